"""Interpolation: ends reproduce A and B, steps come back in A's frame, lengths stay near the line."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.errors import ShapemeshError
from shapemesh.interp import interpolate, length_deviation
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.obj import read_obj, write_obj
from tests.conftest import picture, random_rotation, smooth_grid


def user_copy(V, F, seed, scale=3.0):
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = scale * V @ random_rotation(rng).T + rng.normal(size=3) * 10
    return U, perm[F]


def test_ends_reproduce_a_and_b_in_a_frame():
    n = 4
    F = grid_faces(n)
    VA, FA = user_copy(smooth_grid(n, seed=1, amp=0.4), F, seed=2)
    VB, FB = user_copy(smooth_grid(n, seed=3, amp=0.4), F, seed=4)
    r = interpolate(VA, FA, VB, FB, steps=5, method="gn")
    diag = np.linalg.norm(VA.max(0) - VA.min(0))
    assert np.abs(r.V[0] - VA).max() < 1e-9 * diag          # A itself, in place and numbering
    # B up to a rigid motion (it comes back in A's frame), at B's own size.
    canon_B = r.V[-1]
    assert canon_B.shape == VB.shape
    # B's numbering differs from A's; compare shapes through sorted edge lengths.
    from shapemesh.geometry.features import edge_lengths, feature_layout

    la = np.sort(edge_lengths(canon_B, feature_layout(FA).pairs))
    lb = np.sort(edge_lengths(VB, feature_layout(FB).pairs))
    assert np.abs(la - lb).max() < 1e-9 * diag
    dev = length_deviation(r.V, FA, r.t)
    assert dev[0] < 1e-9 and dev[-1] < 1e-9
    # The vertex blend shrinks what bends; the feature path stays near the line.
    dv = length_deviation(r.V_vertex, FA, r.t)
    assert dev.max() < 0.1 and np.isfinite(dv).all()


def test_bad_requests():
    F = grid_faces(3)
    V = smooth_grid(3)
    with pytest.raises(ShapemeshError, match="^steps must be at least 2"):
        interpolate(V, F, V, F, steps=1, method="gn")
    with pytest.raises(ShapemeshError, match=r"^method net needs model \(an integration network or autoencoder\)$"):
        interpolate(V, F, V, F, steps=3, method="net")
    with pytest.raises(ShapemeshError, match="latent needs an autoencoder"):
        interpolate(V, F, V, F, steps=3, space="latent", method="gn")
    with pytest.raises(ShapemeshError, match="B is a 4x4 grid but A"):
        interpolate(V, F, smooth_grid(4), grid_faces(4), steps=3, method="gn")


def test_cli_writes_steps_and_strip(tmp_path):
    F = grid_faces(3)
    write_obj(tmp_path / "a.obj", smooth_grid(3, seed=1), F)
    write_obj(tmp_path / "b.obj", smooth_grid(3, seed=2), F)
    r = CliRunner().invoke(app, ["interp", str(tmp_path / "a.obj"), str(tmp_path / "b.obj"), "--method", "gn",
                                 "--steps", "3", "-o", str(tmp_path / "out"), "--png"])
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["interp.json", "step_000.obj", "step_001.obj", "step_002.obj", "strip.png"]
    strip = picture(tmp_path / "out" / "strip.png")
    assert strip.shape[1] > strip.shape[0]  # the steps side by side
    A = read_obj(tmp_path / "a.obj").V
    assert np.abs(read_obj(tmp_path / "out" / "step_000.obj").V - A).max() < 1e-9
    info = json.loads((tmp_path / "out" / "interp.json").read_text())
    assert info["t"] == [0.0, 0.5, 1.0] and info["steps"] == 3
    dev, blend = info["length_deviation"], info["vertex_blend_length_deviation"]
    assert max(dev[0], dev[-1], blend[0], blend[-1]) < 1e-9      # A and B lie on their own line
    assert 0 < dev[1] < blend[1]                                 # the blend shortens turning edges more
    r = CliRunner().invoke(app, ["interp", str(tmp_path / "a.obj"), str(tmp_path / "b.obj"), "--method", "gn",
                                 "--steps", "1", "-o", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "--steps must be at least 2" in r.output
    assert not (tmp_path / "o2").exists()


def test_latent_space_interpolation_with_an_autoencoder(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset
    from shapemesh.nn.checkpoint import load_model

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([0, 1])
    F = grid_faces(4)
    r = interpolate(V[0], F, V[1], F, steps=4, space="latent", method="net+gn", model=ae)
    assert r.V.shape == (4, 25, 3) and np.isfinite(r.V).all()
    # Decoded steps are integrated to the best fit of their features: residuals are finite, not zero.
    assert r.residual is not None and np.isfinite(r.residual).all()
    with pytest.raises(ShapemeshError, match="latent needs an autoencoder"):
        interpolate(V[0], F, V[1], F, steps=3, space="latent", model=load_model(tiny_models[0]))


def _renumbered(V, F, seed):
    perm = np.random.default_rng(seed).permutation(len(V))
    U = np.empty_like(V)
    U[perm] = V
    return U, perm[F], perm


def test_the_same_mesh_renumbered_interpolates_to_itself():
    """hypar.obj against itself in another vertex order: every step is A (it morphed into a flip, 3 m off)."""
    from shapemesh.mesh.quad import load_quad_mesh
    from tests.conftest import DATA

    m, F = load_quad_mesh(DATA / "hypar.obj")
    U, FU, perm = _renumbered(m.V, F, seed=5)
    r = interpolate(m.V, F, U, FU, steps=5, method="gn")
    diag = np.linalg.norm(m.V.max(0) - m.V.min(0))
    assert np.abs(r.V - m.V[None]).max() < 1e-9 * diag
    assert np.array_equal(r.b_index, perm) and r.match["feature_distance"] < 1e-12
    # --match none takes B's numbering as given: here a wrong correspondence, and a long way from A.
    r = interpolate(m.V, F, U, FU, steps=3, method="gn", match="none")
    assert np.abs(r.V[-1] - U).max() == 0 and np.abs(r.V[1] - m.V).max() > 0.1 * diag


def test_ends_are_a_and_b_themselves_for_every_method_and_space(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset
    from shapemesh.nn.checkpoint import load_model

    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices(ds.split("val")[:2])
    F = grid_faces(4)
    VA, FA = user_copy(V[0], F, seed=1)
    VB, FB = user_copy(V[1], F, seed=2)
    integ, ae = load_model(tiny_models[0]), load_model(tiny_models[1])
    for space, method, model in [("features", "gn", None), ("features", "net", integ),
                                 ("latent", "gn", ae), ("latent", "net", ae)]:
        r = interpolate(VA, FA, VB, FB, steps=4, space=space, method=method, model=model)
        assert np.array_equal(r.V[0], VA), (space, method)
        assert np.array_equal(r.V[-1], VB[r.b_index]), (space, method)


def test_far_apart_pair_has_no_jump():
    """Two grids bent opposite ways: a fresh start per step jumped between fold basins; continuation does not."""
    from shapemesh.interp import jump_ratio
    from shapemesh.mesh.grid import flat_grid

    n = 6
    G = flat_grid(n)
    A, B = G.copy(), G.copy()
    A[:, 2] = 0.5 * (1 - G[:, 0] ** 2)           # an arch up
    B[:, 2] = -0.5 * (1 - G[:, 1] ** 2)          # a trough down, the other way
    F = grid_faces(n)
    r = interpolate(A, F, B, F, steps=9, method="gn")
    assert jump_ratio(r.V) <= 2.0
    assert np.array_equal(r.V[0], A) and np.array_equal(r.V[-1], B[r.b_index])


def test_bad_match():
    F = grid_faces(3)
    V = smooth_grid(3)
    with pytest.raises(ShapemeshError, match="^match must be one of auto, none"):
        interpolate(V, F, V, F, steps=3, method="gn", match="nearest")


# --- issue 28: the files' numbering is the user's ---------------------------------------------------------------


def _val_pairs(dataset, count):
    """Pairs of one gen dataset's validation meshes, as `integrate --index` writes them: one numbering."""
    from shapemesh.data.store import open_dataset

    with open_dataset(dataset) as ds:
        V, F = ds.vertices(ds.split("val")[:2 * count]), ds.faces
    return [(V[2 * k], V[2 * k + 1]) for k in range(count)], F


