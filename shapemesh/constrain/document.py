"""The constraints document: every kind ``constrain`` knows, as typed objects and as JSON.

A document (docs/formats.md, "Constraints file") is ::

    {"version": 1, "up": "z", "constraints": [{"kind": "planar", "faces": "all"}, ...]}

:func:`read_document` checks one (unknown kinds, unknown keys, a wrong
version or a bad value: one error naming the entry by its index and kind) and
returns a :class:`ConstraintSet` of typed entries; :meth:`ConstraintSet.to_document`
writes it back, so ``read_document(s.to_document()) == s``. Command-line
flags are spellings of the same entries; they are parsed at the app edge
(:mod:`shapemesh.app.constraint_flags`), never here. Selections stay
symbolic (a row, the faces of rows 0 and 1): they are resolved against a mesh
by :func:`shapemesh.constrain.kinds.resolve`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path
from shapemesh.mesh.obj import MAX_COORDINATE

VERSION = 1
UPS = ("x", "y", "z")
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Selection:
    """Which vertices (or faces) an entry applies to; at most one field set, in the file's numbering.

    ``vertices``: vertex indices; ``row``/``column``: one grid line (as
    ``--row``/``--column``); ``rows``/``columns``: several; ``faces``: 'all' or
    face indices (planar); ``corners``: the four grid corners.
    """

    vertices: tuple[int, ...] | None = None
    row: int | None = None
    column: int | None = None
    rows: tuple[int, ...] | None = None
    columns: tuple[int, ...] | None = None
    faces: str | tuple[int, ...] | None = None
    corners: bool = False

    def to_document(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "corners":
                if v:
                    out["corners"] = True
            elif v is not None:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @property
    def given(self) -> list[str]:
        return [k for k in self.to_document()]


@dataclass(frozen=True)
class Point:
    """Vertices at a point: ``at`` (3,), or moved by ``move`` (3,) from the input, or (neither) held where they are."""

    select: Selection
    at: tuple[float, float, float] | None = None
    move: tuple[float, float, float] | None = None
    label: str = field(default="", compare=False)
    kind = "point"
    hard = True


@dataclass(frozen=True)
class Plane:
    """Vertices on the plane ``normal . v = offset``; ``axis`` set for an axis plane (normal a unit axis)."""

    select: Selection
    normal: tuple[float, float, float]
    offset: float
    axis: str | None = None
    label: str = field(default="", compare=False)
    kind = "plane"
    hard = True


@dataclass(frozen=True)
class Planar:
    """Faces planar: ``select.faces`` ('all' or indices), or the faces of grid ``rows``/``columns`` of faces."""

    select: Selection = Selection(faces="all")
    label: str = field(default="", compare=False)
    kind = "planar"
    hard = True


@dataclass(frozen=True)
class EdgeLength:
    """Every edge's length within ``[min, max]``: metres, or (``relative``) ratios to the input's length."""

    min: float
    max: float
    relative: bool = False
    label: str = field(default="", compare=False)
    kind = "edge-length"
    hard = True


@dataclass(frozen=True)
class OnCurve:
    """The vertices of grid ``row`` or ``column`` slide on that line's input polyline."""

    row: int | None = None
    column: int | None = None
    label: str = field(default="", compare=False)
    kind = "on-curve"
    hard = True


@dataclass(frozen=True)
class Boundary:
    """All four sides on their input curves (``--keep-boundary``); ``hold_corners`` also holds the corners."""

    hold_corners: bool = False
    label: str = field(default="", compare=False)
    kind = "boundary"
    hard = True


@dataclass(frozen=True)
class Mirror:
    """Symmetry about the plane ``normal . v = offset``: vertices paired by a grid symmetry, mirror images."""

    normal: tuple[float, float, float]
    offset: float
    axis: str | None = None
    label: str = field(default="", compare=False)
    kind = "mirror"
    hard = True


@dataclass(frozen=True)
class CloseTo:
    """Soft: ``weight |V - reference|^2`` per vertex, vertex to vertex in the file's numbering.

    ``reference``: a path (resolved by the app, relative to the document's
    folder), or ``vertices`` (nv, 3) given inline.
    """

    reference: str | None = None
    vertices: tuple | None = None
    weight: float = 1.0
    label: str = field(default="", compare=False)
    kind = "close-to"
    hard = False


