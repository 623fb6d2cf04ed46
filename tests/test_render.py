"""Figures: exact pixel sizes, atomic writes, checked inputs, shading facts.

Rendered at a low dpi: the tests are about what gets written, not its beauty,
and Agg time grows with the pixel count.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

from shapemesh import render
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.render import (
    RenderInputError, draw_mesh, face_normals, plot_losses, render_comparison,
    render_constrained, render_grid, render_mesh, render_strip, vertex_mse,
)
from tests.conftest import picture

DPI = 40


def curved(n: int = 4, a: float = 0.3) -> np.ndarray:
    V = flat_grid(n)
    V[:, 2] = a * np.sin(V[:, 0]) * np.cos(V[:, 1])
    return V


def png_shape(path) -> tuple[int, int]:
    """(height, width) in pixels of a written PNG."""
    img = imread(path)
    return img.shape[0], img.shape[1]


def only_file(folder, name):
    """The folder holds ``name`` and nothing else: no temporary left behind."""
    assert sorted(p.name for p in folder.iterdir()) == [name]


# --- pixel sizes -----------------------------------------------------------

def test_render_mesh_size_and_no_leftovers(tmp_path):
    V, F = curved(), grid_faces(4)
    out = tmp_path / "mesh.png"
    ret = render_mesh(V, F, out, title="t", size=(5, 4), dpi=DPI,
                      points=V[:2], targets=V[:2] + 0.1, planes=[("x", 0.3), ("z", 0)])
    assert ret == out
    picture(out)  # decodes, not blank
    assert png_shape(out) == (4 * DPI, 5 * DPI)
    only_file(tmp_path, "mesh.png")


def test_render_mesh_with_axes(tmp_path):
    out = tmp_path / "axes.png"
    render_mesh(curved(), grid_faces(4), out, size=(3, 3), dpi=DPI, axes=True, view=(20, 30))
    assert png_shape(out) == (3 * DPI, 3 * DPI)


def test_render_grid_sizes(tmp_path):
    F = grid_faces(4)
    Vs = np.stack([curved(a=a) for a in (0.0, 0.2, 0.4, 0.6, 0.8)])
    out = tmp_path / "grid.png"
    render_grid(Vs, F, out, titles=list("abcde"), ncols=3, size=(6, 4), dpi=DPI)
    assert png_shape(out) == (4 * DPI, 6 * DPI)
    # Default size: ncols x nrows panels, plus the title band.
    out2 = tmp_path / "grid2.png"
    render_grid(list(Vs), F, out2, ncols=3, panel=(2, 1.5), dpi=DPI, same_limits=False)
    assert png_shape(out2) == (2 * 1.5 * DPI, 3 * 2 * DPI)


def test_render_strip_rows(tmp_path):
    F = grid_faces(4)
    seq = [curved(a=a) for a in np.linspace(0, 0.5, 4)]
    out = tmp_path / "strip.png"
    render_strip(seq, F, out, titles=[f"t={t}" for t in range(4)], size=(8, 2), dpi=DPI)
    assert png_shape(out) == (2 * DPI, 8 * DPI)
    out2 = tmp_path / "rows.png"
    render_strip(None, F, out2, rows=[seq, seq[::-1]], row_labels=["features", "vertices"],
                 size=(8, 4), dpi=DPI)
    assert png_shape(out2) == (4 * DPI, 8 * DPI)
    with pytest.raises(ValueError, match="not both"):
        render_strip(seq, F, tmp_path / "x.png", rows=[seq])
    with pytest.raises(ValueError, match="row_labels"):
        render_strip(None, F, tmp_path / "x.png", rows=[seq, seq], row_labels=["one"])
    assert not (tmp_path / "x.png").exists()


def test_render_comparison_titles_carry_mse(tmp_path, monkeypatch):
    V, F = curved(), grid_faces(4)
    shifted = V + [0.1, 0.0, 0.0]
    texts = []
    real_save = render._save

    def spy(fig, path, fmt, dpi):
        texts.extend(t.get_text() for t in fig.texts)
        return real_save(fig, path, fmt, dpi)

    monkeypatch.setattr(render, "_save", spy)
    out = tmp_path / "cmp.png"
    render_comparison(V, {"net": shifted, "same": V.copy()}, F, out, size=(6, 2), dpi=DPI)
    assert png_shape(out) == (2 * DPI, 6 * DPI)
    # A shift of 0.1 in x alone: mean over coordinates of the squares = 0.01 / 3.
    assert any(t.startswith("net") and f"{0.01 / 3:.3g}" in t for t in texts)
    assert any(t.startswith("same") and "MSE 0" in t for t in texts)
    # Several examples as rows.
    out2 = tmp_path / "cmp2.png"
    render_comparison(np.stack([V, V]), {"net": np.stack([shifted, V])}, F, out2,
                      row_labels=["a", "b"], size=(4, 4), dpi=DPI)
    assert png_shape(out2) == (4 * DPI, 4 * DPI)


def test_plot_losses_sources(tmp_path):
    csv = tmp_path / "loss.csv"
    csv.write_text("epoch,train_loss,val_loss,lr\n1,1.0,1.2,0.001\n2,0.5,,0.001\n3,0.25,0.4,0.001\n")
    out = tmp_path / "a.png"
    plot_losses(csv, out, title="one", size=(4, 3), dpi=DPI)
    assert png_shape(out) == (3 * DPI, 4 * DPI)
    plot_losses({"epoch": [1, 2], "train_loss": [1.0, 0.1], "val_loss": [1.1, 0.2]},
                tmp_path / "b.png", size=(4, 3), dpi=DPI)
    ep = np.arange(1, 6)
    plot_losses({"4x4": (ep, 1 / ep, 1.2 / ep), "8x8": (ep, 2 / ep, None), "csv": csv},
                tmp_path / "c.png", size=(4, 3), dpi=DPI)
    assert all(png_shape(tmp_path / n) == (3 * DPI, 4 * DPI) for n in ("b.png", "c.png"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.png", "c.png", "loss.csv"]


def test_plot_losses_bad_input(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("step,loss\n1,2\n")
    with pytest.raises(ValueError, match="train_loss"):
        plot_losses(bad, tmp_path / "l.png")
    bad.write_text("epoch,train_loss,val_loss\n1,x,2\n")
    with pytest.raises(ValueError, match=r"bad.csv:2"):
        plot_losses(bad, tmp_path / "l.png")
    with pytest.raises(ValueError, match="shape"):
        plot_losses({"r": ([1, 2, 3], [1, 2], [1, 2, 3])}, tmp_path / "l.png")
    assert not (tmp_path / "l.png").exists()


# --- atomic writes and failures ----------------------------------------------

@pytest.mark.parametrize("V, F, match", [
    (np.zeros((25, 2)), grid_faces(4), r"nv, 3\)"),
    (flat_grid(4), grid_faces(4)[:, :2], r"\(nf, 4\)"),
    (flat_grid(4), grid_faces(4) + 30, "0..24"),
    (flat_grid(4), grid_faces(4).astype(float), "integers"),
    (np.full((25, 3), np.nan), grid_faces(4), "NaN"),
])
def test_bad_mesh_raises_and_writes_nothing(tmp_path, V, F, match):
    out = tmp_path / "bad.png"
    with pytest.raises(ValueError, match=match):
        render_mesh(V, F, out)
    with pytest.raises(ValueError, match=match):
        render_grid([V, V], F, out)
    assert list(tmp_path.iterdir()) == []


def test_bad_options_raise(tmp_path):
    V, F = curved(), grid_faces(4)
    out = tmp_path / "o.png"
    for kwargs in ({"points": np.zeros((2, 2))}, {"planes": [("w", 0.1)]},
                   {"view": (30,)}, {"size": (0, 3)}):
        with pytest.raises(RenderInputError):
            render_mesh(V, F, out, **kwargs)
    with pytest.raises(ValueError, match="png"):
        render_mesh(V, F, tmp_path / "o.jpg")
    with pytest.raises(ValueError, match="titles"):
        render_grid([V, V], F, out, titles=["only one"])
    with pytest.raises(ValueError, match="vertex count"):
        render_grid([V, V[:-1]], F, out)
    with pytest.raises(ValueError, match="shape"):
        render_comparison(V, {"net": flat_grid(5)}, F, out)
    assert list(tmp_path.iterdir()) == []


def test_input_errors_are_project_errors():
    # Caught once by the CLI as ShapemeshError, by library users as ValueError.
    assert issubclass(RenderInputError, ShapemeshError)
    assert issubclass(RenderInputError, ValueError)


def test_failed_save_keeps_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    V, F = curved(), grid_faces(4)
    out = tmp_path / "keep.png"
    render_mesh(V, F, out, size=(2, 2), dpi=DPI)
    before = out.read_bytes()

    def broken(self, fname, **kwargs):
        with open(fname, "wb") as f:     # a half-written file, then the failure
            f.write(b"\x89PNG partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(OSError, match="disk full"):
        render_mesh(V, F, out, size=(2, 2), dpi=DPI)
    assert out.read_bytes() == before
    only_file(tmp_path, "keep.png")


def test_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ShapemeshError, match="does not exist"):
        render_mesh(curved(), grid_faces(4), tmp_path / "nope" / "m.png", dpi=DPI)
    assert list(tmp_path.iterdir()) == []


# --- drawing facts -----------------------------------------------------------

def _axes3d():
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    ax.view_init(30, -60)
    return ax


def test_face_normals_of_canonical_grid_point_up():
    # Faces are counter-clockwise seen from +z on the flat start grid.
    N = face_normals(flat_grid(3), grid_faces(3).astype(np.int64))
    assert np.allclose(N, [0, 0, 1])
    # Rigid motion: normals rotate with the mesh.
    c, s = np.cos(0.7), np.sin(0.7)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    V = curved(3)
    assert np.allclose(face_normals(V @ Rx.T, grid_faces(3)), face_normals(V, grid_faces(3)) @ Rx.T)


def test_light_direction_is_unit():
    for view in [(30, -60), (90, 0), (-20, 45)]:
        assert np.isclose(np.linalg.norm(render._light_direction(*view)), 1.0)


def test_draw_mesh_shading():
    F = grid_faces(4)
    ax = _axes3d()
    coll = draw_mesh(ax, flat_grid(4), F)
    flat = coll.get_facecolor()
    assert coll in ax.collections and len(flat) == len(F)   # one colour a face
    assert np.allclose(flat, flat[0])            # a plane gets one colour
    curved_colors = draw_mesh(ax, curved(4, 0.8), F).get_facecolor()
    assert np.ptp(curved_colors[:, :3], axis=0).max() > 0.05   # curvature shows
    plain = draw_mesh(ax, curved(4, 0.8), F, shade=False, color="red", alpha=0.5).get_facecolor()
    assert np.allclose(plain, [1, 0, 0, 0.5])


def test_equal_aspect_box():
    ax = _axes3d()
    V = curved(4) * [2.0, 1.0, 1.0]
    lo, hi = V.min(axis=0), V.max(axis=0)
    render._set_box(ax, lo, hi)
    spans = np.array([np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d())])
    assert np.allclose(spans, hi - lo)
    aspect = np.asarray(ax.get_box_aspect(), float)
    assert np.allclose(aspect / aspect[0], spans / spans[0])   # one unit is one length on every axis
    # A flat mesh still gets a (thin) box, not a degenerate one.
    render._set_box(ax, flat_grid(4).min(axis=0), flat_grid(4).max(axis=0))
    assert np.ptp(ax.get_zlim3d()) > 0


def test_vertex_mse():
    V = curved(4)
    assert vertex_mse(V, V) == 0
    assert np.isclose(vertex_mse(V + [0, 0, 0.3], V), 0.03)
    batch = vertex_mse(np.stack([V, V + 1]), np.stack([V, V]))
    assert batch.shape == (2,) and np.allclose(batch, [0, 1])


def test_render_constrained_stages_side_by_side(tmp_path):
    n = 3
    V, F = flat_grid(n), grid_faces(n)
    W = V + [0.0, 0.0, 0.2]
    out = render_constrained({"input": V, "latent": W, "projected": W}, F, tmp_path / "c.png", index=[0, 15],
                             targets=W[[0, 15]], planes=[("z", 0.2)], title="t", panel=(2, 2), dpi=DPI)
    img = imread(out)
    assert img.shape[1] > 2 * img.shape[0]          # three panels in a row
    with pytest.raises(RenderInputError, match="index out of range"):
        render_constrained({"input": V}, F, tmp_path / "d.png", index=[16])
    with pytest.raises(RenderInputError, match="at least one stage"):
        render_constrained({}, F, tmp_path / "e.png", index=[0])
    assert not (tmp_path / "d.png").exists() and not (tmp_path / "e.png").exists()
