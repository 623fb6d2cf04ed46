"""Grid recognition in any numbering and winding; orientation; manifold checks."""

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import grid_faces, row_vertices, column_vertices, vertex_index
from shapemesh.mesh.obj import read_obj
from shapemesh.mesh.topology import check_quad_mesh, orient_faces, recognise_grid
from tests.conftest import DATA


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_canonical_numbering_maps_to_itself(n):
    g = recognise_grid(grid_faces(n), (n + 1) ** 2)
    assert g.n == n
    assert np.array_equal(g.perm, np.arange((n + 1) ** 2))
    assert np.array_equal(g.row(0), row_vertices(n, 0))
    assert np.array_equal(g.column(0), column_vertices(n, 0))


@pytest.mark.parametrize("seed", range(6))
def test_any_renumbering_and_winding_is_recognised(seed):
    n = 6
    rng = np.random.default_rng(seed)
    nv = (n + 1) ** 2
    new_of_old = rng.permutation(nv)
    F = new_of_old[grid_faces(n)]
    F = F[rng.permutation(len(F))]            # scrambled face order
    F = np.roll(F, rng.integers(4), axis=1)   # any starting corner
    if seed % 2:
        F = F[:, ::-1]                        # reversed winding
    g = recognise_grid(F, nv)
    # Canonical vertex c is input vertex perm[c]; the input was built from the
    # canonical grid, so the map is a symmetry of the square composed with
    # new_of_old: neighbours in the grid stay neighbours.
    canon = np.empty(nv, int)
    canon[g.perm] = np.arange(nv)
    old = np.argsort(new_of_old)  # input vertex -> original canonical vertex
    ij = np.stack(np.divmod(old[g.perm], n + 1), 1)  # original (i, j) of each recognised vertex
    I, J = np.divmod(np.arange(nv), n + 1)
    # The recognised grid is a dihedral symmetry of the original: (I, J) -> ij is affine.
    A, *_ = np.linalg.lstsq(np.c_[I, J, np.ones(nv)], ij, rcond=None)
    assert np.allclose(np.c_[I, J, np.ones(nv)] @ A, ij)
    # The rule: (0,0) is the lowest-index corner, row 0 heads to its lower-indexed neighbour.
    corners = g.perm[[0, n, n * (n + 1), nv - 1]]
    assert g.perm[0] == corners.min()
    assert g.perm[1] < g.perm[n + 1]


def test_rhino_exports_are_grids():
    for name, n in [("hypar.obj", 8), ("quadmesh.obj", 9)]:
        m = read_obj(DATA / name)
        g = recognise_grid(m.quads(), len(m.V))
        assert g.n == n
        # Grid neighbours are mesh neighbours: row steps are short, equal-ish edges.
        V = g.to_canonical(m.V)
        P = V.reshape(n + 1, n + 1, 3)
        step = np.linalg.norm(np.diff(P, axis=1), axis=2)
        assert step.max() < 3 * np.median(step)
        assert np.array_equal(g.to_input(V), m.V)


def test_non_grids_are_refused():
    F = grid_faces(4)
    with pytest.raises(ShapemeshError, match="not an M x N quad grid"):
        recognise_grid(np.delete(F, 5, axis=0), 25)  # an interior face missing: a hole
    # A 1 x 8 strip is a grid (rectangles are recognised); two strips side by side are not.
    strip = np.array([[vertex_index(8, 0, j), vertex_index(8, 0, j + 1), 9 + j + 1, 9 + j] for j in range(8)])
    assert recognise_grid(strip, 18).size == (1, 8)
    with pytest.raises(ShapemeshError, match="not an M x N quad grid"):
        recognise_grid(np.concatenate([strip, strip + 18]), 36)
    # Right counts, wrong connectivity: a 3x3 grid with two faces' diagonals swapped.
    F = grid_faces(3).copy()
    F[4] = F[4][[0, 2, 1, 3]]
    with pytest.raises(ShapemeshError):
        recognise_grid(F, 16)


def test_orientation_is_made_consistent():
    F = grid_faces(4)
    G = F.copy()
    G[[1, 5, 7]] = G[[1, 5, 7], ::-1]
    assert np.array_equal(orient_faces(G), F)


def test_non_manifold_and_bad_indices():
    F = np.array([[0, 1, 2, 3], [0, 1, 4, 5], [0, 1, 6, 7]])
    with pytest.raises(ShapemeshError, match="not manifold"):
        check_quad_mesh(F, 8)
    with pytest.raises(ShapemeshError, match="face indices"):
        check_quad_mesh(grid_faces(2), 5)
    with pytest.raises(ShapemeshError, match="belongs to no face"):
        check_quad_mesh(grid_faces(2), 10)


def test_moebius_strip_is_not_orientable():
    # A strip of 5 quads whose ends join with a half twist.
    k = 5
    top, bot = np.arange(k), np.arange(k, 2 * k)
    F = [[top[j], top[j + 1], bot[j + 1], bot[j]] for j in range(k - 1)]
    F.append([top[k - 1], bot[0], top[0], bot[k - 1]])
    with pytest.raises(ShapemeshError, match="not orientable"):
        orient_faces(np.array(F))
