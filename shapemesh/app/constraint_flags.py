"""The command line's spellings of constraints: each flag is one entry of a constraints document.

:func:`flags_to_set` turns the ``constrain`` options into a
:class:`~shapemesh.constrain.document.ConstraintSet` of typed entries, each
labelled as the user wrote it (``--planar rows=0,1``), so that reports and
errors quote the flag; :func:`flags_to_constraints` the points and planes
alone into the linear rows the solvers take
(:func:`~shapemesh.constrain.constraints.linear_constraints`). The spellings:

``--fix-point I=x,y,z``
    vertex I at (x, y, z); ``--move-point I=dx,dy,dz`` moved by (dx, dy, dz).
``--fix-plane x=0.3`` (with ``--row R``, ``--column C`` or ``--vertices I,J``)
    the thesis's axis plane; the selection may also follow the plane after a
    colon, so several planes fit in one call: ``--fix-plane x=0:row=0
    --fix-plane y=8:column=8``;
``--fix-plane 1,1,0=2.5:vertices=0,1,2``
    a general plane ``a x + b y + c z = d``;
``--hold I,J,...`` or ``--hold corners``
    vertices kept where they are;
``--planar`` (all faces), ``--planar rows=0,1``, ``columns=2``, ``faces=0,5,9``
    planar faces (rows and columns of faces);
``--edge-length 0.9..1.1``, ``--edge-ratio 0.95..1.05``
    every edge's length within the range: metres, or ratios to the input's;
``--on-curve row=0`` (or ``column=C``)
    the line slides on its input polyline;
``--keep-boundary``
    all four sides on their input curves;
``--mirror x=2.5`` (or ``A,B,C=D``)
    symmetry about the plane;
``--close-to REF.obj[:WEIGHT]``, ``--fairness W``
    soft terms.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from shapemesh.constrain.constraints import AXES, Constraints, linear_constraints
from shapemesh.constrain.document import (Boundary, CloseTo, ConstraintSet, EdgeLength, Fairness, Mirror, OnCurve,
                                          Planar, Plane, Point, Selection)
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import MAX_COORDINATE

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_AXIS_NORMALS = {k: tuple(float(v) for v in np.eye(3)[i]) for k, i in AXES.items()}


def parse_fix_point(text: str, option: str = "--fix-point") -> tuple[int, np.ndarray]:
    """``'12=1.5,0,-2'`` -> (12, [1.5, 0, -2]); ``option`` names the flag in the error."""
    m = re.fullmatch(rf"\s*(\d+)\s*=\s*({_NUM})\s*,\s*({_NUM})\s*,\s*({_NUM})\s*", text)
    if not m:
        raise ShapemeshError(f"{option} {text!r}: expected I=x,y,z, e.g. {option} 12=0.5,1.0,0.2")
    return _vertex(m.group(1), option, text), np.array([_value(m.group(k), option, text) for k in (2, 3, 4)])


def _vertex(digits: str, option: str, text: str) -> int:
    i = int(digits)
    if i >= 2 ** 62:  # beyond any mesh, and beyond int64 arithmetic
        raise ShapemeshError(f"{option} {text!r}: vertex {digits} is out of range")
    return i


def _value(number: str, option: str, text: str) -> float:
    """A coordinate, finite and within what an OBJ file may hold."""
    v = float(number)
    if not abs(v) <= MAX_COORDINATE:
        raise ShapemeshError(f"{option} {text!r}: {number} is out of range (coordinates up to "
                             f"{MAX_COORDINATE:g} in magnitude)")
    return v


@dataclass
class PlaneSpec:
    """One ``--fix-plane`` as parsed: the plane and, if written after it, the selection.

    Attributes
    ----------
    normal : (3,) array, offset : float
        ``normal . v = offset`` (an axis plane: a unit axis).
    select : tuple (kind, value) or None
        ('row', R), ('column', C) or ('vertices', array); None when the
        selection comes from ``--row``/``--column``/``--vertices``.
    text : str
    """

    normal: np.ndarray
    offset: float
    select: tuple | None
    text: str


def parse_fix_plane(text: str) -> PlaneSpec:
    """``'x=0.3'``, ``'x=0.3:row=0'``, ``'1,1,0=2.5:vertices=0,4'`` -> :class:`PlaneSpec`."""
    plane, _, selection = text.partition(":")
    m = re.fullmatch(rf"\s*([A-Za-z]+|{_NUM}\s*,\s*{_NUM}\s*,\s*{_NUM})\s*=\s*({_NUM})\s*", plane)
    if not m:
        raise ShapemeshError(f"--fix-plane {text!r}: expected AXIS=VALUE or A,B,C=D (the plane A x + B y + C z = "
                             "D), optionally followed by :row=R, :column=C or :vertices=I,J,..., "
                             "e.g. --fix-plane x=0.3:row=0")
    lhs = m.group(1)
    if "," in lhs:
        normal = np.array([_value(s, "--fix-plane", text) for s in lhs.split(",")])
        if not np.linalg.norm(normal) > 0:
            raise ShapemeshError(f"--fix-plane {text!r}: the normal (A, B, C) must not be zero")
    else:
        axis = lhs.lower()
        if axis not in AXES:
            raise ShapemeshError(f"--fix-plane {text!r}: unknown axis {lhs!r}; use x, y or z, or A,B,C=D for a "
                                 "general plane")
        normal = np.eye(3)[AXES[axis]]
    offset = _value(m.group(2), "--fix-plane", text)
    select = None
    if selection.strip():
        s = re.fullmatch(r"\s*(row|column|vertices)\s*=\s*(.+?)\s*", selection)
        if not s:
            raise ShapemeshError(f"--fix-plane {text!r}: after ':' expected row=R, column=C or vertices=I,J,...")
        if s.group(1) == "vertices":
            select = ("vertices", parse_vertices(s.group(2)))
        else:
            if not re.fullmatch(r"\d+", s.group(2)):
                raise ShapemeshError(f"--fix-plane {text!r}: {s.group(1)} must be a whole number")
            select = (s.group(1), _vertex(s.group(2), "--fix-plane", text))
    return PlaneSpec(normal=normal, offset=offset, select=select, text=text)


def parse_vertices(text: str) -> np.ndarray:
    """``'1,2,5'`` -> [1, 2, 5]."""
    if not re.fullmatch(r"\s*\d+\s*(,\s*\d+\s*)*", text or ""):
        raise ShapemeshError(f"--vertices {text!r}: expected comma-separated vertex indices, e.g. 0,1,2")
    return np.array([_vertex(t.strip(), "--vertices", text) for t in text.split(",")], dtype=np.int64)


def select_loose_planes(specs: list, row=None, column=None, vertices: str | None = None) -> None:
    """Give the one ``--fix-plane`` without a selection of its own the ``--row``/``--column``/``--vertices`` given.

    ``specs`` are :class:`PlaneSpec` s (changed in place); more than one without a selection, or a
    selection with none to take it, is refused in one line.
    """
    loose = [s for s in specs if s.select is None]
    given = [(name, k) for name, k in (("row", row), ("column", column)) if k is not None]
    if vertices is not None:
        given.append(("vertices", parse_vertices(vertices)))
    if loose:
        if len(loose) > 1:
            raise ShapemeshError(f"{len(loose)} --fix-plane options have no selection of their own; write each "
                                 "as AXIS=VALUE:row=R (or :column=C, :vertices=I,J,...)")
        if len(given) != 1:
            raise ShapemeshError("--fix-plane needs exactly one of --row R, --column C or --vertices I,J,... "
                                 "(or its own, as --fix-plane x=0.3:row=0)")
        loose[0].select = given[0]
    elif given:
        raise ShapemeshError("--row, --column and --vertices go with a --fix-plane AXIS=VALUE that has no "
                             "selection of its own")


def points_and_planes(*, fix_point=(), move_point=(), fix_plane=(), row=None, column=None,
                      vertices: str | None = None) -> list:
    """The typed :class:`Point` and :class:`Plane` entries of ``--fix-point``, ``--move-point`` and ``--fix-plane``.

    Parameters
    ----------
    fix_point, move_point, fix_plane : lists of str
        As typed (``12=0.5,1,0.2``, ``40=0,0,0.5``, ``x=0.3`` or ``x=0:row=0``).
    row, column : int or None, vertices : str or None
        The selection for the one ``--fix-plane`` written without its own.

    Returns
    -------
    list
        Points (at, then moved) and planes in the order typed, each labelled as written
        (``--fix-plane x=0.3 --row 0``).
    """
    items = []
    for text in fix_point or ():
        i, p = parse_fix_point(text)
        items.append(Point(Selection(vertices=(i,)), at=tuple(float(v) for v in p), label=f"--fix-point {text}"))
    for text in move_point or ():
        i, d = parse_fix_point(text, option="--move-point")
        items.append(Point(Selection(vertices=(i,)), move=tuple(float(v) for v in d), label=f"--move-point {text}"))
    specs = [parse_fix_plane(t) for t in fix_plane or ()]
    select_loose_planes(specs, row, column, vertices)
    for s in specs:
        kind, k = s.select
        sel = Selection(vertices=tuple(int(v) for v in k)) if kind == "vertices" else Selection(**{kind: int(k)})
        if ":" in s.text:
            label = f"--fix-plane {s.text}"
        else:
            label = f"--fix-plane {s.text} --{kind} " + (vertices if kind == "vertices" else str(k))
        n = np.asarray(s.normal, float)
        axis = next((a for a, i in AXES.items() if np.array_equal(n, np.eye(3)[i])), None)
        items.append(Plane(sel, tuple(float(v) for v in n), float(s.offset), axis, label=label))
    return items


def flags_to_constraints(V: np.ndarray, grid, **flags) -> Constraints:
    """The points and planes of the ``constrain`` flags (:func:`points_and_planes`' ``flags``) on one mesh, checked.

    Parameters
    ----------
    V : (nv, 3) array
        The input mesh (for ``--move-point``, relative to where a vertex is).
    grid : GridMap
        Its grid numbering (rows and columns as ``shapemesh info`` prints them).
    """
    return linear_constraints(V, grid, points_and_planes(**flags))


def _indices(text: str, flag: str, what: str) -> tuple[int, ...]:
    if not re.fullmatch(r"\s*\d+\s*(,\s*\d+\s*)*", text):
        raise ShapemeshError(f"{flag}: expected comma-separated {what}, e.g. 0,1,2 (got {text!r})")
    out = tuple(int(t) for t in text.split(","))
    if max(out) >= 2 ** 62:
        raise ShapemeshError(f"{flag}: {max(out)} is out of range")
    return out


def parse_planar(text: str) -> Planar:
    """``'all'``, ``'rows=0,1'``, ``'columns=2'``, ``'faces=0,5'`` -> :class:`Planar`."""
    flag = f"--planar {text}" if text != "all" else "--planar"
    m = re.fullmatch(r"\s*(all|rows|columns|faces)\s*(?:=\s*(.*?))?\s*", text)
    if not m or (m.group(1) == "all") != (m.group(2) is None):
        raise ShapemeshError(f"--planar {text!r}: expected nothing (all faces), rows=R,..., columns=C,... or "
                             "faces=F,..., e.g. --planar rows=0,1")
    if m.group(1) == "all":
        return Planar(Selection(faces="all"), label=flag)
    return Planar(Selection(**{m.group(1): _indices(m.group(2), flag, m.group(1))}), label=flag)


def parse_range(text: str, flag: str) -> tuple[float, float]:
    """``'0.9..1.1'`` -> (0.9, 1.1): finite, ``0 <= lo <= hi``, ``hi > 0``."""
    m = re.fullmatch(rf"\s*({_NUM})\s*\.\.\s*({_NUM})\s*", text)
    if not m:
        raise ShapemeshError(f"{flag} {text!r}: expected MIN..MAX, e.g. {flag} 0.9..1.1")
    lo, hi = float(m.group(1)), float(m.group(2))
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi and hi > 0):
        raise ShapemeshError(f"{flag} {text!r}: needs 0 <= MIN <= MAX and MAX > 0")
    return lo, hi


def parse_on_curve(text: str) -> OnCurve:
    """``'row=0'`` or ``'column=3'`` -> :class:`OnCurve`."""
    m = re.fullmatch(r"\s*(row|column)\s*=\s*(\d+)\s*", text)
    if not m:
        raise ShapemeshError(f"--on-curve {text!r}: expected row=R or column=C, e.g. --on-curve row=0")
    k = int(m.group(2))
    if k >= 2 ** 62:
        raise ShapemeshError(f"--on-curve {text!r}: {k} is out of range")
    return OnCurve(**{m.group(1): k}, label=f"--on-curve {text}")


def parse_mirror(text: str) -> Mirror:
    """``'x=2.5'`` or ``'1,0,0=2.5'`` -> :class:`Mirror`."""
    m = re.fullmatch(rf"\s*([A-Za-z]+|{_NUM}\s*,\s*{_NUM}\s*,\s*{_NUM})\s*=\s*({_NUM})\s*", text)
    if not m:
        raise ShapemeshError(f"--mirror {text!r}: expected AXIS=VALUE or A,B,C=D (the plane A x + B y + C z = D), "
                             "e.g. --mirror x=2.5")
    lhs, offset = m.group(1), float(m.group(2))
    if not np.isfinite(offset):
        raise ShapemeshError(f"--mirror {text!r}: the offset must be finite")
    if "," in lhs:
        normal = tuple(float(v) for v in lhs.split(","))
        if not (np.all(np.isfinite(normal)) and np.linalg.norm(normal) > 0):
            raise ShapemeshError(f"--mirror {text!r}: the normal (A, B, C) must be finite and not zero")
        return Mirror(normal, offset, None, label=f"--mirror {text}")
    axis = lhs.lower()
    if axis not in AXES:
        raise ShapemeshError(f"--mirror {text!r}: unknown axis {lhs!r}; use x, y or z, or A,B,C=D")
    return Mirror(_AXIS_NORMALS[axis], offset, axis, label=f"--mirror {text}")


def parse_close_to(text: str) -> CloseTo:
    """``'ref.obj'`` or ``'ref.obj:10'`` -> :class:`CloseTo` (the reference read later)."""
    path, weight = text, 1.0
    head, sep, tail = text.rpartition(":")
    if sep and re.fullmatch(_NUM, tail.strip()):
        path, weight = head, float(tail)
    if not path:
        raise ShapemeshError(f"--close-to {text!r}: expected REF.obj or REF.obj:WEIGHT")
    if not (np.isfinite(weight) and weight >= 0):
        raise ShapemeshError(f"--close-to {text!r}: the weight must be a number >= 0")
    return CloseTo(reference=path, weight=weight, label=f"--close-to {text}")


def parse_hold(text: str) -> Point:
    """``'corners'`` or ``'0,8,72'`` -> a :class:`Point` holding them where they are."""
    if text.strip() == "corners":
        return Point(Selection(corners=True), label="--hold corners")
    return Point(Selection(vertices=_indices(text, f"--hold {text}", "vertex indices or 'corners'")),
                 label=f"--hold {text}")


def flags_to_set(*, fix_point=(), move_point=(), fix_plane=(), row=None, column=None, vertices=None, hold=(),
                 planar=(), edge_length=(), edge_ratio=(), on_curve=(), keep_boundary: bool = False,
                 mirror=(), close_to=(), fairness=None, up: str = "z") -> ConstraintSet:
    """The constraint set the ``constrain`` flags spell, in the order of the flags' kinds."""
    items = points_and_planes(fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                              column=column, vertices=vertices)
    items += [parse_hold(t) for t in hold or ()]
    items += [parse_planar(t) for t in planar or ()]
    for flag, texts, relative in (("--edge-length", edge_length, False), ("--edge-ratio", edge_ratio, True)):
        for t in texts or ():
            lo, hi = parse_range(t, flag)
            items.append(EdgeLength(lo, hi, relative, label=f"{flag} {t}"))
    items += [parse_on_curve(t) for t in on_curve or ()]
    if keep_boundary:
        items.append(Boundary(label="--keep-boundary"))
    items += [parse_mirror(t) for t in mirror or ()]
    items += [parse_close_to(t) for t in close_to or ()]
    if fairness is not None:
        if not (np.isfinite(fairness) and fairness >= 0):
            raise ShapemeshError(f"--fairness must be a number >= 0 (got {fairness})")
        items.append(Fairness(float(fairness), label=f"--fairness {fairness:g}"))
    return ConstraintSet(up=up, items=items)
