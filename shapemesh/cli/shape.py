"""Commands that make new shapes: interp (and constrain)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import command, say
from shapemesh.errors import ShapemeshError


def load_any_model(path: Path | None, device: str):
    """An integrator or an autoencoder model file, or None."""
    if path is None:
        return None
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.nn.device import resolve_device

    return load_model(path, resolve_device(device))


@command(app)
def interp(
    a: Path = typer.Argument(..., help="First mesh (.obj, an n x n grid in any numbering and frame)."),
    b: Path = typer.Argument(..., help="Last mesh (.obj, the same grid size)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder for step_000.obj, step_001.obj, ... and "
                             "interp.json."),
    model: Path = typer.Option(None, "--model", help="Integration network or autoencoder (.pt)."),
    steps: int = typer.Option(8, "--steps", help="Meshes from A to B inclusive (at least 2)."),
    space: str = typer.Option("features", "--space", help="features (lengths and angles) or latent (autoencoder)."),
    method: str = typer.Option("net+gn", "--method", help="Integration of each step: net, net+gn or gn."),
    png: bool = typer.Option(False, "--png", help="Also write OUT/strip.png: ours above a vertex-space blend."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
):
    """Interpolate from A to B in feature space (or latent space); steps come back in A's frame and numbering.

    Writes OUT/step_000.obj ... and OUT/interp.json (parameters, time per step, each step's length deviation
    from the straight line between A's and B's lengths, and the same for a vertex blend).
    """
    import json
    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.interp import interpolate, length_deviation
    from shapemesh.mesh.obj import write_obj

    if steps < 2:
        raise ShapemeshError(f"--steps must be at least 2 (A and B themselves), got {steps}")
    if out.exists() and not out.is_dir():
        raise ShapemeshError(f"-o {out} exists and is not a folder")
    ma, FA = load_quad_mesh(a)
    mb, FB = load_quad_mesh(b)
    net = load_any_model(model, device)
    r = interpolate(ma.V, FA, mb.V, FB, steps=steps, space=space, method=method, model=net, workers=1)
    out.mkdir(parents=True, exist_ok=True)
    for k, V in enumerate(r.V):
        write_obj(out / f"step_{k:03d}.obj", V, FA, header=f"shapemesh interp t={r.t[k]:.6g} ({space}, {method})")
    dev = length_deviation(r.V, FA, r.t)
    summary = {"a": str(a), "b": str(b), "space": space, "method": method, "steps": steps, "t": r.t.tolist(),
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
        f"max length deviation from the straight line {dev.max():.2e} of the mean length"
        + (f"; {out / 'strip.png'}" if png else ""))


@command(app)
def constrain(
    src: Path = typer.Argument(..., help="The mesh to constrain (.obj, an n x n grid in any numbering and frame)."),
    model: Path = typer.Option(..., "--model", help="Autoencoder model file (shapemesh train autoencoder)."),
    fix_point: list[str] = typer.Option(None, "--fix-point", help="I=x,y,z: vertex I (0-based, the OBJ's) to "
                                        "the point (x, y, z) in the OBJ's coordinates. Repeatable."),
    move_point: list[str] = typer.Option(None, "--move-point", help="I=dx,dy,dz: vertex I to where it is now "
                                         "plus (dx, dy, dz), in the OBJ's coordinates. Repeatable."),
    fix_plane: str = typer.Option(None, "--fix-plane", help="AXIS=VALUE, e.g. x=0.3: put --row R or --vertices "
                                  "on that plane (OBJ coordinates)."),
    row: int = typer.Option(None, "--row", help="Grid row for --fix-plane (rows as 'shapemesh info' numbers them)."),
    column: int = typer.Option(None, "--column", help="Grid column for --fix-plane (as 'shapemesh info' numbers "
                               "them)."),
    vertices: str = typer.Option(None, "--vertices", help="I,J,...: vertices (the OBJ's indices) for --fix-plane."),
    weight: float = typer.Option(1e4, "--weight", help="The thesis's w: constraint weight of the latent search "
                                 "(larger: constraints met more closely by the learned shape itself)."),
    smooth: float = typer.Option(1.0, "--smooth", help="Projection: weight of a smooth change (second "
                                 "differences along grid lines) against the decoded lengths and angles; 0: "
                                 "those only."),
    no_detail: bool = typer.Option(False, "--no-detail", help="Search the decoded shapes themselves, as the "
                                   "thesis does: the result is the autoencoder's version of the mesh, without "
                                   "what it cannot reproduce of the input."),
    no_project: bool = typer.Option(False, "--no-project", help="Stop after the latent search (the thesis's "
                                    "method): constraints met only approximately."),
    out: Path = typer.Option(None, "-o", "--out", help="Output OBJ [default: IN.constrained.obj]."),
    report: Path = typer.Option(None, "--report", help="Write a JSON report."),
    png: Path = typer.Option(None, "--png", help="Write a picture of input, latent search and projection: "
                             "targets green, achieved positions red."),
    device: str = typer.Option("cpu", "--device", help="auto, cpu or cuda."),
):
    """Fix vertices to points or rows to planes: latent-space L-BFGS, then an exact projection."""
    import json

    from shapemesh.cli.common import check_output
    from shapemesh.constrain import Constraints, constrain_mesh, parse_fix_plane, parse_fix_point, parse_vertices
    from shapemesh.data.featurize import load_quad_mesh
    from shapemesh.fileio import atomic_path
    from shapemesh.mesh.obj import write_obj
    from shapemesh.mesh.topology import recognise_grid

    out = out or src.with_name(src.stem + ".constrained.obj")
    check_output(out, src, force_suffix=(".obj",))
    if report:
        check_output(report, src, force_suffix=(".json",))
    if png:
        check_output(png, src, force_suffix=(".png",))
    mesh, F = load_quad_mesh(src)
    grid = recognise_grid(F, len(mesh.V))
    C = Constraints()
    for text in fix_point or []:
        i, p = parse_fix_point(text)
        C.add(i, [True, True, True], p, "point", f"--fix-point {text}")
    for text in move_point or []:
        i, d = parse_fix_point(text, option="--move-point")
        if not 0 <= i < len(mesh.V):
            raise ShapemeshError(f"--move-point {text}: vertex {i} is out of range (the mesh has {len(mesh.V)})")
        C.add(i, [True, True, True], mesh.V[i] + d, "point", f"--move-point {text}")
    planes = []
    lines = [(name, k) for name, k in (("row", row), ("column", column)) if k is not None]
    if fix_plane is not None:
        axis, value = parse_fix_plane(fix_plane)
        if len(lines) + (vertices is not None) != 1:
            raise ShapemeshError("--fix-plane needs exactly one of --row R, --column C or --vertices I,J,...")
        if lines:
            name, k = lines[0]
            if not 0 <= k <= grid.n:
                raise ShapemeshError(f"--{name} {k} is out of range: the mesh has {name}s 0..{grid.n}")
            idx = grid.row(k) if name == "row" else grid.column(k)
            what = f"--{name} {k}"
        else:
            idx = parse_vertices(vertices)
            what = f"--vertices {vertices}"
        mask = np.zeros(3, bool)
        mask[axis] = True
        val = np.zeros(3)
        val[axis] = value
        C.add(idx, mask, val, "plane", f"--fix-plane {fix_plane} {what}")
        planes.append(("xyz"[axis], value))
    elif lines or vertices is not None:
        raise ShapemeshError("--row, --column and --vertices go with --fix-plane AXIS=VALUE")
    C.check(len(mesh.V))
    net = load_any_model(model, device)
    if net.kind != "autoencoder":
        raise ShapemeshError(f"{model} is an {net.kind} model; constrain needs an autoencoder "
                             "(shapemesh train autoencoder DATA.h5 --integrator INT.pt -o AE.pt)")
    if not (np.isfinite(smooth) and smooth >= 0):
        raise ShapemeshError(f"--smooth must be a number >= 0 (got {smooth})")
    r = constrain_mesh(mesh.V, F, net, C, weight=weight, smooth=smooth, project_exactly=not no_project,
                       keep_detail=not no_detail)
    if not np.isfinite(r.V).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: the targets are too far "
                             "from the mesh for the model; move them closer")
    write_obj(out, r.V, F, header=f"shapemesh constrain {src.name}")
    if report:
        with atomic_path(report) as tmp:
            tmp.write_text(json.dumps(r.report, indent=2) + "\n")
    if png:
        from shapemesh.render import render_constrained

        pts = C.mask.all(1)
        stages = {"input": mesh.V, "latent search": r.V_latent}
        if not no_project:
            stages["projected (exact)"] = r.V
        render_constrained(stages, F, png, index=C.index, targets=C.value[pts] if pts.any() else None,
                           planes=planes or None, title=f"{src.name}: constrained")
    stage = r.report["projection" if not no_project else "latent"]
    say(f"wrote {out}: {len(C)} constrained vertices, max residual {stage['residual_max']:.2e} "
        f"({stage['residual_max_over_diagonal']:.1e} of the bounding-box diagonal), moved at most "
        f"{stage['moved_max']:.3g}, in {r.report['seconds']:.2f} s"
        + (f"; {report}" if report else "") + (f"; {png}" if png else ""))
