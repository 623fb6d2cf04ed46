"""Training pairs for free: the symmetries of the grid.

Renumbering an n x n grid by one of the square's 8 symmetries (rotations by
quarter turns, reflections), or an M x N grid by one of the rectangle's 4,
moving it back near the start grid with the matching in-plane isometry, and
optionally mirroring it in z, gives 16 (a rectangle: 8) meshes per mesh. Each is an exact (features, canonical vertices) pair of the same
map the integration network learns: its features are the original features
permuted (and, for a mirror image, the angles negated), and its canonical
frame is recomputed with the dataset's own rule. The generator's distribution
is itself invariant under these maps (the start grid's Laplacian modes are,
and the coefficients are symmetric Gaussians, isotropic in the plane), so the
new pairs lie where the data does: 5800 square training meshes act like 16 x 5800.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from shapemesh.geometry.align import canonical_frame
from shapemesh.geometry.features import FeatureLayout, compute_features
from shapemesh.mesh.grid import GridSize, flat_grid, symmetry_perms


@dataclass
class GridSymmetries:
    """The 16 feature maps of an n x n grid (8 of an M x N one): T of them below.

    Attributes
    ----------
    size : GridSize
        The grid's size.
    perms : (T, nv) int64 array
        Vertex ``v`` of the new mesh is vertex ``perms[t, v]`` of the old one.
    M : (T, 3, 3) array
        Then its coordinates are multiplied by ``M[t]`` (rows as points).
    feature_index, feature_sign : (T, D) arrays
        ``X_new = X[:, feature_index[t]] * feature_sign[t]``.
    """

    size: GridSize
    perms: np.ndarray
    M: np.ndarray
    feature_index: np.ndarray
    feature_sign: np.ndarray

    def __len__(self):
        return len(self.perms)

    def vertices(self, V: np.ndarray, align: str) -> np.ndarray:
        """(N, nv, 3) meshes -> (N, T, nv, 3): every image, in the canonical frame."""
        ref = flat_grid(self.size)
        return np.stack([canonical_frame(V[:, p] @ m, align, reference=ref) for p, m in zip(self.perms, self.M)],
                        axis=1)


def grid_symmetries(n: GridSize, layout: FeatureLayout) -> GridSymmetries:
    """The grid's symmetries, each with and without a mirror in z, as maps of features.

    Parameters
    ----------
    n : GridSize
        Grid size (an int or a pair too, :meth:`GridSize.of`).
    layout : FeatureLayout
        The layout of the grid's features (must be the grid's own).

    Raises
    ------
    ValueError
        The layout is not that of the grid in the canonical numbering.
    """
    n = GridSize.of(n)
    G = flat_grid(n)
    Z = np.diag([1.0, 1.0, -1.0])
    pair_code = {(int(a), int(b)): k for k, (a, b) in enumerate(layout.pairs)}
    hinge_code = {(frozenset(h[:2].tolist()), frozenset(h[2:].tolist())): k for k, h in enumerate(layout.hinges)}
    probe = G + np.random.default_rng(0).normal(scale=0.05, size=G.shape)  # generic: no accidental equalities
    X = compute_features(probe, layout)
    perms, Ms, idx, sgn = [], [], [], []
    for perm in symmetry_perms(n):
        A, *_ = np.linalg.lstsq(G[perm], G, rcond=None)  # G[perm] @ A = G: undo the in-plane move
        A[2, 2] = 1.0
        for M in (A, A @ Z):
            p = perm[layout.pairs]
            li = [pair_code.get((min(u, v), max(u, v))) for u, v in p]
            h = perm[layout.hinges]
            hi = [hinge_code.get((frozenset(x[:2].tolist()), frozenset(x[2:].tolist()))) for x in h]
            if None in li or None in hi:
                raise ValueError(f"the layout is not that of a {n.label} grid in the canonical numbering")
            index = np.array(li + [layout.n_lengths + k for k in hi])
            Xn = compute_features(probe[perm] @ M, layout)
            sign = np.where(np.sign(Xn) == np.sign(X[index]), 1.0, -1.0)
            sign[: layout.n_lengths] = 1.0
            if not np.allclose(Xn, X[index] * sign, atol=1e-9):
                raise ValueError("grid symmetry does not map features to features")  # pragma: no cover
            perms.append(perm), Ms.append(M), idx.append(index), sgn.append(sign)
    return GridSymmetries(n, np.stack(perms), np.stack(Ms), np.stack(idx), np.stack(sgn))


class SymmetryAugment:
    """Training batches for :func:`shapemesh.nn.train.fit` in which each mesh is
    replaced by a random one of its 16 (a rectangle's: 8) images.

    Parameters
    ----------
    sym : GridSymmetries
    X : (N, D) tensor
        Training features.
    Y : (N, T, nv, 3) tensor, optional
        Their meshes' images, from :meth:`GridSymmetries.vertices`; without
        it (the autoencoder, whose target is its input) batches are ``(X',)``.

    Calling it with row indices gives ``(X', Y')``, shaped like an
    unaugmented batch. It draws from torch's global generator, which the
    training checkpoint saves, so runs repeat and resume exactly.
    """

    def __init__(self, sym: GridSymmetries, X: torch.Tensor, Y: torch.Tensor | None = None):
        self.X, self.Y = X, Y
        self.index = torch.as_tensor(sym.feature_index, device=X.device)
        self.sign = torch.as_tensor(sym.feature_sign, dtype=X.dtype, device=X.device)

    def __call__(self, idx: torch.Tensor):
        t = torch.randint(len(self.index), (len(idx),)).to(idx.device)
        x = torch.gather(self.X[idx], 1, self.index[t]) * self.sign[t]
        return (x,) if self.Y is None else (x, self.Y[idx, t])
