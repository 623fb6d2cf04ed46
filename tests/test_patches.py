"""shapemesh.integrate.patches: the constructive layout in patches, merged by rigid fits."""

import numpy as np
import pytest

from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.gn import integrate_gn
from shapemesh.integrate.incidence import Incidence
from shapemesh.integrate.patches import MIN_VERTICES, grid_tiles, kabsch_rotation, patch_layout, pieces, plan
from shapemesh.mesh.grid import flat_grid, grid_faces
from tests.conftest import random_rotation
from tests.test_gn import cylinder_strip, rigid_error, smooth_grid


@pytest.mark.parametrize("n,piece", [(8, 20), (12, 40)])
def test_patches_are_exact_on_consistent_features(n, piece):
    V = smooth_grid(n, 3, seed=50 + n)
    lay = feature_layout(grid_faces(n))
    nv = (n + 1) ** 2
    pp = plan(lay, nv, piece=piece, overlap=2)
    assert len(pp.patch_ptr) - 1 > 2                     # several patches, merged
    X = patch_layout(compute_features(V, lay), lay, nv, piece=piece, overlap=2)
    assert rigid_error(X, V).max() < 1e-9


@pytest.mark.parametrize("size", [12, (9, 14)])
def test_bisected_patches_are_exact_on_a_grid_too(size):
    lay = feature_layout(grid_faces(size))
    nv = int(lay.pairs.max()) + 1
    V = _rect_grid(size, seed=7)
    pp = plan(lay, nv, piece=30, overlap=2, tiles=False)
    assert pp.tiles == 0 and len(pp.patch_ptr) - 1 > 2
    X = patch_layout(compute_features(V, lay), lay, nv, piece=30, overlap=2)  # tiles (the default)
    assert rigid_error(X, V).max() < 1e-9


def _rect_grid(size, seed):
    """A smoothly bent grid of any size, (1, nv, 3)."""
    rng = np.random.default_rng(seed)
    V = flat_grid(size)
    x, y = V[:, 0], V[:, 1]
    V = V + 0.2 * np.stack([np.sin(x + y), np.cos(x - 0.5 * y), np.sin(1.3 * x) * np.cos(y)], 1)
    return V[None] + 1e-3 * rng.standard_normal((1,) + V.shape)


@pytest.mark.parametrize("size", [20, (13, 31)])
def test_grid_tiles_are_alike_cover_the_grid_and_carry_its_features(size):
    lay = feature_layout(grid_faces(size))
    nv = int(lay.pairs.max()) + 1
    pp = grid_tiles(Incidence(lay, nv), piece=49, overlap=1)
    assert pp is not None and pp.tiles > 4
    assert np.array_equal(np.unique(pp.vertex), np.arange(nv))
    # each tile's features, mapped back, are those of the small grid on its vertices
    V = _rect_grid(size, seed=1)
    F = compute_features(V, lay)[0]
    vert = pp.vertex.reshape(pp.tiles, -1)
    tlay = feature_layout(grid_faces((6, 6)))
    for p in range(pp.tiles):
        assert np.allclose(F[pp.features[p]], compute_features(V[:, vert[p]], tlay)[0], atol=1e-14)


def test_grid_tiles_refuse_layouts_that_are_not_grids():
    V, F = cylinder_strip(around=24, rows=6, seed=3)
    lay = feature_layout(F)
    assert grid_tiles(Incidence(lay, V.shape[1])) is None
    # a grid numbered otherwise: the tiles' features are not the layout's
    n = 16
    perm = np.random.default_rng(0).permutation((n + 1) ** 2)
    lay = feature_layout(perm[grid_faces(n)])
    assert grid_tiles(Incidence(lay, (n + 1) ** 2)) is None


def test_pieces_cover_every_vertex_once_and_stay_small():
    n = 20
    nv = (n + 1) ** 2
    cells = pieces(Incidence(feature_layout(grid_faces(n)), nv), 50)
    assert np.array_equal(np.sort(np.concatenate(cells)), np.arange(nv))
    assert max(len(c) for c in cells) <= 50


def test_patches_on_a_mesh_that_is_not_a_grid():
    V, F = cylinder_strip(around=24, rows=6, seed=3)
    lay = feature_layout(F)
    X = patch_layout(compute_features(V, lay), lay, V.shape[1], piece=30, overlap=2)
    assert rigid_error(X, V).max() < 1e-9


def test_kabsch_rotation_recovers_a_rotation():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((1, 10, 3))
    A -= A.mean(1, keepdims=True)
    R = random_rotation(rng)
    assert np.allclose(kabsch_rotation(A, A @ R.T)[0], R)


def test_gn_on_a_large_grid_starts_from_patches_and_is_exact():
    n = 44
    nv = (n + 1) ** 2
    assert nv >= MIN_VERTICES
    V = smooth_grid(n, 1, seed=3)
    lay = feature_layout(grid_faces(n))
    r = integrate_gn(compute_features(V, lay), lay, nv)
    assert r.start_names[0] == "patches" and (r.start == 0).all()
    assert rigid_error(r.V, V).max() < 1e-9


def test_tiles_laid_out_again_from_other_corners_stay_exact(monkeypatch):
    from shapemesh.integrate import patches

    monkeypatch.setattr(patches, "TILE_TOL", 0.0)        # every tile retried from every corner
    size = (14, 17)
    lay = feature_layout(grid_faces(size))
    nv = int(lay.pairs.max()) + 1
    V = _rect_grid(size, seed=2)
    X = patch_layout(compute_features(V, lay), lay, nv, piece=49, overlap=1)
    assert rigid_error(X, V).max() < 1e-9
