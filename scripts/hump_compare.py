"""swp's dam break over a triangular hump (docs/terrain/hump.toml) against ANUGA's finest
profiles (docs/terrain/anuga-hump.csv, from scripts/anuga_hump.py): per spacing and bed-slope
form, the relative L1 difference of the y-averaged depth profile at 2, 5 and 10 s, and the
wall time of the run, as a markdown table.

    cargo build --release --bin swp
    python3 scripts/hump_compare.py [--swp target/release/swp] [--spacings 0.04,0.02,0.01]
"""

import argparse
import csv
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TERRAIN = os.path.join(HERE, "..", "docs", "terrain")


def anuga_profiles(path):
    rows = list(csv.DictReader(open(path)))
    finest = min(float(r["dx"]) for r in rows)
    out = {}
    for r in rows:
        if float(r["dx"]) == finest:
            out.setdefault(float(r["t"]), []).append(float(r["depth"]))
    return {t: np.array(v) for t, v in out.items()}, rows[0]["solver"], finest


def scene(spacing, slope):
    text = open(os.path.join(TERRAIN, "hump.toml")).read()
    text = re.sub(r"spacing = [0-9.]+", f'spacing = {spacing}\nbed_slope = "{slope}"', text)
    return text.replace('"hump.npy"', '"' + os.path.join(os.path.abspath(TERRAIN), "hump.npy") + '"')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--swp", default=os.path.join(HERE, "..", "target", "release", "swp"))
    p.add_argument("--spacings", default="0.04,0.02,0.01")
    p.add_argument("--anuga", default=os.path.join(TERRAIN, "anuga-hump.csv"))
    args = p.parse_args(argv)
    reference, solver, dx = anuga_profiles(args.anuga)
    times = sorted(reference)
    print(f"| spacing | bed slope | particles | " + " | ".join(f"L1 at {t:g} s" for t in times) + " | wall s for 10 s |")
    print("|---|---|---|" + "---|" * len(times) + "---|")
    with tempfile.TemporaryDirectory() as work:
        for spacing in (float(s) for s in args.spacings.split(",")):
            for slope in ("point", "kernel"):
                path = os.path.join(work, f"hump-{spacing}-{slope}.toml")
                open(path, "w").write(scene(spacing, slope))
                errors, wall, particles = [], 0.0, 0
                for t in times:
                    out = os.path.join(work, f"out-{spacing}-{slope}-{t}")
                    started = time.perf_counter()
                    run = subprocess.run([args.swp, "simulate", path, "--until", str(t), "--out", out], capture_output=True, text=True)
                    if run.returncode != 0:
                        sys.exit(run.stderr)
                    wall = time.perf_counter() - started
                    particles = re.search(r"(\d+) particles", run.stdout + run.stderr).group(1)
                    profile = np.load(os.path.join(out, "heights.npy")).mean(axis=0)
                    errors.append(np.abs(profile - reference[t]).sum() / np.abs(reference[t]).sum())
                cells = " | ".join(f"{100 * e:.2f} %" for e in errors)
                print(f"| {spacing} | {slope} | {particles} | {cells} | {wall:.1f} |", flush=True)
    print(f"\nAgainst {solver} at dx = {dx} m.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
