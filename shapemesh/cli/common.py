"""What every command shares: error handling, progress bars, device choice."""

from __future__ import annotations

import contextlib
import ctypes
import functools
import inspect
import os
import signal
import sys
import threading
import time

import typer
from rich.console import Console
from typer.core import TyperCommand, TyperGroup
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from shapemesh.app import common as app_common
from shapemesh.app.common import MAKES, check_output, weld_for  # noqa: F401  (the commands' checks, one home)
from shapemesh.errors import ShapemeshError, spelled
from shapemesh.fileio import watched_outputs

err_console = Console(stderr=True)
out_console = Console()


def fail(message: str, code: int = 2):
    """One line on stderr, then exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


# The exit codes every command shares (shapemesh.errors' exit_code values, and the signals'
# 128 + N); a command adds its own (constrain: 3) through command(..., exit_codes=...).
EXIT_CODES = {0: "done", 1: "the system failed (a full disk, out of memory)",
              2: "bad input (one line on stderr, nothing written)", 130: "interrupted (Ctrl-C; nothing half-written)"}


def exit_codes_help(extra: dict[int, str] | None = None) -> str:
    """The help's exit-code paragraph: the shared codes, with a command's own in their place."""
    codes = {**EXIT_CODES, **(extra or {})}
    return "Exit codes: " + "; ".join(f"{k} {codes[k]}" for k in sorted(codes)) + "."


def help_text(doc: str | None, extra_codes: dict[int, str] | None = None) -> str:
    """A docstring as help: each paragraph on one line (rich wraps it to the terminal), then the exit codes.

    typer's rich help keeps a docstring's own line breaks after its first
    paragraph, and then wraps again, which broke lines mid-sentence.
    """
    paragraphs = [" ".join(p.split()) for p in inspect.cleandoc(doc or "").split("\n\n") if p.strip()]
    return "\n\n".join(paragraphs + [exit_codes_help(extra_codes)])


def _flags_without_metavar(params):
    """typer >= 0.22 shows every option's type, ``--png <bool>`` too, as if a flag took a value: not for flags."""
    for p in params:
        if getattr(p, "is_flag", False) and getattr(p, "metavar", None) is None:
            p.metavar = ""
    return params


class Command(TyperCommand):
    """A typer command whose help shows flags as flags (no ``<bool>``)."""

    def get_params(self, ctx):
        return _flags_without_metavar(super().get_params(ctx))


class Group(TyperGroup):
    """A typer group whose help shows flags as flags (``--help``, ``--version``)."""

    def get_params(self, ctx):
        return _flags_without_metavar(super().get_params(ctx))


# The variables by which a user (or torchrun, which sets OMP_NUM_THREADS=1) says how many threads to use.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def choose_threads() -> int | None:
    """Threads for torch (training, the networks): the cores that other processes leave free, at least one.

    torch takes a thread per core whatever else runs; on a busy machine its
    threads then wait for each other, and ten 8x8 integrator epochs took 76 s
    instead of 11 s with one thread (docs/benchmarks.md, "Threads"). So a
    command takes the cores of its affinity mask less the one-minute load
    average, rounded: all of them on a quiet machine, one when the others are
    busy. Run once per command, at the CLI's entry, never at import (a
    library user's process is theirs). The user's OMP_NUM_THREADS or
    MKL_NUM_THREADS wins, as torchrun's does.

    Returns
    -------
    int or None
        The threads chosen; None when the environment set them.
    """
    if any(v in os.environ for v in THREAD_VARIABLES) and not _chose_threads:
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average (Windows): assume a quiet machine
        load = 0.0
    n = max(1, min(cores, round(cores - load)))
    torch = sys.modules.get("torch")
    if torch is not None:  # already loaded (a test, a notebook): tell it
        torch.set_num_threads(n)
    # and the variable, before torch loads (the commands load it lazily), and for worker processes
    os.environ["OMP_NUM_THREADS"] = str(n)
    _chose_threads.append(n)
    return n


_chose_threads: list[int] = []  # non-empty once choose_threads set OMP_NUM_THREADS itself (not the user)


