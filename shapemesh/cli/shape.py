"""Commands that make new shapes: interp (and constrain)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, command, say, weld_for
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import grid_shape, size_label


def load_any_model(path: Path | None, device: str):
    """An integrator or an autoencoder model file, or None."""
    if path is None:
        return None
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.device import resolve_device

    return load_model(path, resolve_device(device))


def default_model(size, device: str):
    """The model store's autoencoder for grids of ``size`` (a one-line error if there is none)."""
    from shapemesh.store import default_autoencoder

    return load_any_model(default_autoencoder(size), device)


def _refuse_overwriting_inputs(out: Path, names: list[str], command: str, *inputs) -> None:
    """interp and explore write many files into OUT: none may be an input (``interp st/step_000.obj ... -o st``),
    nor a mesh that an earlier run of the same command did not write (a user's own step_001.obj), and OUT must be
    writable. Every OBJ they write starts with ``# shapemesh COMMAND ``."""
    from shapemesh.fileio import check_writable

    if not out.is_dir():
        return
    check_writable(out / names[-1])
    header = f"# shapemesh {command} ".encode()
    given = {Path(i).resolve(): i for i in inputs if i is not None and Path(i).exists()}
    for name in names:
        target = (out / name).resolve()
        if target in given:
            raise ShapemeshError(f"output {out / name} is also an input ({given[target]}): choose another -o folder")
        if name.endswith(".obj") and target.is_file():
            with open(target, "rb") as f:
                ours = f.read(len(header)) == header
            if not ours:
                raise ShapemeshError(f"output {out / name} exists and was not written by 'shapemesh {command}': "
                                     "choose another -o folder")