@dataclass(frozen=True)
class Fairness:
    """Soft: ``weight |D2 V|^2``, the second differences along grid lines of the result itself."""

    weight: float = 1.0
    label: str = field(default="", compare=False)
    kind = "fairness"
    hard = False


KINDS = {c.kind: c for c in (Point, Plane, Planar, EdgeLength, OnCurve, Boundary, Mirror, CloseTo, Fairness)}
_SELECT = ("vertices", "row", "column", "rows", "columns", "faces", "corners")
# The keys each kind takes besides "kind" (and "label", kept for reports).
_KEYS = {
    "point": {"at", "move", "vertices", "row", "column", "rows", "columns", "corners"},
    "plane": {"axis", "normal", "offset", "vertices", "row", "column", "rows", "columns", "corners"},
    "planar": {"faces", "rows", "columns"},
    "edge-length": {"min", "max", "relative"},
    "on-curve": {"row", "column"},
    "boundary": {"hold_corners"},
    "mirror": {"axis", "normal", "offset"},
    "close-to": {"reference", "vertices", "weight"},
    "fairness": {"weight"},
}


@dataclass
class ConstraintSet:
    """A document's content: the up axis and the typed entries, in order.

    Attributes
    ----------
    up : {'x', 'y', 'z'}
    items : list
        :class:`Point`, :class:`Plane`, :class:`Planar`, :class:`EdgeLength`,
        :class:`OnCurve`, :class:`Boundary`, :class:`Mirror`,
        :class:`CloseTo`, :class:`Fairness`.
    """

    up: str = "z"
    items: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.items)

    def __add__(self, other: "ConstraintSet") -> "ConstraintSet":
        if other.up != self.up and other.items and self.items:
            raise ShapemeshError(f"the constraints disagree on the up axis: {self.up!r} and {other.up!r}")
        return ConstraintSet(up=other.up if other.items else self.up, items=[*self.items, *other.items])

    def of_kind(self, *kinds: str) -> list:
        return [c for c in self.items if c.kind in kinds]

    def to_document(self) -> dict:
        """The JSON form (docs/formats.md): ``read_document(s.to_document()) == s``."""
        return {"version": VERSION, "up": self.up, "constraints": [entry_document(c) for c in self.items]}


def entry_document(c) -> dict:
    """One typed entry as its JSON object."""
    d = {"kind": c.kind}
    if isinstance(c, Point):
        d.update(c.select.to_document())
        if c.at is not None:
            d["at"] = list(c.at)
        if c.move is not None:
            d["move"] = list(c.move)
    elif isinstance(c, (Plane, Mirror)):
        if isinstance(c, Plane):
            d.update(c.select.to_document())
        if c.axis is not None:
            d["axis"] = c.axis
        else:
            d["normal"] = list(c.normal)
        d["offset"] = c.offset
    elif isinstance(c, Planar):
        d.update(c.select.to_document())
    elif isinstance(c, EdgeLength):
        d.update({"min": c.min, "max": c.max, "relative": c.relative})
    elif isinstance(c, OnCurve):
        d.update({"row": c.row} if c.row is not None else {"column": c.column})
    elif isinstance(c, Boundary):
        if c.hold_corners:
            d["hold_corners"] = True
    elif isinstance(c, CloseTo):
        if c.reference is not None:
            d["reference"] = c.reference
        else:
            d["vertices"] = [list(v) for v in c.vertices]
        d["weight"] = c.weight
    elif isinstance(c, Fairness):
        d["weight"] = c.weight
    return d


# --------------------------------------------------------------------------
# reading (checked)


