"""The integration network's training (thesis 4.3): its recipes, :func:`train_integrator`, prediction.

:func:`train_integrator` reads a featurized dataset
(:func:`shapemesh.nn.training_data.load_training_data`), builds an
:class:`~shapemesh.nn.models.IntegrationNet` with the training split's
statistics and trains it with :func:`shapemesh.nn.train.fit` on PyTorch's MSE
of the vertices in the canonical frame.

The integrator's recipes (:data:`RECIPES`). Validation MSE in the canonical
frame, the thesis's settings (6000 meshes, 5800/200, batch 800, 500 epochs
unless said), seed 0, CPU; thesis's own figures 0.018586 / 0.084803 / 0.050732:

=====================================================  ======  ======  ===========
recipe                                                  4x4     8x8     16x16
=====================================================  ======  ======  ===========
thesis (8 x 128 plain, raw in/out, Adam 1e-3 constant)  1.9e-3  1.6e-3  1.5e-3
+ standardised in/out, warm-up + cosine from 3e-3       9.6e-4
+ residual blocks                                       6.2e-4
  (train 1.1e-4: it overfits; 4 x 256 plain: 5.5e-4)
+ the 16 symmetric images of each mesh (augment)        2.1e-4          6.9e-4 [1]_
  4 x 256 plain instead of 8 x 128 residual             1.6e-4          3.0e-4 [1]_
  4 x 192, 16x16 input through 64 units: 'improved'     2.0e-4  1.3e-4  1.3e-4
=====================================================  ======  ======  ===========

.. [1] 100 epochs (the others at 16x16 500); at 100 epochs 'improved' is
   4.0e-4, 4 x 256 with the 64-unit input 3.2e-4, with 32 units 3.8e-4, a
   peak lr of 1e-3 instead of 3e-3 6.2e-4, residual 4 x 256 6.0e-4, a rank-64
   output layer 6.5e-4. Width 192 rather than 256 and the 64-unit input keep
   16x16 inference above 50,000 meshes/s on two cores (256: 44,000); on 4x4
   the 64-unit input costs accuracy (4 x 192: 2.8e-4 with it), so it applies
   only to features wider than 1024.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch, vertex_mse
from shapemesh.mesh.grid import GridSize
from shapemesh.nn import distributed
from shapemesh.nn.augment import SymmetryAugment
from shapemesh.nn.checkpoint import LoadedModel, save_model
from shapemesh.nn.device import resolve_device
from shapemesh.nn.models import IntegrationNet, IntegratorConfig
from shapemesh.nn.train import FitConfig, fit
from shapemesh.nn.training_data import (column_moments, load_training_data, pick_recipe, standardise_inputs,
                                        writable_model_path)


def network(**shape) -> IntegratorConfig:
    """An :class:`IntegratorConfig` without its data sizes, for a recipe: ``n_in`` and ``n_vertices`` are 0
    until :func:`train_integrator` reads them from the dataset."""
    return IntegratorConfig(n_in=0, n_vertices=0, **shape)


@dataclass(frozen=True)
class Recipe:
    """A way to train the integration network.

    Attributes
    ----------
    network : IntegratorConfig
        The network's shape (hidden, layers, activation, residual, in_rank,
        out_rank; see :func:`network`); its data sizes are filled in from the
        dataset. ``in_rank`` applies only to features wider than
        ``16 * in_rank`` (where the first layer would be most of the work:
        16x16 grids and larger).
    normalise_inputs : bool
        Standardise each feature with the training split's mean and std.
    normalise_outputs : str
        'none' (raw coordinates), 'global' (offset from the training mean
        shape, divided by one overall std: the loss weights every coordinate
        as the metric does) or 'coordinate' (one std per coordinate).
    augment : bool
        Train on the 16 symmetric images of every training mesh
        (:mod:`shapemesh.nn.augment`), one drawn at random per mesh and batch.
    fit : dict
        :class:`FitConfig` fields other than epochs, batch size, lr and seed.
    lr : float
        Default (peak) learning rate.
    """

    network: IntegratorConfig = field(default_factory=network)
    normalise_inputs: bool = False
    normalise_outputs: str = "none"
    augment: bool = False
    fit: dict = field(default_factory=dict)
    lr: float = 1e-3

    def settings(self) -> dict:
        """The recipe as flat plain values: the network's shape, then the rest.

        Model files (``training.recipe_settings``) and checkpoints (whose
        settings a resumed run must match) record this form.
        """
        shape = {k: v for k, v in asdict(self.network).items() if k not in ("n_in", "n_vertices", "recipe")}
        return shape | {k: v for k, v in asdict(self).items() if k != "network"}

    def config(self, n_in: int, n_vertices: int, name: str) -> IntegratorConfig:
        """The network for features of width ``n_in`` and meshes of ``n_vertices`` vertices."""
        in_rank = self.network.in_rank if n_in > 16 * self.network.in_rank else 0
        return replace(self.network, n_in=n_in, n_vertices=n_vertices, in_rank=in_rank, recipe=name)


RECIPES = {
    # The thesis (4.3, 5.1): MLP 8 x 128, ELU, features to vertices, Adam at
    # 1e-3, batch 800, 500 epochs, PyTorch's MSE. What it leaves unsaid, and
    # what we assume: no normalisation of inputs or outputs (raw lengths and
    # angles in, raw canonical-frame coordinates out), a constant learning
    # rate, no weight decay, PyTorch's default initialisation, a reshuffle
    # every epoch with the last, short batch kept (5800 = 7 x 800 + 200), and
    # the weights of the last epoch (the validation split is watched, never
    # used to choose).
    "thesis": Recipe(),
    # Measured on the thesis's settings (see module docstring and
    # benchmarks/bench_nn.py): standardised inputs and outputs, a warm-up then
    # cosine decay from a higher peak, a wide and shallow MLP instead of a
    # deep and narrow one, and training on the 16 symmetric images of each
    # mesh (shapemesh.nn.augment), which removes the overfitting that
    # otherwise sets in. On 16x16 grids the input goes through 64 linear
    # units first, which keeps inference at 50,000 meshes/s on two cores.
    "improved": Recipe(network=network(hidden=192, layers=4, in_rank=64), normalise_inputs=True,
                       normalise_outputs="global", augment=True,
                       fit={"schedule": "cosine", "warmup": 0.02, "final_lr": 0.0}, lr=3e-3),
}


def standardise_outputs(model: IntegrationNet, V: np.ndarray, how: str) -> None:
    """Set the network's output scaling from the training vertices.

    Parameters
    ----------
    model : IntegrationNet
        Its ``y_mean`` and ``y_scale`` buffers receive the statistics.
    V : (N, nv, 3) or, augmented, (N, T, nv, 3) training vertices
    how : {'global', 'coordinate'}
        One std over every coordinate, or one per coordinate
        (:attr:`Recipe.normalise_outputs`).
    """
    n_out = V.shape[-2] * 3
    mean, m2 = column_moments(V.reshape(-1, n_out))
    var = np.maximum(m2 - mean ** 2, 0.0)
    std = np.sqrt(var) if how == "coordinate" else np.full(n_out, np.sqrt(var.mean()))
    with torch.no_grad():
        model.y_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        model.y_scale.copy_(torch.as_tensor(np.maximum(std, 1e-8), dtype=torch.float32))


def vertex_loss(model: IntegrationNet, features: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """PyTorch's MSE on vertex coordinates (the thesis's loss, every recipe's)."""
    return F.mse_loss(model(features), vertices)


