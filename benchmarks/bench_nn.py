"""The integration network at the thesis's settings: accuracy, training time, throughput.

For 4x4, 8x8 and 16x16 grids (6000 meshes, 5800 train / 200 validation,
500 epochs, batch 800) it trains an integrator per recipe and prints

* the validation MSE in the canonical frame (mean over meshes of the per-mesh
  vertex MSE, the thesis's Figure 6.2 figure) beside the thesis's;
* the mean-shape predictor's MSE and our MSE as a share of it (a small error
  that only reflects small deformations would show here);
* training time;
* for 16x16: meshes per second of ``predict_vertices`` (what
  ``integrate --method net`` runs) on a batch of 10,000, and one mesh's latency.

Run from the repository root, nice'd (it takes a while)::

    nice python benchmarks/bench_nn.py                      # the full run
    nice python benchmarks/bench_nn.py --epochs 50 --sizes 4  # a quick look

Datasets and models go to ``--out`` (default /tmp/shapemesh-bench) and are
reused when present (``--retrain`` trains again); the figures also go to
``OUT/bench_nn.json`` and loss curves per size to ``OUT/losses_N.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from shapemesh.cli.common import progress_bar  # noqa: E402  (--progress: the CLI's bar; training draws none)

THESIS = {4: 0.018586, 8: 0.084803, 16: 0.050732}


def dataset(out: Path, n: int, count: int, val: int) -> Path:
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.data.store import open_dataset

    path = out / f"grid{n}_{count}.h5"
    if path.exists():
        with open_dataset(path) as ds:
            if ds.has_features and ds.count == count and len(ds.split("val")) == val and ds.settings.get("seed") == 0:
                return path
    t = time.perf_counter()
    write_dataset(path, GenSettings(size=n, count=count, val=val, seed=0))
    featurize_dataset(path)
    print(f"# generated {path} in {time.perf_counter() - t:.1f} s", flush=True)
    return path


def throughput(model_path: Path, data: Path, batch: int = 10_000, repeats: int = 3) -> dict:
    from shapemesh.data.store import open_dataset
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.integrator import predict_vertices

    m = load_model(model_path, "cpu")
    with open_dataset(data) as ds:
        X = ds.features()
    X = np.resize(X, (batch, X.shape[1]))  # the dataset's meshes, repeated to fill the batch
    predict_vertices(m, X[:1000])
    best = min(_timed(lambda: predict_vertices(m, X)) for _ in range(repeats))
    one = X[0]
    for _ in range(20):
        predict_vertices(m, one)
    lat = sorted(_timed(lambda: predict_vertices(m, one)) for _ in range(200))
    out = {"meshes_per_s": batch / best, "batch_s": best, "latency_ms_median": 1e3 * lat[len(lat) // 2],
           "latency_ms_p90": 1e3 * lat[int(0.9 * len(lat))]}
    try:  # the whole library path of 'integrate --method net' (float64 in, re-canonicalised out)
        from shapemesh.integration import integrate
    except ImportError:
        return out
    nv = len(m.faces) and int(m.faces.max()) + 1

    def run():
        return integrate(X, m.layout, nv, method="net", size=m.size, align=m.align, model=m)

    run()
    out["integrate_meshes_per_s"] = batch / min(_timed(run) for _ in range(repeats))
    lat = sorted(_timed(lambda: integrate(one, m.layout, nv, method="net", size=m.size, align=m.align, model=m))
                 for _ in range(200))
    out["integrate_latency_ms_median"] = 1e3 * lat[len(lat) // 2]
    return out


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/shapemesh-bench"))
    ap.add_argument("--sizes", default="4,8,16")
    ap.add_argument("--recipes", default="thesis,improved")
    ap.add_argument("--epochs", type=int, default=500)
    ap.add_argument("--batch-size", type=int, default=800)
    ap.add_argument("--count", type=int, default=6000)
    ap.add_argument("--val", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2, help="torch threads (the machine: 2 cores)")
    ap.add_argument("--retrain", action="store_true", help="train even where a model of these settings exists")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 4x4, 600 meshes, 5 epochs (make bench)")
    a = ap.parse_args(argv)
    if a.quick:
        a.sizes, a.count, a.val, a.epochs = "4", 600, 100, 5
        a.out = a.out / "quick"

    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.integrator import train_integrator
    from shapemesh.render import plot_losses

    torch.set_num_threads(a.threads)
    a.out.mkdir(parents=True, exist_ok=True)
    sizes = [int(s) for s in a.sizes.split(",")]
    recipes = a.recipes.split(",")
    results = {"settings": vars(a) | {"out": str(a.out)}, "torch": torch.__version__,
               "threads": torch.get_num_threads(), "runs": [], "throughput": {}}
    print(f"{'grid':>5} {'recipe':>9} {'val MSE':>10} {'thesis':>9} {'/thesis':>8} {'mean shape':>10} "
          f"{'share':>7} {'train MSE':>10} {'time':>7}", flush=True)
    for n in sizes:
        data = dataset(a.out, n, a.count, a.val)
        curves = {}
        for r in recipes:
            model = a.out / f"int{n}_{r}_e{a.epochs}_b{a.batch_size}.pt"
            if model.exists() and not a.retrain:
                t = load_model(model).training
                s = {"val_mse": t["val_mse"], "mean_shape_mse": t["mean_shape_mse"], "seconds": t["seconds"],
                     "train_mse": t["history"]["train_loss"][-1]}
            else:
                s = train_integrator(data, model, epochs=a.epochs, batch_size=a.batch_size, recipe=r, seed=0,
                                     device="cpu", progress=progress_bar if a.progress else None)
            share = s["val_mse"] / s["mean_shape_mse"]
            row = {"size": n, "recipe": r, "model": str(model), "thesis_mse": THESIS.get(n)} | s | {"share": share}
            results["runs"].append(row)
            curves[r] = str(model.with_suffix(".losses.csv"))
            vs = f"{s['val_mse'] / THESIS[n]:8.4f}" if n in THESIS else f"{'':>8}"
            print(f"{n:>2}x{n:<2} {r:>9} {s['val_mse']:10.3e} {THESIS.get(n, float('nan')):9.6f} {vs} "
                  f"{s['mean_shape_mse']:10.3e} {100 * share:6.2f}% {s['train_mse']:10.3e} {s['seconds']:6.0f}s",
                  flush=True)
        plot_losses(curves, a.out / f"losses_{n}.png", title=f"integration network, {n}x{n} (MSE)")
        if n == max(sizes):
            for r in recipes:
                tp = throughput(a.out / f"int{n}_{r}_e{a.epochs}_b{a.batch_size}.pt", data)
                results["throughput"][f"{n}_{r}"] = tp
                print(f"# {n}x{n} {r}: {tp['meshes_per_s']:,.0f} meshes/s on a batch of 10,000 "
                      f"({torch.get_num_threads()} threads); one mesh {tp['latency_ms_median']:.3f} ms median, "
                      f"{tp['latency_ms_p90']:.3f} ms p90", flush=True)
                if "integrate_meshes_per_s" in tp:
                    print(f"# {n}x{n} {r}: integrate(method='net'): {tp['integrate_meshes_per_s']:,.0f} meshes/s, "
                          f"one mesh {tp['integrate_latency_ms_median']:.3f} ms median", flush=True)
    (a.out / "bench_nn.json").write_text(json.dumps(results, indent=1))
    print(f"# wrote {a.out / 'bench_nn.json'} and {a.out}/losses_N.png")


if __name__ == "__main__":
    main()
