"""A dam break over a triangular hump in ANUGA, the reference that swp's hump test and
docs/terrain.md compare against: the geometry of the CADAM benchmark (Hiver 2000; a 38 m
channel, 0.75 m of water behind a dam at 15.5 m, a dry bed beyond, a triangular hump 0.4 m
high from 25.5 to 31.5 m), closed by walls at both ends. Writes the y-averaged depth profile
in columns of 0.04 m at t = 2, 5 and 10 s for each cell size, and prints how far each is from
the finest (ANUGA's own convergence) and what it cost.

    pip install anuga
    OMP_NUM_THREADS=1 python3 scripts/anuga_hump.py [--dx 0.04,0.02] [--out docs/terrain/anuga-hump.csv]
"""

import argparse
import csv
import sys
import tempfile
import time

import anuga
import numpy as np

LENGTH, WIDTH = 38.0, 0.2
DAM, RESERVOIR = 15.5, 0.75
HUMP = (25.5, 28.5, 31.5, 0.4)  # foot, peak, foot, height
TIMES = (2.0, 5.0, 10.0)
COLUMN = 0.04


def bed(x):
    """The triangular hump: 0 outside [25.5, 31.5], rising linearly to 0.4 m at 28.5 m."""
    a, peak, b, height = HUMP
    return np.where((x > a) & (x < b), height * (1.0 - np.abs(x - peak) / (peak - a)), 0.0)


def run(dx, workdir):
    m, n = int(round(LENGTH / dx)), max(2, int(round(WIDTH / dx)))
    domain = anuga.rectangular_cross_domain(m, n, len1=LENGTH, len2=WIDTH)
    domain.set_name(f"hump-{dx}")
    domain.set_datadir(workdir)
    domain.set_quantity("elevation", lambda x, y: bed(x))
    domain.set_quantity("friction", 0.0)
    domain.set_quantity("stage", lambda x, y: np.where(x < DAM, RESERVOIR, bed(x)))
    wall = anuga.Reflective_boundary(domain)
    domain.set_boundary({"left": wall, "right": wall, "top": wall, "bottom": wall})
    columns = int(round(LENGTH / COLUMN))
    profiles = {}
    started = time.perf_counter()
    for t in domain.evolve(yieldstep=1.0, finaltime=max(TIMES)):
        if any(abs(t - want) < 1e-9 for want in TIMES):
            x = domain.centroid_coordinates[:, 0]
            q = domain.quantities
            depth = q["stage"].centroid_values - q["elevation"].centroid_values
            bins = np.minimum((x / COLUMN).astype(int), columns - 1)
            profiles[round(t, 6)] = np.bincount(bins, weights=depth, minlength=columns) / np.maximum(
                np.bincount(bins, minlength=columns), 1
            )
    elapsed = time.perf_counter() - started
    return profiles, len(domain.centroid_coordinates), elapsed


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", default="0.04,0.02")
    p.add_argument("--out", help="CSV file (default: stdout)")
    args = p.parse_args(argv)
    dxs = [float(d) for d in args.dx.split(",")]
    runs = {}
    with tempfile.TemporaryDirectory() as work:
        for dx in dxs:
            runs[dx] = run(dx, work)
            print(f"dx={dx}: {runs[dx][1]} triangles, {runs[dx][2]:.1f} s wall for {max(TIMES)} s", file=sys.stderr)
    finest = min(dxs)
    for dx in dxs:
        for t in TIMES:
            a, b = runs[dx][0][t], runs[finest][0][t]
            print(f"dx={dx} t={t}: L1 against dx={finest} {100 * np.abs(a - b).sum() / np.abs(b).sum():.2f} %", file=sys.stderr)
    out = open(args.out, "w", newline="") if args.out else sys.stdout
    w = csv.writer(out)
    w.writerow(["solver", "dx", "t", "x", "depth"])
    centres = (np.arange(int(round(LENGTH / COLUMN))) + 0.5) * COLUMN
    for dx in dxs:
        for t in TIMES:
            for x, h in zip(centres, runs[dx][0][t]):
                w.writerow(["anuga " + anuga.__version__, dx, t, f"{x:.2f}", f"{h:.6f}"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
