"""``shapemesh report``: the results page of a ``make reproduce`` run."""

from __future__ import annotations

from pathlib import Path

import typer

from shapemesh.cli import app
from shapemesh.cli.common import command, result, say
from shapemesh.errors import ShapemeshError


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
    from shapemesh.cli.common import check_output
    from shapemesh.report import write_report

    try:
        ns = [int(t) for t in sizes.replace(",", " ").split()]
    except ValueError:
        raise ShapemeshError(f"--sizes {sizes!r}: expected grid sizes such as '4 8 16'") from None
    if any(n < 2 for n in ns):
        raise ShapemeshError(f"--sizes {sizes!r}: grid sizes are at least 2")
    from shapemesh.mesh.grid import GridSize

    rects = rect.replace(",", " ").split()
    for r in rects:
        try:
            GridSize.parse(r)
        except ValueError:
            raise ShapemeshError(f"--rect {r!r}: expected MxN, e.g. 12x7") from None
    check_output(out, run, force_suffix=(".md",))
    figures = figures or out.with_suffix("")
    write_report(run, ns, out, figures, progress=lambda s: say(f"report: {s}"), rects=rects)
    result(f"wrote {out} (figures in {figures}/)")