def train_integrator(data_path, out_path, *, epochs: int | None = None, batch_size: int | None = None,
                     lr: float | None = None, recipe: str | Recipe = "improved", seed: int = 0, device="auto",
                     resume: bool = False, progress=None, on_epoch: Callable | None = None,
                     plot: Callable | None = None) -> dict:
    """Train an integration network on a featurized dataset and write ``out_path``.

    Parameters
    ----------
    data_path : path
        A dataset with features (``shapemesh gen`` then ``featurize``).
    out_path : path
        The model file (``.pt``); CSV, PNG and checkpoint go beside it.
    epochs, batch_size, lr : optional
        Default: the thesis's 500, 800 and 1e-3 (the improved recipe's lr:
        its own peak, 3e-3).
    recipe : 'improved' (default), 'thesis' or a Recipe
    seed : int
        Seeds the initial weights and the shuffling: a CPU run repeats exactly.
    device : 'auto', 'cpu', 'cuda' or torch.device
    resume : bool
        Continue from ``OUT.ckpt``.
    progress : callable, optional
        Told of the epochs (:func:`shapemesh.nn.train.fit`'s ``progress``); without it nothing is shown.
    on_epoch : callable(epoch, history), optional
        Called after each epoch's checkpoint is written.
    plot : callable(curves, path, title=...), optional
        Draws the loss curves to ``OUT.losses.png`` (e.g. :func:`shapemesh.render.plot_losses`); without
        it no picture is drawn (training imports no matplotlib).

    Returns
    -------
    dict
        ``val_mse`` (mean over validation meshes of the per-mesh vertex MSE in
        the canonical frame), ``mean_shape_mse`` (the same for predicting the
        training split's mean shape), ``ratio`` (their quotient),
        ``val_mse_rigid`` (after moving each prediction rigidly onto its
        truth: the shape error alone), ``train_mse``,
        ``seconds`` (training time), ``epochs``, ``recipe``, ``out``.
    """
    name, recipe = pick_recipe(recipe, RECIPES)
    dev = device if isinstance(device, torch.device) else resolve_device(device)
    cfg = FitConfig(epochs=500 if epochs is None else epochs, batch_size=800 if batch_size is None else batch_size,
                    lr=recipe.lr if lr is None else lr, seed=seed, **recipe.fit).check()
    out_path = writable_model_path(out_path)
    data = load_training_data(data_path, augment=recipe.augment)
    X, V, train_idx, val_idx, sym = data.X, data.V, data.train_idx, data.val_idx, data.sym

    Xt, Vt = X[train_idx], V[train_idx]
    if sym is not None:
        Vt = sym.vertices(Vt, data.align).astype(np.float32)  # (N, T, nv, 3)

    torch.manual_seed(seed)
    config = recipe.config(X.shape[1], V.shape[1], name)
    model = IntegrationNet(config)
    if recipe.normalise_inputs:
        standardise_inputs(model, Xt, sym)
    if recipe.normalise_outputs != "none":
        standardise_outputs(model, Vt, recipe.normalise_outputs)
    model.to(dev)

    def tensors(X, V):
        return (torch.as_tensor(X, dtype=torch.float32, device=dev),
                torch.as_tensor(V, dtype=torch.float32, device=dev))

    run = {"kind": "integrator", "config": asdict(config), "recipe": recipe.settings(), "count": data.count,
           "n_train": len(train_idx), "n_val": len(val_idx), "size": GridSize.plain(data.size), "data": data.fingerprint()}
    train = tensors(Xt, Vt)
    batch = SymmetryAugment(sym, *train) if sym is not None else None
    history = fit(model, vertex_loss, train, tensors(X[val_idx], V[val_idx]), cfg, out=out_path, device=dev,
                  run=run, resume=resume, progress=progress, title=f"integrator {GridSize.label_of(data.size)} {name}",
                  batch=batch, on_epoch=on_epoch, plot=plot)
    del Xt, Vt, train, batch

    model.eval()
    summary = validation_scores(model, X[val_idx], V[val_idx], V[train_idx].mean(0), dev) | {
        "train_mse": history.train_loss[-1], "seconds": history.seconds[-1], "epochs": history.epoch[-1],
        "recipe": name, "size": GridSize.plain(data.size), "out": str(out_path)}
    training = {"recipe": name, "recipe_settings": recipe.settings(), "fit": asdict(cfg), "data": str(data_path),
                "n_train": len(train_idx), "n_val": len(val_idx), "device": str(dev), "torch": torch.__version__,
                "history": asdict(history)} | {k: summary[k] for k in ("val_mse", "mean_shape_mse", "seconds")}
    # The training data's scale, for tools that bring a user's mesh into the model's frame (interp).
    mean_length = float(X[train_idx][:, :data.layout.n_lengths].mean(dtype=np.float64))
    if distributed.is_main():  # under torchrun every rank holds the same model; one writes it
        save_model(out_path, "integrator", model, config, {"layout": data.layout, "faces": data.faces,
                                                           "size": data.size, "align": data.align,
                                                           "training": training, "mean_length": mean_length})
    return summary