class _Entry:
    """Reading one entry: every error names it (``constraints[3] (planar): ...``)."""

    def __init__(self, k: int, d: dict):
        self.k, self.d = k, d
        self.kind = d.get("kind")
        self.name = f"constraints[{k}] ({self.kind})"

    def fail(self, message: str):
        raise ShapemeshError(f"{self.name}: {message}")

    def index(self, key: str, v) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0 or v >= 2 ** 62:
            self.fail(f"'{key}' must hold whole numbers >= 0 (got {v!r})")
        return int(v)

    def indices(self, key: str) -> tuple[int, ...]:
        v = self.d[key]
        if not isinstance(v, (list, tuple)) or not v:
            self.fail(f"'{key}' must be a non-empty list of whole numbers (got {v!r})")
        return tuple(self.index(key, i) for i in v)

    def number(self, key: str, v=None, *, low: float | None = None, default=None) -> float:
        v = self.d.get(key, default) if v is None else v
        if v is None:
            self.fail(f"'{key}' is missing")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or abs(v) > MAX_COORDINATE:
            self.fail(f"'{key}' must be a finite number (got {v!r})")
        if low is not None and v < low:
            self.fail(f"'{key}' must be >= {low:g} (got {v!r})")
        return float(v)

    def vector(self, key: str) -> tuple[float, float, float]:
        v = self.d[key]
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            self.fail(f"'{key}' must be three numbers [x, y, z] (got {v!r})")
        return tuple(self.number(key, x) for x in v)

    def flag(self, key: str) -> bool:
        v = self.d.get(key, False)
        if not isinstance(v, bool):
            self.fail(f"'{key}' must be true or false (got {v!r})")
        return v

    def selection(self, allowed: tuple[str, ...], required: bool = True) -> Selection:
        given = [k for k in allowed if k in self.d]
        if len(given) > 1:
            self.fail(f"give one selection, not {' and '.join(given)}")
        if not given:
            if required:
                self.fail("needs a selection: one of " + ", ".join(f"'{k}'" for k in allowed))
            return Selection()
        key = given[0]
        if key in ("row", "column"):
            return Selection(**{key: self.index(key, self.d[key])})
        if key == "corners":
            if self.d[key] is not True:
                self.fail("'corners' must be true")
            return Selection(corners=True)
        if key == "faces" and self.d[key] == "all":
            return Selection(faces="all")
        return Selection(**{key: self.indices(key)})

    def plane(self) -> tuple[tuple, float, str | None]:
        if ("axis" in self.d) == ("normal" in self.d):
            self.fail("give either 'axis' (x, y or z) or 'normal' [a, b, c]")
        if "axis" in self.d:
            axis = self.d["axis"]
            if axis not in _AXES:
                self.fail(f"'axis' must be x, y or z (got {axis!r})")
            normal = _AXES[axis]
        else:
            axis, normal = None, self.vector("normal")
            if not np.linalg.norm(normal) > 0:
                self.fail("'normal' must not be zero")
        return normal, self.number("offset", default=0.0), axis


