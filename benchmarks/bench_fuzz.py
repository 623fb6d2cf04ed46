"""Fuzz the OBJ reader and grid recognition at scale (tests/test_fuzz.py, more files).

Prints how many mutated files ended at each stage (refused by the reader,
refused as a quad mesh, a quad mesh but not a grid, a grid) and how many
crashed (raised anything but ShapemeshError), with the first crashes' inputs,
and the time taken.

    python benchmarks/bench_fuzz.py [--count N] [--seed S] [--quick]

Measured (2 cores shared with a training run): 200,000 files, seed 0, 224.6 s
(1.1 ms a file): refused by the reader 154,963 (77.5%), read but refused as a
quad mesh 18,568 (9.3%), a quad mesh but not a grid 3,726 (1.9%), a grid
22,743 (11.4%), crashes 0. ``--quick`` (10,000): 7.5 s, 0 crashes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tests.test_fuzz

from tests.test_fuzz import fuzz  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200_000, help="mutated files (default 200000)")
    ap.add_argument("--seed", type=int, default=0, help="seeds the mutations (default 0)")
    ap.add_argument("--quick", action="store_true", help="10000 files")
    a = ap.parse_args()
    count = 10_000 if a.quick else a.count
    t0 = time.perf_counter()
    outcomes, crashes = fuzz(count, seed=a.seed)
    seconds = time.perf_counter() - t0
    print(f"{count} mutated OBJ files, seed {a.seed}: {seconds:.1f} s ({1e6 * seconds / count:.0f} us per file)")
    for name in ("refused by the reader", "read, refused as a quad mesh", "quad mesh, not a grid", "grid", "crash"):
        print(f"  {name:<30} {outcomes.get(name, 0):>8} ({100 * outcomes.get(name, 0) / count:5.1f}%)")
    for e, tb, data in crashes[:5]:
        print(f"\ncrash: {e}\n{tb}input: {data[:400]!r}")
    return 1 if crashes else 0


if __name__ == "__main__":
    sys.exit(main())
