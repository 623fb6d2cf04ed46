"""Features -> vertices by an exact solver, in the canonical frame.

``gn``: sparse Gauss-Newton from a constructive layout (exact on consistent
features), or from given starts; ``lm-thesis``: the thesis's
Levenberg-Marquardt from the flat grid. The networks' methods (``net``, and
``net+gn``, the network's output as the start of Gauss-Newton) are
:mod:`shapemesh.integration`'s, which sits above both this package and
:mod:`shapemesh.nn`: integrate/ needs no network.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from shapemesh.errors import ShapemeshError, mention
from shapemesh.geometry.align import canonical_frame, pca_align
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize, flat_grid

# The solvers are imported where a method needs them: the CLI imports
# shapemesh.integration for its METHODS on every start, and
# shapemesh.integrate.gn (scipy) took 0.37 s to import here, while
# `import shapemesh.cli` takes 0.38 s in all.
SOLVERS = ("gn", "lm-thesis")


@dataclass
class Integration:
    """Integrated meshes.

    Attributes
    ----------
    V : (N, nv, 3) float64 array
        In the canonical frame (centred; rotated as ``align`` says).
    residual : (N,) float array or None
        Final least-squares residual norm (None for ``net``).
    seconds : float
        Wall time of the whole batch.
    method : str
    """

    V: np.ndarray
    residual: np.ndarray | None
    seconds: float
    method: str


def _as_total(advance):
    """integrate_gn reports meshes done so far; progress bars take increments."""
    if advance is None:
        return None
    last = [0]

    def total(done: int):
        advance(done - last[0])
        last[0] = done

    return total


def integrate(features, layout: FeatureLayout, nv: int, *, method: str = "gn", size: GridSize | None = None,
              align: str = "grid", start: np.ndarray | None = None, workers: int = 1, progress=None,
              inconsistent: bool = False) -> Integration:
    """Integrate a batch of feature vectors by an exact solver.

    Parameters
    ----------
    features : (N, D) or (D,) array
        Lengths then angles in ``layout``'s order; float32 (as stored by
        ``featurize``) or float64.
    layout : FeatureLayout
    nv : int
        Number of vertices.
    method : {'gn', 'lm-thesis'}
    size : GridSize, optional
        Grid size when the layout is the canonical M x N grid's, else None (an
        int ``n``, a pair or 0 are read by :meth:`GridSize.optional`).
    align : str
        Canonical frame of the output ('grid' needs ``size``; 'pca' works for
        any mesh).
    start : (N, nv, 3) array, optional
        For 'gn': start each mesh here (the network's answer, for ``net+gn``)
        instead of from the constructive layout.
    workers : int
        Processes for Gauss-Newton (2 uses both cores here).
    progress : callable(k), optional
    inconsistent : bool
        The features are known not to be any mesh's (interpolation steps,
        decoded latents): gn stops at a least-squares minimum sooner and
        tries fewer starts (several times faster; same minimum on the 8x8 and
        16x16 interpolations of docs/benchmarks.md).

    Returns
    -------
    Integration
    """
    if method not in SOLVERS:
        raise ShapemeshError(f"unknown method {method!r}; choose one of {', '.join(SOLVERS)}")
    progress_done = _as_total(progress)
    X = np.asarray(features)
    # Stored features are float32: a noise floor of ~1e-7 of each length.
    # Gauss-Newton stops each mesh once its residual reaches that floor
    # (float32_floor, detected from the features' own rounding), and, for
    # float32 features that no mesh fits (decoded, edited), once an iteration
    # gains less than 0.1% of the cost: past that it only fits the noise.
    gn_opts = {"ftol": 1e-3, "float32_floor": True} if X.dtype == np.float32 else {}
    if inconsistent:
        # Features no mesh has exactly (interpolation steps, decoded latents):
        # stop at a least-squares minimum to 1e-6 of its cost, and try only
        # the constructive layout and the network's answer.
        gn_opts = {"ftol": 1e-6, "corners": False, "float32_floor": X.dtype == np.float32}
    X = X[None] if X.ndim == 1 else X
    X = X.astype(np.float64)
    size = GridSize.optional(size)
    flat = flat_grid(size) if size else None
    t0 = time.perf_counter()
    if method == "gn":
        from shapemesh.integrate.gn import integrate_gn

        r = integrate_gn(X, layout, nv, starts=None if start is None else [start], flat=flat, workers=workers,
                         progress=progress_done, **gn_opts)
    else:
        from shapemesh.integrate.gn import integrate_lm_thesis

        if flat is None:
            raise ShapemeshError(f"{mention('method')} lm-thesis starts from the flat grid, so it needs a grid mesh")
        r = integrate_lm_thesis(X, layout, flat)
        if progress:
            progress(len(X))
    if align == "grid" and flat is not None:
        V = canonical_frame(r.V, "grid", reference=flat)
    else:
        V = pca_align(r.V)
    seconds = time.perf_counter() - t0
    return Integration(V=V, residual=r.residual, seconds=seconds, method=method)
