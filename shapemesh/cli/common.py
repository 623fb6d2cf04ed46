"""What every command shares: error handling, progress bars, device choice."""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from shapemesh.app import common as app_common
from shapemesh.app.common import MAKES, check_output, weld_for  # noqa: F401  (the commands' checks, one home)
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import watched_outputs

err_console = Console(stderr=True)
out_console = Console()


def fail(message: str, code: int = 2):
    """One line on stderr, then exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def command(app: typer.Typer, name: str | None = None, flags: dict[str, str] | None = None, **kwargs):
    """Register a command whose user-caused errors become one line and exit 2.

    Every command goes through here, so no user ever sees a traceback for bad
    input, and Ctrl-C says that nothing was written (writers are atomic).
    ``flags`` maps library parameter names to this command's flags where they
    differ from ``--name-with-dashes`` (e.g. ``{"count": "-n"}``), for
    :class:`~shapemesh.errors.ParameterError`'s messages.
    """

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            try:
                with _signals_as_exceptions(), watched_outputs():
                    return fn(*args, **kw)
            except ParameterError as e:
                fail(e.as_flag(flags), e.exit_code)
            except ShapemeshError as e:
                fail(str(e), e.exit_code)
            except Terminated:
                fail("terminated; no output file was written or changed", 143)
            except KeyboardInterrupt:
                fail("interrupted; no output file was written or changed", 130)
            except MemoryError:  # gen's flags only where they are the command's (interp named them)
                hint = " (try a smaller --size or -n)" if fn.__name__ == "gen" else ""
                fail(f"out of memory: the job is too large for this machine{hint}", 1)
            except OSError as e:
                where = f" ({e.filename})" if getattr(e, "filename", None) else ""
                fail(f"{e.strerror or e}{where}", 1)

        return app.command(name, **kwargs)(wrapper)

    return decorate


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C so the same clean-up runs."""


@contextlib.contextmanager
def _signals_as_exceptions():
    """Ctrl-C, SIGTERM and SIGHUP as exceptions, reliably, for the duration of a command.

    Python's default for SIGTERM and SIGHUP ends the process at once, skipping
    the ``finally`` blocks that remove temporary files and stop worker
    processes; raised as :class:`Terminated`, a ``kill`` cleans up as Ctrl-C
    does. And a signal's exception that lands in a finaliser (``__del__``, a
    weakref callback: h5py runs many) is swallowed there ("Exception ignored
    in ..."), so the job would go on as if nothing had happened: such an
    exception is raised again 10 ms later, in the job's own code.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    pending: list[type] = []

    def on_signal(signum, frame):
        raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()

    def on_alarm(signum, frame):
        if pending:
            raise pending.pop()()

    def on_unraisable(info):
        if isinstance(info.exc_value, KeyboardInterrupt) and hasattr(signal, "setitimer"):
            pending[:] = [type(info.exc_value)]
            signal.setitimer(signal.ITIMER_REAL, 0.01)
        elif not _hdf5_write_failed(info):
            old_hook(info)

    old_hook = sys.unraisablehook
    handlers = {name: on_alarm if name == "SIGALRM" else on_signal
                for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGALRM") if hasattr(signal, name)}
    old = {name: signal.signal(getattr(signal, name), h) for name, h in handlers.items()}
    sys.unraisablehook = on_unraisable
    try:
        yield
    finally:
        if hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)
        sys.unraisablehook = old_hook
        for name, h in old.items():
            signal.signal(getattr(signal, name), h)


def _hdf5_write_failed(info) -> bool:
    """h5py's complaints, freeing its objects, about a file whose write already failed (and was reported)."""
    store = sys.modules.get("shapemesh.data.store")
    return bool(store is not None and store.close_failed() and isinstance(info.exc_value, RuntimeError)
                and "h5py" in repr(getattr(info, "object", "")) + str(getattr(info, "err_msg", "")))


@contextlib.contextmanager
def progress_bar(total: int, description: str):
    """A rich progress bar on stderr; yields ``advance(k)``."""
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as p:
        task = p.add_task(description, total=total)
        try:
            yield lambda k=1: p.advance(task, k)
        except BaseException:
            # On an error the bar goes: the error is the one line the user sees.
            p.live.transient = True
            raise


def say(message: str) -> None:
    """A status line on stderr, so stdout stays clean for data (e.g. --json -)."""
    print(message, file=sys.stderr)


def cap_workers(workers: int, work: int) -> int:
    """:func:`shapemesh.app.common.cap_workers`, saying on stderr when it caps."""
    return app_common.cap_workers(workers, work, say)


WELD_HELP = ("Merge the OBJ's vertices closer than TOL (its units) first: for exports that give each face its own "
             "corners (Rhino often does).")


def grid_size_option(value: str | None):
    """typer callback for ``--size N|MxN``: the size (``n`` or ``(M, N)``), or typer's usage error."""
    from shapemesh.mesh.grid import parse_size

    if value is None:
        return None
    try:
        return parse_size(value)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
