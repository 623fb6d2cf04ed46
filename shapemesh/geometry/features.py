"""Edge lengths and dihedral angles: the one home of the feature layout.

A *virtual quad* is every face, and every pair of faces sharing an edge: faces
``abcd`` and ``cdef`` sharing ``cd`` give the virtual quad ``a-b-f-e``. Its
four sides and two diagonals are *pairs*; each diagonal splits it into two
triangles whose dihedral angle is a *hinge*.

The feature vector of a mesh is ``lengths (P,)`` then ``angles (H,)``, with

* ``pairs (P, 2)``: unique vertex pairs ``a < b``, sorted;
* ``hinges (H, 4)``: ``(i, j, k, l)``, diagonal ``i-j`` first, then the two
  wing vertices. Triangle ``(i, k, j)`` has normal ``N1 = (x_k - x_i) x (x_j -
  x_i)`` and triangle ``(i, j, l)`` has ``N2 = (x_j - x_i) x (x_l - x_i)``;
  both point the same way as the faces' winding, so a flat mesh has all angles
  zero. ``theta = atan2(e . (N1 x N2), N1 . N2)`` with ``e`` the unit diagonal.

The same functions take numpy arrays (batched, vectorised) or torch tensors
(differentiable); nothing here loops over vertices or meshes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.topology import interior_edge_faces, orient_faces


@dataclass(frozen=True)
class FeatureLayout:
    """Which vertex pairs and hinges make up a mesh's feature vector.

    Attributes
    ----------
    pairs : (P, 2) int32 array
        Vertex pairs whose distances are the lengths.
    hinges : (H, 4) int32 array
        ``(i, j, k, l)``: diagonal ``i-j``, wings ``k`` and ``l``.
    """

    pairs: np.ndarray
    hinges: np.ndarray

    @property
    def n_lengths(self) -> int:
        return len(self.pairs)

    @property
    def n_angles(self) -> int:
        return len(self.hinges)

    @property
    def dim(self) -> int:
        return self.n_lengths + self.n_angles

    def split(self, features):
        """``(..., D)`` features -> ``(lengths (..., P), angles (..., H))``."""
        return features[..., : self.n_lengths], features[..., self.n_lengths:]

    def equals(self, other: "FeatureLayout") -> bool:
        return (self.pairs.shape == other.pairs.shape and self.hinges.shape == other.hinges.shape
                and bool(np.array_equal(self.pairs, other.pairs))
                and bool(np.array_equal(self.hinges, other.hinges)))


def virtual_quads(F: np.ndarray) -> np.ndarray:
    """Every face, then every pair of faces across an interior edge.

    Parameters
    ----------
    F : (m, 4) int array
        Consistently oriented quads.

    Returns
    -------
    Q : (m + e, 4) int64 array
        Virtual quads, wound like the faces; ``e`` is the number of interior
        edges, in the order of :func:`interior_edge_faces`.
    """
    F = np.asarray(F, dtype=np.int64)
    f1, k1, f2, k2 = interior_edge_faces(F)
    # Face 1 read from its shared edge: c = F[k1], d = F[k1+1], then a, b.
    a = F[f1, (k1 + 2) % 4]
    b = F[f1, (k1 + 3) % 4]
    # Face 2 traverses the shared edge as d -> c, then f (next to c), e (next to d).
    f = F[f2, (k2 + 2) % 4]
    e = F[f2, (k2 + 3) % 4]
    return np.concatenate([F, np.stack([a, b, f, e], axis=1)], axis=0)


# The last few layouts, by their faces: a live session's every edit (the projection, the distortion
# report) asks for the same mesh's layout, 7-9 ms each at 16x16. A layout is shared: no caller changes
# its arrays (not marked read-only: torch warns on every tensor made from a read-only array).
_LAYOUTS: dict = {}
_LAYOUTS_KEPT = 8


def feature_layout(F: np.ndarray) -> FeatureLayout:
    """The feature layout of a manifold quad mesh (remembered for the last few meshes: do not change it).

    Parameters
    ----------
    F : (m, 4) int array
        Quads; re-oriented consistently first (a winding flip of the whole mesh
        is kept as given, so the angle signs follow the user's winding).

    Returns
    -------
    FeatureLayout
        On an n x n grid: ``2n(n+1) + 2n^2 + 2(n-1)(n+1) + 4n(n-1)`` pairs and
        ``2n^2 + 4n(n-1)`` hinges.
    """
    F = np.asarray(F)
    key = (F.shape, F.dtype.str, F.tobytes())
    known = _LAYOUTS.get(key)
    if known is not None:
        return known
    Q = virtual_quads(orient_faces(F))
    sides = np.concatenate([Q[:, [0, 1]], Q[:, [1, 2]], Q[:, [2, 3]], Q[:, [3, 0]],
                            Q[:, [0, 2]], Q[:, [1, 3]]], axis=0)
    pairs = np.unique(np.sort(sides, axis=1), axis=0)
    # Two hinges per virtual quad, one per diagonal, interleaved so the hinges of
    # one virtual quad sit side by side.
    hinges = np.stack([Q[:, [0, 2, 1, 3]], Q[:, [1, 3, 2, 0]]], axis=1).reshape(-1, 4)
    layout = FeatureLayout(pairs.astype(np.int32), hinges.astype(np.int32))
    while len(_LAYOUTS) >= _LAYOUTS_KEPT:
        _LAYOUTS.pop(next(iter(_LAYOUTS)))
    _LAYOUTS[key] = layout
    return layout


def _xp(X):
    """numpy or torch, whichever ``X`` belongs to (torch imported only if used)."""
    if type(X).__module__.startswith("torch"):
        import torch

        return torch
    return np


def _components(V, xp):
    """(..., nv, 3) -> three contiguous (..., nv) coordinate arrays.

    Gathering vertices along the last axis of contiguous per-coordinate arrays
    is several times faster than fancy-indexing the middle axis of (N, nv, 3).
    """
    if xp is np:
        return [np.ascontiguousarray(V[..., c]) for c in range(3)]
    return [V[..., c] for c in range(3)]


def _diff(C, a, b):
    """Per-coordinate differences C[b] - C[a] for index arrays a, b."""
    return [c[..., b] - c[..., a] for c in C]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def edge_lengths(V, pairs):
    """Distances of vertex pairs.

    Parameters
    ----------
    V : (..., nv, 3) array or tensor
    pairs : (P, 2) int array

    Returns
    -------
    L : (..., P) array or tensor
    """
    xp = _xp(V)
    d = _diff(_components(V, xp), pairs[:, 0], pairs[:, 1])
    return xp.sqrt(_dot(d, d))


def dihedral_angles(V, hinges):
    """Signed dihedral angles at hinges (see the module docstring).

    Parameters
    ----------
    V : (..., nv, 3) array or tensor
    hinges : (H, 4) int array

    Returns
    -------
    theta : (..., H) array or tensor, in (-pi, pi]
    """
    xp = _xp(V)
    C = _components(V, xp)
    i = hinges[:, 0]
    dj, dk, dl = (_diff(C, i, hinges[:, c]) for c in (1, 2, 3))
    n1 = _cross(dk, dj)
    n2 = _cross(dj, dl)
    # e . (n1 x n2) with e = dj / |dj|
    return xp.atan2(_dot(dj, _cross(n1, n2)) / xp.sqrt(_dot(dj, dj)), _dot(n1, n2))


def compute_features(V, layout: FeatureLayout):
    """Feature vectors: lengths then angles.

    Parameters
    ----------
    V : (..., nv, 3) array or tensor
    layout : FeatureLayout

    Returns
    -------
    X : (..., P + H) array or tensor, same library and dtype as ``V``
    """
    xp = _xp(V)
    return xp.concatenate([edge_lengths(V, layout.pairs), dihedral_angles(V, layout.hinges)], -1) \
        if xp is np else xp.cat([edge_lengths(V, layout.pairs), dihedral_angles(V, layout.hinges)], -1)


def mesh_features(V: np.ndarray, layout: FeatureLayout, source="the mesh") -> np.ndarray:
    """:func:`compute_features` of one mesh, refusing a degenerate one.

    Raises
    ------
    ShapemeshError
        If a feature is not finite (coincident vertices across two faces).
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        X = compute_features(V, layout)
    bad = np.flatnonzero(~np.isfinite(X))
    if bad.size:
        raise ShapemeshError(f"{source}: the mesh is degenerate (coincident vertices, or coordinates too large): "
                             f"feature {bad[0]} is undefined")
    return X


def wrap_angle(a):
    """Angles or angle differences wrapped into (-pi, pi]."""
    xp = _xp(a)
    return xp.atan2(xp.sin(a), xp.cos(a))
