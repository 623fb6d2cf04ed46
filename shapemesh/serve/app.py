"""The HTTP service of ``shapemesh serve``: a JSON API over design sessions, and the page at ``/``.

Every endpoint is documented at ``/docs`` (OpenAPI) and in docs/formats.md.
Errors are JSON ``{"error": "..."}`` with a 4xx status: 400 a bad value, 404
no such session, 409 nothing to undo or redo or no model loaded, 413 a
request or mesh beyond the limits, 422 a body that is not the JSON asked
for, 429 too many sessions. A bad request never takes the service down.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.obj import obj_text
from shapemesh.constrain.document import KINDS
from shapemesh.serve.sessions import Conflict, Limits, NotFound, Session, Sessions, TooLarge, TooMany, jsonable, \
    mesh_from_request

STATIC = Path(__file__).resolve().parent / "static"


class MeshIn(BaseModel):
    """A mesh: the text of an OBJ file, or vertex and face lists (0-based)."""

    obj: str | None = Field(None, description="The text of an OBJ file (quads).")
    vertices: list[list[float]] | None = Field(None, description="[[x, y, z], ...]")
    faces: list[list[int]] | None = Field(None, description="[[i, j, k, l], ...], 0-based")
    name: str = Field("mesh", max_length=200, description="A name for downloads.")
    keep_constraints: bool = Field(False, description="Loading into a session: solve its constraints on the new "
                                   "mesh (same vertex count) instead of starting over.")


class MoveIn(BaseModel):
    """A drag step: one vertex to a place, or a selection by a displacement."""

    vertices: list[int] | None = Field(None, description="Vertex indices (the mesh's own).")
    row: int | None = Field(None, description="A grid row (as 'shapemesh info' numbers them).")
    column: int | None = Field(None, description="A grid column.")
    to: list[float] | None = Field(None, description="[x, y, z]: where the one vertex goes.")
    by: list[float] | None = Field(None, description="[dx, dy, dz]: how far the selection moves.")
    drag: bool = Field(False, description="An intermediate step of a drag: solved with a looser stop "
                       "(constraints still met exactly); POST .../settle when the drag ends.")


class InterpolateIn(BaseModel):
    """Interpolate from the session's current design to mesh B."""

    obj: str = Field(..., description="The text of mesh B's OBJ (the same grid size).")
    steps: int = Field(8, ge=2, le=64)
    space: str = Field("features", description="features or latent (needs the model).")


