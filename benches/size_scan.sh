#!/bin/bash
# Cost and memory against size (docs/performance.md, "Cost and memory against size"):
# the default preset at radii 1.25, 0.75 and 0.5 mm (9,869 to 161,100 particles) run
# to the first 1e-4 of strain, each under /usr/bin/time -v; prints ns per particle-step
# (whole and per stage, from summary.json), peak RSS and RSS per particle.
# Usage: benches/size_scan.sh [workdir]   (from the repository root, after
# `cargo build --release`; needs python3 and GNU time). Options for every run go in
# EXTRA, e.g. EXTRA="--pair-source grid".
set -euo pipefail
D=${DEMBOND:-target/release/dembond}
W=${1:-/tmp/dembond-size-scan}
mkdir -p "$W"
python3 -c "import time; t=time.time(); s=0
for i in range(10**7): s+=i
print('machine speed: python 1e7 loop', round(time.time()-t,2),'s')"
for R in 1.25 0.75 0.5; do
  rm -rf "$W/size-$R"
  /usr/bin/time -v "$D" cylinder --radius-mm $R --max-strain 0.0001 --vtk-frames 0 \
    ${EXTRA:-} --out "$W/size-$R" --quiet > "$W/size-$R.log" 2> "$W/size-$R.time"
  python3 - "$W" "$R" <<'PY'
import json, re, sys
w, r = sys.argv[1], sys.argv[2]
s = json.load(open(f'{w}/size-{r}/summary.json'))
t = open(f'{w}/size-{r}.time').read()
rss = int(re.search(r'Maximum resident set size \(kbytes\): (\d+)', t).group(1))
n, steps = s['particles'], s['steps']
f = lambda x: round(1e9 * x / (n * steps))
st = {k: f(v) for k, v in s['stage_wall_s'].items()}
print(f"radius {r} mm: {n} particles, packing {s['packing_wall_s']:.1f} s, {steps} steps, "
      f"ns per particle-step {f(s['wall_s'])} (stages {st}), peak RSS {rss // 1024} MB, "
      f"{rss / n:.1f} KB per particle")
PY
done
