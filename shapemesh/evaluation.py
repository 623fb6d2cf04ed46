"""The thesis's Figure 6.2 table, and more: integration error per method.

For each method, the validation meshes' features are integrated and compared
with the true vertices:

* ``mse``: the mean over meshes of the per-mesh vertex MSE in the canonical
  frame (mean over vertices and coordinates: PyTorch's MSELoss, the thesis's
  figure);
* ``mse_aligned``: the same after the best rigid (Kabsch) alignment, which
  shows the shape error alone;
* ``outliers``: meshes whose RMS vertex error after alignment exceeds 1% of
  the true mesh's bounding-box diagonal;
* ``ms_per_mesh``: wall time per mesh of the whole batch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch, relative_rms, vertex_mse
from shapemesh.integration import METHODS, integrate

OUTLIER_SHARE = 0.01


@dataclass
class MethodScore:
    method: str
    meshes: int
    mse: float
    mse_aligned: float
    max_mse_aligned: float
    outliers: int
    ms_per_mesh: float
    # (N,) aligned MSE of each mesh, in split order: which meshes a method
    # gets right and which it fails (the thesis's Figures 6.3-6.5 pick from it)
    per_mesh_mse_aligned: list = field(default_factory=list, repr=False)


def score(method: str, V: np.ndarray, T: np.ndarray, seconds: float) -> MethodScore:
    """Scores of integrated meshes ``V`` against the truth ``T``, both (N, nv, 3)."""
    aligned = vertex_mse(kabsch(V, T), T)
    return MethodScore(method=method, meshes=len(T), mse=float(vertex_mse(V, T).mean()),
                       mse_aligned=float(aligned.mean()), max_mse_aligned=float(aligned.max()),
                       outliers=int((relative_rms(V, T) > OUTLIER_SHARE).sum()),
                       ms_per_mesh=1e3 * seconds / max(len(T), 1), per_mesh_mse_aligned=aligned.tolist())


def evaluate(data_path, methods=("gn", "lm-thesis"), *, model=None, split: str = "val", limit: int | None = None,
             workers: int = 1, progress=None) -> list[MethodScore]:
    """Integrate a split of a dataset with each method and score it.

    Parameters
    ----------
    data_path : path
        A featurized dataset.
    methods : sequence of str
        Any of :data:`shapemesh.integration.METHODS`.
    model : LoadedModel, optional
        Needed for 'net' and 'net+gn'.
    split : str
        'val', 'train' or 'all'.
    limit : int, optional
        Only the first ``limit`` meshes of the split.
    progress : callable(method, k), optional

    Returns
    -------
    list of MethodScore
    """
    # h5py only to read the dataset: `integrate one.obj` imports this module (MethodScore) and needs none
    from shapemesh.data.featurize import check_stored_features
    from shapemesh.data.store import open_dataset

    for m in methods:
        if m not in METHODS:
            raise ShapemeshError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    with open_dataset(data_path) as ds:
        check_stored_features(ds)
        idx = ds.split(split)
        if limit is not None:
            idx = idx[:limit]
        if len(idx) == 0:
            raise ShapemeshError(f"{data_path}: split {split!r} is empty")
        X, T, layout = ds.features(idx), ds.vertices(idx), ds.layout()
        size, align = ds.size, ds.align
    bad = np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))
    if bad.size:  # the truth itself: no score could mean anything
        raise ShapemeshError(f"{data_path}: mesh {idx[bad[0]]} has NaN or infinite vertices")
    if {"gn", "net+gn"} & set(methods):
        # Plan the solver for this layout once, untimed (the planning is per
        # layout and process, not per mesh, and would land on whichever method ran first).
        integrate(X[:1], layout, T.shape[1], method="gn", size=size, align=align)
    scores = []
    for m in methods:
        cb = (lambda k, m=m: progress(m, k)) if progress else None
        r = integrate(X, layout, T.shape[1], method=m, size=size, align=align, model=model,
                      workers=workers, progress=cb)
        scores.append(score(m, r.V, T, r.seconds))
    return scores


def scores_json(scores: list[MethodScore]) -> list[dict]:
    return [asdict(s) for s in scores]
