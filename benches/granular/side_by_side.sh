#!/usr/bin/env bash
# The granular side-by-side case, dembond against LIGGGHTS, on this machine:
# each skin (0.4 mm, 0.1 mm) on one core (dembond --threads 1, LIGGGHTS one process)
# and on two (dembond --threads 2, and two MPI ranks of one thread where the `mpi`
# feature builds; LIGGGHTS two MPI ranks), run one after the other.
# Prints one table: wall time of the time loop (dembond: the run's wall_s, which
# includes its output records; LIGGGHTS: its "Loop time"), ns per particle-step, peak resident
# memory, and the physics at the last step (translational kinetic energy, touching
# sphere-sphere contacts, centre of mass height).
#
#   benches/granular/side_by_side.sh [work folder] [steps]
#
# Needs python3, Debian's `liggghts` and, for two ranks, `openmpi-bin`
# (apt-get install liggghts openmpi-bin). Runs missing a tool are skipped with a note.
# Keep the machine otherwise idle while it runs: the ratios are only worth anything
# when both codes see the same machine.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${1:-/tmp/dembond-granular}"
steps="${2:-20000}"
mkdir -p "$work"
(cd "$root" && cargo build --release --quiet)
dembond="$root/target/release/dembond"
# dembond on two MPI ranks too, where Open MPI's compiler wrapper is there to build
# the `mpi` feature (apt-get install libopenmpi-dev libclang-dev).
dembond_mpi=""
if command -v mpicc > /dev/null && command -v mpirun > /dev/null; then
    if (cd "$root" && cargo build --release --quiet --features mpi --bin dembond-mpi); then
        dembond_mpi="$root/target/release/dembond-mpi"
    else
        echo "note: dembond-mpi did not build: its two-rank runs are skipped"
    fi
else
    echo "note: no mpicc/mpirun: dembond's two-rank runs are skipped (apt-get install openmpi-bin libopenmpi-dev libclang-dev)"
fi
python3 "$here/lattice.py" "$work" > /dev/null
cp "$here/drop.ron" "$here/drop.in" "$work/"
cd "$work"

# shellcheck source=timed.sh
source "$here/timed.sh"
have_mpirun=1; command -v mpirun > /dev/null || { have_mpirun=0; echo "note: mpirun not installed: two-rank runs are skipped (apt-get install openmpi-bin)"; }

for skin in 0.0004 0.0001; do
    for threads in 1 2; do
        timed "dembond-$skin-$threads" "$dembond" run drop.ron --out "out-$skin-$threads" \
            --overwrite --threads "$threads" --set "skin_m=$skin" --set "stop.steps=$steps"
        # The same with the pair sources that hold no rapier bodies (the same bits):
        # parry's BVH, and the grid of cells (LIGGGHTS's binning).
        for src in Bvh Grid; do
            low="$(echo "$src" | tr A-Z a-z)"
            timed "dembond$low-$skin-$threads" "$dembond" run drop.ron --out "out$low-$skin-$threads" \
                --overwrite --threads "$threads" --set "skin_m=$skin" --set "stop.steps=$steps" \
                --set "pair_source=$src"
        done
        if [ "$threads" = 2 ] && [ -n "$dembond_mpi" ]; then
            timed "dembond-$skin-r2" mpirun --allow-run-as-root --oversubscribe -np 2 \
                "$dembond_mpi" --threads 1 run drop.ron --out "out-$skin-r2" --overwrite \
                --set "skin_m=$skin" --set "stop.steps=$steps"
            timed "dembondgrid-$skin-r2" mpirun --allow-run-as-root --oversubscribe -np 2 \
                "$dembond_mpi" --threads 1 run drop.ron --out "outgrid-$skin-r2" --overwrite \
                --set "skin_m=$skin" --set "stop.steps=$steps" --set pair_source=Grid
        fi
        if [ "$have_liggghts" = 1 ]; then
            if [ "$threads" = 1 ]; then
                timed "liggghts-$skin-1" liggghts -in drop.in -log "liggghts-$skin-1.log" \
                    -var skin "$skin" -var nsteps "$steps"
            elif [ "$have_mpirun" = 1 ]; then
                timed "liggghts-$skin-2" mpirun --allow-run-as-root --oversubscribe -np 2 \
                    liggghts -in drop.in -log "liggghts-$skin-2.log" -var skin "$skin" \
                    -var nsteps "$steps"
            fi
        fi
    done
