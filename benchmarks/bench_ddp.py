"""Training on several processes (torchrun, DistributedDataParallel, gloo) against one process.

Makes a small dataset (``gen`` then ``featurize``), trains the integrator with
the same command on one process and under
``torchrun --standalone --nproc-per-node N -m shapemesh train integrator``,
and prints, per batch size, the validation MSE (canonical frame, from the
model file), its ratio to the one-process run's, the training time the run
records and the wall time of the whole command (process start, imports,
data loading and, for torchrun, joining the group included).

One process runs with torch's own thread count and with one thread (what
torchrun gives each of its processes); the goal is a validation MSE within 5%
of one process's. With ``--repeat K`` the times are the fastest of K runs
(other jobs on shared cores make single timings noisy). Run from the
repository root::

    python benchmarks/bench_ddp.py                      # 4x4, 1200 meshes, 30 epochs
    python benchmarks/bench_ddp.py --quick              # a few seconds
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# torchrun's variables must not leak into the runs from an outer launcher
TORCHRUN_ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE", "GROUP_RANK", "MASTER_ADDR", "MASTER_PORT",
                "TORCHELASTIC_RUN_ID")


def run(args: list, nproc: int = 1, threads: int | None = None) -> float:
    """Run ``python -m shapemesh ARGS`` (under torchrun when nproc > 1); its wall time in seconds."""
    env = {k: v for k, v in os.environ.items() if k not in TORCHRUN_ENV}
    env.pop("OMP_NUM_THREADS", None)
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}"] \
        if nproc > 1 else [sys.executable]
    t0 = time.perf_counter()
    r = subprocess.run([*launcher, "-m", "shapemesh", *map(str, args)], env=env, cwd=ROOT, capture_output=True,
                       text=True)
    if r.returncode:
        sys.exit(f"failed ({r.returncode}): {' '.join(map(str, args))}\n{r.stderr[-2000:]}")
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=4)
    p.add_argument("--count", type=int, default=1200)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, nargs="+", default=[100, 800])
    p.add_argument("--recipe", default="improved")
    p.add_argument("--nproc", type=int, default=2)
    p.add_argument("--repeat", type=int, default=1,
                   help="run each configuration this many times; the times are the fastest (shared cores are noisy)")
    p.add_argument("--quick", action="store_true", help="300 meshes, 3 epochs, batch 100")
    a = p.parse_args(argv)
    if a.quick:
        a.count, a.epochs, a.batch_size = 300, 3, [100]

    import torch

    from shapemesh.nn.checkpoint import load_model

    print(f"integrator {a.size}x{a.size}, {a.count} meshes, {a.epochs} epochs, recipe {a.recipe}; "
          f"{os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads by default)")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data.h5"
        run(["gen", "--size", a.size, "-n", a.count, "--seed", 0, "-o", data])
        run(["featurize", data])
        configs = [("1 process", 1, None), ("1 process, 1 thread", 1, 1),
                   (f"{a.nproc} processes (torchrun), 1 thread each", a.nproc, 1)]
        print(f"\n{'batch':>5}  {'run':<38} {'val MSE':>10} {'ratio':>9} {'train s':>8} {'wall s':>7}")
        for batch in a.batch_size:
            base = None
            for label, nproc, threads in configs:
                walls, seconds = [], []
                for i in range(a.repeat):
                    out = Path(tmp) / f"m{batch}-{nproc}-{threads}-{i}.pt"
                    walls.append(run(["train", "integrator", data, "-o", out, "--epochs", a.epochs, "--batch-size",
                                      batch, "--recipe", a.recipe, "--device", "cpu"], nproc, threads))
                    t = load_model(out).training
                    seconds.append(t["seconds"])
                wall = min(walls)
                base = t["val_mse"] if base is None else base
                print(f"{batch:>5}  {label:<38} {t['val_mse']:>10.4g} {t['val_mse'] / base:>9.6f} "
                      f"{min(seconds):>8.1f} {wall:>7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
