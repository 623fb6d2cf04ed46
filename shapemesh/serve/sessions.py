"""Design sessions: one mesh, its constraints document, the solution, and an undo history each.

Sessions are independent (a browser tab or a script each) and bounded
(:class:`Limits`); each has a lock, so two requests on one session run one
after the other while other sessions go on. The mesh's grid is recognised
once, when it is loaded; every edit after that is one solver call, started
from the previous solution.
"""

from __future__ import annotations

import copy
import secrets
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from shapemesh.constrain.distortion import mesh_edges
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import MAX_COORDINATE, parse_obj
from shapemesh.mesh.topology import GridMap, check_quad_mesh, recognise_grid


@dataclass
class Solved:
    """A solved document: ``V`` (nv, 3) in the mesh's numbering and frame, ``status`` and ``report``."""

    V: np.ndarray
    status: str
    report: dict


# A drag step's stop: a step gaining less than this fraction of the cost it started from ends it (the
# full solve's is 1e-7). Measured on the 16x16 hypar drag of benchmarks/bench_serve.py: 3 iterations
# where the full stop took 34-40, the shape 3.5e-4 of the diagonal from the converged one; the
# constraints are met exactly all the same. Releasing the drag (settle) solves fully.
DRAG_TOL = 1e-4


def solve_document(V: np.ndarray, F: np.ndarray, document: dict, *, grid: GridMap, model=None,
                   start: np.ndarray | None = None, tol: float | None = None) -> Solved:
    """The app's :func:`~shapemesh.app.shape.solve`, as constrain runs it: the projection from the input (and,
    with a model, the learned space where that distorts), started at ``start`` (the previous solution).

    ``close-to`` references come inline (``{"vertices": [...]}``): a path would let a request read files.
    """
    from shapemesh.app.shape import solve

    if isinstance(document, dict) and isinstance(document.get("constraints"), list):
        for k, e in enumerate(document["constraints"]):
            if isinstance(e, dict) and e.get("kind") == "close-to" and isinstance(e.get("reference"), str):
                raise ShapemeshError(f"constraints[{k}] (close-to): over HTTP the reference is given inline, "
                                     "as {\"vertices\": [[x, y, z], ...]}, not as a file name")
    c = solve(V, F, document, model=model, method="auto" if model is not None else "project", start=start,
              grid=grid, tol=tol)
    return Solved(V=np.asarray(c.V), status=c.status, report=c.report)


class NotFound(ShapemeshError):
    """No such session (HTTP 404)."""


class TooMany(ShapemeshError):
    """Too many sessions open (HTTP 429)."""


class TooLarge(ShapemeshError):
    """A mesh or a request beyond :class:`Limits` (HTTP 413)."""


class Conflict(ShapemeshError):
    """The request is fine but the session cannot do it now: nothing to undo, no model (HTTP 409)."""


@dataclass(frozen=True)
class Limits:
    """What one service holds at most.

    Attributes
    ----------
    sessions : int
        Open sessions; one more is refused (429) until one is deleted or idles
        out (``idle_seconds``).
    vertices : int
        Vertices of one mesh (a 140 x 140 grid).
    body_bytes : int
        Bytes of one request body (413 beyond).
    history : int
        Undo steps kept per session.
    idle_seconds : float
        A session untouched this long is dropped when room is needed.
    """

    sessions: int = 16
    vertices: int = 20_000
    body_bytes: int = 8 << 20
    history: int = 200
    idle_seconds: float = 3600.0


def empty_document(up: str = "z") -> dict:
    return {"version": 1, "up": up, "constraints": []}


@dataclass
class State:
    """One point of the history: the document and its solution."""

    document: dict
    solved: Solved
    settled: bool = True   # False after a drag step (its looser stop) until settle() solves it fully