@pytest.mark.parametrize("space, method, which", [("features", "gn", None), ("features", "net", 0),
                                                   ("latent", "gn", 1), ("latent", "net", 1)])
def test_same_numbered_pairs_keep_their_numbering(tiny_models, tiny_dataset, space, method, which):
    """Two meshes of one dataset, B moved 5 m: the last step is B vertex for vertex (the feature match picked
    another grid symmetry in 4 pairs of 4), every step in A's numbering, in every space and method."""
    from shapemesh.nn.checkpoint import load_model

    model = None if which is None else load_model(tiny_models[which])
    pairs, F = _val_pairs(tiny_dataset, 4)
    for VA, VB in pairs:
        VB = VB + np.array([5.0, 0.0, 0.0])
        r = interpolate(VA, F, VB, F, steps=5, space=space, method=method, model=model)
        assert np.array_equal(r.V[0], VA) and np.array_equal(r.V[-1], VB)
        assert np.array_equal(r.b_index, np.arange(len(VA))) and r.match["symmetry"] is None
        # In A's numbering all along: each vertex moves on from step to step by less than A's diagonal.
        from shapemesh.interp import step_moves

        assert step_moves(r.V).max() < 0.5 * (5 + np.linalg.norm(VA.max(0) - VA.min(0)))


