"""Interpolation between two grid meshes, in feature space or in latent space.

Feature space (the thesis's section 6.1): lengths and dihedral angles are
interpolated linearly and each step is integrated back to vertices. Unlike a
linear blend of vertex positions, which shortens every edge that turns
between the two shapes (a bending shape shrinks), this keeps lengths on the
straight line between A's and B's.

A and B may come from anywhere: both are recognised as grids, put in the
model's frame (B with A's scale, so their relative size is kept), and the steps
come back in A's frame and numbering.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import compute_features, edge_lengths, feature_layout
from shapemesh.integrate.api import integrate
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.topology import recognise_grid
from shapemesh.mesh.user_grid import fit_user_grid

SPACES = ("features", "latent")


@dataclass
class Interpolation:
    """The steps of an interpolation.

    Attributes
    ----------
    t : (K,) array
        Interpolation parameters, 0 to 1 inclusive.
    V : (K, nv, 3) array
        The steps, in A's coordinates and vertex numbering.
    V_vertex : (K, nv, 3) array
        The thesis's alternative, a linear blend of vertex positions (B rigidly
        aligned to A first), for comparison.
    residual : (K,) array or None
        Integration residual of each step (None for the network alone).
    seconds : float
        Time of the integrations (and encoding/decoding).
    """

    t: np.ndarray
    V: np.ndarray
    V_vertex: np.ndarray
    residual: np.ndarray | None
    seconds: float


def _mean_length(model, layout, fallback_mesh) -> float:
    """The training data's mean length feature, or A's own without a model."""
    if model is not None and "mean_length" in model.extra:
        return float(model.extra["mean_length"])
    return float(edge_lengths(fallback_mesh, layout.pairs).mean())


def interpolate(VA, FA, VB, FB, *, steps: int = 8, space: str = "features", method: str = "net+gn",
                model=None, workers: int = 1) -> Interpolation:
    """Interpolate from mesh A to mesh B.

    Parameters
    ----------
    VA, VB : (nv, 3) arrays
        The two meshes, in any frame and numbering.
    FA, FB : (m, 4) int arrays
        Their faces; both must be n x n grids of the same n (the model's).
    steps : int
        Number of meshes, A and B included (at least 2).
    space : {'features', 'latent'}
        'latent' needs an autoencoder ``model``.
    method : {'gn', 'net', 'net+gn'}
        How each step is integrated.
    model : LoadedModel, optional
        An integrator (or, for 'latent', an autoencoder).

    Returns
    -------
    Interpolation
    """
    if steps < 2:
        raise ShapemeshError(f"--steps must be at least 2 (A and B themselves), got {steps}")
    if space not in SPACES:
        raise ShapemeshError(f"unknown --space {space!r}; choose one of {', '.join(SPACES)}")
    if method not in ("gn", "net", "net+gn"):
        raise ShapemeshError(f"--method must be gn, net or net+gn for interpolation (got {method!r})")
    if space == "latent" and (model is None or model.kind != "autoencoder"):
        raise ShapemeshError("--space latent needs an autoencoder model (shapemesh train autoencoder)")
    if space == "features" and model is not None and model.kind == "autoencoder":
        from shapemesh.nn.autoencoder import integrator_of

        model = integrator_of(model)
    if method != "gn" and model is None:
        raise ShapemeshError(f"--method {method} needs --model (an integration network or autoencoder)")
    n = model.size if model is not None else recognise_grid(FA, len(VA)).n
    layout = feature_layout(grid_faces(n))
    align = model.align if model is not None else "grid"
    gA = recognise_grid(FA, len(VA))
    target = _mean_length(model, layout, gA.to_canonical(np.asarray(VA, float)))
    A = fit_user_grid(VA, FA, size=n, layout=layout, mean_length=target, align=align)
    gB = recognise_grid(FB, len(VB))
    if gB.n != n:
        raise ShapemeshError(f"B is a {gB.n}x{gB.n} grid but A (and the model) are {n}x{n}")
    lenB = float(edge_lengths(gB.to_canonical(np.asarray(VB, float)), layout.pairs).mean())
    B = fit_user_grid(VB, FB, size=n, layout=layout, mean_length=A.scale * lenB, align=align)
    XA, XB = compute_features(A.model_vertices, layout), compute_features(B.model_vertices, layout)
    t = np.linspace(0.0, 1.0, steps)
    t0 = time.perf_counter()
    if space == "features":
        X = (1 - t)[:, None] * XA + t[:, None] * XB
        integrator = model
    else:
        from shapemesh.nn.autoencoder import decode_features, encode_features, integrator_of

        Z = encode_features(model, np.stack([XA, XB]))
        X = decode_features(model, (1 - t)[:, None] * Z[0] + t[:, None] * Z[1])
        integrator = integrator_of(model)
    r = integrate(X, layout, (n + 1) ** 2, method=method, size=n, align=align, model=integrator, workers=workers,
                  inconsistent=True)
    seconds = time.perf_counter() - t0
    blend = (1 - t)[:, None, None] * A.model_vertices + t[:, None, None] * B.model_vertices
    return Interpolation(t=t, V=A.to_user_mesh(r.V), V_vertex=A.to_user_mesh(blend), residual=r.residual,
                         seconds=seconds)


def length_deviation(V: np.ndarray, F: np.ndarray, t: np.ndarray) -> np.ndarray:
    """How far each step's lengths are from the straight line between A's and B's.

    Parameters
    ----------
    V : (K, nv, 3) steps (any frame and numbering, faces ``F``); V[0] is A, V[-1] is B.
    t : (K,) parameters

    Returns
    -------
    (K,) array: max |L_k - ((1-t) L_A + t L_B)| / mean(L_A), per step.
    """
    layout = feature_layout(F)
    L = edge_lengths(V, layout.pairs)
    line = (1 - t)[:, None] * L[0] + t[:, None] * L[-1]
    return np.abs(L - line).max(1) / L[0].mean()

