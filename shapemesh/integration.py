"""Features -> vertices by any of the four methods, in the canonical frame: what the commands call.

``gn`` and ``lm-thesis`` are the exact solvers of :mod:`shapemesh.integrate.api`;
``net`` is the integration network's answer, one batched forward pass
(:mod:`shapemesh.nn.integrator`); ``net+gn`` starts Gauss-Newton there. The
dispatch lives here, above both :mod:`shapemesh.integrate` and :mod:`shapemesh.nn`,
so the exact solver needs no network (and integrate/ sits below nn).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from shapemesh.errors import ShapemeshError, mention
from shapemesh.geometry.features import FeatureLayout
from shapemesh.integrate.api import SOLVERS, Integration
from shapemesh.integrate.api import integrate as solve_exactly
from shapemesh.mesh.grid import GridSize

# The network is imported where a method needs it: the CLI imports this module
# for METHODS on every start, and the network's torch took 1.1-1.4 s to import
# here, while `import shapemesh.cli` takes 0.38 s in all.
METHODS = (*SOLVERS, "net", "net+gn")


def integrate(features, layout: FeatureLayout, nv: int, *, method: str = "gn", size: GridSize | None = None,
              align: str = "grid", model=None, workers: int = 1, progress=None,
              inconsistent: bool = False) -> Integration:
    """Integrate a batch of feature vectors.

    Parameters
    ----------
    features : (N, D) or (D,) array
        Lengths then angles in ``layout``'s order; float32 (as stored by
        ``featurize``) or float64.
    layout : FeatureLayout
    nv : int
        Number of vertices.
    method : {'gn', 'lm-thesis', 'net', 'net+gn'}
    size : GridSize, optional
        Grid size when the layout is the canonical M x N grid's, else None (an
        int ``n``, a pair or 0 are read by :meth:`GridSize.optional`).
    align : str
        Canonical frame of the output ('grid' needs ``size``; 'pca' works for
        any mesh).
    model : LoadedModel, optional
        An integrator, for 'net' and 'net+gn'; must have been trained on
        ``layout``.
    workers : int
        Processes for Gauss-Newton (2 uses both cores here).
    progress : callable(k), optional
    inconsistent : bool
        The features are known not to be any mesh's (interpolation steps,
        decoded latents): :func:`shapemesh.integrate.api.integrate`'s.

    Returns
    -------
    Integration
    """
    if method not in METHODS:
        raise ShapemeshError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method in SOLVERS:
        return solve_exactly(features, layout, nv, method=method, size=size, align=align, workers=workers,
                             progress=progress, inconsistent=inconsistent)
    if model is None:
        raise ShapemeshError(f"{mention('method')} {method} needs an integration network: pass "
                             f"{mention('model')} INT.pt")
    from shapemesh.nn.checkpoint import check_layout
    from shapemesh.nn.integrator import predict_vertices

    X = np.asarray(features)
    X = X[None] if X.ndim == 1 else X  # the network takes float32 as it is; gn sees the features' own dtype
    t0 = time.perf_counter()
    check_layout(model, layout, GridSize.optional(size))
    V = predict_vertices(model, X)
    if method == "net":  # the network already answers in its training data's canonical frame
        if progress:
            progress(len(X))
        return Integration(V=V, residual=None, seconds=time.perf_counter() - t0, method=method)
    r = solve_exactly(X, layout, nv, method="gn", size=size, align=align, start=V, workers=workers,
                      progress=progress, inconsistent=inconsistent)
    return dataclasses.replace(r, seconds=time.perf_counter() - t0, method=method)
