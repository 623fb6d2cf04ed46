"""integrate and eval: features back to vertices, for an OBJ mesh or a dataset's meshes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from shapemesh.app.common import Progress, cap_workers, check_output, no_progress, silent, weld_for, write_json
from shapemesh.app.tables import table_text
from shapemesh.app.types import Options, Result
from shapemesh.user_mesh import UserMesh
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import existing_file
from shapemesh.geometry.features import feature_layout, mesh_features
from shapemesh.integration import METHODS, integrate
from shapemesh.evaluation import MethodScore, evaluate, scores_json
from shapemesh.mesh.grid import GridSize, grid_faces
from shapemesh.mesh.obj import write_obj
from shapemesh.mesh.topology import GridMap
from shapemesh.store import default_integrator

BLOCK = 4096  # meshes of a dataset integrated, then written, at a time


def auto_workers(count: int) -> int:
    """Both cores for big batches; one process where a pool's start-up would dominate."""
    return 2 if count >= 400 else 1


def load_integrator(model: Path | None, device: str):
    """The integration network in ``model`` (a LoadedModel), or None for no path."""
    if model is None:
        return None
    # torch (seconds to import) only for the methods that use a network
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.device import resolve_device

    return load_model(model, resolve_device(device), kind="integrator")


def store_integrator(method: str, net, size: GridSize | None, device: str):
    """``net``, or for net and net+gn without a model the model store's integrator for grids of ``size``."""
    if net is not None or method not in ("net", "net+gn"):
        return net
    if not size:
        raise ShapemeshError(f"--method {method} needs --model INT.pt for a mesh that is no grid")
    return load_integrator(default_integrator(size), device)


def unused_model(model: Path | None) -> None:
    """A model that the method does not use must still exist: a typo should not pass unnoticed."""
    if model is not None:
        existing_file(model, "model file")
    return None


def check_method(method: str) -> str:
    """``method`` if it is one of :data:`~shapemesh.integration.METHODS`."""
    if method not in METHODS:
        raise ShapemeshError(f"unknown --method {method!r}; choose one of {', '.join(METHODS)}")
    return method


@dataclass(frozen=True)
class IntegrateOptions(Options):
    """integrate's options.

    Attributes
    ----------
    src : Path
        A featurized dataset (.h5) or a quad mesh (.obj). A grid OBJ is
        integrated in the canonical numbering and written in the file's.
    out : Path
        .h5 (all meshes, with ``source_index`` and ``residual``) or .obj (one mesh).
    method : str
        One of :data:`~shapemesh.integration.METHODS`.
    model : Path, optional
        Integration network for net and net+gn [default: the model store's for the grid size].
    split, index, limit
        A dataset's meshes: ``split`` ('all', 'train', 'val'), one of them
        (``index``) or its first ``limit``.
    workers : int
        Processes for gn (0: auto).
    device : str
        'auto', 'cpu' or 'cuda' (the network).
    weld : float, optional
        Merge an OBJ's vertices closer than this first.
    """

    src: Path
    out: Path
    method: str = "gn"
    model: Path | None = None
    split: str = "all"
    index: int | None = None
    limit: int | None = None
    workers: int = 0
    device: str = "auto"
    weld: float | None = None

    def check(self) -> "IntegrateOptions":
        check_method(self.method)
        if self.workers < 0:
            raise ParameterError("workers", f"must be 0 (auto) or more (got {self.workers})")
        if self.limit is not None and self.limit < 1:
            raise ParameterError("limit", f"must be at least 1 (got {self.limit})")
        if self.limit is not None and self.index is not None:
            raise ShapemeshError("--index picks one mesh and --limit the first meshes: give one of them")
        return self


@dataclass
class Integrated(Result):
    """What :func:`integrate_meshes` wrote.

    Attributes
    ----------
    out : Path
    count : int
        Meshes integrated.
    seconds : float
        Integration time, all meshes.
    residual : (count,) array or None
        Least-squares residual per mesh (None for the network alone).
    method : str
        The method that integrated them.
    """

    out: Path
    count: int
    seconds: float
    residual: np.ndarray | None
    method: str = ""

    def summary(self) -> str:
        res = "" if self.residual is None else f", max residual {np.max(self.residual):.3g}"
        return (f"wrote {self.out}: {self.count} mesh(es) by {self.method} in {self.seconds:.2f} s "
                f"({1e3 * self.seconds / self.count:.2f} ms per mesh{res})")

    def to_json(self) -> dict:
        return {"out": str(self.out), "count": self.count, "method": self.method, "seconds": self.seconds,
                "max_residual": None if self.residual is None else float(np.max(self.residual))}


