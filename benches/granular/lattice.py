#!/usr/bin/env python3
"""The granular side-by-side case's initial state, for dembond and LIGGGHTS alike.

20,000 spheres (radius 1 mm, density 2400 kg/m^3) on a 25 x 25 x 32 cubic lattice of
spacing 2.2 mm whose first site is at (1.1, 1.1, 1.1) mm, x running fastest, then y,
then z. Each coordinate is moved by a uniform draw in [-0.05, 0.05] mm from Python's
Mersenne Twister seeded with 12345, drawn x, y, z for one sphere after another (the
lattice the LIGGGHTS, LAMMPS and Yade runs of this case were made from). Every sphere
starts at (0, 0, -1) m/s.

Writes, in the folder given (default: the current one):
  lattice.data  LIGGGHTS `read_data`, atom_style granular (id type diameter density x y z)
  lattice.csv   dembond's packing file, x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s

With `--scale K` (an integer, default 1) the lattice has K times as many sites along
each axis (25K x 25K x 32K, K^3 x 20,000 spheres) in a box K times as large, drawn
the same way: the case at K^3 times the size, for cost against size
(`size_side_by_side.sh`).

Usage: python3 lattice.py [folder] [--scale K]
"""
import os
import random
import sys

CELLS = (25, 25, 32)
SPACING_M = 2.2e-3
FIRST_M = 1.1e-3
RADIUS_M = 1.0e-3
DENSITY = 2400.0
JITTER_M = 0.05e-3
BOX_M = (0.055, 0.055, 0.075)


def sites(scale=1):
    draw = random.Random(12345)
    nx, ny, nz = (c * scale for c in CELLS)
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                yield tuple(
                    FIRST_M + SPACING_M * n + draw.uniform(-JITTER_M, JITTER_M)
                    for n in (i, j, k)
                )


def main():
    args = sys.argv[1:]
    scale = 1
    if "--scale" in args:
        k = args.index("--scale")
        scale = int(args[k + 1])
        if scale < 1:
            sys.exit(f"--scale must be a whole number of at least 1, not {scale}")
        del args[k : k + 2]
    folder = args[0] if args else "."
    os.makedirs(folder, exist_ok=True)
    box = tuple(b * scale for b in BOX_M)
    centres = list(sites(scale))
    with open(os.path.join(folder, "lattice.data"), "w") as f:
        f.write("granular side-by-side lattice (benches/granular/lattice.py)\n\n")
        f.write(f"{len(centres)} atoms\n1 atom types\n\n")
        f.write(f"0.0 {box[0]!r} xlo xhi\n0.0 {box[1]!r} ylo yhi\n0.0 {box[2]!r} zlo zhi\n\n")
        f.write("Atoms\n\n")
        for n, (x, y, z) in enumerate(centres, 1):
            f.write(f"{n} 1 {2 * RADIUS_M!r} {DENSITY!r} {x!r} {y!r} {z!r}\n")
    with open(os.path.join(folder, "lattice.csv"), "w") as f:
        f.write("x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s\n")
        for x, y, z in centres:
            f.write(f"{x!r},{y!r},{z!r},{RADIUS_M!r},0.0,0.0,-1.0\n")
    print(f"{len(centres)} spheres written to {folder}")


if __name__ == "__main__":
    main()
