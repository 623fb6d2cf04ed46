"""The feature autoencoder: reconstruction through the latent space, per recipe and latent size.

For each grid size it trains autoencoders over the same frozen integrator and
prints, on the validation split,

* the **shape error** of a reconstruction (encode, decode, integrate by the
  network and by ``net+gn``; RMS vertex error after a rigid alignment over the
  bounding-box diagonal): the goal of the improved recipe is at most 0.5%;
* the same for **PCA** with as many components as the latent size (the
  simplest honest baseline: a linear autoencoder) and for the integrator on
  the true features (the floor the network alone sets);
* **spikes**: the largest validation loss after the 10th epoch over the best
  before it (the goal is below 2);
* training time.

Run from the repository root, nice'd; datasets and integrators of
``make reproduce`` are reused when given (``--data-dir reproduce``)::

    nice python benchmarks/bench_autoencoder.py --sizes 8 --latent 32 256 --epochs 60
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def pca_errors(X, V, train, val, k, net):
    from shapemesh.geometry.align import relative_rms
    from shapemesh.nn.autoencoder import principal_basis
    from shapemesh.nn.integrator import predict_vertices
    from shapemesh.nn.training_data import feature_statistics

    mean, scale = feature_statistics(X[train].astype(np.float64))
    B = principal_basis((X[train] - mean) / scale, k)           # (D, k), the model's own PCA (unsymmetrised)
    R = ((X[val] - mean) / scale) @ B @ B.T * scale + mean
    return float(relative_rms(predict_vertices(net, R.astype(np.float32)), V[val]).mean())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 16])
    p.add_argument("--latent", type=int, nargs="+", default=[16, 32, 64, 256])
    p.add_argument("--recipes", nargs="+", default=["improved"])
    p.add_argument("--epochs", type=int, default=None, help="default: each recipe's")
    p.add_argument("--data-dir", type=Path, default=Path("reproduce"),
                   help="folder with gridsN.h5 and intN-improved.pt (make reproduce's)")
    p.add_argument("--out", type=Path, default=Path("/tmp/shapemesh-bench-ae"))
    p.add_argument("--gn", action="store_true", help="also integrate by net+gn (slow at 16x16)")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)

    from shapemesh.data.store import open_dataset
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.geometry.align import relative_rms
    from shapemesh.nn.integrator import predict_vertices
    from shapemesh.report import spike_ratio
    from shapemesh.shape_space import reconstruct_features

    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    print("| grid | recipe | latent | epochs | best epoch | spikes | net | net+gn | PCA (net) | train s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in a.sizes:
        data, int_path = a.data_dir / f"grids{n}.h5", a.data_dir / f"int{n}-improved.pt"
        net = load_model(int_path, "cpu")
        with open_dataset(data) as ds:
            tr, va = ds.split("train"), ds.split("val")
            X, V = ds.features(), ds.vertices()
        floor = float(relative_rms(predict_vertices(net, X[va]), V[va]).mean())
        print(f"| {n}x{n} | integrator on true features | - | - | - | - | {100 * floor:.2f}% | 0 | - | - |",
              flush=True)
        for recipe in a.recipes:
            for k in a.latent:
                out = a.out / f"ae{n}-{recipe}-{k}.pt"
                t0 = time.perf_counter()
                s = train_autoencoder(data, int_path, out, recipe=recipe, latent=k, epochs=a.epochs,
                                      device="cpu", progress=False)
                secs = time.perf_counter() - t0
                m = load_model(out, "cpu")
                hist = m.training["history"]
                e_net = float(relative_rms(reconstruct_features(m, X[va], method="net").V, V[va]).mean())
                e_gn = float(relative_rms(reconstruct_features(m, X[va], method="net+gn").V, V[va]).mean()) \
                    if a.gn else float("nan")
                e_pca = pca_errors(X, V, tr, va, k, net)
                row = {"size": n, "recipe": recipe, "latent": k, "epochs": s["epochs"], "best_epoch": s["best_epoch"],
                       "spikes": spike_ratio(hist["val_loss"]), "net": e_net, "net_gn": e_gn, "pca": e_pca,
                       "floor": floor, "seconds": secs, "val_feature_mse": s["val_feature_mse"]}
                rows.append(row)
                print(f"| {n}x{n} | {recipe} | {k} | {s['epochs']} | {s['best_epoch']} | {row['spikes']:.2f} | "
                      f"{100 * e_net:.2f}% | {100 * e_gn:.2f}% | {100 * e_pca:.2f}% | {secs:.0f} |", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
