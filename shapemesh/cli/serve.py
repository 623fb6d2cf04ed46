"""``shapemesh serve``: the live design session (over :mod:`shapemesh.serve`).

FastAPI, uvicorn and the solver are imported inside the command: ``--help`` need not wait for them.
"""

from __future__ import annotations

from pathlib import Path

import typer

from shapemesh.cli import app
from shapemesh.cli.common import command, result, say


@command(app)
def serve(
    mesh: Path = typer.Argument(None, help="The mesh a new session opens with (.obj or .3dm, a quad grid); "
                                "without one, the page and scripts send their own."),
    model: Path = typer.Option(None, "--model", help="Autoencoder (.pt): the learned space's reconstruct, explore "
                               "(the page's sliders) and interpolate, and constrain's 'auto' method."),
    port: int = typer.Option(8765, "--port", help="TCP port (0: any free one)."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on. The default is this machine only; "
                             "any other opens the solver to the network (a warning is printed)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (the model)."),
):
    """A live design session: a JSON API (OpenAPI at /docs) and a page at / to drag a mesh with its constraints.

    Sessions are independent (a browser tab or a script each); Ctrl-C stops the service.
    """
    from shapemesh.serve.run import ServeOptions, start

    s = start(ServeOptions(mesh=mesh, model=model, port=port, host=host, device=device), say=say)
    result(s.summary())  # stdout: a script reads it
    s.service.run()
