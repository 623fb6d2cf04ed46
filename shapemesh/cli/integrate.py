"""Commands from features back to vertices: integrate, eval (over :mod:`shapemesh.app.integrate`).

The app module is imported inside each command: it loads h5py, which ``--help`` need not wait for.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, command, out_console, progress_bar, result, say
from shapemesh.integration import METHODS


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
    workers: int = typer.Option(0, "--workers", help="Processes for gn: 0 (the default) picks them, all the "
                                "cores for batches of 400 meshes or more and 1 below (a pool of processes costs "
                                "about 0.3 s to start); N uses N (capped at the cores)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (for the network)."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Features back to vertex positions, in the canonical frame (centred, aligned as gen aligns)."""
    from shapemesh.app.integrate import integrate_file

    r = integrate_file(src, out, method=method, model=model, split=split, index=index, limit=limit, workers=workers,
                       device=device, weld=weld, progress=progress_bar, say=say)
    res = "" if r.residual is None else f", max residual {np.max(r.residual):.3g}"
    result(f"wrote {out}: {r.count} mesh(es) by {method} in {r.seconds:.2f} s "
        f"({1e3 * r.seconds / r.count:.2f} ms per mesh{res})")


@command(app, "eval")
def eval_(
    data: Path = typer.Argument(..., help="A featurized dataset (.h5)."),
    methods: str = typer.Option("gn,lm-thesis", "--methods", help=f"Comma-separated, from {', '.join(METHODS)}."),
    model: Path = typer.Option(None, "--model", help="Integration network (.pt), for net and net+gn."),
    split: str = typer.Option("val", "--split", help="Meshes to evaluate: val, train or all."),
    limit: int = typer.Option(None, "--limit", help="Only the first LIMIT meshes of the split."),
    workers: int = typer.Option(0, "--workers", help="Processes for gn and net+gn: 0 (the default) picks them "
                                "by the batch, as integrate does; N uses N (capped at the cores)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (for the network)."),
    json_out: Path = typer.Option(None, "--json", help="Also write the table as JSON ('-': stdout only)."),
):
    """Integration error per method, like the thesis's Figure 6.2 (MSE, aligned MSE, outliers, time)."""
    from rich.table import Table

    from shapemesh.app.integrate import evaluate_file

    names = [m.strip() for m in methods.split(",") if m.strip()]
    e = evaluate_file(data, names, model=model, split=split, limit=limit, workers=workers, device=device,
                      json_out=json_out, progress=progress_bar, say=say)
    if json_out is not None and str(json_out) == "-":
        print(json.dumps(e.rows, indent=2))
        return
    t = Table(title=f"{data} ({split}, {e.scores[0].meshes} meshes)", title_justify="left")
    for col in ("method", "MSE (canonical)", "MSE (aligned)", "max aligned", "outliers", "ms / mesh"):
        t.add_column(col, justify="left" if col == "method" else "right")
    for s in e.scores:
        t.add_row(s.method, f"{s.mse:.3e}", f"{s.mse_aligned:.3e}", f"{s.max_mse_aligned:.3e}",
                  f"{s.outliers}", f"{s.ms_per_mesh:.2f}")
    out_console.print(t)
    if json_out is not None:
        result(f"wrote {json_out}")