def create_app(mesh: tuple[np.ndarray, np.ndarray, str] | None = None, model=None,
               limits: Limits = Limits()) -> FastAPI:
    """The service.

    Parameters
    ----------
    mesh : (V (nv, 3), F (m, 4), name), optional
        The mesh a new session opens with when its request names none.
    model : LoadedModel, optional
        An autoencoder: the learned space's reconstruct, explore and interpolate, and the 'auto' method.
    limits : Limits
    """
    app = FastAPI(title="shapemesh serve", version="1", default_response_class=Answer,
                  description="A live design session: a quad mesh, its constraints, drag steps, undo and redo, "
                              "and where a model is loaded, the learned shape space. See docs/formats.md.")
    sessions = Sessions(limits, model)
    app.state.sessions = sessions
    app.add_middleware(BodyLimit, limit=limits.body_bytes)

    @app.exception_handler(ShapemeshError)
    async def shapemesh_error(request: Request, e: ShapemeshError):
        status = 404 if isinstance(e, NotFound) else 413 if isinstance(e, TooLarge) else \
            429 if isinstance(e, TooMany) else 409 if isinstance(e, Conflict) else 400
        return _error(status, e.spelled())  # the flags it mentions, as the command line says them

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, e: RequestValidationError):
        first = e.errors()[0] if e.errors() else {}
        where = ".".join(str(p) for p in first.get("loc", ()) if p != "body")
        return _error(422, f"the request is not the JSON asked for: {where + ': ' if where else ''}"
                           f"{first.get('msg', 'invalid')}")

    @app.exception_handler(Exception)
    async def crashed(request: Request, e: Exception):  # a bug, not the user's: the service stays up
        return _error(500, f"internal error ({type(e).__name__}): {e}")

    @app.get("/", include_in_schema=False)
    def page():
        return FileResponse(STATIC / "index.html")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon():
        return Response(status_code=204)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api", summary="What this service holds")
    def about():
        return Answer({"sessions": len(sessions.ids()), "limits": limits.__dict__, "model": _model_json(model),
                "kinds": list(KINDS),
                "default_mesh": mesh[2] if mesh else None})

    @app.post("/api/sessions", summary="Open a session on a mesh (or on the service's mesh)", status_code=201)
    def create(body: MeshIn | None = None):
        if body is None or (body.obj is None and body.vertices is None):
            if mesh is None:
                raise ShapemeshError("this service has no mesh of its own: send one ('obj', or 'vertices' and "
                                     "'faces')")
            V, F, name = mesh
        else:
            V, F = mesh_from_request(body.obj, body.vertices, body.faces, limits)
            name = body.name
        s = sessions.create(V, F, name)
        return Answer({"session": s.id, "mesh": s.mesh_json(), "result": s.result_json()}, status_code=201)

    @app.get("/api/sessions", summary="The open sessions")
    def listing():
        return Answer({"sessions": sessions.ids()})

    @app.get("/api/sessions/{sid}", summary="A session: its mesh, grid and current result")
    def show(sid: str):
        s = sessions.get(sid)
        return Answer({"session": s.id, "mesh": s.mesh_json(), "result": s.result_json()})

    @app.delete("/api/sessions/{sid}", summary="Close a session")
    def delete(sid: str):
        sessions.delete(sid)
        return Answer({"deleted": sid})

    @app.put("/api/sessions/{sid}/mesh", summary="Load another mesh into a session")
    def load(sid: str, body: MeshIn):
        old = sessions.get(sid)
        V, F = mesh_from_request(body.obj, body.vertices, body.faces, limits)
        with old.lock:
            s = Session.from_mesh(sid, V, F, model=model, name=body.name, limits=limits)
            if body.keep_constraints:
                s.put_constraints(old.current.document)
                s.undo.clear()
            sessions.replace(sid, s)
        return Answer({"session": s.id, "mesh": s.mesh_json(), "result": s.result_json()})

    @app.get("/api/sessions/{sid}/result", summary="The constrained vertices, status and distortion report")
    def result(sid: str):
        return Answer(sessions.get(sid).result_json())

    @app.get("/api/sessions/{sid}/constraints", summary="The constraints document (save it as a file)")
    def constraints(sid: str):
        return Answer(sessions.get(sid).current.document)

    @app.put("/api/sessions/{sid}/constraints", summary="Put the constraints document; solve")
    def put_constraints(sid: str, document: dict[str, Any]):
        s = sessions.get(sid)
        with s.lock:
            s.put_constraints(document)
            return Answer(s.result_json())

    @app.post("/api/sessions/{sid}/move", summary="A drag step: move one vertex or a selection; solve")
    def move(sid: str, body: MoveIn):
        s = sessions.get(sid)
        picked = [k for k in ("vertices", "row", "column") if getattr(body, k) is not None]
        if len(picked) != 1:
            raise ShapemeshError("move: give exactly one of 'vertices', 'row', 'column'")
        M, N = s.grid.shape
        if body.row is not None and not 0 <= body.row <= M:
            raise ShapemeshError(f"move: row {body.row} is out of range: the mesh has rows 0..{M}")
        if body.column is not None and not 0 <= body.column <= N:
            raise ShapemeshError(f"move: column {body.column} is out of range: the mesh has columns 0..{N}")
        idx = (np.asarray(body.vertices, dtype=np.int64) if body.vertices is not None else
               s.grid.row(body.row) if body.row is not None else s.grid.column(body.column))
        with s.lock:
            s.move(idx, to=body.to, by=body.by, drag=body.drag)
            return Answer(s.result_json())

    def edited(sid: str, edit) -> Answer:
        """``edit(session)`` under the session's lock, then its result."""
        s = sessions.get(sid)
        with s.lock:
            edit(s)
            return Answer(s.result_json())

    @app.post("/api/sessions/{sid}/settle", summary="End a drag: solve the current document fully")
    def settle(sid: str):
        return edited(sid, Session.settle)

    @app.post("/api/sessions/{sid}/undo", summary="Back one edit")
    def undo(sid: str):
        return edited(sid, Session.step_back)  # 409 where there is nothing to undo (sessions.Conflict)

    @app.post("/api/sessions/{sid}/redo", summary="Forward one undone edit")
    def redo(sid: str):
        return edited(sid, Session.step_forward)

    @app.get("/api/sessions/{sid}/mesh.obj", summary="Save: the current mesh as OBJ", response_class=PlainTextResponse)
    def save_obj(sid: str):
        s = sessions.get(sid)
        text = obj_text(s.current.solved.V, s.F, header=f"shapemesh serve {s.name} ({s.current.solved.status})")
        return PlainTextResponse(text, headers=_attachment(f"{s.name}.constrained.obj"))

    @app.get("/api/sessions/{sid}/mesh.3dm", summary="Save: the current mesh as a Rhino file")
    def save_3dm(sid: str):
        from shapemesh.mesh.rhino import mesh_bytes

        s = sessions.get(sid)
        return Response(mesh_bytes(s.current.solved.V, s.F, name=s.name), media_type="application/octet-stream",
                        headers=_attachment(f"{s.name}.constrained.3dm"))

    @app.get("/api/sessions/{sid}/constraints.json", summary="Save: the constraints file")
    def save_constraints(sid: str):
        s = sessions.get(sid)
        return JSONResponse(s.current.document, headers=_attachment(f"{s.name}.constraints.json"))

    # -- the learned space -------------------------------------------------------

    def _needs_model():
        if model is None:
            raise Conflict("no model is loaded: start the service with --model AE.pt")
        return model

    @app.post("/api/sessions/{sid}/reconstruct", summary="The current design through the learned space")
    def reconstruct(sid: str):
        from shapemesh.shape_space import reconstruct_mesh

        net = _needs_model()
        s = sessions.get(sid)
        with s.lock:
            r = reconstruct_mesh(s.current.solved.V, s.F, net, grid=s.grid)
        return Answer({"vertices": r.V.tolist(), "error": r.error, "rms": r.rms, "max_distance": r.max_distance})

    @app.get("/api/sessions/{sid}/explore", summary="Walks along the learned space's main directions")
    def explore(sid: str, directions: int = 4, steps: int = 3, extent: float = 2.0,
                basis: str = "data"):
        from shapemesh.shape_space import explore as walk

        net = _needs_model()
        if not 1 <= steps <= 10:
            raise ShapemeshError(f"steps must lie in 1..10 (got {steps})")
        s = sessions.get(sid)
        with s.lock:
            r = walk(s.current.solved.V, s.F, net, directions=directions, steps=steps, extent=extent, basis=basis,
                     grid=s.grid)
        return Answer({"t": r.t.tolist(), "vertices": r.V.tolist(), "displacement": r.displacement.tolist(),
                "reconstruction_error": r.reconstruction_error, "seconds": r.seconds})

    @app.post("/api/sessions/{sid}/interpolate", summary="From the current design to mesh B")
    def interpolate(sid: str, body: InterpolateIn):
        from shapemesh.interp import interpolate as blend

        if body.space == "latent":
            _needs_model()
        elif body.space != "features":
            raise ShapemeshError(f"space must be features or latent (got {body.space!r})")
        s = sessions.get(sid)
        VB, FB = mesh_from_request(body.obj, None, None, limits)
        with s.lock:
            r = blend(s.current.solved.V, s.F, VB, FB, steps=body.steps, space=body.space, method="gn",
                      model=model if body.space == "latent" else None, grids=(s.grid, None))
        return Answer({"t": r.t.tolist(), "vertices": np.asarray(r.V).tolist(), "seconds": r.seconds})

    return app


