"""Training time by torch thread count, on a quiet machine and under load (docs/benchmarks.md, "Threads").

Trains the 8x8 integration network (improved recipe) and the autoencoder over
it for a few epochs, each in a fresh process, with

* torch's default (a thread per core; what every command did before),
* one thread (``OMP_NUM_THREADS=1``),
* the CLI's choice (:func:`shapemesh.cli.common.choose_threads`: the cores the
  one-minute load average leaves free),

first as the machine is, then under load: ``--load K`` busy Python processes
(``while 1: pass``), started for the measurement and stopped after it. Prints a
Markdown table (seconds per epoch) and the load average at each run.

    .venv/bin/python benchmarks/bench_threads.py            # 1500 meshes, 3 epochs, load 2
    .venv/bin/python benchmarks/bench_threads.py --quick    # 400 meshes, 2 epochs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TRAIN = r"""
import json, os, sys, time
mode, data, out, epochs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
import torch
if mode == "auto":
    from shapemesh.cli.common import choose_threads
    choose_threads()
elif mode == "one":
    torch.set_num_threads(1)
from shapemesh.nn.autoencoder import train_autoencoder
from shapemesh.nn.integrator import train_integrator
threads = torch.get_num_threads()
t = time.perf_counter()
train_integrator(data, out + "/int.pt", epochs=epochs, recipe="improved", device="cpu", progress=False)
t_int = time.perf_counter() - t
t = time.perf_counter()
train_autoencoder(data, out + "/int.pt", out + "/ae.pt", epochs=epochs, device="cpu", progress=False)
t_ae = time.perf_counter() - t
print(json.dumps({"threads": threads, "integrator": t_int / epochs, "autoencoder": t_ae / epochs}))
"""


def run(mode: str, data: Path, out: Path, epochs: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["PYTHONPATH"] = str(ROOT)
    load = os.getloadavg()[0]
    r = subprocess.run([sys.executable, "-c", TRAIN, mode, str(data), str(out), str(epochs)], env=env,
                       capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        raise SystemExit(r.stderr)
    return {**json.loads(r.stdout.strip().splitlines()[-1]), "load": load}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=1500)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--load", type=int, default=2, help="busy processes for the loaded runs")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each, interleaved; the fastest is kept (the "
                    "machine's other work only slows a run down)")
    ap.add_argument("--quick", action="store_true", help="400 meshes, 2 epochs")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.quick:
        a.count, a.epochs = 400, 2
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    cores = len(os.sched_getaffinity(0))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "grids8.h5"
        write_dataset(data, GenSettings(size=8, count=a.count, seed=0))
        featurize_dataset(data)
        for state in ("as it is", f"{a.load} busy processes"):
            busy = []
            if state != "as it is":
                busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(a.load)]
                # let the one-minute load average see them (choose_threads reads it)
                t0 = time.time()
                while os.getloadavg()[0] < a.load - 0.5 and time.time() - t0 < 90:
                    time.sleep(2)
            try:
                best = {}
                for k in range(a.repeat):
                    for mode in ("default", "one", "auto"):
                        out = Path(tmp) / f"{mode}-{len(rows)}-{k}"
                        out.mkdir()
                        r = run(mode, data, out, a.epochs)
                        print(f"  ({state}, {mode}, run {k + 1}: {r})", flush=True)
                        if mode not in best or r["integrator"] + r["autoencoder"] < \
                                best[mode]["integrator"] + best[mode]["autoencoder"]:
                            best[mode] = r
                for mode, r in best.items():
                    rows.append({"machine": state, "mode": mode, **r})
                    print(f"{state:>18} {mode:>8}: {r['threads']} threads, integrator {r['integrator']:.2f} s/epoch, "
                          f"autoencoder {r['autoencoder']:.2f} s/epoch (load average {r['load']:.2f})", flush=True)
            finally:
                for p in busy:
                    p.kill()
                    p.wait()
    names = {"default": "torch's default", "one": "1 thread", "auto": "shapemesh's choice"}
    print(f"\n{a.count} 8x8 meshes, {a.epochs} epochs each, {cores} cores, seconds per epoch (the fastest of "
          f"{a.repeat})\n")
    print("| machine | threads | integrator | autoencoder | load average at start |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['machine']} | {names[r['mode']]}: {r['threads']} | {r['integrator']:.2f} | "
              f"{r['autoencoder']:.2f} | {r['load']:.2f} |")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
