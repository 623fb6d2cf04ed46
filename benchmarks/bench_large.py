"""Large inputs: memory and time of gen, featurize and integrate on a 200,000-mesh dataset.

Runs, as a user would, each as its own process:

    shapemesh gen --size 16 -n 200000 -o large.h5
    shapemesh featurize large.h5                       # in place
    shapemesh integrate large.h5 --method gn --limit 2000 -o large_gn.h5

and prints for each its wall time, its peak resident memory (the process's own,
from the kernel's rusage of the child, as ``/usr/bin/time -v`` reports it; and
the peak of the whole process tree, workers included, sampled from /proc every
50 ms), and the size of what it wrote. gen and featurize stream in blocks of
1024 meshes, so their memory must not grow with -n: compare with ``--quick``
(20,000 meshes). integrate holds its selection in memory; ``--limit`` keeps
the run to minutes (gn takes ~10 ms per 16x16 mesh on stored features).

    python benchmarks/bench_large.py [--quick] [--count N] [--size N] [--limit K] [--out DIR] [--keep]
    python benchmarks/bench_large.py --size 128 --count 100 --no-integrate   # big grids: blocks bounded in bytes

Measured on the development machine (2 cores, 24 GiB), while a training run
used both cores: wall times are under that contention, memory is not affected
by it. Peak RSS in MB (process / process tree):

====================================  ==========  ===========  ===========  ==========
step                                  meshes      wall (s)     peak RSS     file (MB)
====================================  ==========  ===========  ===========  ==========
gen --size 16                         200,000     19.6         142 / 142    1329
gen --size 16                         20,000      2.9          142 / 142    136
featurize (in place)                  200,000     84.7         287 / 284    4390
featurize (in place)                  20,000      7.4          267 / 266    448
integrate --method gn --limit 2000    2,000       60.2         409 / 1012   14
====================================  ==========  ===========  ===========  ==========

gen and featurize do not grow with -n. integrate (2 workers for 2000 meshes)
before it streamed: 1019 / 2230 MB for 2000 meshes, growing ~0.5 MB a mesh;
now it integrates and writes 4096 meshes at a time, and Gauss-Newton solves
chunks of at most ~128 MB of solver state, so it levels off (8x8 grids, one
worker: 348 MB for 1000 meshes, 479 for 4000, 498 for 10,000). The whole
200,000 would take about 40 minutes of gn on two cores.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

SM = str(Path(sys.executable).with_name("shapemesh"))


def tree_rss(pid: int) -> int:
    """Resident bytes of ``pid`` and all its descendants (Linux /proc), 0 if gone."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
            with open(f"/proc/{p}/task/{p}/children") as f:
                todo += [int(x) for x in f.read().split()]
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            pass
    return total


def run(args: list) -> dict:
    """Run ``shapemesh *args``; wall time, peak RSS of the process and of its process tree."""
    t0 = time.perf_counter()
    p = subprocess.Popen([SM, *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak = [0]
    sampling = os.path.exists(f"/proc/{os.getpid()}/task/{os.getpid()}/children")

    def sample():
        while p.poll() is None:
            peak[0] = max(peak[0], tree_rss(p.pid))
            time.sleep(0.05)

    sampler = threading.Thread(target=sample, daemon=True)
    if sampling:
        sampler.start()
    # wait4 gives this child's own rusage (ru_maxrss: its peak resident set, in KiB on Linux).
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    err = p.stderr.read()
    if sampling:
        sampler.join()
    if p.returncode != 0:
        sys.exit(f"shapemesh {' '.join(map(str, args))} failed ({p.returncode}):\n{err}")
    return {"wall": wall, "rss": usage.ru_maxrss * 1024, "tree": peak[0] if sampling else None}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20,000 meshes, integrate 200")
    ap.add_argument("--count", type=int, default=None, help="meshes (default 200000; --quick 20000)")
    ap.add_argument("--size", type=int, default=16, help="grid size (default 16)")
    ap.add_argument("--limit", type=int, default=None, help="meshes to integrate (default 2000; --quick 200)")
    ap.add_argument("--out", default=None, help="folder for the files (default: a temporary one, removed after)")
    ap.add_argument("--keep", action="store_true", help="keep the files")
    ap.add_argument("--no-integrate", action="store_true", help="gen and featurize only (big grids)")
    a = ap.parse_args()
    count = a.count or (20_000 if a.quick else 200_000)
    limit = a.limit or (200 if a.quick else 2000)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="shapemesh-bench-large-"))
    out.mkdir(parents=True, exist_ok=True)
    data, result = out / "large.h5", out / "large_gn.h5"
    mb = 2 ** 20
    print(f"cores: {os.cpu_count()}; {count} meshes of {a.size}x{a.size}; files in {out}")
    print(f"{'step':<44} {'wall (s)':>9} {'peak RSS (MB)':>14} {'tree peak (MB)':>15} {'file (MB)':>10}")
    try:
        steps = [
            (f"gen -n {count} --size {a.size}", ["gen", "--size", a.size, "-n", count, "-o", data], data),
            ("featurize (in place)", ["featurize", data], data),
            (f"integrate --method gn --limit {limit}",
             ["integrate", data, "--method", "gn", "--limit", limit, "-o", result], result),
        ]
        if a.no_integrate:
            steps = steps[:2]
        for name, args, written in steps:
            r = run(args)
            tree = f"{r['tree'] / mb:>15.0f}" if r["tree"] is not None else f"{'n/a':>15}"
            print(f"{name:<44} {r['wall']:>9.1f} {r['rss'] / mb:>14.0f} {tree} {written.stat().st_size / mb:>10.0f}",
                  flush=True)
    finally:
        if not a.keep and not a.out:
            shutil.rmtree(out, ignore_errors=True)
        elif not a.keep:
            for p in (data, result):
                p.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
