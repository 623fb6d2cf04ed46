"""Interpolation between two grid meshes, in feature space or in latent space.

Feature space (the thesis's section 6.1): lengths and dihedral angles are
interpolated linearly and each step is integrated back to vertices. Unlike a
linear blend of vertex positions, which shortens every edge that turns
between the two shapes (a bending shape shrinks), this keeps lengths on the
straight line between A's and B's.

What makes it right for any pair of files:

1. *Correspondence.* The files' correspondence is the user's: where A and B
   number their vertices alike (the same faces), vertex i of B is vertex i
   of A. Only where they differ is B matched to A, by the symmetry of the grid
   (8 for a square) whose features are closest to A's, ties between symmetric
   matches broken by the vertex distance after rigid alignment, so the same
   geometry renumbered interpolates to itself.
2. *Continuous paths.* In-between features are no mesh's exactly, and a
   least-squares fit can land in either of two fold basins, jumping midway.
   Each step is fitted starting from the previous step's mesh (continuation),
   so the path follows one branch.
3. *Exact ends.* Whatever integrated the steps (the network, a decoded
   latent, a branch that ends beside B rather than on it), each end's
   difference from its integrated image is blended out along the path: the
   first step is A and the last B, in place.
4. *Placement.* Each step is put (rigidly) where the vertex blend of A and B
   is at its t, so a path between two placed designs moves from A's place to
   B's, in A's numbering.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from shapemesh.errors import ParameterError, ShapemeshError, mention
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, edge_lengths, feature_layout
from shapemesh.integration import integrate
from shapemesh.integrate.residuals import default_angle_weight
from shapemesh.mesh.grid import grid_faces, grid_vertex_count, symmetry_perms
from shapemesh.mesh.topology import GridMap, recognise_grid
from shapemesh.user_mesh import fit_user_grid

SPACES = ("features", "latent")
MATCHES = ("auto", "none")


@dataclass
class Interpolation:
    """The steps of an interpolation.

    Attributes
    ----------
    t : (K,) array
        Interpolation parameters, 0 to 1 inclusive.
    V : (K, nv, 3) array
        The steps, in A's numbering; the first is A, the last B (matched), in place.
    V_vertex : (K, nv, 3) array
        The thesis's alternative, a linear blend of vertex positions, for comparison.
    residual : (K,) array or None
        Least-squares residual of each step's integration (None for the network alone).
    seconds : float
        Time of the integrations (and encoding/decoding).
    b_index : (nv,) int array
        The correspondence: A's vertex ``i`` is B's vertex ``b_index[i]``.
    match : dict
        How B was matched to A: ``symmetry`` (0 is the identity of the
        canonical numberings), ``feature_distance`` (RMS, over A's median
        length), and the mode.
    """

    t: np.ndarray
    V: np.ndarray
    V_vertex: np.ndarray
    residual: np.ndarray | None
    seconds: float
    b_index: np.ndarray
    match: dict = field(default_factory=dict)


def _weighted(X: np.ndarray, n_lengths: int, w: float) -> np.ndarray:
    """Features as one length-unit vector: lengths, then angles times ``w``."""
    return np.concatenate([X[..., :n_lengths], w * X[..., n_lengths:]], -1)


def same_numbering(FA: np.ndarray, FB: np.ndarray, nvA: int, nvB: int) -> bool:
    """Whether two meshes number their vertices alike: the same vertex count and the same faces.

    A face is the set of its four vertices (its first corner and its
    direction aside), and the faces may come in any order.

    Parameters
    ----------
    FA, FB : (m, 4) int arrays
    nvA, nvB : int
        Vertex counts.
    """
    FA, FB = np.asarray(FA), np.asarray(FB)
    if nvA != nvB or FA.shape != FB.shape:
        return False
    a, b = np.sort(FA, axis=1), np.sort(FB, axis=1)
    return bool(np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]))


# Candidates within this of the best (relative to A's mean length) are ties: a symmetric shape's.
TIE = 1e-6


def match_grids(VA: np.ndarray, gA: GridMap, VB: np.ndarray, gB: GridMap, layout, mode: str = "auto",
                same: bool = False):
    """B's grid numbering that corresponds to A's.

    Parameters
    ----------
    VA, VB : (nv, 3) arrays
    gA, gB : GridMap
    layout : FeatureLayout
        Of the canonical grid.
    mode : {'auto', 'none'}
        'auto': the files' own correspondence where they number their
        vertices alike (``same``); otherwise the grid symmetry whose features
        are closest to A's, ties (a symmetric shape) broken by the vertex
        distance after the best rigid alignment, then by the distance after
        moving the centroids together, then by the first (the identity of the
        recognised numberings), so a mesh against a renumbered copy of itself
        gives the identity. 'none': B's vertex ``i`` is A's vertex ``i``.
    same : bool
        The files number their vertices alike (:func:`same_numbering`).

    Returns
    -------
    GridMap, dict
        B's canonical numbering matched to A's, and what was chosen.
    """
    UA = gA.to_canonical(VA)
    XA = compute_features(UA, layout)
    w = float(default_angle_weight(XA[None], layout)[0])
    if mode == "none" or same:
        g = GridMap(gA.size, gA.perm.copy())
        XB = compute_features(g.to_canonical(VB), layout)
        d = float(np.sqrt(np.mean((_weighted(XB - XA, layout.n_lengths, w)) ** 2)) / w)
        return g, {"mode": mode, "symmetry": None, "feature_distance": d,
                   "numbering": "the files' own" + (" (the same faces)" if same and mode == "auto" else "")}
    perms = symmetry_perms(gA.size)
    cands = np.stack([gB.to_canonical(VB)[p] for p in perms])
    XB = compute_features(cands, layout)
    diff = XB - XA
    diff[:, layout.n_lengths:] = np.arctan2(np.sin(diff[:, layout.n_lengths:]), np.cos(diff[:, layout.n_lengths:]))
    d = np.sqrt(np.mean(_weighted(diff, layout.n_lengths, w) ** 2, axis=1)) / w
    tol = TIE * float(edge_lengths(UA, layout.pairs).mean())
    rigid = np.sqrt(((kabsch(cands, UA) - UA) ** 2).sum(-1).mean(-1))
    moved = cands - cands.mean(-2, keepdims=True) + UA.mean(0)
    placed = np.sqrt(((moved - UA) ** 2).sum(-1).mean(-1))
    keep = np.arange(len(perms))
    for key in (d, rigid, placed):  # each a tie-break of the one before
        keep = keep[key[keep] <= key[keep].min() + tol]
    k = int(keep[0])
    return GridMap(gA.size, gB.perm[perms[k]]), {"mode": "auto", "symmetry": k, "feature_distance": float(d[k]),
                                              "distances": d.tolist(), "rigid_distance": float(rigid[k]),
                                              "numbering": "found from the geometry"}


def _mean_length(model, layout, fallback_mesh) -> float:
    """The training data's mean length feature, or A's own without a model."""
    if model is not None:  # every model file holds it (checked on loading)
        return model.mean_length
    return float(edge_lengths(fallback_mesh, layout.pairs).mean())


def _continue(X: np.ndarray, layout, nv: int, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the steps ``X (K, D)`` one after another, each from the previous one's mesh.

    Continuation: a step's best fit is sought next to the last step's, so the
    path stays on one branch (a fresh start per step may land in the other
    fold basin: the jump of the thesis's interpolations).

    Returns
    -------
    V : (K, nv, 3) array
        The meshes, each rigidly aligned to the one before.
    residual : (K,) array
    """
    from shapemesh.integrate.gn import integrate_gn

    V, res = np.empty((len(X), nv, 3)), np.empty(len(X))
    prev = np.asarray(start, float)
    for k, x in enumerate(X):
        r = integrate_gn(x[None], layout, nv, starts=[prev[None]], constructive=False, multistart=False, ftol=1e-6)
        V[k], res[k] = kabsch(r.V[0], prev), r.residual[0]
        prev = V[k]
    return V, res


