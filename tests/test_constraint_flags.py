"""The command line's spellings of points and planes (shapemesh.app.constraint_flags): parsed into typed entries."""

import numpy as np
import pytest

from shapemesh.app.constraint_flags import (flags_to_constraints, parse_fix_plane, parse_fix_point, parse_vertices,
                                            points_and_planes)
from shapemesh.constrain import linear_constraints
from shapemesh.constrain.document import Plane, Point, Selection
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.topology import recognise_grid
from tests.conftest import smooth_grid


def test_parsers():
    assert parse_fix_point("12=1.5,0,-2e-1")[0] == 12
    assert np.allclose(parse_fix_point(" 3 = .5 , -1 , 2 ")[1], [0.5, -1, 2])
    p = parse_fix_plane("Z=-0.25")
    assert np.array_equal(p.normal, [0, 0, 1]) and p.offset == -0.25 and p.select is None
    p = parse_fix_plane("x=0:row=3")
    assert p.select == ("row", 3)
    p = parse_fix_plane("1,1,0=2.5:vertices=0,4")
    assert np.array_equal(p.normal, [1, 1, 0]) and p.offset == 2.5 and list(p.select[1]) == [0, 4]
    assert list(parse_vertices("1, 2,5")) == [1, 2, 5]
    for bad in ["12", "a=1,2,3", "1=1,2", "1=1,2,3,4"]:
        with pytest.raises(ShapemeshError, match="expected I=x,y,z"):
            parse_fix_point(bad)
    with pytest.raises(ShapemeshError, match="unknown axis 'w'"):
        parse_fix_plane("w=1")
    with pytest.raises(ShapemeshError, match="expected AXIS=VALUE or A,B,C=D"):
        parse_fix_plane("x<1")
    with pytest.raises(ShapemeshError, match="normal .* must not be zero"):
        parse_fix_plane("0,0,0=1")
    with pytest.raises(ShapemeshError, match="after ':' expected row=R"):
        parse_fix_plane("x=1:line=2")
    with pytest.raises(ShapemeshError, match="comma-separated"):
        parse_vertices("1;2")


def test_flags_are_typed_entries_labelled_as_written():
    items = points_and_planes(fix_point=["0=1,2,3"], move_point=["4=0,0,0.5"],
                              fix_plane=["x=0.25", "1,1,0=2:column=2"], row=1)
    assert items == [Point(Selection(vertices=(0,)), at=(1.0, 2.0, 3.0)),
                     Point(Selection(vertices=(4,)), move=(0.0, 0.0, 0.5)),
                     Plane(Selection(row=1), (1.0, 0.0, 0.0), 0.25, "x"),
                     Plane(Selection(column=2), (1.0, 1.0, 0.0), 2.0, None)]
    assert [c.label for c in items] == ["--fix-point 0=1,2,3", "--move-point 4=0,0,0.5",
                                        "--fix-plane x=0.25 --row 1", "--fix-plane 1,1,0=2:column=2"]
    assert points_and_planes(fix_plane=["z=0"], vertices="3,5")[0].select == Selection(vertices=(3, 5))
    for kw, message in ((dict(fix_plane=["x=0", "y=1"], row=0), "2 --fix-plane options have no selection"),
                        (dict(fix_plane=["x=0"]), "--fix-plane needs exactly one of --row R"),
                        (dict(row=0), "--row, --column and --vertices go with a --fix-plane")):
        with pytest.raises(ShapemeshError, match=message):
            points_and_planes(**kw)


def test_flags_to_constraints_is_the_library_on_the_typed_entries():
    """The same rows, bit for bit, as the library's on the entries the flags spell."""
    V, F = smooth_grid(4, seed=1), grid_faces(4)
    g = recognise_grid(F, len(V))
    flags = dict(fix_point=["0=1,2,3"], move_point=["6=0,0,0.5"], fix_plane=["1,2,0=0.5:row=2", "z=0"], column=4)
    C = flags_to_constraints(V, g, **flags)
    D = linear_constraints(V, g, points_and_planes(**flags))
    for name in ("vertex", "normal", "offset", "item"):
        assert np.array_equal(getattr(C, name), getattr(D, name))
    assert len(C) == 2 + 5 + 5 and C.residual(C.meet(V)).max() < 1e-12
