"""Gauss-Newton integration (shapemesh.integrate.gn): exactness, best fits, starts, workers, bad input.

The residuals, the constructive start and the sparse solver have their own
test files (test_residuals.py, test_construct.py, test_sparse.py)."""

import os

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.construct import constructive_layout
from shapemesh.integrate.gn import integrate_gn, integrate_lm_thesis, rounding_floor
from shapemesh.integrate.residuals import angle_weights, residuals
from shapemesh.mesh.grid import flat_grid, grid_faces


def smooth_grid(n, count, seed=0, amp=0.35, inplane=0.25):
    """Flat grid plus low-frequency sin offsets (mostly out of plane)."""
    rng = np.random.default_rng(seed)
    V0 = flat_grid(n)
    x, y = V0[:, 0], V0[:, 1]
    V = np.repeat(V0[None], count, 0)
    scale = np.array([inplane, inplane, 1.0])
    for k in range(3):
        for l in range(3):
            if k + l:
                a = rng.standard_normal((count, 3)) * amp / (k * k + l * l) * scale
                ph = rng.uniform(0, 2 * np.pi, (count, 3))
                V += a[:, None, :] * np.sin(k * np.pi * x[None, :, None] / 2
                                            + l * np.pi * y[None, :, None] / 2 + ph[:, None, :])
    return V


def l_patch(seed=0):
    """An L-shaped patch: a 4 x 4 grid without its 2 x 2 upper-right quads."""
    n = 4
    F = grid_faces(n)
    i, j = np.divmod(np.arange(n * n), n)
    F = F[~((i >= 2) & (j >= 2))]
    used = np.unique(F)
    new = np.full((n + 1) ** 2, -1)
    new[used] = np.arange(len(used))
    V = smooth_grid(n, 2, seed)[:, used]
    return V, new[F].astype(np.int32)


