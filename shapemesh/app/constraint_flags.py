"""The command line's spellings of constraints: each flag is one entry of a constraints document.

:func:`flags_to_set` turns the ``constrain`` options into a
:class:`~shapemesh.constrain.document.ConstraintSet` of typed entries, each
labelled as the user wrote it (``--planar rows=0,1``), so that reports and
errors quote the flag. The spellings:

``--fix-point I=x,y,z``, ``--move-point I=dx,dy,dz``, ``--fix-plane x=0:row=0``
    as before (points and planes);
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

import numpy as np

from shapemesh.constrain.constraints import AXES, parse_fix_plane, parse_fix_point, select_loose_planes
from shapemesh.constrain.document import (Boundary, CloseTo, ConstraintSet, EdgeLength, Fairness, Mirror, OnCurve,
                                          Planar, Plane, Point, Selection)
from shapemesh.errors import ShapemeshError

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_AXIS_NORMALS = {k: tuple(float(v) for v in np.eye(3)[i]) for k, i in AXES.items()}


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
