"""The feature autoencoder (thesis 4.4): training, encoding, decoding.

features -> encoder -> latent -> decoder -> features -> integration network -> vertices

The integration network is **frozen**: it is trained on exact features of real
meshes and is the map from consistent features to vertices. Fine-tuning it
through the autoencoder would let it absorb the decoder's errors, so it would
stop being that map (``net+gn`` and the constraint projection rely on it), and
the latent space would be shaped to suit one integrator's quirks. The decoder
is instead asked to produce features close to real ones, which the frozen
integrator then turns into vertices.

Loss: MSE between the input and the reconstruction in *standardised* feature
space (each feature scaled by its training-split std). The thesis's MSE on raw
features weighs lengths and angles by their units; standardising gives every
feature the same say.

An autoencoder model file embeds its integrator, so it is all ``constrain``
and ``interp --space latent`` need.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from shapemesh.errors import ShapemeshError
from shapemesh.nn.checkpoint import check_layout, load_model, load_plain, model_from_dict, save_model
from shapemesh.nn.device import resolve_device
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder
from shapemesh.nn.train import FitConfig, fit


def reconstruction_loss(model: FeatureAutoencoder, features: torch.Tensor) -> torch.Tensor:
    return F.mse_loss(model(features), model.normalise(features))


def train_autoencoder(data_path, integrator_path, out_path, *, epochs: int = 400, batch_size: int = 1000,
                      lr: float = 1e-3, latent: int = 256, hidden: int = 512, layers: int = 5,
                      schedule: str = "constant", seed: int = 0, device="auto", resume: bool = False,
                      progress: bool = True) -> dict:
    """Train a feature autoencoder on a featurized dataset and write ``out_path``.

    Parameters
    ----------
    data_path : path
        A featurized dataset.
    integrator_path : path
        A trained integration network for the same grids (embedded, frozen).
    out_path : path
        The model file (``.pt``); loss CSV and PNG and the checkpoint go beside it.
    epochs, batch_size, lr : thesis defaults 400, 1000, 1e-3
    latent, hidden, layers : thesis defaults 256, 512, 5
    schedule : 'constant' (thesis) or 'cosine'
    seed : int
    device : 'auto', 'cpu' or 'cuda'
    resume : bool
        Continue from ``OUT.ckpt``.

    Returns
    -------
    dict
        ``val_feature_mse`` (standardised), ``val_vertex_mse`` (decoded and
        integrated by the network, against the true vertices),
        ``seconds``, ``epochs``, ``out``.
    """
    from shapemesh.data.store import open_dataset

    dev = device if isinstance(device, torch.device) else resolve_device(device)
    cfg = FitConfig(epochs=epochs, batch_size=batch_size, lr=lr, seed=seed, schedule=schedule).check()
    if latent < 1 or hidden < 1 or layers < 1:
        raise ShapemeshError("--latent, --hidden and --layers must be at least 1")
    out_path = Path(out_path)
    if not out_path.parent.is_dir():
        raise ShapemeshError(f"cannot write {out_path}: folder {out_path.parent} does not exist")
    integrator = load_model(integrator_path, dev, kind="integrator")
    from shapemesh.data.featurize import check_stored_features

    with open_dataset(data_path) as ds:
        layout, faces, size, align = ds.layout(), ds.faces, ds.size, ds.settings.get("align", "grid")
        check_layout(integrator, layout, size, source=str(data_path))
        check_stored_features(ds)
        train_idx, val_idx = ds.split("train"), ds.split("val")
        X, V = ds.features(), ds.vertices()
    if not (np.isfinite(X).all() and np.isfinite(V).all()):
        raise ShapemeshError(f"{data_path}: features or vertices contain NaN or infinite values")
    if len(train_idx) == 0:
        raise ShapemeshError(f"{data_path} has no training meshes")

    torch.manual_seed(seed)
    config = AutoencoderConfig(n_in=X.shape[1], hidden=hidden, layers=layers, latent=latent)
    model = FeatureAutoencoder(config)
    Xt = X[train_idx].astype(np.float64)
    std = Xt.std(0)
    with torch.no_grad():
        model.x_mean.copy_(torch.as_tensor(Xt.mean(0), dtype=torch.float32))
        model.x_scale.copy_(torch.as_tensor(np.where(std > 1e-6 * std.max(), std, 1.0), dtype=torch.float32))
    model.to(dev)

    def tensors(A):
        return (torch.as_tensor(A, dtype=torch.float32, device=dev),)

    run = {"kind": "autoencoder", "config": asdict(config), "count": len(X), "size": size,
           "integrator": str(integrator_path)}
    history = fit(model, reconstruction_loss, tensors(X[train_idx]), tensors(X[val_idx]), cfg, out=out_path,
                  device=dev, run=run, resume=resume, progress=progress, title=f"autoencoder {size}x{size}")
    model.eval()
    summary = {"val_feature_mse": history.val_loss[-1] if history.val_loss else math.nan,
               "seconds": history.seconds[-1], "epochs": history.epoch[-1], "out": str(out_path)}
    if len(val_idx):
        with torch.inference_mode():
            Xv = torch.as_tensor(X[val_idx], dtype=torch.float32, device=dev)
            Vhat = integrator.module(model.unnormalise(model(Xv))).cpu().numpy()
        summary["val_vertex_mse"] = float(((Vhat - V[val_idx]) ** 2).mean())
    training = {"fit": asdict(cfg), "data": str(data_path), "integrator": str(integrator_path),
                "n_train": len(train_idx), "n_val": len(val_idx), "device": str(dev), "torch": torch.__version__,
                "history": asdict(history)} | {k: v for k, v in summary.items() if k != "out"}
    save_model(out_path, "autoencoder", model, config, {
        "layout": layout, "faces": faces, "size": size, "align": align, "training": training,
        "mean_length": float(Xt[:, :layout.n_lengths].mean()),
        "integrator": load_plain(integrator_path)})
    return summary


def integrator_of(model):
    """The frozen integration network embedded in an autoencoder model file."""
    if model.kind != "autoencoder":
        raise ShapemeshError(f"{model.path} is an {model.kind} model; this needs an autoencoder")
    if "integrator" not in model.extra:
        raise ShapemeshError(f"{model.path} holds no integration network")
    return model_from_dict(model.extra["integrator"], model.path, model.device)


def encode_features(model, X: np.ndarray) -> np.ndarray:
    """(N, D) features -> (N, latent) encodings."""
    with torch.inference_mode():
        Z = model.module.encode(torch.as_tensor(np.asarray(X), dtype=torch.float32, device=model.device))
    return Z.cpu().numpy().astype(np.float64)


def decode_features(model, Z: np.ndarray) -> np.ndarray:
    """(N, latent) encodings -> (N, D) features (lengths then angles)."""
    with torch.inference_mode():
        m = model.module
        X = m.unnormalise(m.decode(torch.as_tensor(np.asarray(Z), dtype=torch.float32, device=model.device)))
    return X.cpu().numpy().astype(np.float64)


def decoder_to_vertices(model, integrator):
    """``decode(z) -> (features (D,), vertices (nv, 3))``, differentiable, for the latent search."""
    ae, net = model.module, integrator.module
    for p in list(ae.parameters()) + list(net.parameters()):
        p.requires_grad_(False)

    def decode(z: torch.Tensor):
        X = ae.unnormalise(ae.decode(z[None]))
        return X[0], net(X)[0]

    return decode