def cylinder_strip(around=10, rows=3, seed=0):
    """A closed ring of quads (no corners at all), gently perturbed."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, around, endpoint=False)
    z = np.linspace(0, 1.2, rows + 1)
    tt, zz = np.meshgrid(t, z)
    r = 1 + 0.1 * np.sin(2 * tt + rng.uniform(0, 6)) + 0.1 * zz
    V = np.stack([r * np.cos(tt), r * np.sin(tt), zz + 0.05 * np.cos(3 * tt)], -1).reshape(-1, 3)
    a, b = np.meshgrid(np.arange(rows), np.arange(around), indexing="ij")
    v = lambda i, k: i * around + k % around  # noqa: E731
    F = np.stack([v(a, b), v(a, b + 1), v(a + 1, b + 1), v(a + 1, b)], -1).reshape(-1, 4)
    return V[None], F.astype(np.int32)


def diag(V):
    return np.linalg.norm(V.max(-2) - V.min(-2), axis=-1)


def rigid_error(X, V):
    """Max vertex distance after the best rigid fit, relative to the bbox diagonal."""
    return (np.linalg.norm(kabsch(X, V) - V, axis=-1).max(-1) / diag(V))


# --------------------------------------------------------------------------
# constructive layout and Gauss-Newton on consistent features


@pytest.mark.parametrize("n", [2, 4, 8])
def test_gn_reconstructs_consistent_features_exactly(n):
    V = smooth_grid(n, 6, seed=10 + n)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay)
    res = integrate_gn(F, lay, (n + 1) ** 2)
    assert rigid_error(res.V, V).max() < 1e-9
    assert np.abs(compute_features(res.V, lay) - F).max() < 1e-10
    assert res.converged.all() and (res.start == 0).all()
    assert np.abs(res.V.mean(1)).max() < 1e-12          # centred


def test_gn_on_a_flat_grid_and_one_vector():
    n = 4
    lay = feature_layout(grid_faces(n))
    V = flat_grid(n)
    F = compute_features(V, lay)
    res = integrate_gn(F, lay, (n + 1) ** 2, flat=V)
    assert res.V.shape == (1, 25, 3)                     # (D,) in: one mesh out
    assert np.abs(compute_features(res.V[0], lay) - F).max() < 1e-10
    # Exactly flat is infinitesimally flexible: z = f(x) + g(y) keeps every
    # virtual quad planar (angles 0) and changes lengths only at second order,
    # so the geometry is fixed to about sqrt(rounding), not to rounding.
    assert np.abs(res.V[0] - V).max() < 1e-5             # aligned to the flat reference


def test_reflected_mesh_reconstructs_reflected():
    n = 4
    V = smooth_grid(n, 3, seed=7)
    M = V * np.array([1.0, 1.0, -1.0])
    lay = feature_layout(grid_faces(n))
    res = integrate_gn(compute_features(M, lay), lay, (n + 1) ** 2)
    assert rigid_error(res.V, M).max() < 1e-9
    assert rigid_error(res.V, V).min() > 1e-3            # a rotation cannot undo a reflection


def test_non_grid_meshes():
    for V, F in (l_patch(seed=1), cylinder_strip(seed=2)):
        lay = feature_layout(F)
        nv = V.shape[1]
        feats = compute_features(V, lay)
        X = constructive_layout(feats, lay, nv)
        assert rigid_error(X, V).max() < 1e-9
        res = integrate_gn(feats, lay, nv)
        assert rigid_error(res.V, V).max() < 1e-9
        assert np.abs(compute_features(res.V, lay) - feats).max() < 1e-10


def test_float32_features_count_as_exact():
    n = 4
    V = smooth_grid(n, 4, seed=8)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay).astype(np.float32)
    res = integrate_gn(F, lay, 25)
    assert (res.start == 0).all()                        # no multi-start
    assert rigid_error(res.V, V).max() < 1e-5


@pytest.mark.parametrize("n", [8, pytest.param(16, marks=pytest.mark.slow)])
def test_float32_stop_keeps_the_accuracy_float32_allows(n):
    """Stopping at the rounding floor costs fewer iterations and no accuracy the
    float32 features hold: the result fits them as well as the true mesh does,
    and its error stays within a small factor of the fully iterated fit's."""
    nv = (n + 1) ** 2
    V = smooth_grid(n, 12, seed=30 + n)
    lay = feature_layout(grid_faces(n))
    F32 = compute_features(V, lay).astype(np.float32)
    floor = rounding_floor(F32, lay, nv, angle_weights(F32.astype(np.float64), lay))
    full = integrate_gn(F32, lay, nv, float32_floor=False)
    fast = integrate_gn(F32, lay, nv)                    # float32 in: floor on by default
    truth = np.linalg.norm(residuals(V, F32.astype(np.float64), lay,
                                     angle_weights(F32.astype(np.float64), lay)), axis=1)
    # each mesh stopped at the floor or, where its minimum lies above it, at the minimum,
    assert (fast.residual <= np.maximum(floor, full.residual) * (1 + 1e-6)).all()
    assert (fast.residual < truth).all()                 # fitting the stored features better than the truth
    assert 0.9 < np.median(full.residual / floor) < 1.1  # the floor predicts the least-squares minimum
    assert fast.iterations.sum() < full.iterations.sum()
    e_fast, e_full = rigid_error(fast.V, V), rigid_error(full.V, V)
    assert np.median(e_fast) < 2 * np.median(e_full)
    assert e_fast.max() < 10 * e_full.max() and e_fast.max() < 1e-5
    assert (fast.start == 0).all()
    # float64 features keep their exactness: no floor, same answer as before
    exact = integrate_gn(F32.astype(np.float64), lay, nv)
    assert np.abs(exact.V - full.V).max() < 1e-12


# --------------------------------------------------------------------------
# inconsistent features: least-squares best fit


@pytest.mark.parametrize("n,count", [(4, 20), pytest.param(8, 10, marks=pytest.mark.slow)])
def test_noisy_features_reach_the_best_fit(n, count):
    V = smooth_grid(n, count, seed=20 + n)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay)
    spread = F.std(0)
    rng = np.random.default_rng(n)
    for level in (0.001, 0.01, 0.03):
        Fn = F + level * spread * rng.standard_normal(F.shape)
        res = integrate_gn(Fn, lay, (n + 1) ** 2, flat=flat_grid(n))
        w = angle_weights(Fn, lay)
        truth = np.linalg.norm(residuals(V, Fn, lay, w), axis=1)
        assert (res.residual <= truth * (1 + 1e-9)).all(), level
        assert np.allclose(res.residual, np.linalg.norm(residuals(res.V, Fn, lay, w), axis=1))