def one_blas_thread() -> None:
    """numpy's BLAS on one thread, unless the user says otherwise: run at the CLI's entry, never at import.

    Our BLAS calls are small (batched 3x3 SVDs, banded solves of a few hundred
    unknowns), where threads cost more than they give; on a busy machine a
    threaded banded Cholesky of 16x16 constraint projection took 40 times
    longer. ``OPENBLAS_NUM_THREADS`` only counts before numpy loads, so it is
    set when numpy has not loaded yet (and for the worker processes either way);
    once numpy is in (``shapemesh.cli`` loads it, as most programs do), OpenBLAS's own
    default holds, and on busy cores the solvers then ran several times slower
    (64x64 gn: 3.5 s against 0.7 s): so the OpenBLAS that numpy bundles is asked,
    by name. The user's ``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS`` wins;
    torch's threads are :func:`choose_threads`'s. A library user's process is
    theirs: ``import shapemesh`` does none of this.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    users_omp = "OMP_NUM_THREADS" in os.environ and not _chose_threads and os.environ["OMP_NUM_THREADS"] != "1"
    if "numpy" not in sys.modules or os.environ["OPENBLAS_NUM_THREADS"] != "1" or users_omp:
        return
    import glob

    libs = os.path.join(os.path.dirname(sys.modules["numpy"].__file__), "..", "numpy.libs")
    try:
        for path in glob.glob(os.path.join(libs, "*openblas*")):
            lib = ctypes.CDLL(path)
            for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                         "openblas_set_num_threads64_", "openblas_set_num_threads"):
                fn = getattr(lib, name, None)
                if fn is not None:
                    fn(1)
                    return
    except OSError:  # not numpy's OpenBLAS wheel (a system BLAS, MKL): leave it as it is
        return


def command(app: typer.Typer, name: str | None = None, flags: dict[str, str] | None = None,
            exit_codes: dict[int, str] | None = None, **kwargs):
    """Register a command whose user-caused errors become one line and exit 2.

    Every command goes through here, so no user ever sees a traceback for bad
    input, and Ctrl-C says that nothing was written (writers are atomic).
    ``flags`` maps library parameter names to this command's flags where they
    differ from ``--name-with-dashes`` (e.g. ``{"count": "-n"}``), for
    :class:`~shapemesh.errors.ParameterError`'s messages and the parameters any
    error mentions (:func:`~shapemesh.errors.mention`). The help is the
    docstring, a line per paragraph, and the exit codes (:data:`EXIT_CODES`,
    with the command's own ``exit_codes``).
    """

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kw):
            try:
                one_blas_thread()  # first: it reads whether OMP_NUM_THREADS is the user's
                choose_threads()
                with _signals_as_exceptions(), watched_outputs():
                    return fn(*args, **kw)
            except ShapemeshError as e:  # a ParameterError says its flag; every error, the flags it mentions
                fail(e.as_flag(flags), e.exit_code)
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

        kwargs.setdefault("help", help_text(fn.__doc__, exit_codes))
        kwargs.setdefault("cls", Command)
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
def progress_bar(total: int, description: str, done: int = 0):
    """Progress on stderr (the app's Progress); yields ``advance(k=1, description=None)``.

    On a terminal a rich bar; otherwise (a log file, a pipe, CI) a line when
    the stage starts, a line at every tenth of it and one when it ends, so a
    long run in a log says where it is and a finished one how long each stage
    took. ``done`` steps are behind already (a resumed training's epochs).
    """
    if not err_console.is_terminal:
        with _progress_log(total, description, done) as advance:
            yield advance
        return
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as p:
        task = p.add_task(description, total=total, completed=done)
        try:
            yield lambda k=1, description=None: p.update(task, advance=k, description=description)
        except BaseException:
            # On an error the bar goes: the error is the one line the user sees.
            p.live.transient = True
            raise


@contextlib.contextmanager
def _progress_log(total: int, description: str, done: int = 0, every: float = 5.0):
    """:func:`progress_bar` for a stderr that is no terminal: a line at each tenth (at most one per ``every``
    seconds) and one when the stage ends. None before the first tenth, so an input refused at the start
    still gives its one line alone.

    A stage that tells its state in its description (training: each epoch's losses) has that description
    logged instead, at each tenth and at the last step, with the seconds so far.
    """
    stage, start = description, time.perf_counter()
    count, shown, told = [done], [0, start], [10 * done // max(total, 1), False]

    def advance(k: int = 1, description: str | None = None):
        count[0] += k
        tenth, now = 10 * count[0] // max(total, 1), time.perf_counter()
        if description is not None:
            told[1] = True
            if tenth > told[0] or count[0] == total:
                told[0] = tenth
                say(f"{description} ({now - start:.0f} s)")
        elif tenth > shown[0] and count[0] < total and now - shown[1] >= every:
            shown[:] = [tenth, now]
            say(f"{stage}: {count[0]}/{total} after {now - start:.0f} s")

    yield advance
    if not told[1]:
        say(f"{stage}: {count[0]}/{total} done in {time.perf_counter() - start:.1f} s")


def _print(message: str, stream) -> None:
    """``print``, with what the stream cannot encode (a file name's undecodable bytes) as backslash escapes."""
    try:
        print(message, file=stream, flush=True)
    except UnicodeEncodeError:  # stdout is strict where stderr backslash-escapes: the same escapes on both
        enc = getattr(stream, "encoding", None) or "utf-8"
        print(message.encode(enc, "backslashreplace").decode(enc), file=stream, flush=True)


def say(message: str) -> None:
    """A diagnostic on stderr (progress, a warning, what a step is doing), so stdout stays clean for results.

    The library's progress may :func:`~shapemesh.errors.mention` a parameter (the model store's
    "--force rebuilds it"): said as its flag.
    """
    _print(spelled(message), sys.stderr)


def result(message: str) -> None:
    """A command's result line on stdout (what was written, the figures), so it can be piped or captured."""
    _print(message, sys.stdout)


def cap_workers(workers: int, work: int) -> int:
    """:func:`shapemesh.app.common.cap_workers`, saying on stderr when it caps."""
    return app_common.cap_workers(workers, work, say)


WELD_HELP = ("Merge the OBJ's vertices closer than TOL (its units) first: for exports that give each face its own "
             "corners (Rhino often does).")


def grid_size_option(value: str | None):
    """typer callback for ``--size N|MxN``: the size (a GridSize), or typer's usage error."""
    from shapemesh.app.choices import parse_size

    if value is None:
        return None
    try:
        return parse_size(value)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
