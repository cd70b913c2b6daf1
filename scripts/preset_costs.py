#!/usr/bin/env python3
"""Which study settings are cheaper than `balanced` and keep a still body at rest.

Reads a `swp bench accuracy` runs.csv (default: docs/accuracy/runs.csv) and prints, per
spacing, the settings whose lattice is stable at rest at their smoothing ratio (square at
H/s 2, 4, 5; hex at 5: docs/validation.md#seeding-lattice), cheapest first: their wall seconds
per simulated second over `balanced`'s (H/s 4, consistent, symplectic Euler, CFL 0.5, square)
averaged over the cases, and their largest and mean error over `balanced`'s.
"""
import collections
import csv
import sys

BALANCED = ("4", "consistent", "symplectic-euler", "0.5", "square", "fixed")
STABLE = {"square": {"2", "4", "5"}, "hex": {"5"}}


def main(path):
    rows = list(csv.DictReader(open(path)))
    headline = lambda r: float(r["front_error"] if r["case"] == "circular-dam-break" else r["l1"])
    cost = lambda r: float(r["wall_per_sim_second"])
    runs = collections.defaultdict(dict)
    for r in rows:
        knobs = (r["smoothing_ratio"], r["kernel"], r["integrator"], r["cfl"], r["lattice"], r["smoothing"])
        runs[(r["spacing"], knobs)][r["case"]] = r
    for spacing in sorted({s for s, _ in runs}, key=float, reverse=True):
        base = runs[(spacing, BALANCED)]
        table = []
        for (s, knobs), by_case in runs.items():
            if s != spacing or by_case.keys() != base.keys() or knobs[0] not in STABLE[knobs[4]]:
                continue
            c = sum(cost(by_case[k]) / cost(base[k]) for k in base) / len(base)
            e = [headline(by_case[k]) / headline(base[k]) for k in base]
            table.append((c, max(e), sum(e) / len(e), knobs))
        print(f"spacing {spacing} m: cost, worst and mean error over balanced's")
        for c, worst, mean, knobs in sorted(table)[:8]:
            print(f"  {c:.2f}  {worst:6.2f}  {mean:6.2f}  H/s {knobs[0]}, {', '.join(knobs[1:])}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/accuracy/runs.csv")