@dataclass
class Session:
    """A mesh being designed.

    Attributes
    ----------
    V0 : (nv, 3) array, F : (m, 4) int array
        The loaded mesh (the input every solve keeps the shape of).
    grid : GridMap
    edges : (e, 2) int array
        The mesh's edges (for stretch colours).
    rest : (e,) array
        The input's edge lengths.
    """

    id: str
    V0: np.ndarray
    F: np.ndarray
    grid: GridMap
    edges: np.ndarray
    rest: np.ndarray
    model: object = None
    name: str = "mesh"
    undo: list = field(default_factory=list)
    redo: list = field(default_factory=list)
    current: State | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    touched: float = field(default_factory=time.monotonic)
    limits: Limits = field(default_factory=Limits)

    # -- the mesh -------------------------------------------------------------

    @classmethod
    def from_mesh(cls, sid: str, V: np.ndarray, F: np.ndarray, *, model=None, name: str = "mesh",
                  limits: Limits = Limits()) -> "Session":
        s = cls(id=sid, V0=V, F=F, grid=recognise_grid(F, len(V), V), edges=mesh_edges(F), rest=np.zeros(0),
                model=model, name=name, limits=limits)
        s.rest = np.linalg.norm(V[s.edges[:, 1]] - V[s.edges[:, 0]], axis=1)
        s.current = State(empty_document(), s._solve(empty_document(), None))
        return s

    def _solve(self, document: dict, start: np.ndarray | None, tol: float | None = None) -> Solved:
        if isinstance(document, dict) and document.get("constraints") == [] and set(document) <= {
                "version", "up", "constraints"} and document.get("version", 1) == 1:
            return Solved(V=self.V0.copy(), status="met", report={"status": "met"})  # nothing asked: the input
        return solve_document(self.V0, self.F, document, grid=self.grid, model=self.model, start=start, tol=tol)

    def _push(self, state: State) -> None:
        self.undo.append(self.current)
        del self.undo[:-self.limits.history]
        self.redo.clear()
        self.current = state

    # -- edits -----------------------------------------------------------------

    def put_constraints(self, document: dict) -> State:
        """Solve ``document`` (from the previous solution) and make it the current state."""
        document = copy.deepcopy(document)
        self._push(State(document, self._solve(document, self.current.solved.V)))
        return self.current

    def move(self, vertices: np.ndarray, *, to=None, by=None, drag: bool = False) -> State:
        """A drag step: ``vertices`` pinned at ``to`` (one vertex) or where they are now plus ``by``.

        Earlier point entries on these vertices give way to the new ones; every other entry stays. The
        solve starts from the current solution; with ``drag`` it stops early (:data:`DRAG_TOL`) and the
        state is unsettled until :meth:`settle`.
        """
        nv = len(self.V0)
        vertices = np.unique(np.asarray(vertices, dtype=np.int64))
        if len(vertices) == 0:
            raise ShapemeshError("move: no vertices given")
        bad = vertices[(vertices < 0) | (vertices >= nv)]
        if len(bad):
            raise ShapemeshError(f"move: vertex {bad[0]} is out of range: the mesh has {nv} vertices (0..{nv - 1})")
        if (to is None) == (by is None):
            raise ShapemeshError("move: give 'to' (one vertex's new place) or 'by' (a displacement), not both")
        V = self.current.solved.V
        if to is not None:
            if len(vertices) != 1:
                raise ShapemeshError("move: 'to' moves one vertex; use 'by' for a selection")
            targets = _point(to, "to")[None]
        else:
            targets = V[vertices] + _point(by, "by")
        doc = copy.deepcopy(self.current.document)
        moved = set(vertices.tolist())
        kept = []
        for e in doc["constraints"]:
            if e.get("kind") == "point" and isinstance(e.get("vertices"), list) and "at" in e:
                rest = [i for i in e["vertices"] if i not in moved]
                if not rest:
                    continue
                e["vertices"] = rest
            kept.append(e)
        kept += [{"kind": "point", "vertices": [int(i)], "at": [float(c) for c in p]}
                 for i, p in zip(vertices, targets)]
        doc["constraints"] = kept
        self._push(State(doc, self._solve(doc, V, DRAG_TOL if drag else None), settled=not drag))
        return self.current

    def settle(self) -> State:
        """The current document solved fully from the current solution (after a drag); no new history step."""
        if not self.current.settled:
            self.current = State(self.current.document, self._solve(self.current.document, self.current.solved.V))
        return self.current

    def step_back(self) -> State:
        """Undo: the state before the current one (the current goes onto redo)."""
        return self._step(self.undo, self.redo, "undo")

    def step_forward(self) -> State:
        """Redo: the state undone last (the current goes onto undo)."""
        return self._step(self.redo, self.undo, "redo")

    def _step(self, source: list, target: list, what: str) -> State:
        if not source:
            raise Conflict(f"nothing to {what}")
        target.append(self.current)
        self.current = source.pop()
        return self.current

    # -- what the client sees ----------------------------------------------------

    def stretch(self, V: np.ndarray) -> np.ndarray:
        """(e,) each edge's length over the input's."""
        return np.linalg.norm(V[self.edges[:, 1]] - V[self.edges[:, 0]], axis=1) / np.maximum(self.rest, 1e-300)

    def mesh_json(self) -> dict:
        M, N = self.grid.shape
        return {"name": self.name, "vertices": self.V0.tolist(), "faces": self.F.tolist(),
                "edges": self.edges.tolist(),
                "grid": {"label": self.grid.label, "quads": [M, N],
                         "rows": [self.grid.row(r).tolist() for r in range(M + 1)],
                         "columns": [self.grid.column(c).tolist() for c in range(N + 1)]}}

    def result_json(self) -> dict:
        s = self.current.solved
        return {"session": self.id, "status": s.status, "status_line": status_line(s),
                "vertices": s.V.tolist(), "stretch": self.stretch(s.V).tolist(),
                "report": jsonable(s.report), "constraints": self.current.document,
                "settled": self.current.settled,
                "undo": len(self.undo), "redo": len(self.redo)}


