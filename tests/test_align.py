"""Rigid and similarity alignment, canonical frames."""

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import canonical_frame, kabsch, pca_align, similarity
from shapemesh.mesh.grid import flat_grid
from tests.conftest import random_rotation, smooth_grid


def test_kabsch_recovers_a_rigid_motion_batched():
    rng = np.random.default_rng(0)
    X = np.stack([smooth_grid(4, seed=s) for s in range(4)])
    R = np.stack([random_rotation(rng) for _ in range(4)])
    Y = np.einsum("nij,nvj->nvi", R, X) + rng.normal(size=(4, 1, 3))
    assert np.abs(kabsch(X, Y) - Y).max() < 1e-12


def test_kabsch_never_reflects():
    X = smooth_grid(4, seed=1, amp=0.5)
    Y = X * [1, 1, -1]
    A = kabsch(X, Y)
    # A proper rotation cannot reach a mirror image of a non-planar shape.
    assert np.abs(A - Y).max() > 1e-3
    B = A - A.mean(0)
    Xc = X - X.mean(0)
    M = np.linalg.lstsq(Xc, B, rcond=None)[0]
    assert np.linalg.det(M) > 0


def test_similarity_recovers_scale_rotation_translation():
    rng = np.random.default_rng(2)
    X = smooth_grid(5, seed=3)
    R = random_rotation(rng)
    Y = 3.7 * X @ R.T + [10, -4, 2]
    s, R2, t = similarity(X, Y)
    assert abs(s - 3.7) < 1e-12 and np.abs(R2 - R).max() < 1e-12
    assert np.abs(s * X @ R2.T + t - Y).max() < 1e-10
    with pytest.raises(ShapemeshError, match="zero extent"):
        similarity(np.zeros((4, 3)), np.ones((4, 3)))


@pytest.mark.parametrize("align", ["grid", "pca"])
def test_canonical_frame_is_invariant_to_rigid_motion(align):
    rng = np.random.default_rng(4)
    X = smooth_grid(6, seed=5, amp=0.5)
    R = random_rotation(rng)
    Y = X @ R.T + rng.normal(size=3)
    ref = flat_grid(6)
    A, B = canonical_frame(X, align, ref), canonical_frame(Y, align, ref)
    assert np.abs(A - B).max() < 1e-10
    assert np.abs(A.mean(0)).max() < 1e-12


def test_pca_axes_are_ordered_by_variance():
    X = smooth_grid(6, seed=6) * [3, 2, 1]
    P = pca_align(X)
    var = P.var(0)
    assert var[0] >= var[1] >= var[2]
    C = np.cov(P.T)
    assert np.abs(C - np.diag(np.diag(C))).max() < 1e-12


def test_unknown_alignment():
    with pytest.raises(ShapemeshError, match="unknown alignment"):
        canonical_frame(flat_grid(2), "best")
