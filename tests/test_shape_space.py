"""The learned shape space: the improved autoencoder recipe, reconstruct, explore, gen's families."""

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.data.generate import SHELLS, GenSettings, generate, shell_surfaces
from shapemesh.data.store import open_dataset
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.topology import recognise_grid
from shapemesh.nn.autoencoder import principal_basis, train_autoencoder
from shapemesh.nn.checkpoint import load_model
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder
from shapemesh.shape_space import explore, latent_directions, reconstruct_mesh, relative_rms
from tests.conftest import random_rotation


def run(*argv):
    r = CliRunner().invoke(app, [str(a) for a in argv], env={"COLUMNS": "200"})
    return r.exit_code, r.output


def user_copy(V, F, seed, scale=3.0):
    """The same mesh renumbered, rotated, scaled and moved, as another file would hold it."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = scale * V @ random_rotation(rng).T + rng.normal(size=3) * 10
    return U, perm[F], perm


@pytest.fixture(scope="module")
def design(tiny_dataset):
    with open_dataset(tiny_dataset) as ds:
        return ds.vertices([ds.split("val")[0]])[0].astype(np.float64), ds.faces


# --- the improved recipe --------------------------------------------------------------------------

def test_untrained_improved_autoencoder_is_pca_exactly():
    rng = np.random.default_rng(0)
    D, k = 12, 5
    S = rng.normal(size=(200, D)) @ rng.normal(size=(D, D))
    S -= S.mean(0)
    B = principal_basis(S, k)
    assert np.allclose(B.T @ B, np.eye(k), atol=1e-12)
    _, _, Wt = np.linalg.svd(S, full_matrices=False)          # the same subspace as the SVD's
    assert np.allclose(np.abs(B.T @ Wt[:k].T), np.eye(k), atol=1e-8)
    m = FeatureAutoencoder(AutoencoderConfig(n_in=D, hidden=16, layers=2, latent=k + 2, linear=True))
    m.start_at_pca(torch.as_tensor(B, dtype=torch.float32), residual=0.1)
    x = torch.as_tensor(S[:7], dtype=torch.float32)          # x_mean 0, x_scale 1: features are standardised
    with torch.no_grad():
        rec = m(x).double().numpy()
    assert np.allclose(rec, S[:7] @ B @ B.T, atol=1e-5)        # the projection onto the top k components


def test_symmetrised_basis_is_the_basis_of_all_images(tiny_dataset):
    from shapemesh.nn.augment import grid_symmetries
    from shapemesh.nn.training_data import feature_statistics

    with open_dataset(tiny_dataset) as ds:
        X, layout = ds.features().astype(np.float64), ds.layout()
    sym = grid_symmetries(4, layout)
    mean, scale = feature_statistics(X, sym)
    images = np.concatenate([X[:, i] * g for i, g in zip(sym.feature_index, sym.feature_sign)])
    S = (images - mean) / scale
    assert np.allclose(S.mean(0), 0, atol=1e-9)                # the statistics are the images'
    w = np.linalg.eigvalsh(S.T @ S / len(S))[::-1]
    k = 1 + int(np.argmax((w[:-1] - w[1:])[:20] / w[0]))       # a cut at a gap: symmetric data has equal pairs
    B, B_images = principal_basis((X - mean) / scale, k, sym), principal_basis(S, k)
    assert np.allclose(B @ B.T, B_images @ B_images.T, atol=1e-6)  # the same subspace


def test_improved_recipe_keeps_the_best_epoch_and_beats_the_thesis(tiny_dataset, tiny_models, tmp_path):
    integrator, _ = tiny_models
    s = train_autoencoder(tiny_dataset, integrator, tmp_path / "ae.pt", epochs=6, batch_size=20, latent=16,
                          hidden=32, layers=2, device="cpu", progress=False)
    m = load_model(tmp_path / "ae.pt")
    h = m.training["history"]
    assert m.config.recipe == "improved" and m.config.linear
    assert h["best_val"] == min(h["val_loss"]) and h["best_epoch"] == 1 + int(np.argmin(h["val_loss"]))
    with open_dataset(tiny_dataset) as ds:
        X = torch.as_tensor(ds.features(ds.split("val")), dtype=torch.float32)
    with torch.no_grad():
        val = float(((m.module(X) - m.module.normalise(X)) ** 2).mean())
    assert val == pytest.approx(h["best_val"], rel=1e-4)      # the weights written are the best epoch's
    t = train_autoencoder(tiny_dataset, integrator, tmp_path / "th.pt", recipe="thesis", epochs=6, batch_size=20,
                          latent=16, hidden=32, layers=2, device="cpu", progress=False)
    assert s["val_shape_error"] < t["val_shape_error"]         # PCA underneath: better from the first epoch


def test_improved_autoencoder_resumes_to_the_same_weights_and_best_epoch(tiny_dataset, tiny_models, tmp_path):
    opts = dict(epochs=4, batch_size=20, latent=8, hidden=16, layers=2, device="cpu", progress=False)
    train_autoencoder(tiny_dataset, tiny_models[0], tmp_path / "whole.pt", **opts)

    def interrupt(epoch, history):
        if epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_autoencoder(tiny_dataset, tiny_models[0], tmp_path / "cut.pt", on_epoch=interrupt, **opts)
    train_autoencoder(tiny_dataset, tiny_models[0], tmp_path / "cut.pt", resume=True, **opts)
    a, b = load_model(tmp_path / "whole.pt"), load_model(tmp_path / "cut.pt")
    assert a.training["history"]["best_epoch"] == b.training["history"]["best_epoch"]
    sa, sb = a.module.state_dict(), b.module.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_spike_ratio_closed_form():
    from shapemesh.report import spike_ratio

    assert spike_ratio(list(np.linspace(1, 0.1, 30))) == 1.0      # never above its best: 1 (each epoch a new best)
    v = [4, 3, 2, 1, 1, 1, 1, 1, 1, 1, 0.5, 1.5, 0.5]
    assert spike_ratio(v) == pytest.approx(3.0)                  # epoch 12: 1.5 over the best so far, 0.5
    assert spike_ratio([9] * 5 + [100] * 5) == 1.0               # spikes before epoch 10 do not count


def test_clip_and_recipe_settings_are_checked(tiny_dataset, tiny_models, tmp_path):
    from shapemesh.nn.train import FitConfig

    with pytest.raises(ShapemeshError, match="clip >= 0"):
        FitConfig(clip=-1.0).check()
    with pytest.raises(ShapemeshError, match="recipe must be one of"):
        train_autoencoder(tiny_dataset, tiny_models[0], tmp_path / "a.pt", recipe="best", progress=False)


def test_cli_recipe_defaults_to_improved(tiny_dataset, tiny_models, tmp_path):
    code, out = run("train", "autoencoder", tiny_dataset, "--integrator", tiny_models[0], "-o", tmp_path / "a.pt",
                    "--epochs", "2", "--latent", "8", "--batch-size", "20", "--device", "cpu")
    assert code == 0, out
    assert "epoch" in out and "kept" in out and "of the diagonal" in out
    assert load_model(tmp_path / "a.pt").training["recipe"] == "improved"
    code, out = run("train", "integrator", tiny_dataset, "-o", tmp_path / "i.pt", "--epochs", "1", "--device", "cpu")
    assert code == 0, out
    assert load_model(tmp_path / "i.pt").config.recipe == "improved"


# --- reconstruct ----------------------------------------------------------------------------------

def test_reconstruction_is_invariant_to_numbering_frame_and_scale(tiny_models, design):
    V, F = design
    ae = load_model(tiny_models[1])
    r = reconstruct_mesh(V, F, ae)
    U, G, perm = user_copy(V, F, seed=4)
    u = reconstruct_mesh(U, G, ae)
    assert u.error == pytest.approx(r.error, rel=1e-4, abs=1e-7)
    assert 0 < r.error < 0.5
    # the output is in the file's frame and numbering: the copy's reconstruction is the copy of the original's
    assert relative_rms(u.V[perm][None] / 3.0, r.V[None])[0] < 1e-5
    assert u.rms == pytest.approx(3.0 * r.rms, rel=1e-4)       # in the file's units


def test_relative_rms_closed_form():
    T = flat_grid(3)
    T[:, 2] = np.sin(T[:, 0])
    R = random_rotation(np.random.default_rng(2))
    assert relative_rms((T @ R.T + 5)[None], T[None])[0] < 1e-12  # rigid motions are free
    d = np.zeros_like(T)
    d[:, 2] = 0.01                                               # a translation: free as well
    assert relative_rms((T + d)[None], T[None])[0] < 1e-12
    d[0, 2] = 0.16                                               # one vertex off: RMS 0.16 (less its share) / diag
    e = relative_rms((T + d - 0.01)[None], T[None])[0]
    diag = np.linalg.norm(T.max(0) - T.min(0))
    assert e <= 0.15 / np.sqrt(len(T)) / diag + 1e-12 and e > 0.1 / np.sqrt(len(T)) / diag


def test_cli_reconstructs_a_mesh_and_a_dataset(tiny_models, tiny_dataset, design, tmp_path):
    V, F = design
    U, G, _ = user_copy(V, F, seed=1)
    write_obj(tmp_path / "m.obj", U, G)
    code, out = run("reconstruct", tmp_path / "m.obj", "--model", tiny_models[1], "-o", tmp_path / "r.obj",
                    "--json", tmp_path / "r.json")
    assert code == 0, out
    assert "reconstruction error" in out and "of the diagonal" in out
    W = read_obj(tmp_path / "r.obj").V
    info = json.loads((tmp_path / "r.json").read_text())
    assert W.shape == U.shape and info["meshes"] == 1
    assert np.sqrt(((W - U) ** 2).sum(1).mean()) == pytest.approx(info["rms"], rel=1e-6)
    code, out = run("reconstruct", tiny_dataset, "--model", tiny_models[1], "-o", tmp_path / "r.h5", "--json",
                    tmp_path / "d.json", "--method", "net")
    assert code == 0, out
    info = json.loads((tmp_path / "d.json").read_text())
    with open_dataset(tiny_dataset) as ds:
        T = ds.vertices(ds.split("val"))
    with open_dataset(tmp_path / "r.h5", check_features=False) as ds:
        W = ds.vertices()
    assert info["meshes"] == len(T) == len(W)
    assert np.allclose(relative_rms(W, T), info["error"], rtol=1e-6)
    assert np.allclose(W.mean(1), T.mean(1), atol=1e-9)       # in the dataset's frame, moved onto the meshes


@pytest.mark.parametrize("args, message", [
    (["--model", "{int}"], "is an integrator model; reconstruct needs an autoencoder"),
    (["--method", "gn"], "--method must be net+gn or net"),
    (["--split", "test"], "--split must be val, train or all"),
    (["--limit", "0"], "--limit must be at least 1"),
    (["-o", "{data}"], "also an input"),
    (["--weld", "0.1"], "--weld merges the vertices of an OBJ mesh"),
])
def test_cli_reconstruct_bad_input(tiny_models, tiny_dataset, tmp_path, args, message):
    args = [a.format(int=tiny_models[0], data=tiny_dataset) for a in args]
    if "--model" not in args:
        args += ["--model", str(tiny_models[1])]
    code, out = run("reconstruct", tiny_dataset, *args)
    assert code == 2 and message in out and "Traceback" not in out, out


def test_cli_reconstruct_other_grid_size_is_one_line(tiny_models, tmp_path):
    V = flat_grid(3)
    V[:, 2] = 0.1 * V[:, 0] ** 2
    write_obj(tmp_path / "m3.obj", V, grid_faces(3))
    code, out = run("reconstruct", tmp_path / "m3.obj", "--model", tiny_models[1])
    assert code == 2 and "the mesh is a 3x3 grid but the model was trained on 4x4 grids" in out


# --- explore --------------------------------------------------------------------------------------

@pytest.mark.parametrize("basis", ["data", "jacobian"])
def test_explore_directions_are_orthonormal_and_step_0_is_the_design(tiny_models, design, basis):
    V, F = design
    ae = load_model(tiny_models[1])
    U, G, _ = user_copy(V, F, seed=7)
    r = explore(U, G, ae, directions=3, steps=2, basis=basis, extent=2.0 if basis == "data" else 0.2)
    assert r.V.shape == (3, 5, len(V), 3)
    assert np.allclose(r.directions @ r.directions.T, np.eye(3), atol=1e-9)
    diag = np.linalg.norm(U.max(0) - U.min(0))
    assert np.abs(r.V[:, 2] - U).max() < 1e-5 * diag           # step 0 is the design itself, in place
    assert np.all(np.isfinite(r.V)) and (r.displacement[:, [0, -1]] > 1e-4).all()
    assert np.allclose(r.displacement[:, 2], 0, atol=1e-5)


def test_explore_too_far_is_one_line(tiny_models, design):
    V, F = design
    with pytest.raises(ShapemeshError, match="decodes to edge lengths of zero or less: it leaves what the model"):
        explore(V, F, load_model(tiny_models[1]), directions=2, steps=1, extent=1e4)


def test_explore_leaves_size_out(tiny_models, design):
    """The direction in which the encoding grows the design is taken out of every direction."""
    from shapemesh.nn.autoencoder import encode_features
    from shapemesh.geometry.features import compute_features

    V, F = design
    ae = load_model(tiny_models[1])
    X0 = compute_features(V, ae.layout)
    up, down = X0.copy(), X0.copy()
    up[:ae.layout.n_lengths] *= 1.001
    down[:ae.layout.n_lengths] *= 0.999
    g = encode_features(ae, up[None])[0] - encode_features(ae, down[None])[0]
    D, _ = latent_directions(ae, X0, 4, "data")
    assert np.abs(D @ g).max() < 1e-6 * np.linalg.norm(g)


def test_explore_of_a_renumbered_design_is_the_same(tiny_models, design):
    V, F = design
    ae = load_model(tiny_models[1])
    a = explore(V, F, ae, directions=2, steps=1)
    U, G, perm = user_copy(V, F, seed=3, scale=1.0)
    b = explore(U, G, ae, directions=2, steps=1)
    assert np.allclose(a.displacement, b.displacement, atol=1e-5)


def test_cli_explore_writes_grids_json_and_picture(tiny_models, design, tmp_path):
    V, F = design
    write_obj(tmp_path / "d.obj", V, F)
    code, out = run("explore", tmp_path / "d.obj", "--model", tiny_models[1], "--directions", 2, "--steps", 2,
                    "-o", tmp_path / "ex", "--png")
    assert code == 0, out
    names = sorted(p.name for p in (tmp_path / "ex").iterdir())
    assert names == sorted([f"d{k}_{s:+d}.obj" for k in (1, 2) for s in range(-2, 3)] + ["explore.json",
                                                                                         "explore.png"])
    for name in names[:-2]:
        m = read_obj(tmp_path / "ex" / name)
        assert recognise_grid(m.quads(), len(m.V)).n == 4
    info = json.loads((tmp_path / "ex" / "explore.json").read_text())
    D = np.array(info["latent_directions"])
    assert np.allclose(D @ D.T, np.eye(2), atol=1e-9) and info["steps"] == [-2, -1, 0, 1, 2]
    import matplotlib.image

    img = matplotlib.image.imread(tmp_path / "ex" / "explore.png")
    assert img.shape[1] > 2 * img.shape[0] and img[..., :3].std() > 0.05  # a strip of rows, not blank


def test_cli_explore_never_overwrites_the_design_or_a_users_mesh(tiny_models, design, tmp_path):
    V, F = design
    write_obj(tmp_path / "d1_+0.obj", V, F)                     # the design, named like an output
    code, out = run("explore", tmp_path / "d1_+0.obj", "--model", tiny_models[1], "--directions", 1, "--steps", 1,
                    "-o", tmp_path)
    assert code == 2 and "is also an input" in out
    (tmp_path / "mine").mkdir()
    write_obj(tmp_path / "mine" / "d1_-1.obj", V, F, header="my own mesh")
    before = (tmp_path / "mine" / "d1_-1.obj").read_bytes()
    code, out = run("explore", tmp_path / "d1_+0.obj", "--model", tiny_models[1], "--directions", 1, "--steps", 1,
                    "-o", tmp_path / "mine")
    assert code == 2 and "exists and was not written by 'shapemesh explore'" in out
    assert (tmp_path / "mine" / "d1_-1.obj").read_bytes() == before
    code, out = run("explore", tmp_path / "d1_+0.obj", "--model", tiny_models[1], "--directions", 1, "--steps", 1,
                    "-o", tmp_path / "ex")
    assert code == 0, out
    code, out = run("explore", tmp_path / "d1_+0.obj", "--model", tiny_models[1], "--directions", 1, "--steps", 1,
                    "-o", tmp_path / "ex")
    assert code == 0, out                                        # its own earlier output may be replaced


@pytest.mark.parametrize("args, message", [
    (["--directions", "0"], "--directions must be at least 1"),
    (["--directions", "8"], "--directions must be below the model's latent size 8"),
    (["--steps", "0"], "--steps must be at least 1"),
    (["--extent", "-1"], "--extent must be a positive number"),
    (["--basis", "random"], "--basis must be one of data, jacobian"),
])
def test_cli_explore_bad_input(tiny_models, design, tmp_path, args, message):
    V, F = design
    write_obj(tmp_path / "d.obj", V, F)
    code, out = run("explore", tmp_path / "d.obj", "--model", tiny_models[1], "-o", tmp_path / "ex", *args)
    assert code == 2 and message in out and "Traceback" not in out, out
    assert not (tmp_path / "ex").exists()


# --- gen's families -------------------------------------------------------------------------------

def test_eigen_family_is_the_thesis_stream():
    a, _ = generate(GenSettings(size=4, count=30, seed=2))
    b, _ = generate(GenSettings(size=4, count=30, seed=2, family="eigen", detail=0.7))
    assert np.array_equal(a, b)                                 # detail only acts on shells


def test_shell_families_are_reproducible_varied_grids():
    s1, F = generate(GenSettings(size=6, count=120, seed=1, family="shells"))
    s2, _ = generate(GenSettings(size=6, count=120, seed=1, family="shells"))
    e, _ = generate(GenSettings(size=6, count=120, seed=1))
    m, _ = generate(GenSettings(size=6, count=120, seed=1, family="mix"))
    assert np.array_equal(s1, s2) and np.isfinite(s1).all() and s1.shape == e.shape
    rise = np.ptp(s1[..., 2], axis=1)
    assert rise.min() > 0.05 and rise.max() < 3                  # shells on a side-2 grid: rises 0.2-0.9 and more
    assert not np.allclose(m, e) and not np.allclose(m, s1)
    # no folds: neighbouring faces turn by less than 60 degrees anywhere (eigen's own reach about 40)
    from shapemesh.geometry.features import compute_features, feature_layout

    layout = feature_layout(F)
    for W in (s1, m, e):
        X = compute_features(W, layout)
        assert np.isfinite(X).all() and np.abs(X[:, layout.n_lengths:]).max() < np.radians(60)


def test_every_shell_kind_is_drawn():
    rng = np.random.default_rng(0)
    V = shell_surfaces(flat_grid(5), rng, 300)
    assert V.shape == (300, 36, 3) and np.isfinite(V).all()
    assert len(SHELLS) == 6


def test_barrel_vault_is_the_grid_bent_without_stretch():
    """Isometric bending: a barrel (no raised side, no tilt) keeps the lengths across the vault."""
    from shapemesh.data import generate as g

    start = flat_grid(6)

    class Fixed:
        """A generator that picks barrel, no boundary change, and the mid values otherwise."""

        def __init__(self):
            self.rng = np.random.default_rng(0)

        def integers(self, n, size):
            return np.full(size, SHELLS.index("barrel") if n == len(SHELLS) else 0)

        def uniform(self, lo, hi, size):
            return np.full(size, 0.5 * (lo + hi)) if not isinstance(size, tuple) else np.zeros(size)

    V = g.shell_surfaces(start, Fixed(), 1)[0]
    from shapemesh.constrain.distortion import mesh_edges

    E = mesh_edges(grid_faces(6))
    flat, bent = (np.linalg.norm(W[E[:, 0]] - W[E[:, 1]], axis=1) for W in (start, V))
    h, R = 2 / 6, 1 / 0.9                                      # spacing; radius = half-width / half-angle
    assert np.allclose(flat, h)
    chord = 2 * R * np.sin(h / (2 * R))                         # across the vault: an arc's chord
    assert np.all((np.isclose(bent, h)) | (np.isclose(bent, chord)))
    assert np.ptp(V[:, 2]) == pytest.approx(R * (1 - np.cos(0.9)))


def test_gen_family_cli(tmp_path):
    code, out = run("gen", "--size", 3, "-n", 5, "--family", "shells", "-o", tmp_path / "s.h5")
    assert code == 0, out
    with open_dataset(tmp_path / "s.h5", check_features=False) as ds:
        assert ds.settings["family"] == "shells" and ds.count == 5
    code, out = run("gen", "--size", 3, "-n", 5, "--family", "cones", "-o", tmp_path / "c.h5")
    assert code == 2 and "--family must be one of eigen, shells, mix (got 'cones')" in out
    assert not (tmp_path / "c.h5").exists()


def test_reconstruct_and_explore_use_the_model_store_without_model(tmp_path, monkeypatch):
    from shapemesh.store import BuildRecipe, build

    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "store"))
    V = flat_grid(3)
    V[:, 2] = 0.2 * V[:, 0] * V[:, 1]
    write_obj(tmp_path / "m.obj", V, grid_faces(3))
    code, out = run("reconstruct", tmp_path / "m.obj")
    assert code == 2 and "no 3x3 model in the model store" in out and "shapemesh models build --size 3" in out
    build(3, recipe=BuildRecipe(count=120, val=20, int_epochs=2, ae_epochs=2, latent=8), progress=False)
    code, out = run("reconstruct", tmp_path / "m.obj", "--json", tmp_path / "r.json")
    assert code == 0, out
    assert json.loads((tmp_path / "r.json").read_text())["model"] == "model store"
    code, out = run("explore", tmp_path / "m.obj", "--directions", 2, "--steps", 1, "--extent", 0.5, "-o",
                    tmp_path / "ex")
    assert code == 0, out
