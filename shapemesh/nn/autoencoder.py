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
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from shapemesh.errors import ShapemeshError, mention
from shapemesh.geometry.align import relative_rms
from shapemesh.mesh.grid import GridSize
from shapemesh.nn.augment import SymmetryAugment
from shapemesh.nn.checkpoint import load_model, load_plain, model_from_dict, save_model
from shapemesh.nn.device import resolve_device
from shapemesh.nn.distributed import is_main
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder
from shapemesh.nn.train import FitConfig, fit
from shapemesh.nn.training_data import load_training_data, pick_recipe, standardise_inputs, writable_model_path


def reconstruction_loss(model: FeatureAutoencoder, features: torch.Tensor) -> torch.Tensor:
    return F.mse_loss(model(features), model.normalise(features))


@dataclass(frozen=True)
class AutoencoderRecipe:
    """A way to train the feature autoencoder.

    Attributes
    ----------
    hidden, layers, latent : int
        Encoder and decoder MLPs, and the latent dimension.
    linear : bool
        Linear paths beside the MLPs, started at PCA (:class:`AutoencoderConfig`).
    augment : bool
        Train on the 16 symmetric images of every mesh's features.
    epochs, batch_size : int
    lr : float
        (Peak) learning rate.
    fit : dict
        Further :class:`FitConfig` fields (schedule, warm-up, clipping, ...).
    """

    hidden: int = 512
    layers: int = 5
    latent: int = 256
    linear: bool = False
    augment: bool = False
    epochs: int = 400
    batch_size: int = 1000
    lr: float = 1e-3
    fit: dict = field(default_factory=dict)


RECIPES = {
    # The thesis (4.4, 5.2): encoder and decoder 5 x 512 (ELU), latent 256,
    # Adam at a constant 1e-3, batch 1000, 400 epochs, the last epoch's
    # weights. We add standardised features (the loss weighs every feature
    # alike). Its validation loss spikes and it often ends far above its best
    # (docs/results.md).
    "thesis": AutoencoderRecipe(),
    # What the improved integrator taught, and PCA underneath: fixed linear
    # paths on the principal components, so training starts from PCA's
    # reconstruction and the MLPs learn what PCA misses, in units of what it
    # misses (AutoencoderConfig.linear); the 16 grid
    # symmetries as augmentation (and in the statistics and the PCA); a
    # warm-up, then cosine decay to zero; the gradient norm clipped; AdamW's
    # weight decay; the best validation epoch kept. Measured in
    # benchmarks/bench_autoencoder.py and docs/results.md.
    "improved": AutoencoderRecipe(hidden=512, layers=3, latent=256, linear=True, augment=True, epochs=150,
                                  batch_size=250, lr=1e-3,
                                  fit={"schedule": "cosine", "warmup": 0.05, "final_lr": 0.0,
                                       "weight_decay": 1e-4, "clip": 1.0, "keep_best": True}),
}


def principal_basis(S: np.ndarray, k: int, sym=None) -> np.ndarray:
    """The top ``k`` principal directions of standardised features.

    Parameters
    ----------
    S : (N, D) array
        Standardised training features (mean zero).
    k : int
    sym : GridSymmetries, optional
        The directions of all 16 images' covariance (computed from the
        permuted covariance, without making the images).

    Returns
    -------
    (D, min(k, D)) float64 array, orthonormal columns, by falling variance.
    """
    C = S.T @ S / max(len(S), 1)
    if sym is not None:
        C = np.mean([np.outer(g, g) * C[np.ix_(i, i)] for i, g in zip(sym.feature_index, sym.feature_sign)],
                    axis=0)
    w, U = np.linalg.eigh(C)
    return np.ascontiguousarray(U[:, ::-1][:, :min(k, C.shape[0])])