done

python3 - "$work" "$steps" <<'PY'
import json, os, re, sys
work, steps = sys.argv[1], int(sys.argv[2])
n = 20000
rows = {}
ratios = []
for line in open(os.path.join(work, "results.txt")):
    label, wall, kb = line.split()
    rows[label] = (float(wall), int(kb))
print(f"| code | skin (mm) | cores | loop wall (s) | ns per particle-step | ms per pair-list update | peak RSS (MB) | KE (J) | contacts | z of centre (mm) |")
print("|---|---|---|---|---|---|---|---|---|---|")
for skin in ("0.0004", "0.0001"):
    loops = {}
    for cores in (1, 2):
        for kind, prefix, suffix, name in (("dembond", "", f"{cores}", "dembond"),
                                           ("dembondbvh", "bvh", f"{cores}", "dembond, pair_source Bvh"),
                                           ("dembondgrid", "grid", f"{cores}", "dembond, pair_source Grid"),
                                           ("dembond-r2", "", "r2", "dembond, 2 MPI ranks"),
                                           ("dembondgrid-r2", "grid", "r2", "dembond, 2 MPI ranks, Grid")):
            label = f"dembond{prefix}-{skin}-{suffix}"
            if label not in rows or (kind.endswith("-r2") and cores != 2):
                continue
            s = json.load(open(os.path.join(work, f"out{prefix}-{skin}-{suffix}", "summary.json")))
            loop = s["wall_s"]
            loops[(kind, cores)] = loop
            per_rank = " per rank" if kind.endswith("-r2") else ""
            # Split: rank 0's stage time over rank 0's own updates.
            u = s["ranks"][0]["pair_list_updates"] if s.get("ranks") else s["pair_list_updates"]
            per_update = s["stage_wall_s"]["pairs"] / max(u["full"] + u["partial"], 1) * 1e3
            print(f"| {name} | {float(skin)*1e3:g} | {cores} | {loop:.2f} | {loop/(n*steps)*1e9:.1f} | {per_update:.1f} | "
                  f"{rows[label][1]/1024:.0f}{per_rank} | {s['energies']['kinetic_translation_j']:.4f} | "
                  f"{s['touching_contacts']} | {s['centre_of_mass_m'][2]*1e3:.3f} |")
        label = f"liggghts-{skin}-{cores}"
        log = os.path.join(work, f"{label}.log")
        if label in rows and os.path.exists(log):
            text = open(log).read()
            m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs", text)
            loop = float(m.group(1))
            loops[("liggghts", cores)] = loop
            last = [l.split() for l in text.splitlines() if re.match(rf"\s*{steps}\s+{n}\s", l)][-1]
            neigh = float(re.search(r"Neigh time \(%\) = ([0-9.eE+-]+)", text).group(1))
            builds = int(re.search(r"Neighbor list builds = (\d+)", text).group(1))
            print(f"| LIGGGHTS | {float(skin)*1e3:g} | {cores} | {loop:.2f} | {loop/(n*steps)*1e9:.1f} | {neigh/max(builds,1)*1e3:.1f} | "
                  f"{rows[label][1]/1024:.0f}{' per rank' if cores == 2 else ''} | {float(last[2]):.4f} | "
                  f"{float(last[3]):.0f} | {float(last[4])*1e3:.3f} |")
    for cores in (1, 2):
        for kind, how in (("dembond", f"{cores} thread(s)"), ("dembondbvh", f"{cores} thread(s), pair_source Bvh"),
                          ("dembondgrid", f"{cores} thread(s), pair_source Grid"),
                          ("dembond-r2", "2 MPI ranks"), ("dembondgrid-r2", "2 MPI ranks, pair_source Grid")):
            if (kind, cores) in loops and ("liggghts", cores) in loops:
                r = loops[("liggghts", cores)] / loops[(kind, cores)]
                ratios.append(f"skin {float(skin)*1e3:g} mm, {cores} core(s): LIGGGHTS time / dembond ({how}) time = {r:.2f}")
print()
print("\n".join(ratios))
PY
