"""Commands that make new shapes: interp, constrain, reconstruct, explore (over :mod:`shapemesh.app.shape`).

The app module is imported inside each command: it loads torch, which ``--help`` need not wait for.
"""

from __future__ import annotations

from pathlib import Path

import re

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, Command, command, progress_bar, result, say


@command(app)
def interp(
    a: Path = typer.Argument(..., help="First mesh (.obj, an M x N quad grid in any numbering and frame)."),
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
    match: str = typer.Option("auto", "--match", help="How B's vertices correspond to A's: auto (the files' "
                              "own where they share their faces; otherwise the grid symmetry whose lengths and "
                              "angles are closest to A's, ties broken by vertex distance) or none (vertex i of B is vertex i of A)."),
    png: bool = typer.Option(False, "--png", help="Also write OUT/strip.png: ours above a vertex-space blend."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Interpolate from A to B in feature space (or latent space); step 0 is A, the last step B, in A's numbering.

    Writes OUT/step_000.obj ... and OUT/interp.json (parameters, the match of B to A, time per step, each
    step's length deviation from the straight line between A's and B's lengths, the path's worst step over its
    mean step, and the same for a vertex blend).
    """
    from shapemesh.app.shape import interpolate_files

    i = interpolate_files(a, b, out, model=model, steps=steps, space=space, method=method, match=match, png=png,
                          device=device, weld=weld)
    r, jumps = i.r, i.jumps
    result(f"wrote {steps} steps to {out}/ in {r.seconds:.2f} s ({1e3 * r.seconds / steps:.1f} ms per step); "
        f"max length deviation from the straight line {i.deviation.max():.2e} of the mean length; worst step "
        f"{jumps['ours']:.2f} x the mean (vertex blend {jumps['vertex_blend']:.2f})"
        + (f"; {out / 'strip.png'}" if png else ""))


class _OptionalValues(Command):
    """``--planar`` may stand alone (all faces) or take a selection; ``--print-constraints`` alone prints to stdout.

    click has no option with an optional value here, so the arguments are completed before parsing:
    ``--planar`` not followed by a selection gets ``all``, ``--print-constraints`` not followed by a
    ``.json`` path gets ``-``.
    """

    OPTIONAL = {"--planar": (re.compile(r"(all|rows|columns|faces)\s*(=|$)"), "all"),
                "--print-constraints": (re.compile(r".*\.json$|-$", re.IGNORECASE), "-")}

    def parse_args(self, ctx, args):
        out = []
        for k, a in enumerate(args):
            out.append(a)
            if a in self.OPTIONAL:
                pattern, default = self.OPTIONAL[a]
                if k + 1 >= len(args) or not pattern.match(args[k + 1]):
                    out.append(default)
        return super().parse_args(ctx, out)


@command(app, cls=_OptionalValues, exit_codes={0: "met within --max-stretch and --max-fold", 3: "met only by distorting beyond --max-stretch or --max-fold, or infeasible: the constraints contradict each other (the output and report are written all the same)"})
def constrain(
    src: Path = typer.Argument(..., help="The mesh to constrain (.obj, an M x N quad grid in any numbering and frame)."),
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
    constraints: Path = typer.Option(None, "--constraints", help="A constraints file (JSON, docs/formats.md): any "
                                     "mix of the kinds below; joined with the flags."),
    hold: list[str] = typer.Option(None, "--hold", help="I,J,... or 'corners': vertices kept where they are. "
                                   "Repeatable."),
    planar: list[str] = typer.Option(None, "--planar", help="Planar faces: alone, every face; or rows=R,... / "
                                     "columns=C,... (rows or columns of faces) or faces=F,... Repeatable."),
    edge_length: list[str] = typer.Option(None, "--edge-length", help="MIN..MAX: every edge's length within it, "
                                          "in the file's units (e.g. 0.9..1.1)."),
    edge_ratio: list[str] = typer.Option(None, "--edge-ratio", help="MIN..MAX: every edge's length within it times "
                                         "its input length (e.g. 0.95..1.05; 0..1: none longer than now)."),
    on_curve: list[str] = typer.Option(None, "--on-curve", help="row=R or column=C: the grid line slides on its "
                                       "input polyline. Repeatable."),
    keep_boundary: bool = typer.Option(False, "--keep-boundary", help="All four sides slide on their input curves "
                                       "(with --hold corners, the corners held too)."),
    mirror: list[str] = typer.Option(None, "--mirror", help="AXIS=VALUE or A,B,C=D: symmetric about the plane "
                                     "(vertices paired by the grid symmetry closest to it). Repeatable."),
    close_to: list[str] = typer.Option(None, "--close-to", help="REF.obj[:WEIGHT]: soft, close to a reference mesh "
                                       "of the same grid, vertex to vertex (weight 1 by default)."),
    fairness: float = typer.Option(None, "--fairness", help="Soft: weight of the result's own second differences "
                                   "along grid lines (straight, even grid lines)."),
    print_constraints: str = typer.Option(None, "--print-constraints", metavar="[PATH.json]", help="Write the "
                                          "constraints file of the flags given (to stdout, or PATH.json) and exit."),
    method: str = typer.Option("auto", "--method", help="How the shape changes: 'project' (keep the input's "
                               "lengths and angles, change smoothly, meet the constraints exactly; needs no "
                               "model), 'latent' (the thesis's latent-space search with an autoencoder, then "
                               "the same exact projection), or 'auto': project, and where that distorts and a "
                               "model is at hand, latent too, keeping the less stretched (measured best, "
                               "docs/results.md)."),
    model: Path = typer.Option(None, "--model", help="Autoencoder for --method latent and auto \\[default: the "
                               "model store's for the mesh's grid size, 'shapemesh models list']."),
    motion: str = typer.Option("upright", "--motion", help="What the mesh may do for free: 'upright' (move and "
                               "turn about the up axis: constraints such a motion can meet are met by one; the "
                               "mesh is never tipped), 'rigid' (any rotation too), 'translation' (move only) or "
                               "'none' (held where it is)."),
    up: str = typer.Option(None, "--up", help="The vertical of the file's frame: x, y or z (z: Rhino's; y for "
                           "y-up files) \\[default: the constraints file's up, else z]. 'upright' turns about "
                           "it; the report gives the tilt."),
    allow_scale: bool = typer.Option(False, "--allow-scale", help="Also a free uniform scale; distortion is then "
                                     "measured against the scaled input."),
    max_stretch: float = typer.Option(1.25, "--max-stretch", help="An edge longer or shorter than the input's by "
                                      "more than this factor makes the result 'distorted': the output is still "
                                      "written, and the command exits with code 3."),
    max_fold: float = typer.Option(20.0, "--max-fold", help="Degrees: a fold (across either diagonal of a quad "
                                   "or an edge between two quads) that changes by more makes the result "
                                   "'distorted' (exit 3)."),
    weight: float = typer.Option(1e4, "--weight", help="--method latent: the thesis's w, the constraints' "
                                 "weight in the latent search."),
    smooth: float = typer.Option(10.0, "--smooth", help="Projection: weight of a smooth change (second "
                                 "differences along grid lines) against the lengths and angles; 0: those only "
                                 "(docs/benchmarks.md: 10 measured best beside the edge and fold terms)."),
    no_detail: bool = typer.Option(False, "--no-detail", help="--method latent: search the decoded shapes "
                                   "themselves, as the thesis does (the result is the autoencoder's version of "
                                   "the mesh)."),
    no_project: bool = typer.Option(False, "--no-project", help="--method latent: stop after the latent search "
                                    "(the thesis's method): constraints met only approximately."),
    out: Path = typer.Option(None, "-o", "--out", help="Output OBJ \\[default: IN.constrained.obj]."),
    report: Path = typer.Option(None, "--report", help="Write a JSON report: residuals, distortion, the rigid "
                                "motion taken, times."),
    png: bool = typer.Option(False, "--png", help="Also draw the stages beside the output, OUT with .png (name it "
                             "with -o): targets green, the constrained vertices red."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda (--method latent)."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
    watch: bool = typer.Option(False, "--watch", help="Solve again whenever the mesh or the --constraints file "
                               "changes on disk (Rhino, a Grasshopper file writer): one line per solve, the "
                               "output replaced atomically; Ctrl-C ends it (exit 130)."),
):
    """Constrain a mesh, keeping its shape: points, planes, planar faces, edge-length bounds, curves, symmetry,
    closeness and fairness; hard constraints met exactly (to 1e-9 of the mean edge).
    """
    from shapemesh.app.shape import constrain_file, constraint_set, print_constraints as write_constraints

    kinds = dict(hold=hold, planar=planar, edge_length=edge_length, edge_ratio=edge_ratio, on_curve=on_curve,
                 keep_boundary=keep_boundary, mirror=mirror, close_to=close_to, fairness=fairness)
    if print_constraints is not None:
        text = write_constraints(constraint_set(constraints=constraints, fix_point=fix_point, move_point=move_point,
                                                fix_plane=fix_plane, row=row, column=column, vertices=vertices,
                                                up=up, **kinds), print_constraints)
        if print_constraints == "-":
            typer.echo(text, nl=False)
        else:
            result(f"wrote {print_constraints}")
        return
    def run():
        return constrain_file(src, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                              column=column, vertices=vertices, constraints=constraints, **kinds, method=method,
                              model=model, motion=motion, allow_scale=allow_scale, max_stretch=max_stretch,
                              max_fold=max_fold, up=up, weight=weight, smooth=smooth, no_detail=no_detail,
                              no_project=no_project, out=out, report=report, png=png, device=device, weld=weld)

    if watch:
        _watch(run, [src] + ([constraints] if constraints else []))
    c = run()
    r = c.r
    result(summary_line(c.out, r) + (f"; {report}" if report else "") + (f"; {c.png}" if png else "")
           + ("" if len(c.constraints) or (c.design is not None and c.design.nonlinear) else
              " (no constraints given: the output is the input)"))
    failure = r.failure(str(report) if report else None)  # Distorted or Infeasible: exit 3
    if failure is not None:
        raise failure


def _watch(run, paths):
    """constrain --watch: a line per solve (time, the summary or the error); Ctrl-C ends it with 130."""
    import time

    from shapemesh.app.watch import watch

    def once():
        c = run()
        return f"[{time.strftime('%H:%M:%S')}] " + summary_line(c.out, c.r)

    say(f"watching {', '.join(map(str, paths))} (Ctrl-C to stop)")
    try:
        n = watch(paths, once, say)
    except KeyboardInterrupt:
        say("stopped watching")
        raise typer.Exit(130)
    raise typer.Exit(0 if n else 1)  # pragma: no cover (watch returns only with solves=)


def summary_line(out: Path, r) -> str:
    """The one line ``constrain`` prints: what was met, how the shape fared, the rigid motion taken."""
    d, m = r.report["distortion"], r.report["rigid_motion"]
    moved = (f"translation {np.linalg.norm(m['translation']):.3g}, rotation {m['rotation_degrees']:.1f} deg, "
             f"tilt {m['tilt_degrees']:.1f} deg")
    kinds = r.report.get("residuals") or {}
    residual = (f"residual {r.report['residual_max_over_diagonal']:.1e} of the diagonal"
                if set(kinds) <= {"point", "plane"} else
                "residuals " + ", ".join(f"{k} {v['max_over_mean_edge']:.1e}" for k, v in kinds.items())
                + " of the mean edge")
    return (f"wrote {out}: {r.status} ({r.report['method']}); {residual}; edge ratios "
            f"{d['edge_ratio_min']:.3f}..{d['edge_ratio_max']:.3f}, fold change up to "
            f"{d['fold_max_degrees']:.1f} deg, bending energy {d['bending_energy_before']:.3g} -> "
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
    from shapemesh.app.shape import reconstruct_file

    rc = reconstruct_file(src, model=model, out=out, split=split, limit=limit, method=method, json_path=json_path,
                          workers=workers, device=device, weld=weld, progress=progress_bar)
    if rc.mesh is not None:
        r = rc.mesh
        line = (f"{src.name}: reconstruction error {100 * r.error:.2f}% of the diagonal (RMS {r.rms:.3g}, largest "
                f"vertex distance {r.max_distance:.3g}, in the file's units)")
    else:
        err, summary = rc.error, rc.summary
        line = (f"{summary['meshes']} meshes of {src.name} ({split}): reconstruction error mean "
                f"{100 * err.mean():.2f}%, median {100 * np.median(err):.2f}%, max {100 * err.max():.2f}% of the "
                f"diagonal; {summary['over_0.5%']} over 0.5%")
    result(line + (f"; wrote {out}" if out else "") + (f"; {json_path}" if json_path else ""))


@command(app, cls=_OptionalValues, flags={"k": "-k"})
def explore(
    src: Path = typer.Argument(..., help="The design (.obj, an M x N quad grid in any numbering and frame)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder: with -k or constraints alt_01.obj ... (the "
                             "alternatives), design.obj (the design constrained), explore.json and explore.png; "
                             "else dK_+S.obj for direction K (1 first) and step S, and explore.json."),
    k: int = typer.Option(None, "-k", help="Write K alternatives that all meet the constraints, spread apart "
                          "(farthest-point choice among --candidates projected steps) \\[default 8 with "
                          "constraints or --basis tangent]."),
    basis: str = typer.Option(None, "--basis", help="tangent (with -k: the directions of least shape-energy change "
                              "inside the constraints' tangent space; no model), data (the principal directions of "
                              "the training data's encodings) or jacobian (the directions that move this design "
                              "most) \\[default: tangent with -k or constraints, else data]."),
    seed: int = typer.Option(0, "--seed", help="With -k: seed of the random combinations of directions."),
    candidates: int = typer.Option(32, "--candidates", help="With -k: random combinations projected and chosen "
                                   "from (over four step sizes)."),
    max_stretch: float = typer.Option(1.25, "--max-stretch", help="With -k: drop candidates that stretch or "
                                      "shrink an edge of the (constrained) design by more than this factor."),
    max_fold: float = typer.Option(20.0, "--max-fold", help="With -k: drop candidates that turn a hinge of the "
                                   "design (a quad's diagonal fold, an edge between quads) by more than this many "
                                   "degrees."),
    constraints: Path = typer.Option(None, "--constraints", help="A constraints file (JSON, docs/formats.md), as "
                                     "constrain takes it; implies -k."),
    fix_point: list[str] = typer.Option(None, "--fix-point", help="As constrain's (I=x,y,z). Repeatable."),
    move_point: list[str] = typer.Option(None, "--move-point", help="As constrain's (I=dx,dy,dz). Repeatable."),
    fix_plane: list[str] = typer.Option(None, "--fix-plane", help="As constrain's (x=0:row=0). Repeatable."),
    row: int = typer.Option(None, "--row", help="Grid row for a --fix-plane without its own selection."),
    column: int = typer.Option(None, "--column", help="Grid column for a --fix-plane without its own selection."),
    vertices: str = typer.Option(None, "--vertices", help="I,J,...: vertices for a --fix-plane without its own "
                                 "selection."),
    hold: list[str] = typer.Option(None, "--hold", help="I,J,... or 'corners': vertices kept where they are."),
    planar: list[str] = typer.Option(None, "--planar", help="Planar faces: alone, every face; or rows=R,... / "
                                     "columns=C,... / faces=F,..."),
    edge_length: list[str] = typer.Option(None, "--edge-length", help="MIN..MAX: every edge's length within it."),
    edge_ratio: list[str] = typer.Option(None, "--edge-ratio", help="MIN..MAX: every edge's length within it times "
                                         "its input length."),
    on_curve: list[str] = typer.Option(None, "--on-curve", help="row=R or column=C: the line slides on its input "
                                       "polyline."),
    keep_boundary: bool = typer.Option(False, "--keep-boundary", help="All four sides slide on their input curves."),
    mirror: list[str] = typer.Option(None, "--mirror", help="AXIS=VALUE or A,B,C=D: symmetric about the plane."),
    close_to: list[str] = typer.Option(None, "--close-to", help="REF.obj[:WEIGHT]: soft, close to a reference."),
    fairness: float = typer.Option(None, "--fairness", help="Soft: weight of straight, even grid lines."),
    motion: str = typer.Option("upright", "--motion", help="With -k: what the design may do for free (as "
                               "constrain's: upright, rigid, translation, none); free motions are not alternatives."),
    up: str = typer.Option(None, "--up", help="With -k: the vertical, x, y or z \\[default: the constraints file's, "
                           "else z]."),
    smooth: float = typer.Option(10.0, "--smooth", help="With -k: weight of a smooth change in the shape energy "
                                 "(directions and projection), as constrain's."),
    model: Path = typer.Option(None, "--model", help="Autoencoder (.pt) for --basis data or jacobian \\[default: "
                               "the model store's for the grid size]."),
    directions: int = typer.Option(None, "--directions", help="How many main directions of the shape space to walk "
                                   "(default 4), or with -k to combine (default 8)."),
    steps: int = typer.Option(3, "--steps", help="Without -k: steps each way along each direction (2 x STEPS + 1 "
                              "meshes, the design in the middle)."),
    extent: float = typer.Option(2.0, "--extent", help="Without -k: the last step, in standard deviations of the "
                                 "training data along the direction ('data' basis) or in units of 5% of the grid's "
                                 "side of vertex motion ('jacobian')."),
    png: bool = typer.Option(False, "--png", help="Without -k: also draw OUT/explore.png, a row per direction (with "
                             "-k it is always drawn)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Explore around a design: K alternatives that all meet the constraints (-k, any constraint of constrain, or
    --basis tangent), or a walk along the main directions of the learned shape space.

    Exit codes: 0 written; 3 the constraints are infeasible (nothing to explore around); 2 bad input.
    """
    from shapemesh.app.shape import explore_alternatives, explore_file

    kinds = dict(constraints=constraints, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                 column=column, vertices=vertices, hold=hold, planar=planar, edge_length=edge_length,
                 edge_ratio=edge_ratio, on_curve=on_curve, keep_boundary=keep_boundary, mirror=mirror,
                 close_to=close_to, fairness=fairness)
    constrained = any(v not in (None, False, []) for v in kinds.values())
    if k is not None or constrained or basis == "tangent":
        e = explore_alternatives(src, out, k=8 if k is None else k, basis=basis or "tangent", seed=seed,
                                 directions=8 if directions is None else directions, candidates=candidates,
                                 max_stretch=max_stretch, max_fold=max_fold, **kinds, motion=motion, up=up, smooth=smooth,
                                 model=model,
                                 device=device, weld=weld)
        s = e.summary
        stretch = max(r["change"]["stretch"] for r in s["alternatives"])
        worst = max(max((v["max_over_mean_edge"] for v in r["residuals"].values()), default=0.0)
                    for r in s["alternatives"])
        result(f"wrote {len(e.names)} alternatives ({s['basis']}) to {out}/ in {s['seconds']['total']:.2f} s: diversity "
            f"{100 * s['diversity']:.2f}% of the diagonal, stretch against the design up to {stretch:.3f}, residuals "
            f"up to {worst:.1e} of the mean edge; {s['feasible']} of {s['candidates']} candidates feasible within "
            f"the limits ({s['failed']} failed); {out / 'explore.png'}")
        return
    e = explore_file(src, out, model=model, directions=4 if directions is None else directions, steps=steps,
                     extent=extent, basis=basis or "data", png=png, device=device, weld=weld)
    r = e.r
    result(f"wrote {e.summary['directions']} x {len(r.t)} meshes to {out}/ in {r.seconds:.2f} s; the last steps move "
        "the design by " + ", ".join(f"{100 * r.displacement[k, -1]:.1f}%" for k in range(e.summary['directions']))
        + f" of its diagonal (the design's own reconstruction error: {100 * r.reconstruction_error:.2f}%)"
        + (f"; {out / 'explore.png'}" if png else ""))