def read_entry(k: int, d) -> object:
    """Entry ``k`` of a document (a dict) as its typed object."""
    if not isinstance(d, dict):
        raise ShapemeshError(f"constraints[{k}]: each constraint is an object with a 'kind' (got {d!r})")
    e = _Entry(k, d)
    if e.kind not in KINDS:
        raise ShapemeshError(f"constraints[{k}]: unknown kind {e.kind!r}; the kinds are " + ", ".join(KINDS))
    unknown = sorted(set(d) - _KEYS[e.kind] - {"kind", "label"})
    if unknown:
        e.fail("unknown key" + ("s " if len(unknown) > 1 else " ") + ", ".join(repr(u) for u in unknown)
               + "; it takes " + ", ".join(sorted(_KEYS[e.kind])))
    label = d.get("label")
    if label is not None and not isinstance(label, str):
        e.fail("'label' must be a string")
    label = label or e.name
    if e.kind == "point":
        if "at" in d and "move" in d:
            e.fail("give 'at' or 'move', not both")
        return Point(e.selection(("vertices", "row", "column", "rows", "columns", "corners")),
                     at=e.vector("at") if "at" in d else None, move=e.vector("move") if "move" in d else None,
                     label=label)
    if e.kind == "plane":
        normal, offset, axis = e.plane()
        return Plane(e.selection(("vertices", "row", "column", "rows", "columns", "corners")), normal, offset, axis,
                     label=label)
    if e.kind == "planar":
        s = e.selection(("faces", "rows", "columns"), required=False)
        return Planar(s if s.given else Selection(faces="all"), label=label)
    if e.kind == "edge-length":
        lo, hi = e.number("min", low=0.0), e.number("max", low=0.0)
        if not lo <= hi:
            e.fail(f"'min' {lo:g} is above 'max' {hi:g}")
        if not hi > 0:
            e.fail("'max' must be above 0")
        return EdgeLength(lo, hi, e.flag("relative"), label=label)
    if e.kind == "on-curve":
        s = e.selection(("row", "column"))
        return OnCurve(row=s.row, column=s.column, label=label)
    if e.kind == "boundary":
        return Boundary(hold_corners=e.flag("hold_corners"), label=label)
    if e.kind == "mirror":
        normal, offset, axis = e.plane()
        return Mirror(normal, offset, axis, label=label)
    if e.kind == "close-to":
        if ("reference" in d) == ("vertices" in d):
            e.fail("give either 'reference' (an OBJ path) or 'vertices' [[x, y, z], ...]")
        weight = e.number("weight", low=0.0, default=1.0)
        if "reference" in d:
            if not isinstance(d["reference"], str) or not d["reference"]:
                e.fail("'reference' must be a path")
            return CloseTo(reference=d["reference"], weight=weight, label=label)
        rows = d["vertices"]
        if not isinstance(rows, list) or not rows:
            e.fail("'vertices' must be a list of [x, y, z]")
        return CloseTo(vertices=tuple(tuple(e.number("vertices", x) for x in _triple(e, r)) for r in rows),
                       weight=weight, label=label)
    return Fairness(weight=e.number("weight", low=0.0, default=1.0), label=label)


def _triple(e: _Entry, r):
    if not isinstance(r, (list, tuple)) or len(r) != 3:
        e.fail(f"'vertices' must be a list of [x, y, z] (got {r!r})")
    return r


def read_document(doc) -> ConstraintSet:
    """A constraints document (a dict, as parsed from JSON) as a checked :class:`ConstraintSet`.

    A :class:`ConstraintSet` is returned as it is.
    """
    if isinstance(doc, ConstraintSet):
        return doc
    if not isinstance(doc, dict):
        raise ShapemeshError("a constraints document is a JSON object {\"version\": 1, \"constraints\": [...]}")
    unknown = sorted(set(doc) - {"version", "up", "constraints"})
    if unknown:
        raise ShapemeshError("constraints document: unknown key" + ("s " if len(unknown) > 1 else " ")
                             + ", ".join(repr(u) for u in unknown) + "; it takes version, up, constraints")
    if doc.get("version") != VERSION:
        raise ShapemeshError(f"constraints document: 'version' must be {VERSION} (got {doc.get('version')!r})")
    up = doc.get("up", "z")
    if up not in UPS:
        raise ShapemeshError(f"constraints document: 'up' must be x, y or z (got {up!r})")
    items = doc.get("constraints", [])
    if not isinstance(items, list):
        raise ShapemeshError("constraints document: 'constraints' must be a list")
    return ConstraintSet(up=up, items=[read_entry(k, d) for k, d in enumerate(items)])


def load_constraints(path) -> ConstraintSet:
    """Read a constraints file (JSON); a path-valued ``close-to`` reference is made relative to its folder."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ShapemeshError(f"constraints file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ShapemeshError(f"cannot read the constraints file {path}: {e}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ShapemeshError(f"{path} is not JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    try:
        s = read_document(doc)
    except ShapemeshError as e:
        raise ShapemeshError(f"{path}: {e}") from None
    items = []
    for c in s.items:
        if isinstance(c, CloseTo) and c.reference is not None and not Path(c.reference).is_absolute():
            c = CloseTo(reference=str(path.parent / c.reference), weight=c.weight, label=c.label)
        items.append(c)
    return ConstraintSet(up=s.up, items=items)


def dump_constraints(s: ConstraintSet, path=None) -> str:
    """The document as JSON text; written (atomically) to ``path`` when given."""
    text = json.dumps(s.to_document(), indent=2) + "\n"
    if path is not None:
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    return text
