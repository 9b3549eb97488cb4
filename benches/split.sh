#!/usr/bin/env bash
# The cylinder on one process and on two MPI ranks, 1 and 2 threads each, one run
# after another (docs/scaling.md). Needs `cargo build --release --features mpi` and
# Open MPI. Usage: benches/split.sh [extra cylinder options, e.g. --preset paper --max-strain 0.0004]
set -euo pipefail
cd "$(dirname "$0")/.."
B=target/release/dembond
"$B" --version >/dev/null
M="mpirun --allow-run-as-root --oversubscribe -np 2"
OUT=${OUT:-out/split-bench}
mkdir -p "$OUT"
first=""
for cfg in p1 p2 r2t1 r2t2; do
  dir="$OUT/$cfg"
  rm -rf "$dir"
  case $cfg in
    p1) $B --threads 1 cylinder "$@" --out "$dir" --quiet >"$dir.log" 2>&1 ;;
    p2) $B --threads 2 cylinder "$@" --out "$dir" --quiet >"$dir.log" 2>&1 ;;
    r2t1) $M $B --threads 1 cylinder "$@" --out "$dir" --quiet >"$dir.log" 2>&1 ;;
    r2t2) $M $B --threads 2 cylinder "$@" --out "$dir" --quiet >"$dir.log" 2>&1 ;;
  esac
  loop=$(python3 -c "import json;print(round(json.load(open('$dir/summary.json'))['wall_s'],1))")
  same=""
  if [ -z "$first" ]; then first="$dir/stress_strain.csv"; else
    cmp -s "$first" "$dir/stress_strain.csv" && same="same CSV" || same="CSV DIFFERS"; fi
  echo "$cfg: loop $loop s $same"
done