def _point(value, name: str) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        p = None
    if p is None or p.shape != (3,) or not (np.abs(p) <= MAX_COORDINATE).all():
        raise ShapemeshError(f"move: '{name}' must be three finite numbers [x, y, z], got {value!r}")
    return p


def status_line(s: Solved) -> str:
    """One line, as ``constrain`` says it: the status, the worst stretch and fold, the residual."""
    r = s.report
    d = r.get("distortion")
    if not d:
        return f"{s.status}: no constraints"
    fold = d.get("fold_max_degrees", d.get("dihedral_change_max_degrees", 0.0))
    return (f"{s.status}: stretch {d['stretch']:.3f} (edges {d['edge_ratio_min']:.3f}..{d['edge_ratio_max']:.3f}), "
            f"fold {fold:.1f} deg, residual {r.get('residual_max_over_diagonal', 0.0):.1e} of the diagonal, "
            f"{1e3 * r.get('seconds', 0.0):.0f} ms")


def jsonable(x):
    """Plain JSON values from a report (numpy scalars and arrays, tuples)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def mesh_from_request(obj: str | None, vertices, faces, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """``(V, F)`` from OBJ text or vertex and face lists, checked: a manifold quad mesh within the limits."""
    if (obj is None) == (vertices is None):
        raise ShapemeshError("give the mesh as 'obj' (the text of an OBJ file) or as 'vertices' and 'faces'")
    if obj is not None:
        mesh = parse_obj(obj, "the OBJ")
        V, F = mesh.V, mesh.quads()
    else:
        if faces is None:
            raise ShapemeshError("'vertices' go with 'faces' (lists of four 0-based vertex indices)")
        try:
            V = np.asarray(vertices, dtype=float)
            F = np.asarray(faces, dtype=np.int64)
        except (TypeError, ValueError, OverflowError):
            raise ShapemeshError("'vertices' must be [[x, y, z], ...] and 'faces' [[i, j, k, l], ...]") from None
        if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
            raise ShapemeshError(f"'vertices' must be a non-empty list of [x, y, z], got shape {V.shape}")
        if not (np.abs(V) <= MAX_COORDINATE).all():
            raise ShapemeshError(f"'vertices' must be finite numbers up to {MAX_COORDINATE:g} in magnitude")
        if F.ndim != 2 or F.shape[1] != 4 or len(F) == 0:
            raise ShapemeshError(f"'faces' must be a non-empty list of quads [i, j, k, l], got shape {F.shape}")
        if (F < 0).any() or (F >= len(V)).any():
            raise ShapemeshError(f"'faces' index a vertex out of range (0..{len(V) - 1})")
    if len(V) > limits.vertices:
        raise TooLarge(f"the mesh has {len(V)} vertices; this service takes at most {limits.vertices}")
    F = check_quad_mesh(F, len(V))
    V = np.asarray(V, dtype=np.float64)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    Q = V[F]
    sides = np.linalg.norm(Q - np.roll(Q, -1, axis=1), axis=2)     # (m, 4)
    if not sides.min() > 1e-12 * diag:
        f = int(np.argmin(sides.min(1)))
        raise ShapemeshError(f"face {f} has two corners at the same place (an angle there is undefined)")
    return V, F


class Sessions:
    """The open sessions, bounded by ``limits.sessions``."""

    def __init__(self, limits: Limits = Limits(), model=None):
        self.limits = limits
        self.model = model
        self._all: dict[str, Session] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._all)

    def create(self, V: np.ndarray, F: np.ndarray, name: str = "mesh") -> Session:
        with self._lock:
            if len(self._all) >= self.limits.sessions:
                now = time.monotonic()
                idle = [s for s in self._all.values()
                        if s is not None and now - s.touched > self.limits.idle_seconds]
                if not idle:
                    raise TooMany(f"{len(self._all)} sessions are open, the most this service keeps: delete one "
                                  "(DELETE /api/sessions/ID)")
                del self._all[min(idle, key=lambda s: s.touched).id]
            sid = secrets.token_hex(8)
            self._all[sid] = None  # the place is held while the first solve runs
        try:
            s = Session.from_mesh(sid, V, F, model=self.model, name=name, limits=self.limits)
        except BaseException:
            with self._lock:
                self._all.pop(sid, None)
            raise
        with self._lock:
            self._all[sid] = s
        return s

    def get(self, sid: str) -> Session:
        s = self._all.get(sid)
        if s is None:
            raise NotFound(f"no session {sid!r} (it was deleted, or the service restarted): create one with "
                           "POST /api/sessions")
        s.touched = time.monotonic()
        return s

    def delete(self, sid: str) -> None:
        with self._lock:
            if self._all.get(sid) is None:
                raise NotFound(f"no session {sid!r}")
            del self._all[sid]

    def replace(self, sid: str, session: Session) -> None:
        with self._lock:
            self._all[sid] = session

    def ids(self) -> list[str]:
        return [k for k, v in self._all.items() if v is not None]
