"""How much a result changed the shape of its input, rigid motions aside.

Every measure here is blind to rigid motions (and the ratios to a common
scale only through ``scale``), so a mesh that was only moved scores as
undistorted: edge-length ratios 1, dihedral change 0, the same bending
energy, feature RMS 0.
"""

from __future__ import annotations

import numpy as np

from shapemesh.geometry.features import FeatureLayout, compute_features, dihedral_angles, feature_layout
from shapemesh.integrate.residuals import default_angle_weight, residuals
from shapemesh.mesh.topology import interior_edge_faces

# ``--max-stretch``: an edge that grows or shrinks by more than this factor
# (1.25: a quarter longer, or a fifth shorter) makes a result "met by
# distorting" rather than "met".
MAX_STRETCH = 1.25
# ``--max-fold``: a fold (any hinge of :func:`fold_hinges`) that opens or
# closes by more than this many degrees makes a result "distorted". Chosen by
# measurement (docs/benchmarks.md, "Against the peers"): on the 45 cases of
# benchmarks/bench_peers.py shapemesh's folds change by a median 6.3 degrees
# and 36 stay under 20; the 9 above are crowns raised 10-20% of the diagonal
# and 30% squeezes (up to 65 degrees on the COMPAS shells), visible creases,
# as are issue 24's (28-65 degrees); issue 24's upright edits that keep the
# shape stay under 17.
MAX_FOLD = 20.0
# A limit within this of 1 (an edge ratio of 1 +- 1e-9) cannot separate a
# change from round-off: a mesh that was only moved has ratios 1 +- 1e-15.
STRETCH_TOLERANCE = 1e-9


