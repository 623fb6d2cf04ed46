"""gen and featurize throughput, through the CLI as a user runs them.

Prints wall times of ``shapemesh gen`` and ``shapemesh featurize`` (process
start included) for the thesis's 6000-mesh 16x16 dataset, and for larger grids.

    python benchmarks/bench_data.py [--quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SM = str(Path(sys.executable).with_name("shapemesh"))


def timed(*args) -> float:
    t = time.perf_counter()
    subprocess.run([SM, *map(str, args)], check=True, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller counts")
    ap.add_argument("--out", default=None, help="folder for the datasets (default: a temporary one)")
    a = ap.parse_args()
    out = Path(a.out or tempfile.mkdtemp(prefix="shapemesh-bench-data-"))
    cases = [(16, 600 if a.quick else 6000), (32, 200 if a.quick else 2000), (64, 50 if a.quick else 500)]
    print(f"cores: {os.cpu_count()}")
    print(f"{'grid':>6} {'meshes':>7} {'gen (s)':>8} {'featurize (s)':>14} {'file (MB)':>10} {'features':>9}")
    for n, count in cases:
        p = out / f"d{n}.h5"
        tg = timed("gen", "--size", n, "-n", count, "-o", p)
        tf = timed("featurize", p)
        import h5py

        with h5py.File(p) as f:
            d = f["features"].shape[1]
        print(f"{n:>4}x{n:<2}{count:>7} {tg:>8.2f} {tf:>14.2f} {p.stat().st_size / 2**20:>10.1f} {d:>9}")


if __name__ == "__main__":
    main()