@command(app)
def interp(
    a: Path = typer.Argument(..., help="First mesh (.obj, an n x n grid in any numbering and frame)."),
    b: Path = typer.Argument(..., help="Last mesh (.obj, the same grid size)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder for step_000.obj, step_001.obj, ... and "
                             "interp.json."),
    model: Path = typer.Option(None, "--model", help="Integration network or autoencoder (.pt) \\[default: the "
                               "model store's for the grid size, when --method net or --space latent needs one]."),
    steps: int = typer.Option(8, "--steps", help="Meshes from A to B inclusive (at least 2)."),
    space: str = typer.Option("features", "--space", help="features (lengths and angles) or latent (autoencoder)."),
    method: str = typer.Option("gn", "--method", help="Integration of each step: gn (Gauss-Newton, each step "
                               "from the previous one, so the path cannot jump; needs no model), net (the "
                               "integration network alone) or net+gn (here the same as gn)."),
    match: str = typer.Option("auto", "--match", help="How B's vertices correspond to A's: auto (the grid "
                              "symmetry whose lengths and angles are closest to A's: files may number their "
                              "vertices differently) or none (vertex i of B is vertex i of A)."),
    png: bool = typer.Option(False, "--png", help="Also write OUT/strip.png: ours above a vertex-space blend."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Interpolate from A to B in feature space (or latent space); step 0 is A, the last step B, in A's numbering.

    Writes OUT/step_000.obj ... and OUT/interp.json (parameters, the match of B to A, time per step, each
    step's length deviation from the straight line between A's and B's lengths, the path's worst step over its
    median step, and the same for a vertex blend).
    """
    import json
    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.interp import interpolate, jump_ratio, length_deviation
    from shapemesh.mesh.obj import write_obj

    if steps < 2:
        raise ShapemeshError(f"--steps must be at least 2 (A and B themselves), got {steps}")
    if out.exists() and not out.is_dir():
        raise ShapemeshError(f"-o {out} exists and is not a folder")
    _refuse_overwriting_inputs(out, [f"step_{k:03d}.obj" for k in range(steps)] + (["strip.png"] if png else [])
                               + ["interp.json"], "interp", a, b, model)
    ma, FA = load_quad_mesh(a, weld_for(a, weld))
    mb, FB = load_quad_mesh(b, weld_for(b, weld))
    if method == "net+gn" and model is None:
        method = "gn"  # the same here (continuation), and it needs no model
    net = load_any_model(model, device)
    if net is None and (space == "latent" or method != "gn"):  # the model store's, for A's grid size
        from shapemesh.mesh.topology import recognise_grid
        from shapemesh.store import default_autoencoder, default_integrator

        n = recognise_grid(FA, len(ma.V), ma.V).size
        net = load_any_model(default_autoencoder(n) if space == "latent" else default_integrator(n), device)
    r = interpolate(ma.V, FA, mb.V, FB, steps=steps, space=space, method=method, model=net, match=match)
    out.mkdir(parents=True, exist_ok=True)
    for k, V in enumerate(r.V):
        write_obj(out / f"step_{k:03d}.obj", V, FA, header=f"shapemesh interp t={r.t[k]:.6g} ({space}, {method})")
    dev = length_deviation(r.V, FA, r.t)
    jumps = {"ours": jump_ratio(r.V) if steps > 2 else 1.0,
             "vertex_blend": jump_ratio(r.V_vertex) if steps > 2 else 1.0}
    summary = {"a": str(a), "b": str(b), "space": space, "method": method, "steps": steps, "t": r.t.tolist(),
               "match": r.match, "b_index": r.b_index.tolist(), "jump_ratio": jumps,
               "seconds": r.seconds, "ms_per_step": 1e3 * r.seconds / steps,
               "length_deviation": dev.tolist(),
               "vertex_blend_length_deviation": length_deviation(r.V_vertex, FA, r.t).tolist(),
               "residual": None if r.residual is None else np.asarray(r.residual, float).tolist()}
    from shapemesh.fileio import atomic_path

    with atomic_path(out / "interp.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
    if png:
        from shapemesh.render import render_strip

        render_strip(None, FA, out / "strip.png", rows=[r.V, r.V_vertex],
                     row_labels=[f"{space} ({method})", "vertex blend (thesis)"],
                     titles=[f"t = {x:.2f}" for x in r.t])
    say(f"wrote {steps} steps to {out}/ in {r.seconds:.2f} s ({1e3 * r.seconds / steps:.1f} ms per step); "
        f"max length deviation from the straight line {dev.max():.2e} of the mean length; worst step "
        f"{jumps['ours']:.2f} x the median (vertex blend {jumps['vertex_blend']:.2f})"
        + (f"; {out / 'strip.png'}" if png else ""))


@command(app)
def constrain(
    src: Path = typer.Argument(..., help="The mesh to constrain (.obj, an n x n grid in any numbering and frame)."),
    fix_point: list[str] = typer.Option(None, "--fix-point", help="I=x,y,z: vertex I (0-based, the OBJ's) to "
                                        "the point (x, y, z) in the OBJ's coordinates. Repeatable."),
    move_point: list[str] = typer.Option(None, "--move-point", help="I=dx,dy,dz: vertex I to where it is now "
                                         "plus (dx, dy, dz), in the OBJ's coordinates. Repeatable."),
    fix_plane: list[str] = typer.Option(None, "--fix-plane", help="A plane and the vertices to put on it: "
                                        "AXIS=VALUE (e.g. x=0.3) or A,B,C=D (the plane A x + B y + C z = D), "
                                        "then :row=R, :column=C or :vertices=I,J,... (e.g. x=0:row=0), or one "
                                        "--fix-plane with --row/--column/--vertices. Repeatable."),
    row: int = typer.Option(None, "--row", help="Grid row for a --fix-plane without its own selection (rows "
                            "as 'shapemesh info' numbers them)."),
    column: int = typer.Option(None, "--column", help="Grid column for a --fix-plane without its own selection."),
    vertices: str = typer.Option(None, "--vertices", help="I,J,...: vertices (the OBJ's indices) for a "
                                 "--fix-plane without its own selection."),
    method: str = typer.Option("auto", "--method", help="How the shape changes: 'project' (keep the input's "
                               "lengths and angles, change smoothly, meet the constraints exactly; needs no "
                               "model), 'latent' (the thesis's latent-space search with an autoencoder, then "
                               "the same exact projection), or 'auto': project, and where that distorts and a "
                               "model is at hand, latent too, keeping the less stretched (measured best, "
                               "docs/results.md)."),
    model: Path = typer.Option(None, "--model", help="Autoencoder for --method latent and auto \\[default: the "
                               "model store's for the mesh's grid size, 'shapemesh models list']."),
    motion: str = typer.Option("rigid", "--motion", help="What the mesh may do for free: 'rigid' (rotate and "
                               "move: constraints a rigid motion can meet are met by one), 'translation' (move "
                               "only) or 'none'."),
    allow_scale: bool = typer.Option(False, "--allow-scale", help="Also a free uniform scale; distortion is then "
                                     "measured against the scaled input."),
    max_stretch: float = typer.Option(1.25, "--max-stretch", help="An edge longer or shorter than the input's by "
                                      "more than this factor makes the result 'distorted': the output is still "
                                      "written, and the command exits with code 3."),
    weight: float = typer.Option(1e4, "--weight", help="--method latent: the thesis's w, the constraints' "
                                 "weight in the latent search."),
    smooth: float = typer.Option(1.0, "--smooth", help="Projection: weight of a smooth change (second "
                                 "differences along grid lines) against the lengths and angles; 0: those only."),
    no_detail: bool = typer.Option(False, "--no-detail", help="--method latent: search the decoded shapes "
                                   "themselves, as the thesis does (the result is the autoencoder's version of "
                                   "the mesh)."),
    no_project: bool = typer.Option(False, "--no-project", help="--method latent: stop after the latent search "
                                    "(the thesis's method): constraints met only approximately."),
    out: Path = typer.Option(None, "-o", "--out", help="Output OBJ \\[default: IN.constrained.obj]."),
    report: Path = typer.Option(None, "--report", help="Write a JSON report: residuals, distortion, the rigid "
                                "motion taken, times."),
    png: Path = typer.Option(None, "--png", help="Write a picture of the stages: targets green, achieved "
                             "positions red."),
    device: str = typer.Option("cpu", "--device", help="auto, cpu or cuda (--method latent)."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Fix vertices to points and rows to planes, keeping the shape; constraints met exactly.

    Exit codes: 0 met within --max-stretch; 3 met only by distorting beyond it (the output and report are
    written); 2 bad input.
    """
    import json

    from shapemesh.cli.common import check_output
    from shapemesh.constrain import METHODS, MOTIONS, build_constraints, constrain_mesh
    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.fileio import atomic_path
    from shapemesh.mesh.obj import write_obj
    from shapemesh.mesh.topology import recognise_grid

    if method not in METHODS:
        raise ShapemeshError(f"--method must be one of {', '.join(METHODS)} (got {method!r})")
    if motion not in MOTIONS:
        raise ShapemeshError(f"--motion must be one of {', '.join(MOTIONS)} (got {motion!r})")
    for flag, value, ok in (("--weight", weight, weight > 0), ("--smooth", smooth, smooth >= 0),
                            ("--max-stretch", max_stretch, max_stretch >= 1)):
        if not (ok and np.isfinite(value)):
            what = {"--weight": "a positive number", "--smooth": "a number >= 0", "--max-stretch": "a number >= 1"}
            raise ShapemeshError(f"{flag} must be {what[flag]} (got {value})")
    if method != "latent" and (no_detail or no_project):
        raise ShapemeshError("--no-detail and --no-project go with --method latent")
    if method == "project" and model is not None:
        raise ShapemeshError("--model goes with --method latent or auto; --method project uses no model")
    out = out or src.with_name(src.stem + ".constrained.obj")
    check_output(out, src, force_suffix=(".obj",))
    if report:
        check_output(report, src, force_suffix=(".json",))
    if png:
        check_output(png, src, force_suffix=(".png",))
    mesh, F = load_quad_mesh(src, weld_for(src, weld))
    grid = recognise_grid(F, len(mesh.V), mesh.V)
    C = build_constraints(mesh.V, grid, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                          column=column, vertices=vertices)
    autoencoder = autoencoder_for(model, method, grid.size, device)
    r = constrain_mesh(mesh.V, F, autoencoder, C, method=method, weight=weight, smooth=smooth,
                       project_exactly=not no_project, keep_detail=not no_detail, motion=motion,
                       allow_scale=allow_scale, max_stretch=max_stretch)
    if not np.isfinite(r.V).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: the targets are too far "
                             "from the mesh for the model; move them closer")
    if model is not None or r.report["method"] == "latent":
        r.report["model"] = str(model) if model is not None else "model store"
    write_obj(out, r.V, F, header=f"shapemesh constrain {src.name} ({r.status})")
    if report:
        with atomic_path(report) as tmp:
            tmp.write_text(json.dumps(r.report, indent=2) + "\n")
    if png:
        from shapemesh.render import render_constrained

        index, targets = C.points
        stages = {"input": mesh.V}
        if r.V_latent is not None:
            stages["latent search"] = r.V_latent
        if r.V_latent is None or not no_project:
            stages[f"result ({r.status})"] = r.V
        render_constrained(stages, F, png, index=C.index, targets=targets if len(targets) else None,
                           points_index=index, planes=[_drawn_plane(n, d) for n, d in C.planes] or None,
                           title=f"{src.name}: constrained")
    say(summary_line(out, r) + (f"; {report}" if report else "") + (f"; {png}" if png else "")
        + ("" if len(C) else " (no constraints given: the output is the input)"))
    verdict = r.verdict()
    if r.status == "distorted":
        from shapemesh.constrain import Distorted

        raise Distorted(verdict)


def _autoencoder(model: Path | None, n, device: str, needed_by: str):
    """``--model`` (or the store's for grids of size ``n``), checked to be an autoencoder for that size
    (or its transpose: an M x N model reads an N x M mesh with rows and columns exchanged)."""
    net = load_any_model(model, device) if model is not None else default_model(n, device)
    if net.kind != "autoencoder":
        raise ShapemeshError(f"{model} is an {net.kind} model; {needed_by} needs an autoencoder "
                             "(shapemesh train autoencoder DATA.h5 --integrator INT.pt -o AE.pt)")
    if grid_shape(net.size) not in (grid_shape(n), grid_shape(n)[::-1]):
        raise ShapemeshError(f"the mesh is a {size_label(n)} grid but the model was trained on "
                             f"{size_label(net.size)} grids")
    return net


def autoencoder_for(model: Path | None, method: str, n, device: str):
    """What ``constrain_mesh`` takes as its model: a loaded autoencoder, or a loader called only when needed.

    ``--method latent`` (or a ``--model`` given) loads and checks it now, before any work; ``auto`` without
    ``--model`` loads the store's only if the projection distorts, and does without when the store has none.
    """
    def load():
        if model is None and method == "auto":
            from shapemesh.store import find_entry

            if find_entry(n) is None:
                return None  # auto without a model: the projection alone
        return _autoencoder(model, n, device, f"--method {method}")

    return load() if method == "latent" or model is not None else load


def _drawn_plane(normal: np.ndarray, offset: float):
    """A plane as the renderer takes it: ('x', value) for an axis plane, else (normal, offset)."""
    k = np.flatnonzero(np.abs(normal) == 1.0)
    return ("xyz"[k[0]], offset * normal[k[0]]) if len(k) else (tuple(normal), offset)


def summary_line(out: Path, r) -> str:
    """The one line ``constrain`` prints: what was met, how the shape fared, the rigid motion taken."""
    d, m = r.report["distortion"], r.report["rigid_motion"]
    moved = f"translation {np.linalg.norm(m['translation']):.3g}, rotation {m['rotation_degrees']:.1f} deg"
    return (f"wrote {out}: {r.status} ({r.report['method']}); residual "
            f"{r.report['residual_max_over_diagonal']:.1e} of the diagonal; edge ratios "
            f"{d['edge_ratio_min']:.3f}..{d['edge_ratio_max']:.3f}, dihedral change up to "
            f"{d['dihedral_change_max_degrees']:.1f} deg, bending energy {d['bending_energy_before']:.3g} -> "
            f"{d['bending_energy_after']:.3g}; rigid motion: {moved}; {r.report['seconds']:.2f} s")


@command(app)
def reconstruct(
    src: Path = typer.Argument(..., help="A featurized dataset (.h5) or a grid mesh (.obj, any numbering and "
                               "frame)."),
    model: Path = typer.Option(None, "--model", help="Autoencoder (.pt) \\[default: the model store's for the "
                               "grid size]."),
    out: Path = typer.Option(None, "-o", "--out", help="Write the reconstructions: .obj for a mesh (its frame and "
                             "numbering), .h5 for a dataset (its frame and numbering, with the error per mesh) "
                             "\\[default: print the errors only]."),
    split: str = typer.Option("val", "--split", help="Dataset meshes to reconstruct: val, train or all."),
    limit: int = typer.Option(None, "--limit", help="Only the first LIMIT meshes of --split."),
    method: str = typer.Option("net+gn", "--method", help="Integration of the decoded features: net+gn (the "
                               "mesh whose lengths and angles are closest to them) or net (the network alone)."),
    json_path: Path = typer.Option(None, "--json", help="Write the per-mesh errors and the summary as JSON."),
    workers: int = typer.Option(1, "--workers", help="Processes for Gauss-Newton."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Send meshes through the learned shape space (encode, decode, integrate) and say how far they come back.

    The error is the RMS vertex distance after the best rigid alignment, over the bounding-box diagonal: how far
    a mesh lies from what the model can represent (under 0.5% is close).
    """
    import json

    from shapemesh.cli.common import check_output
    from shapemesh.fileio import atomic_path
    from shapemesh.shape_space import reconstruct_dataset, reconstruct_mesh

    if method not in ("net+gn", "net"):
        raise ShapemeshError(f"--method must be net+gn or net (got {method!r})")
    if limit is not None and limit < 1:
        raise ShapemeshError(f"--limit must be at least 1 (got {limit})")
    if workers < 1:
        raise ShapemeshError(f"--workers must be at least 1 (got {workers})")
    is_obj = src.suffix.lower() == ".obj"
    weld = weld_for(src, weld)
    if out is not None:
        check_output(out, src, *([model] if model else []), force_suffix=(".obj",) if is_obj else (".h5", ".hdf5"))
    if json_path is not None:
        check_output(json_path, src, force_suffix=(".json",))
    if is_obj:
        from shapemesh.data.featurize import load_quad_mesh
        from shapemesh.mesh.obj import write_obj
        from shapemesh.mesh.topology import recognise_grid

        mesh, F = load_quad_mesh(src, weld)
        net = _autoencoder(model, recognise_grid(F, len(mesh.V)).size, device, "reconstruct")
        r = reconstruct_mesh(mesh.V, F, net, method=method)
        summary = {"source": str(src), "model": str(model or "model store"), "method": method, "meshes": 1,
                   "error": [r.error], "mean_error": r.error, "rms": r.rms, "max_distance": r.max_distance}
        if out is not None:
            write_obj(out, r.V, F, header=f"shapemesh reconstruct {src.name}: error {100 * r.error:.3f}% of the "
                      "diagonal")
        line = (f"{src.name}: reconstruction error {100 * r.error:.2f}% of the diagonal (RMS {r.rms:.3g}, largest "
                f"vertex distance {r.max_distance:.3g}, in the file's units)")
    else:
        from shapemesh.cli.common import progress_bar
        from shapemesh.data.store import open_dataset, write_meshes
        from shapemesh.nn.checkpoint import check_layout

        if split not in ("val", "train", "all"):
            raise ShapemeshError(f"--split must be val, train or all (got {split!r})")
        with open_dataset(src) as ds:
            idx = ds.split(split)[:limit]
            if len(idx) == 0:
                raise ShapemeshError(f"split {split!r} of {src} holds no meshes")
            V, X, F, size = ds.vertices(idx), ds.features(idx), ds.faces, ds.size
            layout = ds.layout()
        net = _autoencoder(model, size, device, "reconstruct")
        check_layout(net, layout, size, source=str(src))
        with progress_bar(len(idx), f"reconstruct ({method})") as advance:
            W, err = reconstruct_dataset(V, X, net, method=method, workers=workers,
                                         progress=advance)
        if out is not None:
            write_meshes(out, W, F, size=size, settings={"reconstructed_from": str(src), "split": split,
                                                        "method": method, "model": str(model or "model store")},
                         extra={"source_index": idx, "error": err})
        summary = {"source": str(src), "model": str(model or "model store"), "method": method, "split": split,
                   "meshes": len(idx), "source_index": idx.tolist(), "error": err.tolist(),
                   "mean_error": float(err.mean()), "median_error": float(np.median(err)),
                   "max_error": float(err.max()), "over_0.5%": int((err > 0.005).sum()),
                   "over_1%": int((err > 0.01).sum())}
        line = (f"{len(idx)} meshes of {src.name} ({split}): reconstruction error mean {100 * err.mean():.2f}%, "
                f"median {100 * np.median(err):.2f}%, max {100 * err.max():.2f}% of the diagonal; "
                f"{summary['over_0.5%']} over 0.5%")
    if json_path is not None:
        with atomic_path(json_path) as tmp:
            tmp.write_text(json.dumps(summary, indent=2) + "\n")
    say(line + (f"; wrote {out}" if out else "") + (f"; {json_path}" if json_path else ""))


@command(app)
def explore(
    src: Path = typer.Argument(..., help="The design (.obj, an n x n grid in any numbering and frame)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder: dK_+S.obj for direction K (1 first) and "
                             "step S, and explore.json."),
    model: Path = typer.Option(None, "--model", help="Autoencoder (.pt) \\[default: the model store's for the "
                               "grid size]."),
    directions: int = typer.Option(4, "--directions", help="How many main directions of the shape space to walk."),
    steps: int = typer.Option(3, "--steps", help="Steps each way along each direction (2 x STEPS + 1 meshes, the "
                              "design in the middle)."),
    extent: float = typer.Option(2.0, "--extent", help="The last step, in standard deviations of the training "
                                 "data along the direction ('data' basis) or in units of 5% of the grid's side "
                                 "of vertex motion ('jacobian')."),
    basis: str = typer.Option("data", "--basis", help="data (the principal directions of the training data's "
                              "encodings: the shape space's main ways of varying, the same for every design) or "
                              "jacobian (the directions that move this design most)."),
    png: bool = typer.Option(False, "--png", help="Also draw OUT/explore.png: a row per direction."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Walk the main directions of the learned shape space around a design: a few meaningful knobs, not 256."""
    import json

    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.fileio import atomic_path
    from shapemesh.mesh.obj import write_obj
    from shapemesh.mesh.topology import recognise_grid
    from shapemesh.shape_space import BASES
    from shapemesh.shape_space import explore as walk

    if basis not in BASES:
        raise ShapemeshError(f"--basis must be one of {', '.join(BASES)} (got {basis!r})")
    if directions < 1:
        raise ShapemeshError(f"--directions must be at least 1 (got {directions})")
    if steps < 1:
        raise ShapemeshError(f"--steps must be at least 1 (got {steps})")
    if not (np.isfinite(extent) and extent > 0):
        raise ShapemeshError(f"--extent must be a positive number (got {extent})")
    if out.exists() and not out.is_dir():
        raise ShapemeshError(f"-o {out} exists and is not a folder")
    mesh, F = load_quad_mesh(src, weld_for(src, weld))
    net = _autoencoder(model, recognise_grid(F, len(mesh.V)).size, device, "explore")
    if directions >= net.config.latent:
        raise ShapemeshError(f"--directions must be below the model's latent size {net.config.latent} (got "
                             f"{directions})")
    names = [[f"d{k + 1}_{s:+d}.obj" for s in range(-steps, steps + 1)] for k in range(directions)]
    _refuse_overwriting_inputs(out, [n for row in names for n in row] + (["explore.png"] if png else [])
                               + ["explore.json"], "explore", src, model)
    r = walk(mesh.V, F, net, directions=directions, steps=steps, extent=extent, basis=basis)
    out.mkdir(parents=True, exist_ok=True)
    for k, row in enumerate(names):
        for j, name in enumerate(row):
            write_obj(out / name, r.V[k, j], F, header=f"shapemesh explore {src.name}: direction {k + 1}, step "
                      f"{int(r.t[j]):+d}")
    summary = {"source": str(src), "model": str(model or "model store"), "basis": basis, "directions": directions,
               "steps": r.t.tolist(), "extent": extent, "latent_directions": r.directions.tolist(),
               "latent_step": r.scale.tolist(), "displacement": r.displacement.tolist(),
               "reconstruction_error": r.reconstruction_error, "seconds": r.seconds, "files": names}
    with atomic_path(out / "explore.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
    if png:
        from shapemesh.render import render_strip

        render_strip(None, F, out / "explore.png", rows=list(r.V),
                     row_labels=[f"direction {k + 1}" for k in range(directions)],
                     titles=[f"step {int(s):+d}" for s in r.t], title=f"{src.name}: the shape space around it")
    say(f"wrote {directions} x {len(r.t)} meshes to {out}/ in {r.seconds:.2f} s; the last steps move the design by "
        + ", ".join(f"{100 * r.displacement[k, -1]:.1f}%" for k in range(directions))
        + f" of its diagonal (the design's own reconstruction error: {100 * r.reconstruction_error:.2f}%)"
        + (f"; {out / 'explore.png'}" if png else ""))
