"""Integration error per method (shapemesh/evaluation.py): the scores and the evaluation of a split.

Facts checked: the exact vertices score zero; the aligned scores do not see a
rigid motion while the canonical-frame MSE does; an outlier is a mesh off by
more than 1% of its diagonal; gn evaluated on a dataset is exact to the
features' float32 rounding; unknown methods and empty splits are refused.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.evaluation import OUTLIER_SHARE, MethodScore, evaluate, score, scores_json
from tests.conftest import random_rotation, smooth_grid


@pytest.fixture(scope="module")
def truth():
    return np.stack([smooth_grid(4, seed=s) for s in range(5)])


def test_the_exact_vertices_score_zero(truth):
    s = score("gn", truth.copy(), truth, seconds=0.5)
    assert s.method == "gn" and s.meshes == 5
    assert s.mse == 0 and s.mse_aligned < 1e-28 and s.max_mse_aligned < 1e-28 and s.outliers == 0
    assert np.allclose(s.per_mesh_mse_aligned, 0, atol=1e-28) and len(s.per_mesh_mse_aligned) == 5
    assert s.ms_per_mesh == pytest.approx(100.0)  # 1e3 * 0.5 s / 5 meshes


def test_a_rigid_motion_is_seen_by_mse_only(truth):
    rng = np.random.default_rng(0)
    moved = np.stack([V @ random_rotation(rng).T + rng.normal(size=3) for V in truth])
    s = score("net", moved, truth, seconds=0.0)
    assert s.mse > 0.01                                   # the canonical frame's error: the motion itself
    assert s.mse_aligned < 1e-24 and s.max_mse_aligned < 1e-24 and s.outliers == 0  # the shape is exact


def test_mse_is_the_mean_of_squares_and_outliers_pass_one_percent_of_the_diagonal(truth):
    diag = np.linalg.norm(truth.max(1) - truth.min(1), axis=1)                # (N,)
    share = np.array([0, 0.5, 2, 0, 3]) * OUTLIER_SHARE                        # 0, 0.5, 2, 0 and 3 % of it
    moved = truth.copy()
    moved[:, :, 2] += (share * diag)[:, None]                                 # every vertex, along z
    s = score("gn", moved, truth, 0.0)
    assert s.mse == pytest.approx(np.mean((share * diag) ** 2 / 3))           # over vertices and coordinates
    assert s.mse_aligned < 1e-24 and s.outliers == 0                          # a translation: no shape error
    bent = truth.copy()
    bent[:, 0, 2] += 5 * share * diag                                         # one vertex of 25: RMS share * diag
    b = score("gn", bent, truth, 0.0)
    assert b.outliers == 2                                 # meshes 2 and 4 (2% and 3%, less a little for the fit)
    assert np.argmax(b.per_mesh_mse_aligned) == 4 and b.max_mse_aligned == max(b.per_mesh_mse_aligned)


def test_scores_are_plain_json(truth):
    rows = scores_json([score("gn", truth, truth, 1.0), score("net", truth + 0.1, truth, 2.0)])
    back = json.loads(json.dumps(rows))
    assert [r["method"] for r in back] == ["gn", "net"]
    assert set(back[0]) == set(MethodScore.__dataclass_fields__)
    assert back[1]["mse"] == pytest.approx(0.01)


def test_gn_on_a_dataset_is_exact_to_float32(tiny_dataset):
    calls = []
    scores = evaluate(tiny_dataset, ["gn", "lm-thesis"], split="val", limit=3,
                      progress=lambda m, k: calls.append((m, k)))
    gn, lm = scores
    assert (gn.method, lm.method) == ("gn", "lm-thesis") and gn.meshes == lm.meshes == 3
    assert gn.mse_aligned < 1e-10 and gn.outliers == 0    # features stored as float32: exact to their rounding
    assert len(gn.per_mesh_mse_aligned) == 3 and gn.ms_per_mesh > 0
    assert sum(k for m, k in calls if m == "gn") == 3 and sum(k for m, k in calls if m == "lm-thesis") == 3


def test_unknown_methods_empty_splits_and_a_missing_model_are_refused(tiny_dataset):
    with pytest.raises(ShapemeshError, match=r"unknown method 'best'; choose from gn, lm-thesis, net, net\+gn"):
        evaluate(tiny_dataset, ["gn", "best"])
    with pytest.raises(ShapemeshError, match="split 'val' is empty"):
        evaluate(tiny_dataset, ["gn"], limit=0)
    with pytest.raises(ShapemeshError, match="^method net needs an integration network: pass model INT.pt$"):
        evaluate(tiny_dataset, ["net"], limit=1)
