"""The ``shapemesh`` command: thin typer functions over the library.

Each subcommand parses its options and calls one library function; errors a
user can cause are :class:`~shapemesh.errors.ShapemeshError` and come out as
one line on stderr with exit code 2 (see :func:`shapemesh.cli.common.command`).
"""

from __future__ import annotations

import typer

from shapemesh import __version__

app = typer.Typer(
    name="shapemesh",
    help="Learned, constrained shape spaces for architectural quad meshes.",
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
    """Learned, constrained shape spaces for architectural quad meshes."""


# Each module adds its commands to ``app``; the import order is the --help order.
from shapemesh.cli import dataset  # noqa: E402,F401
from shapemesh.cli.train import train_app  # noqa: E402

app.add_typer(train_app, name="train")
from shapemesh.cli import integrate, report, shape  # noqa: E402,F401



def main():
    app()