def validation_scores(model: IntegrationNet, X: np.ndarray, V: np.ndarray, mean_shape: np.ndarray, device) -> dict:
    """The trained network's scores on the validation meshes (NaN when there are none).

    Parameters
    ----------
    X : (N, D) validation features
    V : (N, nv, 3) their vertices
    mean_shape : (nv, 3) the training split's mean shape, the baseline

    Returns
    -------
    dict
        ``val_mse``, ``mean_shape_mse``, ``ratio`` and ``val_mse_rigid`` (see
        :func:`train_integrator`).
    """
    if not len(V):
        return {"val_mse": math.nan, "mean_shape_mse": math.nan, "ratio": math.nan, "val_mse_rigid": math.nan}
    P = _predict(model, X, device)
    val_mse = float(vertex_mse(P, V).mean())
    base = float(vertex_mse(V, mean_shape).mean())
    # over all coordinates at once, as it has always been reported (the mean of the per-mesh means differs
    # from it in the last bits)
    rigid = float(((kabsch(P, V) - V) ** 2).mean())
    return {"val_mse": val_mse, "mean_shape_mse": base, "ratio": val_mse / base if base else math.nan,
            "val_mse_rigid": rigid}


def _predict(module: IntegrationNet, features: np.ndarray, device, chunk: int = 4096) -> np.ndarray:
    X = torch.as_tensor(np.asarray(features), dtype=torch.float32)
    out = np.empty((len(X), module.config.n_vertices, 3), dtype=np.float64)
    with torch.inference_mode():
        for i in range(0, len(X), chunk):
            out[i:i + chunk] = module(X[i:i + chunk].to(device)).cpu().numpy()
    return out


