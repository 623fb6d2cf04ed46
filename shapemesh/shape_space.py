"""What the learned shape space knows: reconstruction through it, and directions to explore in it.

An autoencoder model file holds the encoder, the decoder and the frozen
integration network (:mod:`shapemesh.nn.autoencoder`). *Reconstructing* a mesh
sends its features through the latent space and back to vertices:

    features -> encode -> z -> decode -> features' -> integrate (net+gn) -> vertices'

How far ``vertices'`` lies from the mesh, rigid motions aside, is how far the
mesh lies from what the model can represent: the error every latent-space tool
(``interp --space latent``, ``constrain --method latent``) starts from.

*Exploring* walks a few meaningful directions around a design: the principal
directions of the training data's encodings (PCA in latent space), ordered by
how much of the data's spread they carry. The thesis's 256 latent dimensions
are too many for a person; the first few principal directions are the shape
space's main ways of varying.
"""

from __future__ import annotations

from dataclasses import dataclass

import time

import numpy as np
import torch

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch, relative_rms
from shapemesh.geometry.features import compute_features
from shapemesh.integration import integrate
from shapemesh.mesh.grid import symmetry_perms
from shapemesh.mesh.topology import GridMap, recognise_grid
from shapemesh.user_mesh import UserGrid, fit_user_grid
from shapemesh.nn.autoencoder import decode_features, decoder_to_vertices, encode_features, integrator_of
from shapemesh.nn.checkpoint import LoadedModel


@dataclass
class Reconstruction:
    """Meshes sent through the latent space.

    Attributes
    ----------
    V : (N, nv, 3) float64 array
        The reconstructions in the model's canonical frame and numbering.
    features : (N, D) float64 array
        The decoded features (lengths then angles) they were integrated from.
    latent : (N, latent) float64 array
        The encodings.
    seconds : float
    """

    V: np.ndarray
    features: np.ndarray
    latent: np.ndarray
    seconds: float


def reconstruct_features(model: LoadedModel, X: np.ndarray, *, method: str = "net+gn", workers: int = 1,
                         progress=None) -> Reconstruction:
    """Encode, decode and integrate a batch of feature vectors.

    Parameters
    ----------
    model : LoadedModel
        An autoencoder model file (its embedded integrator integrates).
    X : (N, D) array
        Features in the model's layout (canonical numbering).
    method : {'net+gn', 'net', 'gn'}
        'net+gn' (default): the network's answer polished by Gauss-Newton, so
        the result is the mesh whose features are closest to the decoded ones;
        'net': the network alone (fast, what the latent search sees).
    workers : int
    progress : callable(k), optional

    Returns
    -------
    Reconstruction
    """
    if model.kind != "autoencoder":
        raise ShapemeshError(f"{model.path} is an {model.kind} model; reconstruction needs an autoencoder")
    t0 = time.perf_counter()
    X = np.asarray(X)
    Z = encode_features(model, X)
    Xd = decode_features(model, Z)
    net = integrator_of(model)
    layout = model.layout
    nv = int(np.max(model.faces)) + 1
    r = integrate(Xd, layout, nv, method=method, size=model.size, align=model.align,
                  model=net, workers=workers, progress=progress, inconsistent=True)
    return Reconstruction(V=r.V, features=Xd, latent=Z, seconds=time.perf_counter() - t0)


def best_numbering(model: LoadedModel, V: np.ndarray, F: np.ndarray, grid: GridMap) -> UserGrid:
    """The grid numbering, of the grid's symmetries (a square's 8, a rectangle's 4), whose features the
    autoencoder reconstructs best.

    Recognition numbers a grid from the file's vertex order; this picks the
    numbering from the shape itself, so a renumbered file gives the same
    reconstruction and the same latent search.

    Parameters
    ----------
    model : LoadedModel
        An autoencoder.
    V : (nv, 3) array, F : (m, 4) int array
        The user's mesh, in the user's frame and numbering.
    grid : GridMap
        Its recognised numbering.

    Returns
    -------
    UserGrid
        The mesh in the model's frame, in that numbering.
    """
    g = grid.oriented_for(model.size)
    fits = [fit_user_grid(V, F, size=model.size, layout=model.layout, mean_length=model.mean_length,
                          align=model.align, grid=g.renumbered(p)) for p in symmetry_perms(model.size)]
    X = np.stack([compute_features(g.model_vertices, model.layout) for g in fits])
    with torch.inference_mode():
        Xt = torch.as_tensor(X, dtype=torch.float32, device=model.device)
        err = ((model.module(Xt) - model.module.normalise(Xt)) ** 2).mean(1).double().cpu().numpy()
    # Ties (a symmetric shape: the same features, to rounding) keep the file's own numbering, the first (the
    # identity), so the choice does not hang on the last bits of float32.
    ties = np.flatnonzero(err <= err.min() * (1 + 1e-4) + 1e-12)
    return fits[int(ties[0])]


