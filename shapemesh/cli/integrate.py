"""Commands from features back to vertices: integrate, eval."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, cap_workers, check_output, command, out_console, progress_bar, say, weld_for
from shapemesh.errors import ShapemeshError
from shapemesh.integrate.api import METHODS


BLOCK = 4096  # meshes of a dataset integrated, then written, at a time


def auto_workers(count: int) -> int:
    """Both cores for big batches; one process where a pool's start-up would dominate."""
    return 2 if count >= 400 else 1


def _load_model(model: Path | None, device: str):
    if model is None:
        return None
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.device import resolve_device

    return load_model(model, resolve_device(device), kind="integrator")


def _store_integrator(method: str, net, size: int, device: str):
    """``net``, or for net and net+gn without --model the model store's integrator for grids of ``size``."""
    if net is not None or method not in ("net", "net+gn"):
        return net
    if not size:
        raise ShapemeshError(f"--method {method} needs --model INT.pt for a mesh that is no grid")
    from shapemesh.store import default_integrator

    return _load_model(default_integrator(size), device)


def _unused_model(model: Path | None) -> None:
    """A --model that the method does not use must still exist: a typo should not pass unnoticed."""
    if model is not None:
        from shapemesh.fileio import existing_file

        existing_file(model, "model file")
    return None


def _method(method: str) -> str:
    if method not in METHODS:
        raise ShapemeshError(f"unknown --method {method!r}; choose one of {', '.join(METHODS)}")
    return method


