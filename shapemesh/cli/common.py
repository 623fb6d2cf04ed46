"""What every command shares: error handling, progress bars, device choice."""

from __future__ import annotations

import contextlib
import functools
import sys

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from shapemesh.errors import ShapemeshError

err_console = Console(stderr=True)
out_console = Console()


def fail(message: str, code: int = 2):
    """One line on stderr, then exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def command(app: typer.Typer, name: str | None = None, **kwargs):
    """Register a command whose user-caused errors become one line and exit 2.

    Every command goes through here, so no user ever sees a traceback for bad
    input, and Ctrl-C says that nothing was written (writers are atomic).
    """

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            try:
                return fn(*args, **kw)
            except ShapemeshError as e:
                fail(str(e), e.exit_code)
            except KeyboardInterrupt:
                fail("interrupted; no output file was written or changed", 130)
            except OSError as e:
                where = f" ({e.filename})" if getattr(e, "filename", None) else ""
                fail(f"{e.strerror or e}{where}", 1)

        return app.command(name, **kwargs)(wrapper)

    return decorate


@contextlib.contextmanager
def progress_bar(total: int, description: str):
    """A rich progress bar on stderr; yields ``advance(k)``."""
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as p:
        task = p.add_task(description, total=total)
        yield lambda k=1: p.advance(task, k)


def check_output(path, *inputs, force_suffix: tuple[str, ...] | None = None):
    """Check an output path before any work: suffix, folder, and not one of the inputs."""
    from pathlib import Path

    p = Path(path)
    if force_suffix and p.suffix.lower() not in force_suffix:
        raise ShapemeshError(f"output {p} must end in {' or '.join(force_suffix)}")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise ShapemeshError(f"cannot write {p}: folder {folder} does not exist")
    for i in inputs:
        if i is not None and Path(i).exists() and p.exists() and p.resolve() == Path(i).resolve():
            raise ShapemeshError(f"output {p} is also an input; choose another name")
    return p


def say(message: str) -> None:
    """A status line on stderr, so stdout stays clean for data (e.g. --json -)."""
    print(message, file=sys.stderr)
