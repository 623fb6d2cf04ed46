"""constrain: constraints met exactly after projection, in the user's frame; bad input refused."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.constrain import Constraints, constrain_mesh, parse_fix_plane, parse_fix_point, parse_vertices, project
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import grid_faces, row_vertices
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.nn.checkpoint import load_model
from tests.conftest import DATA, random_rotation, smooth_grid

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_parsers():
    assert parse_fix_point("12=1.5,0,-2e-1")[0] == 12
    assert np.allclose(parse_fix_point(" 3 = .5 , -1 , 2 ")[1], [0.5, -1, 2])
    assert parse_fix_plane("Z=-0.25") == (2, -0.25)
    assert list(parse_vertices("1, 2,5")) == [1, 2, 5]
    for bad in ["12", "a=1,2,3", "1=1,2", "1=1,2,3,4"]:
        with pytest.raises(ShapemeshError, match="expected I=x,y,z"):
            parse_fix_point(bad)
    with pytest.raises(ShapemeshError, match="unknown axis 'w'"):
        parse_fix_plane("w=1")
    with pytest.raises(ShapemeshError, match="expected AXIS=VALUE"):
        parse_fix_plane("x<1")
    with pytest.raises(ShapemeshError, match="comma-separated"):
        parse_vertices("1;2")


def test_contradictions_and_ranges():
    C = Constraints()
    C.add(3, [True] * 3, [0, 0, 0], "point", "a")
    C.add([3, 4], [True, False, False], [1, 0, 0], "plane", "b")
    with pytest.raises(ShapemeshError, match="contradictory constraints: vertex 3 x"):
        C.check(25)
    C = Constraints()
    C.add(30, [True] * 3, [0, 0, 0], "point", "a")
    with pytest.raises(ShapemeshError, match="vertex 30 is out of range"):
        C.check(25)
    with pytest.raises(ShapemeshError, match="no constraints"):
        Constraints().check(25)


def test_projection_is_exact_and_a_no_op_when_already_met():
    n = 6
    V = smooth_grid(n, seed=2, amp=0.4)
    F = grid_faces(n)
    C = Constraints()
    r0 = row_vertices(n, 0)
    C.add(r0, [False, True, False], [0, V[r0, 1].mean() - 0.05, 0], "plane", "y")
    C.add(n * (n + 1) + n, [True] * 3, V[-1] + [0.05, 0.02, 0.1], "point", "p")
    P = project(V, F, C.check(len(V)))
    assert C.residual(P.V).max() == 0.0  # eliminated coordinates: exact, not approximately
    assert P.feature_rms < 1e-2
    # Constraints that already hold change nothing.
    D = Constraints()
    D.add(5, [True] * 3, V[5], "point", "q")
    Q = project(V, F, D.check(len(V)))
    assert np.abs(Q.V - V).max() < 1e-9


def user_copy(V, F, seed, scale=5.0):
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = scale * V @ random_rotation(rng).T + [30, -10, 4]
    return U, perm[F], perm


def test_constrain_in_a_user_frame(tiny_dataset, tiny_models, tmp_path):
    from shapemesh.data.store import open_dataset

    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    U, FU, perm = user_copy(V, grid_faces(4), seed=1)
    write_obj(tmp_path / "in.obj", U, FU)
    r = run("info", tmp_path / "in.obj")
    row0 = [int(x) for x in r.output.split("row 0 (input indices)")[1].split("│")[1].split()]
    c = float(U[row0, 0].mean() + 0.3)
    out, rep, png = tmp_path / "out.obj", tmp_path / "r.json", tmp_path / "p.png"
    r = run("constrain", tmp_path / "in.obj", "--model", tiny_models[1], "--fix-plane", f"x={c}", "--row", 0,
            "--fix-point", f"{row0[0]}={c},{U[row0[0], 1]},{U[row0[0], 2] + 0.2}",
            "-o", out, "--report", rep, "--png", png)
    assert r.exit_code == 0, r.output
    W = read_obj(out).V
    diag = np.linalg.norm(U.max(0) - U.min(0))
    assert np.abs(W[row0, 0] - c).max() < 1e-9 * diag          # the plane, in the user's frame
    assert np.abs(W[row0[0]] - [c, U[row0[0], 1], U[row0[0], 2] + 0.2]).max() < 1e-9 * diag
    assert [list(f) for f in read_obj(out).faces] == FU.tolist()  # numbering and faces kept
    report = json.loads(rep.read_text())
    assert report["projection"]["residual_max_over_diagonal"] < 1e-9
    assert len(report["projection"]["constraints"]) == len(row0) + 1
    assert png.stat().st_size > 1000


def test_no_project_is_the_thesis_method(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([0])[0]
    C = Constraints()
    C.add(0, [True] * 3, V[0] + [0.3, 0, 0], "point", "p")
    r = constrain_mesh(V, grid_faces(4), ae, C, project_exactly=False, keep_detail=False, weight=100)
    assert "projection" not in r.report and np.array_equal(r.V, r.V_latent)
    assert r.report["latent"]["residual_max"] > 0


def test_keep_detail_starts_from_the_input_itself(tiny_models, tiny_dataset):
    """decode(l) + V_in - decode(l0) is V_in at l0: a constraint that already holds changes nothing.

    The thesis's search (keep_detail=False) returns the autoencoder's
    reconstruction instead, which differs from the input by its error.
    """
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    U, FU, perm = user_copy(V, grid_faces(4), seed=2, scale=3.0)
    C = Constraints()
    C.add(int(perm[0]), [True] * 3, U[perm[0]], "point", "already there")
    diag = np.linalg.norm(U.max(0) - U.min(0))
    ours = constrain_mesh(U, FU, ae, C)
    assert np.abs(ours.V_latent - U).max() < 1e-5 * diag    # float32 networks
    assert np.abs(ours.V - U).max() < 1e-5 * diag
    thesis = constrain_mesh(U, FU, ae, C, keep_detail=False, project_exactly=False)
    assert np.abs(thesis.V_latent - U).max() > 1e-3 * diag


@pytest.mark.parametrize("extra, message", [
    (["--fix-plane", "x=0", "--row", 9], "--row 9 is out of range"),
    (["--fix-plane", "q=0", "--row", 0], "unknown axis 'q'"),
    (["--fix-plane", "x=0"], "exactly one of --row"),
    (["--fix-plane", "x=0", "--row", 0, "--column", 1], "exactly one of --row"),
    (["--fix-plane", "x=0", "--column", 5], "--column 5 is out of range"),
    (["--row", 0], "go with --fix-plane"),
    (["--column", 0], "go with --fix-plane"),
    (["--move-point", "25=0,0,0"], "vertex 25 is out of range"),
    (["--move-point", "1=0,0"], "--move-point '1=0,0': expected I=x,y,z"),
    (["--move-point", "1=0.1,0,0", "--fix-point", "1=0,0,0"], "contradictory constraints"),
    (["--fix-point", "99=0,0,0"], "vertex 99 is out of range"),
    (["--fix-point", "1=0,0"], "expected I=x,y,z"),
    (["--fix-point", "1=0,0,0", "--fix-point", "1=1,0,0"], "contradictory constraints"),
    ([], "no constraints"),
    (["--fix-point", "1=0,0,0", "--weight", "-1"], "--weight must be a positive number"),
    (["--fix-point", "1=0,0,0", "--smooth", "-1"], "--smooth must be a number >= 0"),
])
def test_bad_constraints(tmp_path, tiny_models, extra, message):
    write_obj(tmp_path / "in.obj", smooth_grid(4), grid_faces(4))
    r = run("constrain", tmp_path / "in.obj", "--model", tiny_models[1], "-o", tmp_path / "o.obj", *extra)
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o.obj").exists()


def test_wrong_mesh_or_model(tmp_path, tiny_models):
    r = run("constrain", DATA / "hypar.obj", "--model", tiny_models[1], "--fix-point", "0=0,0,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "8x8 grid but the model was trained on 4x4" in r.output
    # A 1 x 4 strip of quads: manifold, but no square grid.
    strip = [[j, j + 1, 6 + j, 5 + j] for j in range(4)]
    write_obj(tmp_path / "strip.obj", smooth_grid(4)[:10], strip)
    r = run("constrain", tmp_path / "strip.obj", "--model", tiny_models[1], "--fix-point", "0=0,0,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "not an n x n quad grid" in r.output
    write_obj(tmp_path / "in.obj", smooth_grid(4), grid_faces(4))
    r = run("constrain", tmp_path / "in.obj", "--model", tiny_models[0], "--fix-point", "0=0,0,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "constrain needs an autoencoder" in r.output


def test_move_point_and_column_in_the_users_numbering(tiny_dataset, tiny_models, tmp_path):
    """--move-point is relative to where the vertex is; --column C is the grid line 'info' calls column C."""
    from shapemesh.data.store import open_dataset
    from shapemesh.mesh.topology import recognise_grid

    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[1]])[0]
    U, FU, perm = user_copy(V, grid_faces(4), seed=4, scale=0.5)
    write_obj(tmp_path / "in.obj", U, FU)
    grid = recognise_grid(FU, len(U))
    col, corner = grid.column(2), int(grid.row(4)[4])
    c = float(U[col, 1].mean() - 0.05)
    out, png = tmp_path / "out.obj", tmp_path / "p.png"
    r = run("constrain", tmp_path / "in.obj", "--model", tiny_models[1], "--move-point", f"{corner}=0.02,-0.01,0.03",
            "--fix-plane", f"y={c}", "--column", 2, "-o", out, "--png", png)
    assert r.exit_code == 0, r.output
    W = read_obj(out).V
    diag = np.linalg.norm(U.max(0) - U.min(0))
    assert np.abs(W[col, 1] - c).max() < 1e-9 * diag
    assert np.abs(W[corner] - (U[corner] + [0.02, -0.01, 0.03])).max() < 1e-9 * diag
    assert png.stat().st_size > 1000


def test_latent_search_does_not_import_dynamo(tiny_models, tiny_dataset):
    """torch.optim.LBFGS imports torch._dynamo on first use (seconds per CLI call); we use scipy's."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from shapemesh.constrain import Constraints, constrain_mesh\n"
            "from shapemesh.mesh.grid import grid_faces\n"
            "from shapemesh.nn.checkpoint import load_model\n"
            "from shapemesh.data.store import open_dataset\n"
            f"ae = load_model({str(tiny_models[1])!r})\n"
            f"ds = open_dataset({str(tiny_dataset)!r}); V = ds.vertices([0])[0]\n"
            "C = Constraints(); C.add(0, [True]*3, V[0] + [0.1, 0, 0], 'point', 'p')\n"
            "constrain_mesh(V, grid_faces(4), ae, C)\n"
            "print('torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_smooth_projection_spreads_a_squeeze():
    """Corners squeezed together: without the smoothness term the corner quads take the change."""
    from shapemesh.constrain import roughness
    from shapemesh.mesh.grid import line_triples

    n = 4
    V = smooth_grid(n, seed=3, amp=0.3)
    last = (n + 1) ** 2 - 1
    C = Constraints()
    C.add(0, [True] * 3, V[0] + [0.3, 0.3, 0], "point", "a")
    C.add(last, [True] * 3, V[last] - [0.3, 0.3, 0], "point", "b")
    C.check(len(V))
    P = {s: project(V, grid_faces(n), C, smooth=s, lines=line_triples(n)) for s in (0.0, 1.0)}
    assert all(C.residual(p.V).max() == 0 for p in P.values())
    assert roughness(P[1.0].V, n) < 0.8 * roughness(P[0.0].V, n)
    assert P[1.0].feature_rms > P[0.0].feature_rms       # the price: lengths and angles kept less closely
