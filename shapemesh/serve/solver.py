"""The one solver call of the service: a constraints document on a mesh -> the constrained mesh.

A thin adapter until the app's ``solve`` (the constraints document of
docs/formats.md, every kind) is in: it reads the document's ``point`` and
``plane`` entries into :class:`~shapemesh.constrain.Constraints` and calls
:func:`~shapemesh.constrain.constrain_mesh` with the mesh's grid recognised
once per session and ``start``, the previous solution (a drag step starts
where the last one ended).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemesh.constrain import Constraints, constrain_mesh
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import MAX_COORDINATE
from shapemesh.mesh.topology import GridMap

VERSION = 1
KINDS = ("point", "plane")
_KEYS = {"point": {"kind", "vertices", "row", "column", "rows", "columns", "at", "move"},
         "plane": {"kind", "vertices", "row", "column", "rows", "columns", "axis", "normal", "offset"}}
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class Solved:
    """A solved document: ``V`` (nv, 3) in the mesh's numbering and frame, ``status`` and ``report``."""

    V: np.ndarray
    status: str
    report: dict


def _where(k: int, entry) -> str:
    kind = entry.get("kind") if isinstance(entry, dict) else None
    return f"constraints[{k}]" + (f" ({kind})" if isinstance(kind, str) else "")


def _vector(value, where: str, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (3,) or not (np.abs(v) <= MAX_COORDINATE).all():
        raise ShapemeshError(f"{where}: '{name}' must be three finite numbers [x, y, z], got {value!r}")
    return v


def _selection(entry: dict, where: str, nv: int, grid: GridMap) -> np.ndarray:
    """The vertices an entry names: ``vertices``, ``row``/``rows``, ``column``/``columns`` (the file's)."""
    picked = [key for key in ("vertices", "row", "column", "rows", "columns") if key in entry]
    if len(picked) != 1:
        raise ShapemeshError(f"{where}: give exactly one of 'vertices', 'row', 'column', 'rows', 'columns'"
                             + (f" (got {', '.join(picked)})" if picked else ""))
    key = picked[0]
    value = entry[key]
    many = value if key in ("vertices", "rows", "columns") else [value]
    if not isinstance(many, list) or not many or not all(isinstance(i, int) and not isinstance(i, bool)
                                                         for i in many):
        raise ShapemeshError(f"{where}: '{key}' must be " + ("a non-empty list of whole numbers" if key in
                             ("vertices", "rows", "columns") else "a whole number") + f", got {value!r}")
    if key == "vertices":
        bad = [i for i in many if not 0 <= i < nv]
        if bad:
            raise ShapemeshError(f"{where}: vertex {bad[0]} is out of range: the mesh has {nv} vertices "
                                 f"(0..{nv - 1})")
        return np.asarray(many, dtype=np.int64)
    row = key.startswith("row")
    last = grid.shape[0] if row else grid.shape[1]
    bad = [i for i in many if not 0 <= i <= last]
    if bad:
        what = "row" if row else "column"
        raise ShapemeshError(f"{where}: {what} {bad[0]} is out of range: the mesh has {what}s 0..{last}")
    return np.concatenate([grid.row(i) if row else grid.column(i) for i in many])


def read_document(document, V: np.ndarray, grid: GridMap) -> Constraints:
    """The ``point`` and ``plane`` entries of a constraints document as :class:`Constraints`.

    Parameters
    ----------
    document : dict
        ``{"version": 1, "up": "z", "constraints": [...]}`` (docs/formats.md).
    V : (nv, 3) array
        The input mesh (``at`` omitted and ``move`` are relative to it).
    grid : GridMap
        Its grid numbering (rows and columns).
    """
    if not isinstance(document, dict):
        raise ShapemeshError("the constraints document must be a JSON object with 'version' and 'constraints'")
    unknown = sorted(set(document) - {"version", "up", "constraints"})
    if unknown:
        raise ShapemeshError(f"constraints document: unknown key '{unknown[0]}' (keys: version, up, constraints)")
    if document.get("version", VERSION) != VERSION:
        raise ShapemeshError(f"constraints document: version {document.get('version')!r} is not known (this "
                             f"shapemesh reads version {VERSION})")
    if document.get("up", "z") not in AXES:
        raise ShapemeshError(f"constraints document: 'up' must be x, y or z, got {document.get('up')!r}")
    entries = document.get("constraints", [])
    if not isinstance(entries, list):
        raise ShapemeshError("constraints document: 'constraints' must be a list")
    C = Constraints()
    nv = len(V)
    for k, e in enumerate(entries):
        where = _where(k, e)
        if not isinstance(e, dict) or "kind" not in e:
            raise ShapemeshError(f"{where}: each constraint is an object with a 'kind'")
        kind = e["kind"]
        if kind not in KINDS:
            raise ShapemeshError(f"{where}: kind {kind!r} is not supported here (kinds: {', '.join(KINDS)})")
        extra = sorted(set(e) - _KEYS[kind])
        if extra:
            raise ShapemeshError(f"{where}: unknown key '{extra[0]}' (keys: {', '.join(sorted(_KEYS[kind]))})")
        idx = _selection(e, where, nv, grid)
        if kind == "point":
            if "at" in e and "move" in e:
                raise ShapemeshError(f"{where}: give 'at' or 'move', not both")
            if "at" in e:
                C.add_point(idx, _vector(e["at"], where, "at"), where)
            else:
                d = _vector(e["move"], where, "move") if "move" in e else np.zeros(3)
                for i in idx:  # each vertex from where it is in the input
                    C.add_point(i, V[i] + d, where)
        else:
            if ("axis" in e) == ("normal" in e):
                raise ShapemeshError(f"{where}: give 'axis' (x, y or z) or 'normal' [a, b, c], with 'offset'")
            off = e.get("offset")
            if isinstance(off, bool) or not isinstance(off, (int, float)) or not abs(off) <= MAX_COORDINATE:
                raise ShapemeshError(f"{where}: 'offset' must be a finite number, got {off!r}")
            if "axis" in e:
                if e["axis"] not in AXES:
                    raise ShapemeshError(f"{where}: 'axis' must be x, y or z, got {e['axis']!r}")
                normal = np.eye(3)[AXES[e["axis"]]]
            else:
                normal = _vector(e["normal"], where, "normal")
            C.add_plane(idx, normal, float(off), where)
    return C.check(nv, float(np.linalg.norm(V.max(0) - V.min(0))) if nv else 1.0)


def solve_document(V: np.ndarray, F: np.ndarray, document: dict, *, grid: GridMap, model=None,
                   start: np.ndarray | None = None, max_stretch: float = 1.25) -> Solved:
    """Constrain ``(V, F)`` by ``document``: the projection from the input, warm-started at ``start``.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh in its own numbering and frame.
    document : dict
        A constraints document.
    grid : GridMap
        ``(V, F)``'s grid, recognised once.
    model : LoadedModel, optional
        An autoencoder: method 'auto' (the learned space where the projection distorts).
    start : (nv, 3) array, optional
        The previous solution.

    Returns
    -------
    Solved
    """
    C = read_document(document, V, grid)
    r = constrain_mesh(V, F, model, C, method="auto" if model is not None else "project", grid=grid,
                       max_stretch=max_stretch, start=start)
    if not np.isfinite(r.V).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: move the targets closer")
    return Solved(V=r.V, status=r.status, report=r.report)
