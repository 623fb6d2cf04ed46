"""Features of whole datasets and of single OBJ meshes."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from shapemesh.data.store import block_meshes, open_dataset, write_features
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout, compute_features, feature_layout, mesh_features
from shapemesh.mesh.quad import load_quad_mesh
from shapemesh.mesh.topology import GridMap, recognise_grid


def featurize_dataset(src, dst=None, *, progress=None, float64: bool = False) -> FeatureLayout:
    """Compute features for every mesh of a dataset file, block by block.

    Parameters
    ----------
    src : path
        A dataset written by ``gen`` (or any file of the schema).
    dst : path, optional
        Output; ``src`` itself (in place, atomically) when None.
    progress : callable(k), optional
        Called with the number of meshes done per block.
    float64 : bool
        Store float64 features instead of float32: twice the size, and gn
        integrates them exactly and without working down to float32's
        rounding (docs/benchmarks.md).

    Returns
    -------
    FeatureLayout
    """
    with open_dataset(src, check_features=False) as ds:
        layout = feature_layout(ds.faces)
        count = ds.count
    dtype = np.float64 if float64 else np.float32

    def compute(V):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # reported below
            return compute_features(V, layout).astype(dtype)

    # Blocks of at most 1024 meshes and ~64 MB of float64 features (so a
    # 128x128 dataset streams 32 meshes at a time in bounded memory).
    block = block_meshes(layout.dim * 8)

    def blocks():
        # Sub-blocks of 256 meshes stay in cache; two threads use both cores
        # (numpy releases the GIL in the arithmetic).
        with open_dataset(src, check_features=False) as ds, ThreadPoolExecutor(2) as pool:
            for start in range(0, count, block):
                V = ds.h5["vertices"][start:start + block]
                bad = ~np.isfinite(V).all(axis=(1, 2))
                if bad.any():
                    raise ShapemeshError(f"{src}: mesh {start + np.flatnonzero(bad)[0]} has NaN or infinite vertices")
                parts = np.array_split(V, max(min(2, len(V)), len(V) // 256))
                X = np.concatenate(list(pool.map(compute, parts)))
                bad = ~np.isfinite(X).all(axis=1)
                if bad.any():
                    raise ShapemeshError(f"{src}: mesh {start + np.flatnonzero(bad)[0]} is degenerate (coincident "
                                         "vertices, or coordinates too large): its features are undefined")
                yield start, X
                if progress:
                    progress(len(V))

    write_features(src, dst or src, layout, blocks(), dtype=dtype)
    with open_dataset(dst or src) as ds:  # what was written reads back as what was computed
        check_stored_features(ds)
    return layout


def check_stored_features(ds, sample: int = 8) -> None:
    """Refuse a dataset whose stored features are not those of its vertices, on a sample of meshes.

    Features from another mesh (rows shuffled), in degrees, or in another
    layout would train a network on the wrong targets or score a method
    against the wrong truth, silently. ``sample`` meshes spread over the file
    are featurized again (milliseconds) and compared.

    Parameters
    ----------
    ds : Dataset
        Open, with features.
    sample : int

    Raises
    ------
    ShapemeshError
        Naming the first mesh and feature that differ.
    """
    if not ds.has_features:
        return
    idx = np.unique(np.linspace(0, ds.count - 1, min(sample, ds.count)).round().astype(np.int64))
    layout = ds.layout()
    V, X = ds.vertices(idx), ds.features(idx).astype(np.float64)
    ok = np.isfinite(V).all(axis=(1, 2)) & np.isfinite(X).all(axis=1)  # non-finite rows: other checks say so
    if not ok.any():
        return
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        Y = compute_features(V[ok], layout)
    diff = X[ok] - Y
    diff[:, layout.n_lengths:] = np.arctan2(np.sin(diff[:, layout.n_lengths:]), np.cos(diff[:, layout.n_lengths:]))
    bad = ~(np.abs(diff) <= 1e-4 * (1 + np.abs(Y)))  # float32 storage: about 1e-7 relative
    if bad.any():
        r, j = np.argwhere(bad)[0]
        mesh = idx[ok][r]
        raise ShapemeshError(f"{ds.path}: the stored features are not those of the vertices (mesh {mesh}, feature "
                             f"{j}: stored {X[ok][r, j]:.6g}, the vertices give {Y[r, j]:.6g}): run 'shapemesh "
                             f"featurize {ds.path}' again")


@dataclass
class MeshFeatures:
    """A quad mesh from a file, with its features.

    Attributes
    ----------
    V : (nv, 3) float64 array, in the file's numbering
    F : (m, 4) int64 array, the file's faces
    layout : FeatureLayout over the file's numbering
    features : (D,) float64 array
    grid : GridMap or None
        Set when the mesh is an n x n grid.
    """

    V: np.ndarray
    F: np.ndarray
    layout: FeatureLayout
    features: np.ndarray
    grid: GridMap | None


def featurize_obj(path, weld: float | None = None) -> MeshFeatures:
    """Features of an OBJ quad mesh (any manifold quad mesh, not only grids); ``weld`` as
    :func:`~shapemesh.mesh.quad.load_quad_mesh`'s."""
    mesh, F = load_quad_mesh(path, weld)
    try:
        grid = recognise_grid(F, len(mesh.V))
    except ShapemeshError:
        grid = None
    layout = feature_layout(F)
    return MeshFeatures(mesh.V, F, layout, mesh_features(mesh.V, layout, path), grid)
