"""The ``shapemesh`` command: thin typer functions over the application layer (:mod:`shapemesh.app`).

Each subcommand parses its options, calls one function of :mod:`shapemesh.app` and prints; errors a
user can cause are :class:`~shapemesh.errors.ShapemeshError` and come out as
one line on stderr with exit code 2 (see :func:`shapemesh.cli.common.command`).
"""

from __future__ import annotations

import importlib
import os
import sys
from types import SimpleNamespace

import typer

from shapemesh import __version__
from shapemesh.cli.common import Group, exit_codes_help, one_blas_thread

app = typer.Typer(
    name="shapemesh",
    cls=Group,
    help="Learned, constrained shape spaces for architectural quad meshes.\n\nResults go to stdout, progress and "
         "warnings to stderr. " + exit_codes_help({3: "constrain: met only by distorting past --max-stretch (the "
                                                  "output is written)"}),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)


def _version(value: bool):
    if value:
        typer.echo(f"shapemesh {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    # no docstring: it would replace the app's help, which carries the exit codes
    pass


# Each module adds its commands to ``app``; the import order is the --help order.
from shapemesh.cli import dataset  # noqa: E402,F401
from shapemesh.cli.train import train_app  # noqa: E402

app.add_typer(train_app, name="train")
from shapemesh.cli import integrate, report, shape  # noqa: E402,F401
from shapemesh.cli.models import models_app  # noqa: E402

app.add_typer(models_app, name="models")
from shapemesh.cli import serve  # noqa: E402,F401



def main():
    """The console script: typer's own usage errors come out as one line too."""
    one_blas_thread()  # before any command's BLAS (each command's wrapper asks again: tests call those alone)

    # typer before 0.20 runs on click; later ones carry their own copy, and click may be installed beside it
    # (another package's dependency): catch the exceptions of both, or a usage error is a traceback.
    found = []
    for name in ("typer._click.exceptions", "click.exceptions"):
        try:
            found.append(importlib.import_module(name))
        except ImportError:
            pass
    cx = SimpleNamespace(**{k: tuple(getattr(m, k) for m in found if hasattr(m, k))
                            for k in ("UsageError", "ClickException", "Abort")})

    try:
        code = app(standalone_mode=False)
    except cx.UsageError as e:  # a bad option value, a missing argument, an unknown option
        if type(e).__name__ == "NoArgsIsHelpError":  # plain `shapemesh`: the help
            e.show()
        else:
            where = e.ctx.command_path if e.ctx is not None else "shapemesh"
            print(f"error: {e.format_message()} (see '{where} --help')", file=sys.stderr)
        sys.exit(e.exit_code)
    except cx.ClickException as e:  # e.g. a path typer finds unreadable
        print(f"error: {e.format_message()}", file=sys.stderr)
        sys.exit(e.exit_code)
    except (typer.Abort, *cx.Abort):
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    _exit(code if isinstance(code, int) else 0)


def _exit(code: int):
    """Exit; at once when an HDF5 file could not be closed (a full disk), which HDF5 would try again and crash.

    HDF5 keeps a file whose last flush failed open, and closing it a second
    time, as it does when the process ends, is a segmentation fault. The
    one-line error is out by then, and the temporary file removed.
    """
    store = sys.modules.get("shapemesh.data.store")
    if store is not None and store.close_failed():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