@dataclass
class MeshReconstruction:
    """A user's mesh sent through the latent space.

    Attributes
    ----------
    V : (nv, 3) float64 array
        The reconstruction in the user's frame and numbering, moved rigidly
        onto the input (rigid motions are free).
    error : float
        RMS vertex distance to the input over its bounding-box diagonal (the
        box of the canonical frame, :func:`canonical_diagonal`).
    rms : float
        The same distance in the file's units.
    max_distance : float
        The largest vertex distance, in the file's units.
    """

    V: np.ndarray
    error: float
    rms: float
    max_distance: float


def reconstruct_mesh(V: np.ndarray, F: np.ndarray, model: LoadedModel, *, method: str = "net+gn",
                     grid: GridMap | None = None) -> MeshReconstruction:
    """Reconstruct a user's grid mesh (any numbering, frame and scale) through the learned space.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        A grid mesh of the model's grid size (an M x N model takes N x M meshes too).
    model : LoadedModel
        An autoencoder.
    method : {'net+gn', 'net'}
    grid : GridMap, optional
        The mesh's recognised numbering, if already known (:attr:`UserMesh.grid`).

    Returns
    -------
    MeshReconstruction
    """
    V = np.asarray(V, dtype=np.float64)
    ug = best_numbering(model, V, F, grid if grid is not None else recognise_grid(F, len(V)))
    X = compute_features(ug.model_vertices, model.layout)[None]
    r = reconstruct_features(model, X, method=method)
    W = kabsch(ug.to_user_mesh(r.V[0])[None], V[None])[0]
    d = np.linalg.norm(W - V, axis=1)
    # The diagonal of the canonical frame's box: a box in the user's axes would change with the mesh's rotation.
    diag = canonical_diagonal(ug)
    rms = float(np.sqrt((d ** 2).mean()))
    return MeshReconstruction(V=W, error=rms / max(diag, 1e-300), rms=rms, max_distance=float(d.max()))


def canonical_diagonal(ug: UserGrid) -> float:
    """The bounding-box diagonal of a user's mesh in the model's canonical frame, in the user's units.

    A box in the user's axes grows and shrinks as the mesh turns; this one is
    the shape's own, so errors over it do not depend on where the mesh lies.
    """
    M = ug.model_vertices
    return float(np.linalg.norm(M.max(0) - M.min(0))) / ug.scale