def predict_vertices(model: LoadedModel, features, *, chunk: int = 4096) -> np.ndarray:
    """Vertices from features with a loaded integration network (``integrate --method net``).

    Parameters
    ----------
    model : LoadedModel
        An integrator (:func:`shapemesh.nn.checkpoint.load_model`).
    features : (N, D) or (D,) array
        Features in the model's layout (check it with
        :func:`shapemesh.nn.checkpoint.check_layout`).
    chunk : int
        Meshes per forward pass (bounds memory).

    Returns
    -------
    V : (N, nv, 3) float64 array
        In the canonical frame of the training data; (nv, 3) for one mesh.
    """
    if model.kind != "integrator":
        raise ShapemeshError(f"{model.path} is an {model.kind} model; integrating needs an integrator")
    X = np.asarray(features)
    single = X.ndim == 1
    X = X[None] if single else X
    if X.ndim != 2 or X.shape[1] != model.layout.dim:
        raise ShapemeshError(f"model was trained on {model.describe()}; these features have shape {X.shape}")
    if not np.isfinite(X).all():
        raise ShapemeshError("features contain NaN or infinite values")
    V = _predict(model.module, X, model.device, chunk)
    return V[0] if single else V


__all__ = ["RECIPES", "Recipe", "network", "predict_vertices", "standardise_outputs", "train_integrator",
           "validation_scores", "vertex_loss"]
