"""Rigid and similarity alignment, and the canonical frame, batched over meshes."""

from __future__ import annotations

import numpy as np

from shapemesh.errors import ShapemeshError

ALIGN_CHOICES = ("grid", "pca")


def proper_rotation(H: np.ndarray) -> np.ndarray:
    """The rotation R maximising trace(R H) for (..., 3, 3) H (Kabsch)."""
    U, _, Vt = np.linalg.svd(H)
    d = np.where(np.linalg.det(U @ Vt) < 0, -1.0, 1.0)
    D = np.zeros(H.shape)
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    # sum_i y_i . R x_i = trace(R H) for H = X^T Y = U S Vt; maximal at R = V D U^T.
    return np.swapaxes(Vt, -1, -2) @ D @ np.swapaxes(U, -1, -2)


def vertex_mse(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per-mesh vertex MSE, as the thesis reports it: (..., nv, 3), (..., nv, 3) -> (...).

    The mean over vertices and coordinates of the squared difference (what
    PyTorch's ``MSELoss`` gives on one mesh); no alignment is applied.
    """
    return ((np.asarray(V) - np.asarray(T)) ** 2).mean(axis=(-1, -2))


def relative_rms(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Shape error of ``V`` against ``T``: RMS vertex distance after the best rigid
    alignment, over the bounding-box diagonal of ``T``.

    Parameters
    ----------
    V, T : (N, nv, 3) arrays

    Returns
    -------
    (N,) array
        0.005 is 0.5% of the diagonal (the goal of the improved recipe).
    """
    T = np.asarray(T, dtype=np.float64)
    A = kabsch(np.asarray(V, dtype=np.float64), T)
    rms = np.sqrt(((A - T) ** 2).sum(-1).mean(-1))
    diag = np.linalg.norm(T.max(-2) - T.min(-2), axis=-1)
    return rms / np.maximum(diag, 1e-300)


def centre(V: np.ndarray) -> np.ndarray:
    """Subtract the vertex mean: (..., nv, 3) -> (..., nv, 3)."""
    return V - V.mean(axis=-2, keepdims=True)


def kabsch(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Rigidly move ``X`` onto ``Y`` (least squares, rotation and translation).

    Parameters
    ----------
    X : (..., nv, 3) array
    Y : (..., nv, 3) or (nv, 3) array

    Returns
    -------
    X_aligned : (..., nv, 3) array
    """
    Y = np.broadcast_to(Y, X.shape)
    mx, my = X.mean(-2, keepdims=True), Y.mean(-2, keepdims=True)
    Xc, Yc = X - mx, Y - my
    R = proper_rotation(np.swapaxes(Xc, -1, -2) @ Yc)
    return Xc @ np.swapaxes(R, -1, -2) + my


def similarity(X: np.ndarray, Y: np.ndarray):
    """The similarity (scale s, rotation R, translation t) best mapping X onto Y.

    ``Y ~ s * X @ R.T + t`` in least squares (Umeyama 1991).

    Parameters
    ----------
    X, Y : (nv, 3) arrays

    Returns
    -------
    s : float, R : (3, 3) array, t : (3,) array
    """
    mx, my = X.mean(0), Y.mean(0)
    Xc, Yc = X - mx, Y - my
    R = proper_rotation(Xc.T @ Yc)
    var = (Xc * Xc).sum()
    if var <= 0:
        raise ShapemeshError("the mesh has zero extent: all vertices coincide")
    s = float(np.einsum("ij,ij->", Yc, Xc @ R.T) / var)
    return s, R, my - s * mx @ R.T


def pca_align(V: np.ndarray) -> np.ndarray:
    """Centre and rotate principal axes onto x, y, z (the thesis's frame).

    The sign of each axis is chosen so the coordinate correlates positively
    with the vertex index (deterministic for a fixed connectivity), the third
    axis then completing a proper rotation.

    Parameters
    ----------
    V : (..., nv, 3) array

    Returns
    -------
    V_aligned : (..., nv, 3) array
    """
    Vc = centre(V)
    C = np.swapaxes(Vc, -1, -2) @ Vc
    _, vecs = np.linalg.eigh(C)
    axes = vecs[..., ::-1]  # columns: largest variance first
    w = np.arange(V.shape[-2], dtype=np.float64) - (V.shape[-2] - 1) / 2
    proj = Vc @ axes
    s = np.sign(np.einsum("...vk,v->...k", proj, w))
    s[s == 0] = 1.0
    axes = axes * s[..., None, :]
    axes[..., :, 2] = np.cross(axes[..., :, 0], axes[..., :, 1])
    return Vc @ axes


def canonical_frame(V: np.ndarray, align: str = "grid", reference: np.ndarray | None = None) -> np.ndarray:
    """Put meshes in the canonical frame: centred, then rotated.

    Parameters
    ----------
    V : (..., nv, 3) array
    align : {"grid", "pca"}
        ``grid``: the rotation that best fits each mesh to ``reference`` (the
        flat start grid): continuous in the shape, so a network learns it more
        easily than PCA's, which jumps where two principal variances cross.
        ``pca``: the thesis's principal-axes frame.
    reference : (nv, 3) array
        Needed for ``grid``.

    Returns
    -------
    (..., nv, 3) array
    """
    if align == "pca":
        return pca_align(V)
    if align == "grid":
        if reference is None:
            raise ValueError("align='grid' needs the reference mesh")
        return kabsch(V, centre(reference))
    raise ShapemeshError(f"unknown alignment {align!r}; choose one of {', '.join(ALIGN_CHOICES)}")


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation drawn uniformly (Haar measure): (3, 3), determinant +1 (for tests and benchmarks)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q
