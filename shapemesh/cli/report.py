"""``shapemesh report``: the results page of a ``make reproduce`` run."""

from __future__ import annotations

from pathlib import Path

import typer

from shapemesh.cli import app
from shapemesh.cli.common import command, result, say


@command(app)
def report(
    run: Path = typer.Argument(..., help="The run folder that make reproduce fills (default there: reproduce/)."),
    out: Path = typer.Option(..., "-o", "--out", help="The Markdown page to write (e.g. docs/results.md)."),
    figures: Path = typer.Option(None, "--figures", help="Folder for the page's figures \\[default: beside the "
                                 "page, PAGE-NAME/]."),
    sizes: str = typer.Option("4 8 16", "--sizes", help="Grid sizes to report, space- or comma-separated."),
    rect: str = typer.Option("", "--rect", help="Rectangular grids of the run to report too (MxN, as make "
                             "reproduce's RECT names them, e.g. 12x7), space- or comma-separated."),
):
    """Write the thesis-versus-shapemesh results page from a make reproduce run."""
    from shapemesh.app.report import ReportOptions, make_report, parse_rects, parse_sizes

    options = ReportOptions(run=run, out=out, figures=figures, sizes=parse_sizes(sizes), rects=parse_rects(rect))
    result(make_report(options, say=say).summary())
