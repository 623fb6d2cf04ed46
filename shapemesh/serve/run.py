"""Running the service: read the mesh and model once, bind the port, serve until Ctrl-C."""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from shapemesh.app.types import Options, Result
from shapemesh.errors import ParameterError, ShapemeshError

LOCAL = ("127.0.0.1", "localhost", "::1")  # the addresses of this machine only


@dataclass
class Service:
    """A bound, not yet running service: ``url``, and :meth:`run` (blocks until Ctrl-C)."""

    app: object
    sock: socket.socket
    url: str

    def run(self) -> None:
        import uvicorn

        config = uvicorn.Config(self.app, log_level="warning", lifespan="off")
        uvicorn.Server(config).run(sockets=[self.sock])


def read_mesh(path):
    """``(V, F, name)`` of an .obj or .3dm quad grid (a clear error when it is no grid)."""
    from shapemesh.app.common import weld_for
    from shapemesh.user_mesh import UserMesh

    path = Path(path)
    user = UserMesh.read(path, weld_for(path, None))
    user.require_grid()
    return user.V, user.F, path.stem


def open_service(mesh=None, *, model=None, host: str = "127.0.0.1", port: int = 8765, device: str = "cpu",
                 limits=None) -> Service:
    """Read ``mesh`` and ``model``, bind ``host:port`` and build the app (nothing served yet).

    Parameters
    ----------
    mesh : path, optional
        The mesh a new session opens with.
    model : path, optional
        An autoencoder model file.
    port : int
        0 picks a free port.
    """
    if not 0 <= port <= 65535:
        raise ParameterError("port", f"must lie in 0..65535 (got {port})")
    try:
        import fastapi  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError:
        raise ShapemeshError("shapemesh serve needs fastapi and uvicorn: pip install 'shapemesh[serve]'") from None
    from shapemesh.serve.app import create_app
    from shapemesh.serve.sessions import Limits

    default = read_mesh(mesh) if mesh is not None else None
    net = None
    if model is not None:
        from shapemesh.app.shape import load_any_model

        net = load_any_model(Path(model), device)
        if net.kind != "autoencoder":
            raise ShapemeshError(f"{model} is an {net.kind} model; serve --model needs an autoencoder")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # Answers go out at once: with Nagle's algorithm a response written in two parts (head, body) waited
    # for the client's delayed acknowledgement, 40 ms on every request. Accepted connections inherit it.
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    try:
        sock.bind((host, port))
    except (OSError, UnicodeError) as e:  # taken, not ours, or no such address
        sock.close()
        why = getattr(e, "strerror", None) or e
        raise ShapemeshError(f"cannot listen on {host}:{port}: {why} (another service there? try --port 0 for "
                             "any free port; --host takes an address of this machine)") from None
    sock.listen(64)
    bound = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    app = create_app(default, model=net, limits=limits or Limits())
    return Service(app=app, sock=sock, url=f"http://{shown}:{bound}/")


@dataclass(frozen=True)
class ServeOptions(Options):
    """serve's options.

    Attributes
    ----------
    mesh : Path, optional
        The mesh a new session opens with (.obj or .3dm, a quad grid).
    model : Path, optional
        An autoencoder (.pt): the learned space's reconstruct, explore and interpolate, and 'auto'.
    port : int
        TCP port, 0..65535 (0: any free one).
    host : str
        Address to listen on; any but this machine's own opens the solver to the network.
    device : str
        'auto', 'cpu' or 'cuda' (the model).
    """

    mesh: Path | None = None
    model: Path | None = None
    port: int = 8765
    host: str = "127.0.0.1"
    device: str = "auto"

    def check(self) -> "ServeOptions":
        if not 0 <= self.port <= 65535:
            raise ParameterError("port", f"must lie in 0..65535 (got {self.port})")
        return self


@dataclass
class Serving(Result):
    """A bound service (:func:`start`): its ``url``; ``service.run()`` serves until Ctrl-C."""

    service: Service
    url: str

    def summary(self) -> str:
        return f"shapemesh serve: {self.url}  (API docs {self.url}docs; Ctrl-C to stop)"

    def to_json(self) -> dict:
        return {"url": self.url}


def start(options: ServeOptions, say: Callable[[str], None] = lambda s: None) -> Serving:
    """Bind the service of ``options`` (nothing served yet); ``say`` hears the warning for a host other than this
    machine."""
    o = options.check()
    service = open_service(o.mesh, model=o.model, host=o.host, port=o.port, device=o.device)
    if o.host not in LOCAL:
        say(f"warning: listening on {o.host}: anyone who can reach this machine can use the solver and read the "
            "sessions (there is no login); use --host 127.0.0.1 for this machine only")
    return Serving(service=service, url=service.url)