def train_autoencoder(data_path, integrator_path, out_path, *, recipe: str | AutoencoderRecipe = "improved",
                      epochs: int | None = None, batch_size: int | None = None, lr: float | None = None,
                      latent: int | None = None, hidden: int | None = None, layers: int | None = None,
                      schedule: str | None = None, seed: int = 0, device="auto", resume: bool = False,
                      progress=None, on_epoch=None, plot=None) -> dict:
    """Train a feature autoencoder on a featurized dataset and write ``out_path``.

    Parameters
    ----------
    data_path : path
        A featurized dataset.
    integrator_path : path
        A trained integration network for the same grids (embedded, frozen).
    out_path : path
        The model file (``.pt``); loss CSV and PNG and the checkpoint go beside it.
    recipe : 'improved' (default), 'thesis' or an AutoencoderRecipe
    epochs, batch_size, lr, latent, hidden, layers : optional
        Override the recipe's (thesis: 400, 1000, 1e-3, 256, 512, 5).
    schedule : 'constant' (thesis) or 'cosine', optional
        Override the recipe's.
    seed : int
    device : 'auto', 'cpu' or 'cuda'
    resume : bool
        Continue from ``OUT.ckpt``.
    progress : callable, optional
        Told of the epochs (:func:`shapemesh.nn.train.fit`'s ``progress``); without it nothing is shown.
    on_epoch : callable(epoch, history), optional
        Called after each epoch's checkpoint is written.
    plot : callable(curves, path, title=...), optional
        Draws the loss curves to ``OUT.losses.png`` (e.g. :func:`shapemesh.render.plot_losses`); without
        it no picture is drawn (training imports no matplotlib).
        Called after each epoch's checkpoint is written.

    Returns
    -------
    dict
        ``val_feature_mse`` (standardised), ``val_vertex_mse`` (decoded and
        integrated by the network, against the true vertices),
        ``val_shape_error`` (the same meshes' RMS vertex error after a rigid
        alignment over the diagonal, see :func:`shapemesh.geometry.align.relative_rms`),
        ``best_epoch``, ``seconds``, ``epochs``, ``recipe``, ``out``.
    """
    name, recipe = pick_recipe(recipe, RECIPES)
    latent = recipe.latent if latent is None else latent
    hidden = recipe.hidden if hidden is None else hidden
    layers = recipe.layers if layers is None else layers
    dev = device if isinstance(device, torch.device) else resolve_device(device)
    cfg = FitConfig(epochs=recipe.epochs if epochs is None else epochs,
                    batch_size=recipe.batch_size if batch_size is None else batch_size,
                    lr=recipe.lr if lr is None else lr, seed=seed,
                    **(recipe.fit | ({"schedule": schedule} if schedule else {}))).check()
    if latent < 1 or hidden < 1 or layers < 1:
        raise ShapemeshError(f"{mention('latent')}, {mention('hidden')} and {mention('layers')} must be at least 1")
    out_path = writable_model_path(out_path)
    integrator = load_model(integrator_path, dev, kind="integrator")
    data = load_training_data(data_path, augment=recipe.augment, integrator=integrator)
    X, V, train_idx, val_idx, sym = data.X, data.V, data.train_idx, data.val_idx, data.sym

    torch.manual_seed(seed)
    config = AutoencoderConfig(n_in=X.shape[1], hidden=hidden, layers=layers, latent=latent,
                               linear=recipe.linear, recipe=name)
    model = FeatureAutoencoder(config)
    Xt = X[train_idx].astype(np.float64)
    mean, scale = standardise_inputs(model, Xt, sym)
    if recipe.linear:
        S = (Xt - mean) / scale
        basis = principal_basis(S, latent, sym)
        residual = float(np.sqrt(np.mean((S - S @ basis @ basis.T) ** 2)))
        model.start_at_pca(torch.as_tensor(basis, dtype=torch.float32), residual)
    model.to(dev)

    def tensors(A):
        return (torch.as_tensor(A, dtype=torch.float32, device=dev),)

    run = {"kind": "autoencoder", "config": asdict(config), "recipe": asdict(recipe), "count": data.count,
           "size": GridSize.plain(data.size), "integrator": str(integrator_path), "data": data.fingerprint()}
    train = tensors(X[train_idx])
    batch = SymmetryAugment(sym, *train) if sym is not None else None
    history = fit(model, reconstruction_loss, train, tensors(X[val_idx]), cfg, out=out_path, device=dev,
                  run=run, resume=resume, progress=progress, title=f"autoencoder {GridSize.label_of(data.size)} {name}",
                  batch=batch, on_epoch=on_epoch, plot=plot)
    model.eval()
    summary = {"val_feature_mse": (history.best_val if cfg.keep_best else history.val_loss[-1])
               if history.val_loss and history.val_loss[-1] is not None else math.nan,
               "best_epoch": history.best_epoch, "seconds": history.seconds[-1], "epochs": history.epoch[-1],
               "recipe": name, "out": str(out_path)}
    if len(val_idx):
        with torch.inference_mode():
            Xv = torch.as_tensor(X[val_idx], dtype=torch.float32, device=dev)
            Vhat = integrator.module(model.unnormalise(model(Xv))).cpu().numpy()
        summary["val_vertex_mse"] = float(((Vhat - V[val_idx]) ** 2).mean())
        summary["val_shape_error"] = float(relative_rms(Vhat, V[val_idx]).mean())
    training = {"recipe": name, "recipe_settings": asdict(recipe), "fit": asdict(cfg), "data": str(data_path),
                "integrator": str(integrator_path), "n_train": len(train_idx), "n_val": len(val_idx),
                "device": str(dev), "torch": torch.__version__,
                "history": asdict(history)} | {k: v for k, v in summary.items() if k != "out"}
    if is_main():  # under torchrun every rank holds the same model; one writes it
        save_model(out_path, "autoencoder", model, config, {
            "layout": data.layout, "faces": data.faces, "size": data.size, "align": data.align, "training": training,
            "mean_length": float(Xt[:, :data.layout.n_lengths].mean()),
            "latent_pca": latent_pca(model, X[train_idx], dev),
            "integrator": load_plain(integrator_path)})
    return summary


def latent_pca(model: FeatureAutoencoder, X: np.ndarray, device, chunk: int = 4096) -> dict:
    """Principal directions of the training data's encodings, for ``explore``.

    Parameters
    ----------
    model : FeatureAutoencoder
    X : (N, D) training features

    Returns
    -------
    dict
        ``mean`` (latent,), ``directions`` (latent, latent) orthonormal rows by
        falling variance, ``std`` (latent,) the data's spread along each.
    """
    with torch.inference_mode():
        Z = np.concatenate([model.encode(torch.as_tensor(X[i:i + chunk], dtype=torch.float32, device=device))
                            .double().cpu().numpy() for i in range(0, len(X), chunk)])
    mean = Z.mean(0)
    _, s, Vt = np.linalg.svd(Z - mean, full_matrices=True)
    std = np.zeros(Z.shape[1])
    std[:len(s)] = s / np.sqrt(max(len(Z) - 1, 1))
    return {"mean": mean.astype(np.float32), "directions": Vt.astype(np.float32), "std": std.astype(np.float32)}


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
