"""report: the results page of a ``make reproduce`` run (:mod:`shapemesh.report`) for the command line."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from shapemesh.app.common import check_output, silent
from shapemesh.app.types import Options, Result
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import GridSize
from shapemesh.report import write_report


def parse_sizes(text: str) -> tuple[int, ...]:
    """``--sizes``' grid sizes, space- or comma-separated (``'4 8 16'``), each at least 2."""
    try:
        ns = tuple(int(t) for t in text.replace(",", " ").split())
    except ValueError:
        raise ShapemeshError(f"--sizes {text!r}: expected grid sizes such as '4 8 16'") from None
    if any(n < 2 for n in ns):
        raise ShapemeshError(f"--sizes {text!r}: grid sizes are at least 2")
    return ns


def parse_rects(text: str) -> tuple[str, ...]:
    """``--rect``'s rectangular grids (``'12x7'``, as make reproduce's RECT names them), space- or comma-separated."""
    rects = tuple(text.replace(",", " ").split())
    for r in rects:
        try:
            GridSize.parse(r)
        except ValueError:
            raise ShapemeshError(f"--rect {r!r}: expected MxN, e.g. 12x7") from None
    return rects


@dataclass(frozen=True)
class ReportOptions(Options):
    """report's options.

    Attributes
    ----------
    run : Path
        The run folder that make reproduce fills.
    out : Path
        The Markdown page (.md).
    figures : Path, optional
        The page's figures [default: beside the page, PAGE-NAME/].
    sizes : tuple of int
        The square grid sizes to report (:func:`parse_sizes` reads the command line's).
    rects : tuple of str
        Rectangular grids of the run, as it names them ('12x7'; :func:`parse_rects`).
    """

    run: Path
    out: Path
    figures: Path | None = None
    sizes: tuple[int, ...] = (4, 8, 16)
    rects: tuple[str, ...] = ()


@dataclass
class Reported(Result):
    """What :func:`make_report` wrote: the page ``out`` and its ``figures`` folder."""

    out: Path
    figures: Path

    def summary(self) -> str:
        return f"wrote {self.out} (figures in {self.figures}/)"


def make_report(options: ReportOptions, say: Callable[[str], None] = silent) -> Reported:
    """Write the thesis-versus-shapemesh results page from a make reproduce run (report); ``say`` hears what is
    being made."""
    o = options.check()
    out = Path(o.out)
    check_output(out, o.run, force_suffix=(".md",))
    figures = o.figures or out.with_suffix("")
    write_report(o.run, list(o.sizes), out, figures, progress=lambda s: say(f"report: {s}"), rects=list(o.rects))
    return Reported(out=out, figures=Path(figures))