def reconstruct_dataset(V: np.ndarray, X: np.ndarray, model: LoadedModel, *, method: str = "net+gn",
                        workers: int = 1, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Reconstruct dataset meshes (the dataset's frame and numbering: canonical).

    Parameters
    ----------
    V : (N, nv, 3) array
        The meshes.
    X : (N, D) array
        Their features, in the model's layout.
    model : LoadedModel
    method, workers, progress : see :func:`reconstruct_features`

    Returns
    -------
    W : (N, nv, 3) float64 array
        The reconstructions, each moved rigidly onto its mesh.
    error : (N,) array
        :func:`relative_rms` of each.
    """
    r = reconstruct_features(model, X, method=method, workers=workers, progress=progress)
    V = np.asarray(V, dtype=np.float64)
    W = kabsch(r.V, V)
    return W, relative_rms(W, V)


BASES = ("data", "jacobian")


def latent_directions(model: LoadedModel, X0: np.ndarray, k: int, basis: str = "data") -> tuple[np.ndarray, np.ndarray]:
    """``k`` orthonormal latent directions to explore around a design, and a step scale for each.

    Size is not a shape: the direction in which the encoding moves when the
    design is scaled (the data's largest spread, as gen's grids vary in size)
    is taken out, so each direction changes the shape itself.

    Parameters
    ----------
    model : LoadedModel
        An autoencoder.
    X0 : (D,) array
        The design's features (model frame and numbering).
    k : int
    basis : {'data', 'jacobian'}
        'data': the principal directions of the training data's encodings
        (stored in the model file at training); a unit step is one standard
        deviation of the data along it. 'jacobian': the right singular vectors
        of the decoder-and-integrator's Jacobian at ``z0`` (the latent
        directions that move this design's vertices most); a unit step moves
        the vertices by an RMS of 5% of the training grid's side, to first
        order, and is at most the data's largest standard deviation in
        latent space.

    Returns
    -------
    directions : (k, latent) float64 array, orthonormal rows
    scale : (k,) float64 array
        Latent distance of a unit step along each.
    """
    L = model.config.latent
    if not 1 <= k < L:
        raise ShapemeshError(f"directions must lie in 1..{L - 1}, below the model's latent size (got {k})")
    n_len = model.layout.n_lengths
    z0 = encode_features(model, X0[None])[0]
    eps = 1e-3
    up, down = X0.copy(), X0.copy()
    up[:n_len] *= 1 + eps
    down[:n_len] *= 1 - eps
    g = (encode_features(model, up[None])[0] - encode_features(model, down[None])[0]) / (2 * eps)
    g = g / max(np.linalg.norm(g), 1e-300)               # the encoding's way of growing the design
    P = np.eye(L) - np.outer(g, g)
    if basis == "data":
        pca = model.extra.get("latent_pca")
        if pca is None:
            raise ShapemeshError(f"{model.path} holds no principal directions of its training data (an older model "
                                 "file): use the Jacobian basis, or train it again")
        D = np.asarray(pca["directions"], dtype=np.float64)
        std = np.asarray(pca["std"], dtype=np.float64)
        C = P @ (D.T * std ** 2) @ D @ P                  # the data's latent covariance, size taken out
        w, U = np.linalg.eigh(C)
        return np.ascontiguousarray(U[:, ::-1][:, :k].T), np.sqrt(np.maximum(w[::-1][:k], 0.0))
    if basis != "jacobian":
        raise ShapemeshError(f"basis must be one of {', '.join(BASES)} (got {basis!r})")
    decode = decoder_to_vertices(model, integrator_of(model))
    z = torch.as_tensor(z0, dtype=torch.float32, device=model.device)
    J = torch.autograd.functional.jacobian(lambda t: decode(t)[1].reshape(-1), z).double().cpu().numpy()
    _, s, Vt = np.linalg.svd(J @ P, full_matrices=False)
    nv = J.shape[0] // 3
    side = 2.0  # the training grids' side (gen's start grid)
    scale = 0.05 * side * np.sqrt(nv) / np.maximum(s[:k], 1e-12)
    pca = model.extra.get("latent_pca")
    if pca is not None:  # a unit step no longer than the data's largest spread: beyond it lies no data
        scale = np.minimum(scale, float(np.max(np.asarray(pca["std"], dtype=np.float64))))
    return Vt[:k], scale


@dataclass
class Exploration:
    """Meshes along latent directions around a design.

    Attributes
    ----------
    V : (K, 2S+1, nv, 3) float64 array
        Row k walks direction k from -S to +S steps; column S is the design
        itself. In the user's frame and numbering, each moved rigidly onto
        the design.
    t : (2S+1,) array
        Step numbers -S..S.
    directions : (K, latent) array
        Orthonormal in latent space.
    scale : (K,) array
        Latent distance per step along each direction.
    displacement : (K, 2S+1) array
        RMS vertex distance from the design over its bounding-box diagonal.
    reconstruction_error : float
        The design's own reconstruction error (how well the model knows it).
    seconds : float
    """

    V: np.ndarray
    t: np.ndarray
    directions: np.ndarray
    scale: np.ndarray
    displacement: np.ndarray
    reconstruction_error: float
    seconds: float


def explore(V: np.ndarray, F: np.ndarray, model: LoadedModel, *, directions: int = 4, steps: int = 3,
            extent: float = 2.0, basis: str = "data", grid: GridMap | None = None) -> Exploration:
    """Walk the ``directions`` main latent directions around a user's design, ``steps`` each way.

    Each step decodes ``z0 + s * extent / steps * scale_k * d_k`` and keeps the
    design's own detail: its features are the design's plus the decoded
    change, ``X(z) - X(z0)``, integrated by net+gn. So step 0 is the design
    exactly, and a model that reconstructs the design coarsely still moves it
    only by what the latent step changes.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The design, an n x n grid (any numbering and frame).
    model : LoadedModel
        An autoencoder for n x n grids.
    directions, steps : int
        K directions, S steps each way (2S+1 meshes per direction).
    extent : float
        The last step's size in units of each direction's scale (see
        :func:`latent_directions`: standard deviations of the data for the
        'data' basis).
    basis : {'data', 'jacobian'}
    grid : GridMap, optional
        The design's recognised numbering, if already known (:attr:`UserMesh.grid`).

    Returns
    -------
    Exploration
    """
    if steps < 1:
        raise ShapemeshError(f"steps must be at least 1 (got {steps})")
    if not (np.isfinite(extent) and extent > 0):
        raise ShapemeshError(f"extent must be a positive number (got {extent})")
    t0 = time.perf_counter()
    V = np.asarray(V, dtype=np.float64)
    ug = best_numbering(model, V, F, grid if grid is not None else recognise_grid(F, len(V)))
    M = ug.model_vertices
    X0 = compute_features(M, model.layout)
    z0 = encode_features(model, X0[None])[0]
    D, scale = latent_directions(model, X0, directions, basis)
    t = np.arange(-steps, steps + 1)
    Z = z0 + (t[None, :, None] * (extent / steps) * scale[:, None, None]) * D[:, None, :]   # (K, 2S+1, L)
    Xd = decode_features(model, np.concatenate([z0[None], Z.reshape(-1, len(z0))]))
    X = X0 + (Xd[1:] - Xd[0])                                                              # the design's detail kept
    X[t.tolist().index(0)::len(t)] = X0                                                   # step 0: the design itself
    bad = ~(X[:, :model.layout.n_lengths] > 0).all(1)
    if bad.any():
        k, j = divmod(int(np.flatnonzero(bad)[0]), len(t))
        raise ShapemeshError(f"step {int(t[j]):+d} of direction {k + 1} decodes to edge lengths of zero or less: it "
                             "leaves what the model knows; use a smaller extent")
    nv = len(M)
    # One batch: every step, then the design's own reconstruction dec(z0) (for how well the model knows it).
    r = integrate(np.concatenate([X, Xd[:1]]), model.layout, nv, method="net+gn", size=model.size,
                  align=model.align, model=integrator_of(model), inconsistent=True)
    W = kabsch(r.V[:-1], M)                                                                # onto the design
    W = ug.to_user_mesh(W).reshape(directions, len(t), nv, 3)
    W = kabsch(W, V)
    disp = np.sqrt(((W - V) ** 2).sum(-1).mean(-1)) / max(canonical_diagonal(ug), 1e-300)
    return Exploration(V=W, t=t.astype(float), directions=D, scale=scale * extent / steps, displacement=disp,
                       reconstruction_error=float(relative_rms(r.V[-1:], M[None])[0]),
                       seconds=time.perf_counter() - t0)


def latent_steps(V: np.ndarray, F: np.ndarray, model: LoadedModel, coefficients: np.ndarray, *,
                 basis: str = "data", grid: GridMap | None = None, max_iter: int = 10) -> tuple[np.ndarray, float]:
    """Decode steps around a design along combinations of its latent directions, keeping its detail.

    Step ``n`` decodes ``z0 + sum_i coefficients[n, i] * scale_i * d_i`` (``d_i``, ``scale_i`` of
    :func:`latent_directions`, ``m`` of them) and, as :func:`explore` does, integrates the design's features
    plus the decoded change, so a zero step is the design itself: by Gauss-Newton started from the design
    (``max_iter`` iterations at most).

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The design (any numbering and frame).
    model : LoadedModel
        An autoencoder for its grid size.
    coefficients : (N, m) array
        Each step's multiples of the first ``m`` directions' scales.
    basis : {'data', 'jacobian'}
    grid : GridMap, optional

    Returns
    -------
    W : (N, nv, 3) array
        The decoded meshes in the design's frame and numbering, each moved rigidly onto it (NaN where a step
        decodes to an edge length of zero or less: beyond what the model knows).
    reconstruction_error : float
        The design's own reconstruction error (how well the model knows it).
    """
    coefficients = np.atleast_2d(np.asarray(coefficients, float))
    V = np.asarray(V, dtype=np.float64)
    ug = best_numbering(model, V, F, grid if grid is not None else recognise_grid(F, len(V)))
    M = ug.model_vertices
    X0 = compute_features(M, model.layout)
    z0 = encode_features(model, X0[None])[0]
    D, scale = latent_directions(model, X0, coefficients.shape[1], basis)
    Z = z0 + (coefficients * scale) @ D
    Xd = decode_features(model, np.concatenate([z0[None], Z]))
    X = X0 + (Xd[1:] - Xd[0])
    # A step that decodes to a length of zero or less leaves what the model knows: it comes back as NaN.
    bad = ~(X[:, :model.layout.n_lengths] > 0).all(1)
    X[bad] = X0
    from shapemesh.integrate.gn import integrate_gn

    # Gauss-Newton from the design itself: each step's features are the design's plus a change, so the design
    # is a start a few iterations away (the network and the constructive starts cost 5-10 times more here).
    r = integrate_gn(np.concatenate([X, Xd[:1]]), model.layout, len(M), starts=[np.repeat(M[None], len(X) + 1, 0)],
                     multistart=False, constructive=False, max_iter=max_iter)
    W = kabsch(ug.to_user_mesh(kabsch(r.V[:-1], M)), V)
    W[bad] = np.nan
    return W, float(relative_rms(kabsch(r.V[-1:], M), M[None])[0])