def test_extra_starts_and_progress():
    n = 3
    V = smooth_grid(n, 4, seed=9)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay) * (1 + 0.01 * np.random.default_rng(0).standard_normal(lay.dim))
    seen = []
    res = integrate_gn(F, lay, 16, starts=[V], progress=seen.append)
    assert "starts[0]" in res.start_names
    assert seen and seen[-1] == 4 and seen == sorted(seen)


def test_without_corners_only_the_given_starts_are_tried():
    """corners=False (inconsistent features, e.g. interpolation steps): the constructive layout and the
    given starts only, and no worse a fit than the given start itself."""
    n = 3
    V = smooth_grid(n, 4, seed=9)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay) * (1 + 0.01 * np.random.default_rng(0).standard_normal(lay.dim))
    full = integrate_gn(F, lay, 16, starts=[V])
    few = integrate_gn(F, lay, 16, starts=[V], corners=False)
    assert len(few.start_names) == 2 and few.start_names[1] == "starts[0]" and "flat" not in few.start_names
    assert len(full.start_names) > len(few.start_names)
    alone = integrate_gn(F, lay, 16, starts=[V], multistart=False)
    assert (few.residual <= alone.residual + 1e-12).all()


def test_two_workers_match_one():
    n = 3
    V = smooth_grid(n, 6, seed=11)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay)
    one = integrate_gn(F, lay, 16)
    two = integrate_gn(F, lay, 16, workers=2)
    assert np.allclose(one.V, two.V, atol=1e-12)
    assert np.array_equal(one.iterations, two.iterations)


# --------------------------------------------------------------------------
# the thesis's baseline and bad input


def test_lm_thesis_runs_from_the_flat_grid():
    n = 3
    V = smooth_grid(n, 3, seed=12)
    lay = feature_layout(grid_faces(n))
    res = integrate_lm_thesis(compute_features(V, lay), lay, flat_grid(n), max_iter=50)
    assert res.V.shape == V.shape and np.isfinite(res.V).all()
    assert np.isfinite(res.residual).all() and (res.iterations >= 1).all()


def test_bad_input_is_a_shapemesh_error():
    n = 2
    lay = feature_layout(grid_faces(n))
    F = compute_features(smooth_grid(n, 1)[0], lay)
    with pytest.raises(ShapemeshError, match="length 10 but the layout has"):
        integrate_gn(F[:10], lay, 9)
    bad = F.copy()
    bad[3] = np.nan
    with pytest.raises(ShapemeshError, match="NaN or infinite"):
        integrate_gn(bad, lay, 9)
    with pytest.raises(ShapemeshError, match="NaN or infinite"):
        constructive_layout(bad, lay, 9)
    with pytest.raises(ShapemeshError, match="vertex"):
        integrate_gn(F, lay, 5)
    with pytest.raises(ShapemeshError, match="start 0 has shape"):
        integrate_gn(F, lay, 9, starts=[np.zeros((2, 9, 3))])
    with pytest.raises(ShapemeshError, match="start must be"):
        integrate_lm_thesis(F, lay, np.zeros((9, 2)))


def test_gn_does_not_import_torch():
    """Start-up: importing torch costs more than a whole 16x16 `integrate one.obj`,
    so gn (and the integrate command's gn path) must not need it."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from shapemesh.geometry.features import compute_features, feature_layout\n"
            "from shapemesh.integrate.api import integrate\n"
            "from shapemesh.mesh.grid import flat_grid, grid_faces\n"
            "lay = feature_layout(grid_faces(3))\n"
            "F = compute_features(flat_grid(3) + 0.1 * np.sin(flat_grid(3)[:, ::-1]), lay)\n"
            "integrate(F.astype(np.float32), lay, 16, size=3)\n"
            "print('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