class BodyLimit:
    """ASGI middleware: a request body beyond ``limit`` bytes gets 413 before any handler reads it.

    A declared Content-Length is checked first; a body sent without one (chunked) is read up to the
    limit here and handed on whole.
    """

    def __init__(self, app, limit: int):
        self.app, self.limit = app, limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        size = headers.get(b"content-length")
        if size is not None:
            if not size.isdigit() or int(size) > self.limit:
                return await _error(413, f"the request body is larger than {self.limit} bytes")(scope, receive, send)
            return await self.app(scope, receive, send)
        body, more = b"", True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                return
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > self.limit:
                return await _error(413, f"the request body is larger than {self.limit} bytes")(scope, receive, send)
        sent = False

        async def replay():
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


class Answer(JSONResponse):
    """A JSON answer written by :func:`json.dumps` at once: FastAPI's encoder, which walks every float of the
    vertex lists through pydantic, took longer than a 16 x 16 solve."""

    def render(self, content) -> bytes:
        return json.dumps(content, separators=(",", ":"), allow_nan=False).encode()


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _attachment(name: str) -> dict:
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
    return {"Content-Disposition": f'attachment; filename="{safe}"'}


def _model_json(model) -> dict | None:
    if model is None:
        return None
    return jsonable({"kind": model.kind, "size": GridSize.file_form(model.size), "path": str(getattr(model, "path", "")),
                     "latent": getattr(model.config, "latent", None)})