def integrate_meshes(options: IntegrateOptions, *, progress: Progress = no_progress,
                     say: Callable[[str], None] = silent, block: int | None = None) -> Integrated:
    """Integrate an OBJ mesh's or a featurized dataset's features back to vertices; write .obj or .h5 (integrate).

    Parameters
    ----------
    options : IntegrateOptions
    progress : Progress
        ``progress(total, description)`` context yielding ``advance(k)``.
    say : callable(str)
        Notes (workers capped).
    block : int, optional
        Meshes of a dataset integrated, then written, at a time [default: :data:`BLOCK`].

    Returns
    -------
    Integrated
    """
    o = options.check()
    src, out, method, model, device = Path(o.src), Path(o.out), o.method, o.model, o.device
    check_output(out, src, force_suffix=(".h5", ".hdf5", ".obj", ".3dm"),
                 makes=None if out.suffix.lower() in (".obj", ".3dm") else "integrated")
    weld_for(src, o.weld)
    net = load_integrator(model, device) if method in ("net", "net+gn") else unused_model(model)
    kw = dict(method=method, net=net, workers=o.workers, device=device, progress=progress, say=say)
    if src.suffix.lower() in (".obj", ".3dm"):
        return _integrate_obj(src, out, weld=o.weld, **kw)
    return _integrate_dataset(src, out, split=o.split, index=o.index, limit=o.limit, block=block or BLOCK, **kw)


def _integrate_obj(src: Path, out: Path, *, method, net, workers, device, weld, progress, say) -> Integrated:
    user = UserMesh.read(src, weld)
    F, nv, grid = user.F, len(user.V), user.grid
    net = store_integrator(method, net, user.size, device)
    if grid is not None and net is not None:
        grid = grid.oriented(net.size) or grid  # an M x N network reads an N x M mesh transposed
    if grid is not None:
        size, align, perm = grid.size, "grid", grid.perm
        layout, V0 = feature_layout(grid_faces(size)), grid.to_canonical(user.V)
    else:
        size, align, perm = None, "pca", None
        layout, V0 = feature_layout(F), user.V
    X = mesh_features(V0, layout, src)[None]
    scale = 1.0
    if net is not None:
        # A user's mesh is in its own units (metres, say): the network needs the
        # training data's scale, and the result goes back to the user's.
        scale = net.mean_length / float(X[0, :layout.n_lengths].mean())
        X[:, :layout.n_lengths] *= scale
    workers = cap_workers(workers, 1, say) or 1
    with progress(1, f"integrate ({method})") as advance:
        r = integrate(X, layout, nv, method=method, size=size, align=align, model=net, workers=workers,
                      progress=advance)
    V = r.V / scale
    if perm is not None:
        V = GridMap(size=size, perm=perm).to_input(V)
    if out.suffix.lower() in (".obj", ".3dm"):
        write_obj(out, V[0], F, header=f"shapemesh integrate --method {method} {src.name}")
    else:
        from shapemesh.data.store import write_meshes  # h5py: only for an .h5 output

        write_meshes(out, V, F, size=size if perm is None else None, settings={"integrated_from": str(src),
                     "method": method, "align": align}, source_index=np.arange(1), residual=r.residual)
    return Integrated(out=out, count=1, seconds=r.seconds, residual=r.residual, method=method)


def _integrate_dataset(src: Path, out: Path, *, method, net, split, index, limit, workers, device, progress, say,
                       block: int) -> Integrated:
    from shapemesh.data.store import DatasetWriter, open_dataset  # h5py: only for a dataset (not one OBJ)

    want_obj = out.suffix.lower() in (".obj", ".3dm")
    with open_dataset(src) as ds:
        idx = ds.split(split)
        if index is not None:
            if not 0 <= index < len(idx):
                raise ShapemeshError(f"--index {index} is out of range: split {split!r} of {src} holds "
                                     f"{len(idx)} meshes")
            idx = idx[[index]]
        elif limit is not None:
            idx = idx[:limit]
        if want_obj and len(idx) != 1:
            raise ShapemeshError(f"an .obj output holds one mesh but {len(idx)} were selected: pass --index I "
                                 "or write .h5")
        layout, F, nv = ds.layout(), ds.faces, ds.n_vertices
        size, align = ds.size, ds.align
        if ds.grid_perm is not None:  # a featurized OBJ: features in the file's own numbering
            size, align = None, "pca"
        net = store_integrator(method, net, size, device)
        workers = cap_workers(workers, len(idx), say) or auto_workers(len(idx))

        def blocks():
            """Integrate ``block`` meshes at a time, so memory stays bounded however many there are."""
            for start in range(0, len(idx), block):
                yield start, integrate(ds.features(idx[start:start + block]), layout, nv, method=method,
                                       size=size, align=align, model=net, workers=workers, progress=advance)

        with progress(len(idx), f"integrate ({method})") as advance:
            if want_obj:
                (_, r), = blocks()
                write_obj(out, r.V[0], F, header=f"shapemesh integrate --method {method} {src.name}")
                return Integrated(out=out, count=1, seconds=r.seconds, residual=r.residual, method=method)
            seconds, parts = 0.0, []
            with DatasetWriter(out, len(idx), F, size=size, settings={
                    "integrated_from": str(src), "method": method, "align": align}) as w:
                for start, r in blocks():
                    w.write(start, r.V)
                    seconds += r.seconds
                    parts.append(r.residual)
                residual = None if parts[0] is None else np.concatenate(parts)
                w.set_split(np.arange(len(idx)), np.arange(0))
                w.set_per_mesh(source_index=idx, residual=residual)
    return Integrated(out=out, count=len(idx), seconds=seconds, residual=residual, method=method)


