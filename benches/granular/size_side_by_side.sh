#!/usr/bin/env bash
# Cost against size on the granular side-by-side case, dembond against LIGGGHTS: the
# drop of side_by_side.sh at 20,000 spheres and, with `lattice.py --scale 2`, at
# 160,000 (the same lattice spacing, draw and fall in a box twice as large along each
# axis), each on one core (dembond --threads 1 with rapier's source and with the grid;
# LIGGGHTS one process), one after the other. Prints ns per particle-step for each
# code and size, the large case's cost over the small one's, and the physics at the
# last step (translational kinetic energy, touching sphere-sphere contacts, centre of
# mass height), docs/performance.md's cost against size.
#
#   benches/granular/size_side_by_side.sh [work folder] [steps] [skin (m)]
#
# Defaults: /tmp/dembond-granular-size, 10000 steps, 0.0001. Needs python3 and, for
# its rows, Debian's `liggghts` (skipped with a note where it is missing). Keep the
# machine otherwise idle while it runs.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${1:-/tmp/dembond-granular-size}"
steps="${2:-10000}"
skin="${3:-0.0001}"
mkdir -p "$work"
(cd "$root" && cargo build --release --quiet)
dembond="$root/target/release/dembond"
# shellcheck source=timed.sh
source "$here/timed.sh"

for k in 1 2; do
    d="$work/x$k"
    mkdir -p "$d"
    python3 "$here/lattice.py" "$d" --scale "$k" > /dev/null
    cp "$here/drop.ron" "$here/drop.in" "$d/"
    # drop.ron's floor and four walls, scaled with the box (the same as LIGGGHTS's
    # planes at 0 and `side`).
    plates=$(python3 - "$k" <<'PY'
import sys
k = int(sys.argv[1])
h, c, z = 0.0275 * k, 0.04 * k, 0.0375 * k
w = 0.055 * k + 0.005
sets = [
    ("0", (h, h, -0.005), (c, c, 0.005)),
    ("1", (-0.005, h, z), (0.005, c, c)),
    ("2", (w, h, z), (0.005, c, c)),
    ("3", (h, -0.005, z), (c, 0.005, c)),
    ("4", (h, w, z), (c, 0.005, c)),
]
f = lambda v: "[" + ",".join(repr(x) for x in v) + "]"
print(" ".join(f"--set plates[{i}].center_m={f(ce)} --set plates[{i}].half_extents_m={f(he)}" for i, ce, he in sets))
PY
)
    for src in Rapier Grid; do
        low="$(echo "$src" | tr A-Z a-z)"
        # shellcheck disable=SC2086
        (cd "$d" && timed "dembond$low-x$k" "$dembond" run drop.ron --out "out$low" --overwrite \
            --threads 1 --set "skin_m=$skin" --set "stop.steps=$steps" --set "pair_source=$src" $plates)
    done
    if [ "$have_liggghts" = 1 ]; then
        (cd "$d" && timed "liggghts-x$k" liggghts -in drop.in -log liggghts.log -var skin "$skin" \
            -var nsteps "$steps" -var side "$(python3 -c "print(0.055 * $k)")")
    fi
done

python3 - "$work" "$steps" "$skin" <<'PY'
import json, os, re, sys
work, steps, skin = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
rows = {}
for line in open(os.path.join(work, "results.txt")):
    label, wall, kb = line.split()
    rows[label] = (float(wall), int(kb))
print(f"skin {skin * 1e3:g} mm, {steps} steps, one core")
print("| code | spheres | loop wall (s) | ns per particle-step | peak RSS (MB) | per sphere (KB) | KE (J) | contacts | z of centre (mm) |")
print("|---|---|---|---|---|---|---|---|---|")
cost = {}
for code, name in (("dembondrapier", "dembond, rapier's source"), ("dembondgrid", "dembond, grid"), ("liggghts", "LIGGGHTS")):
    for k in (1, 2):
        label = f"{code}-x{k}"
        if label not in rows:
            continue
        n = 20000 * k ** 3
        if code == "liggghts":
            text = open(os.path.join(work, f"x{k}", "liggghts.log")).read()
            loop = float(re.search(r"Loop time of ([0-9.eE+-]+) on", text).group(1))
            last = [l.split() for l in text.splitlines() if re.match(rf"\s*{steps}\s+{n}\s", l)][-1]
            ke, contacts, zc = float(last[2]), float(last[3]), float(last[4])
        else:
            s = json.load(open(os.path.join(work, f"x{k}", f"out{code[7:]}", "summary.json")))
            loop = s["wall_s"]
            ke, contacts, zc = s["energies"]["kinetic_translation_j"], s["touching_contacts"], s["centre_of_mass_m"][2]
        c = loop / (n * steps) * 1e9
        cost[(code, k)] = c
        kb = rows[label][1]
        print(f"| {name} | {n:,} | {loop:.2f} | {c:.1f} | {kb / 1024:.0f} | {kb / n:.2f} | {ke:.4f} | {contacts:.0f} | {zc * 1e3:.3f} |")
print()
for code, name in (("dembondrapier", "dembond, rapier's source"), ("dembondgrid", "dembond, grid"), ("liggghts", "LIGGGHTS")):
    if (code, 1) in cost and (code, 2) in cost:
        print(f"{name}: 160,000 spheres cost {cost[(code, 2)] / cost[(code, 1)]:.2f}x the 20,000 per particle-step")
PY
