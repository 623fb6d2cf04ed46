"""shapemesh.integrate.construct: the constructive layout (vertices from the features alone).

Facts: exact (up to a rigid motion and rounding) on consistent features of
small grids, from any corner and on meshes that are not grids; the schedule
places every vertex exactly once, the root triangle first; signed angles fix
the chirality (a mirrored mesh is laid out mirrored).
"""

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.construct import constructive_layout, corner_roots, default_root, schedule
from shapemesh.integrate.incidence import Incidence, expand_rows
from shapemesh.mesh.grid import grid_faces
from tests.test_gn import cylinder_strip, l_patch, rigid_error, smooth_grid


def placed_order(s):
    """Every vertex the schedule places, in order (root triangle first)."""
    out = [np.asarray(s.root)]
    for st in s.steps:
        out.append(st.unit.verts[:, 0])
        if st.kind == "B":
            out.append(st.partner.verts[:, 0])
    return np.concatenate(out)


@pytest.mark.parametrize("n", [2, 3, 4, 8])
def test_constructive_layout_alone_is_close_to_truth(n):
    V = smooth_grid(n, 5, seed=n)
    lay = feature_layout(grid_faces(n))
    X = constructive_layout(compute_features(V, lay), lay, (n + 1) ** 2)
    assert rigid_error(X, V).max() < 1e-9


@pytest.mark.parametrize("n", [3, 6])
def test_exact_from_every_corner(n):
    V = smooth_grid(n, 3, seed=40 + n)
    lay = feature_layout(grid_faces(n))
    nv = (n + 1) ** 2
    F = compute_features(V, lay)
    for root in corner_roots(lay, nv):
        assert rigid_error(constructive_layout(F, lay, nv, root=root), V).max() < 1e-9, root


def test_exact_on_meshes_that_are_not_grids():
    for V, F in (l_patch(seed=1), cylinder_strip(seed=2)):
        lay = feature_layout(F)
        X = constructive_layout(compute_features(V, lay), lay, V.shape[1])
        assert rigid_error(X, V).max() < 1e-9


def test_a_mirrored_mesh_is_laid_out_mirrored():
    n = 4
    V = smooth_grid(n, 2, seed=7)
    M = V * np.array([1.0, 1.0, -1.0])
    lay = feature_layout(grid_faces(n))
    X = constructive_layout(compute_features(M, lay), lay, 25)
    assert rigid_error(X, M).max() < 1e-9
    assert rigid_error(X, V).min() > 1e-3


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_schedule_places_every_vertex_once(n):
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    for root in corner_roots(lay, nv):
        order = placed_order(schedule(lay, nv, root))
        assert np.array_equal(np.sort(order), np.arange(nv)), root


def test_schedule_references_are_placed_before_use():
    """Each wave's trilateration references are vertices placed in earlier waves."""
    n = 6
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    s = schedule(lay, nv)
    known = np.zeros(nv, bool)
    known[s.root] = True
    for st in s.steps:
        refs = st.unit.tri_v[st.unit.tri_m]
        assert known[refs].all()
        known[st.unit.verts[:, 0]] = True
        if st.kind == "B":
            known[st.partner.verts[:, 0]] = True


def test_schedule_grows_a_grid_from_a_corner():
    n = 5
    lay = feature_layout(grid_faces(n))
    s = schedule(lay, 36)
    assert 0 in s.root and default_root(lay, 36) == 0
    assert s.counts["C"] == 0 and s.counts["A"] > 0
    assert sorted(corner_roots(lay, 36)) == [0, 5, 30, 35]


def test_unreachable_parts_are_a_shapemesh_error():
    """Two quads sharing one vertex only: the features do not fix one against the other."""
    F = np.array([[0, 1, 2, 3], [2, 4, 5, 6]], dtype=np.int32)
    lay = feature_layout(F)
    with pytest.raises(ShapemeshError, match="joined by less than an edge"):
        schedule(lay, 7)


def test_incidence_rows():
    lay = feature_layout(grid_faces(2))
    inc = Incidence(lay, 9)
    owner, pos = expand_rows(inc.nbr_ptr, np.array([4, 0]))
    centre = set(inc.nbr[pos[owner == 0]].tolist())
    assert centre == set(range(9)) - {4}                 # the centre is paired with every other vertex
    assert np.array_equal(inc.pair_index(lay.pairs[:, 1], lay.pairs[:, 0]), np.arange(lay.n_lengths))
    with pytest.raises(ShapemeshError):
        inc.pair_index(np.array([0]), np.array([0]))


def test_rings_are_graph_distances_over_the_lengths():
    """Incidence.rings: breadth-first rings equal scipy's unweighted shortest paths, also within a subset."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    size = (3, 5)
    L = feature_layout(grid_faces(size))
    nv = 24
    topo = Incidence(L, nv)
    A = sp.coo_matrix((np.ones(len(L.pairs)), L.pairs.T), shape=(nv, nv))
    D = shortest_path(A, directed=False, unweighted=True)
    assert np.array_equal(topo.rings([0]), D[0])
    assert np.array_equal(topo.rings([0, 23]), np.minimum(D[0], D[23]))
    inside = np.zeros(nv, bool)
    inside[:12] = True  # the first two vertex rows and two vertices of the third
    sub = shortest_path(A.tocsr()[:12][:, :12], directed=False, unweighted=True)[5]
    got = topo.rings(5, inside)
    assert np.array_equal(got[:12], np.where(np.isinf(sub), -1, sub)) and (got[12:] == -1).all()