@dataclass(frozen=True)
class EvalOptions(Options):
    """eval's options.

    Attributes
    ----------
    data : Path
        A featurized dataset (.h5).
    methods : tuple of str
        From :data:`~shapemesh.integration.METHODS`.
    model : Path, optional
        Integration network, for net and net+gn.
    split, limit
        The meshes: 'val', 'train' or 'all'; the first ``limit``.
    workers : int
        Processes for gn and net+gn (0: auto).
    device : str
        'auto', 'cpu' or 'cuda' (the network).
    json_out : Path, optional
        Also write the rows as JSON ('-': no file; the summary is the JSON).
    """

    data: Path
    methods: tuple[str, ...] = ("gn", "lm-thesis")
    model: Path | None = None
    split: str = "val"
    limit: int | None = None
    workers: int = 0
    device: str = "auto"
    json_out: Path | None = None

    def check(self) -> "EvalOptions":
        for m in self.methods:
            check_method(m)
        if not self.methods:
            raise ShapemeshError("--methods is empty")
        if self.limit is not None and self.limit < 1:
            raise ParameterError("limit", f"must be at least 1 (got {self.limit})")
        return self


@dataclass
class Evaluation(Result):
    """What :func:`evaluate_methods` measured: the scores per method, and the JSON rows written (if any)."""

    scores: list[MethodScore]
    rows: list[dict]
    data: Path | None = None
    split: str = "val"
    json_out: Path | None = None

    def table(self):
        """The scores as a rich table, titled by the dataset, the split and the meshes."""
        from rich.table import Table

        t = Table(title=f"{self.data} ({self.split}, {self.scores[0].meshes} meshes)", title_justify="left")
        for col in ("method", "MSE (canonical)", "MSE (aligned)", "max aligned", "outliers", "ms / mesh"):
            t.add_column(col, justify="left" if col == "method" else "right")
        for s in self.scores:
            t.add_row(s.method, f"{s.mse:.3e}", f"{s.mse_aligned:.3e}", f"{s.max_mse_aligned:.3e}",
                      f"{s.outliers}", f"{s.ms_per_mesh:.2f}")
        return t

    def summary(self, console=None) -> str:
        """The JSON rows (for ``json_out`` '-'), else the table as ``console`` prints it, and the file written."""
        if self.json_out is not None and str(self.json_out) == "-":
            return json.dumps(self.rows, indent=2)
        text = table_text(self.table(), console)
        return text if self.json_out is None else f"{text}\nwrote {self.json_out}"

    def to_json(self) -> dict:
        return {"data": str(self.data), "split": self.split, "rows": self.rows}


def evaluate_methods(options: EvalOptions, *, progress: Progress = no_progress,
                     say: Callable[[str], None] = silent) -> Evaluation:
    """Integration error per method on a split of a featurized dataset, like the thesis's Figure 6.2 (eval).

    Parameters
    ----------
    options : EvalOptions
    progress : Progress
    say : callable(str)
        Notes (workers capped).

    Returns
    -------
    Evaluation
    """
    o = options.check()
    data, names, model, split, limit, json_out = o.data, list(o.methods), o.model, o.split, o.limit, o.json_out
    to_file = json_out is not None and str(json_out) != "-"
    if to_file:
        check_output(json_out, data, force_suffix=(".json",))
    net = load_integrator(model, o.device) if {"net", "net+gn"} & set(names) else unused_model(model)
    if net is None and {"net", "net+gn"} & set(names):
        raise ShapemeshError("methods net and net+gn need --model INT.pt")
    from shapemesh.data.store import open_dataset  # h5py: only for a dataset (not integrate one.obj)

    with open_dataset(data) as ds:
        n = len(ds.split(split)) if limit is None else min(limit, len(ds.split(split)))
    workers = cap_workers(o.workers, n, say) or auto_workers(n)
    with progress(n * len(names), "eval") as advance:
        scores = evaluate(data, names, model=net, split=split, limit=limit, workers=workers,
                          progress=lambda m, k: advance(k))
    rows = scores_json(scores)
    if to_file:
        write_json(json_out, rows)
    return Evaluation(scores=scores, rows=rows, data=data, split=split, json_out=json_out)
