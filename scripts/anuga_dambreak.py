"""The dam breaks of `swp bench accuracy` (Ritter: 1 m on a dry bed; Stoker: 1 m against 0.1 m;
dam at x = 5 m in a 10 m channel, to 0.4 s) in ANUGA, a finite-volume shallow-water code, on
this machine: the relative L1 error of the y-averaged depth profile against the same exact
solutions, and the wall time per simulated second.

    pip install anuga
    python3 scripts/anuga_dambreak.py [--dx 0.04,0.02,0.01] [--out anuga.csv]
"""

import argparse
import csv
import math
import os
import sys
import tempfile
import time

import anuga
import numpy as np

G = 9.81


def ritter(x, t, h0=1.0, x0=5.0):
    c0 = math.sqrt(G * h0)
    xi = (x - x0) / t
    return np.where(xi <= -c0, h0, np.where(xi < 2 * c0, (2 * c0 - xi) ** 2 / (9 * G), 0.0))


def stoker_middle(h0, h1):
    """Middle depth: 2(c0 - cm) = S (1 - h1/hm), S = sqrt(g hm (hm + h1) / (2 h1)) (as src/analytic.rs)."""
    c0 = math.sqrt(G * h0)
    f = lambda hm: 2 * (c0 - math.sqrt(G * hm)) - math.sqrt(G * hm * (hm + h1) / (2 * h1)) * (1 - h1 / hm)
    lo, hi = h1, h0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def stoker(x, t, h0=1.0, h1=0.1, x0=5.0):
    hm = stoker_middle(h0, h1)
    c0, cm = math.sqrt(G * h0), math.sqrt(G * hm)
    um = 2 * (c0 - cm)
    s = math.sqrt(G * hm * (hm + h1) / (2 * h1))
    xi = (x - x0) / t
    fan = (2 * c0 - xi) ** 2 / (9 * G)
    return np.where(xi <= -c0, h0, np.where(xi < um - cm, fan, np.where(xi < s, hm, h1)))


def run(case, dx, workdir):
    length, width = 10.0, 0.2
    m, n = int(round(length / dx)), max(2, int(round(width / dx)))
    domain = anuga.rectangular_cross_domain(m, n, len1=length, len2=width)
    domain.set_name(f"{case}-{dx}")
    domain.set_datadir(workdir)
    domain.set_quantity("elevation", 0.0)
    domain.set_quantity("friction", 0.0)
    low = 0.0 if case == "ritter" else 0.1
    domain.set_quantity("stage", lambda x, y: np.where(x < 5.0, 1.0, low))
    wall = anuga.Reflective_boundary(domain)
    domain.set_boundary({"left": wall, "right": wall, "top": wall, "bottom": wall})
    end = 0.4
    started = time.perf_counter()
    steps = 0
    for _ in domain.evolve(yieldstep=end, finaltime=end):
        steps += 1
    elapsed = time.perf_counter() - started
    x = domain.centroid_coordinates[:, 0]
    depth = domain.quantities["stage"].centroid_values - domain.quantities["elevation"].centroid_values
    # The y-averaged profile in columns of dx, as swp rasters it.
    bins = np.minimum((x / dx).astype(int), m - 1)
    profile = np.bincount(bins, weights=depth, minlength=m) / np.maximum(np.bincount(bins, minlength=m), 1)
    centres = (np.arange(m) + 0.5) * dx
    exact = ritter(centres, end) if case == "ritter" else stoker(centres, end)
    l1 = float(np.abs(profile - exact).sum() / np.abs(exact).sum())
    return {
        "case": case,
        "solver": "anuga " + anuga.__version__,
        "dx": dx,
        "triangles": len(x),
        "wall_seconds": elapsed,
        "wall_per_sim_second": elapsed / end,
        "l1": l1,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dx", default="0.04,0.02,0.01")
    p.add_argument("--out", help="CSV file (default: stdout)")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for case in ("ritter", "stoker"):
            for dx in (float(d) for d in args.dx.split(",")):
                rows.append(run(case, dx, work))
                print(f"{case} dx={dx}: L1 {100 * rows[-1]['l1']:.2f} %, {rows[-1]['wall_per_sim_second']:.3f} s per simulated s, {rows[-1]['triangles']} triangles", file=sys.stderr)
    out = open(args.out, "w", newline="") if args.out else sys.stdout
    w = csv.DictWriter(out, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