def test_same_faces_in_another_order_and_winding_are_the_same_numbering():
    from shapemesh.interp import same_numbering

    F = grid_faces(3)
    G = np.roll(F[::-1], 1, axis=1)[:, ::-1]
    assert same_numbering(F, G, 16, 16)
    assert not same_numbering(F, G, 16, 17)
    H = F.copy()
    H[0] = [0, 1, 2, 3]
    assert not same_numbering(F, H, 16, 16)


@pytest.mark.parametrize("seed", range(6))
def test_symmetric_mesh_against_a_renumbered_copy_is_the_identity(seed):
    """The hypar (symmetric: several grid symmetries give its features, one a rigid half turn) against a
    renumbered copy of itself: the correspondence is the true one, every step is A vertex for vertex (steps 2-4
    came out as A renumbered, and interp.json said the worst step was 1.00x the median)."""
    from shapemesh.mesh.quad import load_quad_mesh
    from shapemesh.interp import jump_ratio
    from tests.conftest import DATA

    m, F = load_quad_mesh(DATA / "hypar.obj")
    U, FU, perm = _renumbered(m.V, F, seed=seed)
    r = interpolate(m.V, F, U, FU, steps=5, method="gn")
    diag = np.linalg.norm(m.V.max(0) - m.V.min(0))
    assert np.array_equal(r.b_index, perm)
    assert np.abs(r.V - m.V[None]).max() < 1e-9 * diag
    assert jump_ratio(r.V) == 1.0


@pytest.mark.parametrize("seed", range(3))
def test_renumbered_and_moved_pair_is_matched_and_ends_on_b(seed):
    """B another mesh, renumbered and moved 5 m: B is found by its geometry and the last step is B (matched)."""
    from tests.conftest import DATA
    from shapemesh.mesh.quad import load_quad_mesh

    m, F = load_quad_mesh(DATA / "hypar.obj")
    W = m.V.copy()
    W[:, 2] *= 1.3  # another rise: a different shape
    W += np.array([5.0, -2.0, 0.0])
    U, FU, perm = _renumbered(W, F, seed=seed + 10)
    r = interpolate(m.V, F, U, FU, steps=4, method="gn")
    assert np.array_equal(r.b_index, perm)  # the true correspondence, of the symmetric ones
    assert np.array_equal(r.V[-1], W) and np.array_equal(r.V[0], m.V)


def test_jump_ratio_sees_a_renumbering_step():
    """Measured on the vertices' own motion: a path that stands still but for a renumbering shows its jump."""
    from shapemesh.interp import jump_ratio
    from shapemesh.mesh.grid import flat_grid, symmetry_perms

    G = flat_grid(4)
    R = G[symmetry_perms(4)[3]]
    assert jump_ratio(np.stack([G, G, R, R, R])) == 4.0
    assert jump_ratio(np.stack([G, G, G])) == 1.0
    assert jump_ratio(np.stack([G + k for k in range(4)])) == pytest.approx(1.0)


def test_interp_cli_keeps_the_numbering_of_same_numbered_files(tmp_path, tiny_dataset):
    pairs, F = _val_pairs(tiny_dataset, 1)
    VA, VB = pairs[0]
    write_obj(tmp_path / "a.obj", VA, F)
    write_obj(tmp_path / "b.obj", VB + np.array([5.0, 0, 0]), F)
    res = CliRunner().invoke(app, ["interp", str(tmp_path / "a.obj"), str(tmp_path / "b.obj"), "--steps", "5",
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    last, b = read_obj(tmp_path / "out" / "step_004.obj").V, read_obj(tmp_path / "b.obj").V
    assert np.array_equal(last, b)
    info = json.loads((tmp_path / "out" / "interp.json").read_text())
    assert info["match"]["numbering"].startswith("the files' own") and info["b_index"] == list(range(len(VA)))