@command(app)
def integrate(
    src: Path = typer.Argument(..., help="Featurized dataset (.h5) or a quad mesh (.obj)."),
    method: str = typer.Option("gn", "--method", "-m", help=f"One of {', '.join(METHODS)}."),
    out: Path = typer.Option(..., "-o", "--out", help="Output .h5 (all meshes) or .obj (one mesh)."),
    model: Path = typer.Option(None, "--model", help="Integration network (.pt), for net and net+gn \\[default: "
                               "the model store's for the grid size, 'shapemesh models list']."),
    split: str = typer.Option("all", "--split", help="Meshes of a dataset to integrate: all, train or val."),
    index: int = typer.Option(None, "--index", help="One mesh: an index into --split (into the file with the "
                              "default --split all)."),
    limit: int = typer.Option(None, "--limit", help="Only the first LIMIT meshes of --split."),
    workers: int = typer.Option(0, "--workers", help="Processes for gn [default 0: auto, 2 (both cores) for "
                                "batches of 400 meshes or more, else 1: a worker pool costs ~0.3 s to start]."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (for the network)."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Features back to vertex positions, in the canonical frame (centred, aligned as gen aligns)."""
    from shapemesh.data.featurize import load_quad_mesh, mesh_features
    from shapemesh.data.store import DatasetWriter, open_dataset, write_meshes
    from shapemesh.geometry.features import feature_layout
    from shapemesh.mesh.grid import grid_faces
    from shapemesh.mesh.topology import recognise_grid
    from shapemesh.integrate.api import integrate as run
    from shapemesh.mesh.obj import write_obj

    _method(method)
    if workers < 0:
        raise ShapemeshError(f"--workers must be 0 (auto) or more (got {workers})")
    if limit is not None and limit < 1:
        raise ShapemeshError(f"--limit must be at least 1 (got {limit})")
    if limit is not None and index is not None:
        raise ShapemeshError("--index picks one mesh and --limit the first meshes: give one of them")
    check_output(out, src, force_suffix=(".h5", ".hdf5", ".obj"),
                 makes=None if out.suffix.lower() == ".obj" else "integrated")
    weld_for(src, weld)
    want_obj = out.suffix.lower() == ".obj"
    net = _load_model(model, device) if method in ("net", "net+gn") else _unused_model(model)
    scale = 1.0
    if src.suffix.lower() == ".obj":
        mesh, F = load_quad_mesh(src, weld)
        nv = len(mesh.V)
        try:  # a grid is integrated in the canonical numbering and written in the file's
            grid = recognise_grid(F, nv)
        except ShapemeshError:
            grid = None
        net = _store_integrator(method, net, grid.size if grid else 0, device)
        if grid is not None and net is not None:
            grid = grid.oriented(net.size) or grid  # an M x N network reads an N x M mesh transposed
        if grid is not None:
            size, align, perm = grid.size, "grid", grid.perm
            layout, V0 = feature_layout(grid_faces(size)), grid.to_canonical(mesh.V)
        else:
            size, align, perm = 0, "pca", None
            layout, V0 = feature_layout(F), mesh.V
        X = mesh_features(V0, layout, src)[None]
        if net is not None:
            # A user's mesh is in its own units (metres, say): the network needs the
            # training data's scale, and the result goes back to the user's.
            scale = float(net.extra["mean_length"]) / float(X[0, :layout.n_lengths].mean())
            X[:, :layout.n_lengths] *= scale
        idx = np.arange(1)
        workers = cap_workers(workers, 1) or 1
        with progress_bar(1, f"integrate ({method})") as advance:
            r = run(X, layout, nv, method=method, size=size, align=align, model=net, workers=workers,
                    progress=advance)
        V = r.V / scale
        if perm is not None:
            from shapemesh.mesh.topology import GridMap

            V = GridMap(size=size, perm=perm).to_input(V)
        if want_obj:
            write_obj(out, V[0], F, header=f"shapemesh integrate --method {method} {src.name}")
        else:
            extra = {"source_index": idx} | ({} if r.residual is None else {"residual": r.residual})
            write_meshes(out, V, F, size=size if perm is None else 0, settings={"integrated_from": str(src),
                         "method": method, "align": align}, extra=extra)
        count, seconds, residual = 1, r.seconds, r.residual
    else:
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
            size, align = ds.size, ds.settings.get("align", "grid")
            if "grid/perm" in ds.h5:  # a featurized OBJ: features in the file's own numbering
                size, align = 0, "pca"
            net = _store_integrator(method, net, size, device)
            workers = cap_workers(workers, len(idx)) or auto_workers(len(idx))

            def blocks():
                """Integrate BLOCK meshes at a time, so memory stays bounded however many there are."""
                for start in range(0, len(idx), BLOCK):
                    yield start, run(ds.features(idx[start:start + BLOCK]), layout, nv, method=method, size=size,
                                     align=align, model=net, workers=workers, progress=advance)

            with progress_bar(len(idx), f"integrate ({method})") as advance:
                if want_obj:
                    (_, r), = blocks()
                    write_obj(out, r.V[0], F, header=f"shapemesh integrate --method {method} {src.name}")
                    seconds, residual = r.seconds, r.residual
                else:
                    seconds, parts = 0.0, []
                    with DatasetWriter(out, len(idx), F, size=size, settings={
                            "integrated_from": str(src), "method": method, "align": align}) as w:
                        for start, r in blocks():
                            w.write(start, r.V)
                            seconds += r.seconds
                            parts.append(r.residual)
                        residual = None if parts[0] is None else np.concatenate(parts)
                        w.set_split(np.arange(len(idx)), np.arange(0))
                        w.h5["source_index"] = idx
                        if residual is not None:
                            w.h5["residual"] = residual
        count = len(idx)
    res = "" if residual is None else f", max residual {np.max(residual):.3g}"
    say(f"wrote {out}: {count} mesh(es) by {method} in {seconds:.2f} s "
        f"({1e3 * seconds / count:.2f} ms per mesh{res})")


@command(app, "eval")
def eval_(
    data: Path = typer.Argument(..., help="A featurized dataset (.h5)."),
    methods: str = typer.Option("gn,lm-thesis", "--methods", help=f"Comma-separated, from {', '.join(METHODS)}."),
    model: Path = typer.Option(None, "--model", help="Integration network (.pt), for net and net+gn."),
    split: str = typer.Option("val", "--split", help="Meshes to evaluate: val, train or all."),
    limit: int = typer.Option(None, "--limit", help="Only the first LIMIT meshes of the split."),
    workers: int = typer.Option(0, "--workers", help="Processes for gn and net+gn [default 0: auto, see integrate]."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (for the network)."),
    json_out: Path = typer.Option(None, "--json", help="Also write the table as JSON ('-': stdout only)."),
):
    """Integration error per method, like the thesis's Figure 6.2 (MSE, aligned MSE, outliers, time)."""
    from rich.table import Table

    from shapemesh.integrate.evaluate import evaluate, scores_json

    names = [m.strip() for m in methods.split(",") if m.strip()]
    for m in names:
        _method(m)
    if not names:
        raise ShapemeshError("--methods is empty")
    if limit is not None and limit < 1:
        raise ShapemeshError(f"--limit must be at least 1 (got {limit})")
    if json_out is not None and str(json_out) != "-":
        check_output(json_out, data, force_suffix=(".json",))
    net = _load_model(model, device) if {"net", "net+gn"} & set(names) else _unused_model(model)
    if net is None and {"net", "net+gn"} & set(names):
        raise ShapemeshError("methods net and net+gn need --model INT.pt")
    from shapemesh.data.store import open_dataset

    with open_dataset(data) as ds:
        n = len(ds.split(split)) if limit is None else min(limit, len(ds.split(split)))
    workers = cap_workers(workers, n) or auto_workers(n)
    with progress_bar(n * len(names), "eval") as advance:
        scores = evaluate(data, names, model=net, split=split, limit=limit, workers=workers,
                          progress=lambda m, k: advance(k))
    t = Table(title=f"{data} ({split}, {scores[0].meshes} meshes)", title_justify="left")
    for col in ("method", "MSE (canonical)", "MSE (aligned)", "max aligned", "outliers", "ms / mesh"):
        t.add_column(col, justify="left" if col == "method" else "right")
    for s in scores:
        t.add_row(s.method, f"{s.mse:.3e}", f"{s.mse_aligned:.3e}", f"{s.max_mse_aligned:.3e}",
                  f"{s.outliers}", f"{s.ms_per_mesh:.2f}")
    rows = scores_json(scores)
    if json_out is not None and str(json_out) == "-":
        print(json.dumps(rows, indent=2))
        return
    out_console.print(t)
    if json_out is not None:
        from shapemesh.fileio import atomic_path

        with atomic_path(json_out) as tmp:
            tmp.write_text(json.dumps(rows, indent=2) + "\n")
        say(f"wrote {json_out}")
