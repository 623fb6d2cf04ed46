"""Commands from features back to vertices: integrate, eval (over :mod:`shapemesh.app.integrate`).

The app module is imported inside each command: it loads h5py, which ``--help`` need not wait for.
"""

from __future__ import annotations

from pathlib import Path

import typer

from shapemesh.app.choices import METHODS
from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, command, out_console, progress_bar, result, say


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
    from shapemesh.app.integrate import IntegrateOptions, integrate_meshes

    options = IntegrateOptions(src=src, out=out, method=method, model=model, split=split, index=index, limit=limit,
                               workers=workers, device=device, weld=weld)
    result(integrate_meshes(options, progress=progress_bar, say=say).summary())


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
    from shapemesh.app.integrate import EvalOptions, evaluate_methods

    names = tuple(m.strip() for m in methods.split(",") if m.strip())
    options = EvalOptions(data=data, methods=names, model=model, split=split, limit=limit, workers=workers,
                          device=device, json_out=json_out)
    result(evaluate_methods(options, progress=progress_bar, say=say).summary(out_console))
