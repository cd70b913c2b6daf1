#!/usr/bin/env python3
"""ZFP's fixed-accuracy mode on the fields `swp bench codec --dump DIR` wrote, at the same
bounds, for the README's side-by-side table (pip install zfpy numpy).

    cargo run --release --bin swp -- bench codec --dump /tmp/fields
    python3 scripts/bench_zfp.py /tmp/fields
"""

import pathlib
import statistics
import sys
import time

import numpy as np
import zfpy


def main(argv):
    directory = pathlib.Path(argv[1] if len(argv) > 1 else "/tmp/fields")
    bounds = [float(b) for b in argv[2].split(",")] if len(argv) > 2 else [1e-3, 1e-4]
    reps = 21
    print("| frame | bound | raw | ZFP | ratio | encode | decode | max error |")
    print("|---|---|---|---|---|---|---|---|")
    for path in sorted(directory.glob("field-*.f32"), key=lambda p: int(p.stem.split("-")[1])):
        n = int(path.stem.split("-")[1])
        field = np.fromfile(path, "<f4").reshape(n, n)
        for bound in bounds:
            enc, dec = [], []
            for _ in range(reps):
                t = time.perf_counter()
                packed = zfpy.compress_numpy(field, tolerance=bound)
                enc.append(time.perf_counter() - t)
                t = time.perf_counter()
                back = zfpy.decompress_numpy(packed)
                dec.append(time.perf_counter() - t)
            worst = float(np.max(np.abs(back.astype(np.float64) - field.astype(np.float64))))
            print(
                f"| {n}² | {bound * 1e3:g} mm | {field.nbytes // 1024} kB | {len(packed) / 1024:.1f} kB | "
                f"{field.nbytes / len(packed):.1f}× | {statistics.median(enc) * 1e3:.2f} ms | "
                f"{statistics.median(dec) * 1e3:.2f} ms | {worst * 1e3:.3f} mm |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