def fold_hinges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every fold of a quad mesh, as triangle pairs: both diagonal splits of every quad, and every quad edge.

    A quad ``(a, b, c, d)`` is two triangles either way it is split (across
    ``a-c`` or ``b-d``): one hinge each. At an edge between two quads, each
    quad's triangle on that edge is one of two (one per split), so the edge
    carries four hinges. A crease along a grid line shows in the latter; a
    quad folding across a diagonal in the former.

    Parameters
    ----------
    F : (m, 4) int array (consistently oriented)

    Returns
    -------
    hinges : (h, 4) int array
        ``(p, q, r, s)``: the triangles ``(p, q, r)`` and ``(q, p, s)`` on the edge ``p-q``.
    kind : (h,) int array
        0 a quad's diagonal, 1 an edge between two quads.
    """
    F = np.asarray(F, dtype=np.int64)
    diag = np.concatenate([F[:, [0, 2, 1, 3]], F[:, [1, 3, 2, 0]]])
    # Quad sides matched as unordered pairs, so that faces of either
    # orientation (a file's own, mixed) give the same hinges.
    p, q = F.reshape(-1), np.roll(F, -1, axis=1).reshape(-1)
    key = np.minimum(p, q) * (int(F.max(initial=0)) + 1) + np.maximum(p, q)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    twin = np.flatnonzero(ks[1:] == ks[:-1])
    twin = twin[(np.r_[twin[1:], -10] != twin + 1) & (np.r_[-10, twin[:-1]] != twin - 1)]  # exactly two sides
    s1, s2 = order[twin], order[twin + 1]
    f1, k1, f2, k2 = s1 // 4, s1 % 4, s2 // 4, s2 % 4
    p, q = F[f1, k1], F[f1, (k1 + 1) % 4]
    wings1 = np.stack([F[f1, (k1 + 2) % 4], F[f1, (k1 + 3) % 4]], 1)
    wings2 = np.stack([F[f2, (k2 + 2) % 4], F[f2, (k2 + 3) % 4]], 1)
    edge = np.concatenate([np.stack([p, q, wings1[:, i], wings2[:, j]], 1) for i in (0, 1) for j in (0, 1)])
    return np.concatenate([diag, edge]), np.r_[np.zeros(len(diag), np.int64), np.ones(len(edge), np.int64)]


def fold_angles(V: np.ndarray, hinges: np.ndarray) -> np.ndarray:
    """(h,) signed angle (radians) between the two triangles of each hinge, about its edge; 0 when flat."""
    V = np.asarray(V, float)
    p, q, r, s = (V[hinges[:, k]] for k in range(4))
    e = q - p
    n1, n2 = np.cross(e, r - p), np.cross(s - q, -e)
    e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
    return np.arctan2(np.einsum("hc,hc->h", np.cross(n1, n2), e), np.einsum("hc,hc->h", n1, n2))


def fold_change(V_in: np.ndarray, V_out: np.ndarray, F: np.ndarray) -> tuple[float, np.ndarray, str]:
    """The largest change of any fold (degrees), its hinge ``(p, q, r, s)`` and where it is.

    Blind to rigid motions and to scale. Returns ``(degrees, hinge (4,),
    'diagonal' | 'edge')``; ``(0, [], '')`` for a mesh without folds.
    """
    hinges, kind = fold_hinges(F)
    if len(hinges) == 0:
        return 0.0, np.zeros(0, np.int64), ""
    d = fold_angles(V_out, hinges) - fold_angles(V_in, hinges)
    d = np.abs(np.arctan2(np.sin(d), np.cos(d)))
    k = int(np.argmax(d))
    return float(np.degrees(d[k])), hinges[k], ("diagonal", "edge")[kind[k]]


def mesh_edges(F: np.ndarray) -> np.ndarray:
    """(E, 2) the unique sides of the faces, each pair sorted."""
    F = np.asarray(F, dtype=np.int64)
    E = np.stack([F, np.roll(F, -1, axis=1)], -1).reshape(-1, 2)
    return np.unique(np.sort(E, axis=1), axis=0)


def bending_energy(V: np.ndarray, F: np.ndarray) -> float:
    """Discrete-shells bending energy of a quad mesh: ``sum_e 3 theta_e^2 |e|^2 / (A_1 + A_2)``.

    ``theta_e`` is the angle between the normals of the two faces at
    interior edge ``e`` (a quad's normal: the cross product of its
    diagonals), ``A`` their areas (Grinspun et al. 2003). Dimensionless, so
    the same shape at any size scores the same; 0 for a plane.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array (consistently oriented)
    """
    V = np.asarray(V, float)
    F = np.asarray(F, dtype=np.int64)
    N = np.cross(V[F[:, 2]] - V[F[:, 0]], V[F[:, 3]] - V[F[:, 1]])
    area = 0.5 * np.linalg.norm(N, axis=1)
    f1, k1, f2, _ = interior_edge_faces(F)
    n1, n2 = N[f1], N[f2]
    theta = np.arctan2(np.linalg.norm(np.cross(n1, n2), axis=1), np.einsum("ec,ec->e", n1, n2))
    c, d = F[f1, k1], F[f1, (k1 + 1) % F.shape[1]]
    e2 = ((V[d] - V[c]) ** 2).sum(1)
    return float((3 * theta ** 2 * e2 / np.maximum(area[f1] + area[f2], 1e-300)).sum())


def distortion(V_in: np.ndarray, V_out: np.ndarray, F: np.ndarray, *, layout: FeatureLayout | None = None,
               scale: float = 1.0) -> dict:
    """How far ``V_out`` is from a rigid motion (times ``scale``) of ``V_in``.

    Parameters
    ----------
    V_in, V_out : (nv, 3) arrays
        Same numbering and faces.
    F : (m, 4) int array
    layout : FeatureLayout, optional
        Default: ``feature_layout(F)``.
    scale : float
        A uniform scale the user allowed (``--allow-scale``): lengths are
        compared with the input's times ``scale``.

    Returns
    -------
    dict
        ``edge_ratio_min``, ``edge_ratio_max`` (output over input length of
        each face side), ``stretch`` (the largest ``max(ratio, 1/ratio)``)
        and ``worst_edge`` (its two vertices, in ``F``'s numbering),
        ``dihedral_change_max_degrees`` (over the feature layout's hinges),
        ``fold_max_degrees`` (the largest change over every fold,
        :func:`fold_hinges`), ``worst_fold`` (its hinge ``p, q, r, s``: the
        edge ``p-q`` and the triangles' far corners) and ``worst_fold_at``
        ('diagonal' or 'edge'), ``bending_energy_before`` and ``_after``,
        ``feature_rms`` (length and angle residuals against the input's, as in
        the projection, over the input's median length).
    """
    layout = layout or feature_layout(F)
    E = mesh_edges(F)
    length = lambda V: np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)  # noqa: E731
    ratio = length(V_out) / (scale * length(V_in))
    stretch = np.maximum(ratio, 1 / ratio)
    worst = int(np.argmax(stretch))
    dtheta = dihedral_angles(V_out, layout.hinges) - dihedral_angles(V_in, layout.hinges)
    dtheta = np.abs(np.arctan2(np.sin(dtheta), np.cos(dtheta)))
    X_in = compute_features(V_in * scale, layout)
    w = default_angle_weight(X_in[None], layout)
    r = residuals(np.asarray(V_out, float)[None], X_in[None], layout, w)[0]
    fold, hinge, at = fold_change(V_in, V_out, F)
    return {"fold_max_degrees": fold, "worst_fold": [int(k) for k in hinge], "worst_fold_at": at,
            "edge_ratio_min": float(ratio.min()), "edge_ratio_max": float(ratio.max()),
            "stretch": float(stretch[worst]), "worst_edge": [int(E[worst, 0]), int(E[worst, 1])],
            "worst_edge_ratio": float(ratio[worst]),
            "dihedral_change_max_degrees": float(np.degrees(dtheta.max(initial=0.0))),
            "bending_energy_before": bending_energy(V_in, F), "bending_energy_after": bending_energy(V_out, F),
            "feature_rms": float(np.sqrt((r @ r) / len(r)) / w[0])}