def interpolate(VA, FA, VB, FB, *, steps: int = 8, space: str = "features", method: str = "gn",
                model=None, workers: int = 1, match: str = "auto", grids: tuple | None = None) -> Interpolation:
    """Interpolate from mesh A to mesh B.

    Parameters
    ----------
    VA, VB : (nv, 3) arrays
        The two meshes, in any frame and numbering.
    FA, FB : (m, 4) int arrays
        Their faces; both grids of the same size (the model's), B possibly transposed (N x M for M x N).
    steps : int
        Number of meshes, A and B included (at least 2).
    space : {'features', 'latent'}
        'latent' needs an autoencoder ``model``.
    method : {'gn', 'net', 'net+gn'}
        How each step is integrated: 'gn' by continuation (each step from the
        previous one, A's mesh the first start); 'net' the network alone;
        'net+gn' is 'gn' here (continuation needs no network start; the name
        stays for scripts).
    model : LoadedModel, optional
        An integrator (or, for 'latent', an autoencoder).
    match : {'auto', 'none'}
        How B's vertices correspond to A's (:func:`match_grids`): with 'auto', files that number their
        vertices alike (the same faces) keep their correspondence; others are matched from the geometry.
    grids : (GridMap or None, GridMap or None), optional
        A's and B's recognised numberings, where already known (:attr:`UserMesh.grid`).

    Returns
    -------
    Interpolation
    """
    if steps < 2:
        raise ParameterError("steps", f"must be at least 2 (A and B themselves), got {steps}")
    if space not in SPACES:
        raise ShapemeshError(f"unknown {mention('space')} {space!r}; choose one of {', '.join(SPACES)}")
    if method not in ("gn", "net", "net+gn"):
        raise ParameterError("method", f"must be gn, net or net+gn for interpolation (got {method!r})")
    if method == "net+gn":
        method = "gn"  # continuation needs no network start
    if match not in MATCHES:
        raise ParameterError("match", f"must be one of {', '.join(MATCHES)} (got {match!r})")
    if space == "latent" and (model is None or model.kind != "autoencoder"):
        raise ParameterError("space", "latent needs an autoencoder model (shapemesh train autoencoder)")
    if space == "features" and model is not None and model.kind == "autoencoder":
        from shapemesh.nn.autoencoder import integrator_of

        model = integrator_of(model)
    if method != "gn" and model is None:
        raise ShapemeshError(f"{mention('method')} {method} needs {mention('model')} (an integration network or "
                             "autoencoder)")
    VA, VB = np.asarray(VA, float), np.asarray(VB, float)
    known_A, known_B = grids or (None, None)
    found_A = known_A if known_A is not None else recognise_grid(FA, len(VA), VA)
    n = model.size if model is not None else found_A.size
    gA = found_A.oriented_for(n, "A")
    found_B = known_B if known_B is not None else recognise_grid(FB, len(VB), VB)
    gB = found_B.oriented(n)  # an N x M B is read with its rows as A's columns
    if gB is None:
        raise ShapemeshError(f"B is a {found_B.label} grid but A (and the model) are {n.label}")
    layout = model.layout if model is not None else feature_layout(grid_faces(n))
    align = model.align if model is not None else "grid"
    same = same_numbering(FA, FB, len(VA), len(VB))
    gB, matched = match_grids(VA, gA, VB, gB, layout, match, same=same)
    target = _mean_length(model, layout, gA.to_canonical(VA))
    A = fit_user_grid(VA, FA, size=n, layout=layout, mean_length=target, align=align, grid=gA)
    lenB = float(edge_lengths(gB.to_canonical(VB), layout.pairs).mean())
    B = fit_user_grid(VB, FB, size=n, layout=layout, mean_length=A.scale * lenB, align=align, grid=gB)
    MA, MB = A.model_vertices, B.model_vertices
    XA, XB = compute_features(MA, layout), compute_features(MB, layout)
    t = np.linspace(0.0, 1.0, steps)
    nv = grid_vertex_count(n)
    t0 = time.perf_counter()
    if space == "features":
        X = (1 - t)[:, None] * XA + t[:, None] * XB
        integrator = model
    else:
        from shapemesh.nn.autoencoder import decode_features, encode_features, integrator_of

        Z = encode_features(model, np.stack([XA, XB]))
        X = decode_features(model, (1 - t)[:, None] * Z[0] + t[:, None] * Z[1])
        integrator = integrator_of(model)
    residual = None
    if method == "net":
        W = integrate(X, layout, nv, method="net", size=n, align=align, model=integrator).V
    else:
        # From A itself: exact at t = 0 in feature space, the nearest start for a decoded latent.
        W, residual = _continue(X, layout, nv, MA)
    seconds = time.perf_counter() - t0
    # Exact ends: blend out each end's difference from its integrated image.
    DA = kabsch(MA, W[0]) - W[0]
    DB = kabsch(MB, W[-1]) - W[-1]
    W = W + (1 - t)[:, None, None] * DA + t[:, None, None] * DB
    # Place each step where the vertex blend of A and B (user frame, A's numbering) is.
    UA = gA.to_canonical(VA)
    UB = gB.to_canonical(VB)
    blend = (1 - t)[:, None, None] * UA + t[:, None, None] * UB
    placed = kabsch(W / A.scale, blend)
    placed[0], placed[-1] = UA, UB  # the ends are A and B themselves, to the last bit
    b_index = gB.perm[gA.inverse]
    return Interpolation(t=t, V=gA.to_input(placed), V_vertex=gA.to_input(blend), residual=residual,
                         seconds=seconds, b_index=b_index, match=matched)


def step_moves(V: np.ndarray) -> np.ndarray:
    """(K - 1,) the largest vertex move from each step to the next, in place, each vertex to itself.

    Measured on the vertices' own motion (no alignment): a step that
    renumbers the mesh, or turns it over, moves its vertices and shows here.
    """
    V = np.asarray(V, dtype=np.float64)
    return np.linalg.norm(V[1:] - V[:-1], axis=-1).max(-1)


def jump_ratio(V: np.ndarray) -> float:
    """The largest step-to-step vertex move over the mean one (1 for an even path; a jump shows as > 2).

    The mean, not the median: a path that stands still but for one jump
    (steps 0-1 A, the rest A renumbered) has a median move of 0, and its jump
    would not show. A path that does not move at all is even (1).
    """
    m = step_moves(V)
    mean = float(m.mean()) if len(m) else 0.0
    return float(m.max() / mean) if mean > 0 else 1.0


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
