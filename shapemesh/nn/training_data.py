"""What every network's training starts from: a checked dataset and its feature statistics.

:func:`load_training_data` is the preamble the integrator's and the
autoencoder's trainers share (read and check the featurized dataset, its split
and, for augmentation, the grid's symmetries); :func:`feature_statistics` and
:func:`standardise_inputs` are their one input standardisation.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from shapemesh.data.featurize import check_stored_features
from shapemesh.data.store import open_dataset
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize
from shapemesh.nn.augment import GridSymmetries, grid_symmetries
from shapemesh.nn.checkpoint import LoadedModel, check_layout


@dataclass
class TrainingData:
    """A featurized dataset, read whole and checked, with its split.

    Attributes
    ----------
    X : (N, D) array
        Features of every mesh (float32, or float64 if featurized so).
    V : (N, nv, 3) float64 array
        Vertices of every mesh, in the dataset's canonical frame.
    train_idx, val_idx : int arrays
        The split (``train_idx`` is not empty).
    layout : FeatureLayout
    faces : (F, 4) int64 array
    size : GridSize or None
        Grid size, None for meshes that are not a grid.
    align : str
        The dataset's canonical-frame rule ('grid' or 'pca').
    count : int
        Meshes in the file (N).
    sym : GridSymmetries or None
        The grid's symmetries as maps of features, when augmenting.
    """

    X: np.ndarray
    V: np.ndarray
    train_idx: np.ndarray
    val_idx: np.ndarray
    layout: FeatureLayout
    faces: np.ndarray
    size: GridSize | None
    align: str
    count: int
    sym: GridSymmetries | None = None

    def fingerprint(self) -> str:
        """A digest of the meshes, their features and the split: what a resumed run must train on again
        (another dataset of the same shape and size has another)."""
        h = hashlib.blake2b(digest_size=16)
        for a in (self.X, self.V, self.train_idx, self.val_idx):
            h.update(np.ascontiguousarray(a).data)
        return h.hexdigest()


def load_training_data(data_path, *, augment: bool, integrator: LoadedModel | None = None) -> TrainingData:
    """Read a featurized dataset for training and refuse one a network cannot learn from.

    Parameters
    ----------
    data_path : path
        A dataset with features (``shapemesh gen`` then ``featurize``).
    augment : bool
        Train on the grid's symmetric images: the dataset must be a grid, and
        :attr:`TrainingData.sym` holds its symmetries.
    integrator : LoadedModel, optional
        A network the data must fit (the autoencoder's frozen integrator):
        checked first, before the stored features.

    Raises
    ------
    ShapemeshError
        No features, features that are not those of the vertices, features or
        vertices that are not finite, an empty training split, augmentation
        of meshes that are not a grid, or data that the integrator does not
        take.
    """
    with open_dataset(data_path) as ds:
        layout, faces, size, align = ds.layout(), ds.faces, ds.size, ds.align
        if integrator is not None:
            check_layout(integrator, layout, size, source=str(data_path))
        check_stored_features(ds)
        train_idx, val_idx = ds.split("train"), ds.split("val")
        X, V = ds.features(), ds.vertices()
        count = ds.count
    if not (np.isfinite(X).all() and np.isfinite(V).all()):
        raise ShapemeshError(f"{data_path}: features or vertices contain NaN or infinite values")
    if len(train_idx) == 0:
        raise ShapemeshError(f"{data_path} has no training meshes")
    sym = None
    if augment:
        if not size or V.shape[1] != size.n_vertices:
            raise ShapemeshError(f"{data_path}: the improved recipe's symmetry augmentation needs a grid dataset "
                                 "(its meshes are not a grid)")
        sym = grid_symmetries(size, layout)
    return TrainingData(X, V, train_idx, val_idx, layout, faces, size, align, count, sym)


def pick_recipe(recipe, recipes: dict) -> tuple[str, object]:
    """``(name, recipe)`` for a recipe's name in ``recipes`` or a recipe object (named 'custom')."""
    if not isinstance(recipe, str):
        return "custom", recipe
    if recipe not in recipes:
        raise ParameterError("recipe", f"must be one of {', '.join(recipes)} (got {recipe!r})")
    return recipe, recipes[recipe]


def writable_model_path(out_path) -> Path:
    """``out_path`` as a Path, refused before any work when its folder does not exist."""
    out_path = Path(out_path)
    if not out_path.parent.is_dir():
        raise ShapemeshError(f"cannot write {out_path}: folder {out_path.parent} does not exist")
    return out_path


def feature_statistics(X: np.ndarray, sym: GridSymmetries | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean and scale that standardise features: (N, D) -> (D,), (D,) float64.

    With ``sym`` they are those of all 16 images of every mesh, computed
    without making the images, so they are the same for every image. A
    feature constant over the data keeps scale 1: it carries no information,
    and dividing by its tiny spread would only amplify noise.
    """
    m1, m2 = column_moments(X)
    if sym is not None:
        m1 = np.mean([m1[i] * s for i, s in zip(sym.feature_index, sym.feature_sign)], axis=0)
        m2 = np.mean([m2[i] for i in sym.feature_index], axis=0)
    std = np.sqrt(np.maximum(m2 - m1 ** 2, 0.0))
    return m1, np.where(std > 1e-6 * max(std.max(), 1e-30), std, 1.0)


def standardise_inputs(model: nn.Module, X: np.ndarray, sym: GridSymmetries | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Set ``model``'s input standardisation from the training features.

    Parameters
    ----------
    model : IntegrationNet or FeatureAutoencoder
        Its ``x_mean`` and ``x_scale`` buffers receive the statistics (as float32).
    X : (N, D) array
        Training features.
    sym : GridSymmetries, optional
        With augmentation: the statistics of all 16 images.

    Returns
    -------
    mean, scale : (D,) float64 arrays
        :func:`feature_statistics`, for the caller's own use of the
        standardised features.
    """
    mean, scale = feature_statistics(X, sym)
    with torch.no_grad():
        model.x_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        model.x_scale.copy_(torch.as_tensor(scale, dtype=torch.float32))
    return mean, scale


def column_moments(A: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """Column means of A and of A**2, in float64, a block of rows at a time (no full copy)."""
    s1, s2 = np.zeros(A.shape[1]), np.zeros(A.shape[1])
    for i in range(0, len(A), chunk):
        a = A[i:i + chunk].astype(np.float64)
        s1 += a.sum(0)
        s2 += (a * a).sum(0)
    return s1 / len(A), s2 / len(A)


__all__ = ["TrainingData", "column_moments", "feature_statistics", "load_training_data", "pick_recipe",
           "standardise_inputs", "writable_model_path"]
