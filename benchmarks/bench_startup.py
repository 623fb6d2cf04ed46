"""What one command costs to start: CPU time, peak memory and the heavy modules it loads (issue 29).

Runs each command through the console script's entry point (``shapemesh.__main__.main``) in a fresh process, ``--repeat``
times, and prints per command the median and range of its CPU time (user + system, the process's own
``rusage``), its peak resident memory, the wall time, and which of torch, h5py, matplotlib, scipy and
pydantic it had imported at exit. The commands are the ones a live loop or a script calls on one mesh:
``constrain --method project`` of the hypar (no model), ``info`` and ``integrate --method gn`` of it,
and ``--help``.

Run: ``python benchmarks/bench_startup.py`` (``--quick``: 3 runs each; ``--repeat N``; ``--tree PATH``: measure
another checkout, e.g. an earlier commit's worktree, with this interpreter).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HYPAR = ROOT / "tests" / "data" / "hypar.obj"
HEAVY = ("torch", "h5py", "matplotlib", "scipy", "pydantic")

# The child: the console script's entry point (an earlier checkout's __main__ imports its cli's main), then (at exit, whether the command succeeded or not) its
# rusage and the top-level modules it holds, as JSON on the file REPORT.
CHILD = """
import atexit, json, resource, sys, time
t0 = time.perf_counter()
def report():
    r = resource.getrusage(resource.RUSAGE_SELF)
    with open(REPORT, "w") as f:
        json.dump({"cpu": r.ru_utime + r.ru_stime, "rss_mb": r.ru_maxrss / 1024, "wall": time.perf_counter() - t0,
                   "modules": sorted({m.split(".")[0] for m in sys.modules})}, f)
atexit.register(report)
sys.argv = ["shapemesh", *ARGS]
from shapemesh.__main__ import main
main()
"""


def run_once(args: list[str], folder: Path, tree: Path = ROOT) -> dict:
    """One fresh process of ``shapemesh ARGS`` (from ``tree``'s root, so that checkout is imported)."""
    report = folder / "report.json"
    code = f"REPORT, ARGS = {str(report)!r}, {args!r}\n" + CHILD
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    r = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"shapemesh {' '.join(args)} failed (exit {r.returncode}): {r.stderr.strip()}")
    return json.loads(report.read_text())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=7, help="fresh processes per command (default 7)")
    p.add_argument("--quick", action="store_true", help="3 runs each")
    p.add_argument("--tree", type=Path, default=ROOT, help="the checkout to measure (default: this one)")
    a = p.parse_args()
    repeat = 3 if a.quick else a.repeat
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        commands = {
            "constrain --method project": ["constrain", str(HYPAR), "--fix-plane", "x=0.3", "--row", "0",
                                           "--method", "project", "-o", str(d / "c.obj")],
            "info": ["info", str(HYPAR)],
            "integrate --method gn": ["integrate", str(HYPAR), "-o", str(d / "i.obj"), "--method", "gn"],
            "--help": ["--help"],
        }
        print(f"{a.tree}: load average {os.getloadavg()[0]:.2f}; {repeat} fresh processes each; "
              f"python {sys.version.split()[0]}; wall from the child's first line")
        print(f"{'command':28s} {'CPU s median (range)':24s} {'wall s':>7s} {'peak MB':>8s}  heavy modules loaded")
        for name, args in commands.items():
            runs = [run_once(args, d, a.tree) for _ in range(repeat)]
            cpu = sorted(r["cpu"] for r in runs)
            heavy = [m for m in HEAVY if m in runs[0]["modules"]]
            print(f"{name:28s} {statistics.median(cpu):5.2f} ({cpu[0]:.2f}-{cpu[-1]:.2f})          "
                  f"{statistics.median(r['wall'] for r in runs):7.2f} {max(r['rss_mb'] for r in runs):8.0f}  "
                  f"{', '.join(heavy) or '-'}")
        print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
