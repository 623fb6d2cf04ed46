"""Commands that make new shapes: interp, constrain, reconstruct, explore (over :mod:`shapemesh.app.shape`).

Each command builds its options (:mod:`shapemesh.app.shape`'s dataclasses) from its flags, calls one app
function and prints the result's ``summary()``. The app module is imported inside each command, so that
``--help`` does not wait for it.
"""

from __future__ import annotations

import functools
import inspect
from pathlib import Path

import re

import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, Command, command, progress_bar, result, say

# The constraint options constrain and explore share, declared once: each becomes a field of
# shapemesh.app.shape.ConstraintFlags (the same name). ``with_constraint_flags`` puts them in a command's
# signature in place of its ``flags`` parameter.
CONSTRAINT_OPTIONS = {
    "fix_point": (list[str], typer.Option(None, "--fix-point", help="I=x,y,z: vertex I (0-based, the OBJ's) to "
                                          "the point (x, y, z) in the OBJ's coordinates. Repeatable.")),
    "move_point": (list[str], typer.Option(None, "--move-point", help="I=dx,dy,dz: vertex I to where it is now "
                                           "plus (dx, dy, dz), in the OBJ's coordinates. Repeatable.")),
    "fix_plane": (list[str], typer.Option(None, "--fix-plane", help="A plane and the vertices to put on it: "
                                          "AXIS=VALUE (e.g. x=0.3) or A,B,C=D (the plane A x + B y + C z = D), "
                                          "then :row=R, :column=C or :vertices=I,J,... (e.g. x=0:row=0), or one "
                                          "--fix-plane with --row/--column/--vertices. Repeatable.")),
    "row": (int, typer.Option(None, "--row", help="Grid row for a --fix-plane without its own selection (rows "
                              "as 'shapemesh info' numbers them).")),
    "column": (int, typer.Option(None, "--column", help="Grid column for a --fix-plane without its own "
                                 "selection.")),
    "vertices": (str, typer.Option(None, "--vertices", help="I,J,...: vertices (the OBJ's indices) for a "
                                   "--fix-plane without its own selection.")),
    "constraints": (Path, typer.Option(None, "--constraints", help="A constraints file (JSON, docs/formats.md): "
                                       "any mix of the kinds below; joined with the flags.")),
    "hold": (list[str], typer.Option(None, "--hold", help="I,J,... or 'corners': vertices kept where they are. "
                                     "Repeatable.")),
    "planar": (list[str], typer.Option(None, "--planar", help="Planar faces: alone, every face; or rows=R,... / "
                                       "columns=C,... (rows or columns of faces) or faces=F,... Repeatable.")),
    "edge_length": (list[str], typer.Option(None, "--edge-length", help="MIN..MAX: every edge's length within "
                                            "it, in the file's units (e.g. 0.9..1.1).")),
    "edge_ratio": (list[str], typer.Option(None, "--edge-ratio", help="MIN..MAX: every edge's length within it "
                                           "times its input length (e.g. 0.95..1.05; 0..1: none longer than "
                                           "now).")),
    "on_curve": (list[str], typer.Option(None, "--on-curve", help="row=R or column=C: the grid line slides on "
                                         "its input polyline. Repeatable.")),
    "keep_boundary": (bool, typer.Option(False, "--keep-boundary", help="All four sides slide on their input "
                                         "curves (with --hold corners, the corners held too).")),
    "mirror": (list[str], typer.Option(None, "--mirror", help="AXIS=VALUE or A,B,C=D: symmetric about the plane "
                                       "(vertices paired by the grid symmetry closest to it). Repeatable.")),
    "close_to": (list[str], typer.Option(None, "--close-to", help="REF.obj[:WEIGHT]: soft, close to a reference "
                                         "mesh of the same grid, vertex to vertex (weight 1 by default).")),
    "fairness": (float, typer.Option(None, "--fairness", help="Soft: weight of the result's own second "
                                     "differences along grid lines (straight, even grid lines).")),
}


def with_constraint_flags(fn):
    """Give ``fn`` the :data:`CONSTRAINT_OPTIONS` in place of its ``flags`` parameter, and call it with them
    gathered into one ``flags`` (a ConstraintFlags: repeated options as tuples)."""
    sig = inspect.signature(fn)
    shared = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=option, annotation=kind)
              for name, (kind, option) in CONSTRAINT_OPTIONS.items()]
    params = []
    for p in sig.parameters.values():
        params += shared if p.name == "flags" else [p.replace(kind=inspect.Parameter.KEYWORD_ONLY)]

    @functools.wraps(fn)
    def wrapper(**kw):
        from shapemesh.app.shape import ConstraintFlags

        given = {name: kw.pop(name) for name in CONSTRAINT_OPTIONS}
        flags = ConstraintFlags(**{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})
        return fn(flags=flags, **kw)

    wrapper.__signature__ = sig.replace(parameters=params)
    wrapper.__annotations__ = {p.name: p.annotation for p in params}
    return wrapper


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
    from shapemesh.app.shape import InterpOptions, interpolate_files

    result(interpolate_files(InterpOptions(a, b, out, model=model, steps=steps, space=space, method=method,
                                           match=match, png=png, device=device, weld=weld)).summary())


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
@with_constraint_flags
def constrain(
    src: Path = typer.Argument(..., help="The mesh to constrain (.obj, an M x N quad grid in any numbering and frame)."),
    flags=None,  # the constraint options (CONSTRAINT_OPTIONS), from --fix-point to --fairness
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
    from shapemesh.app.shape import ConstrainOptions, SolveOptions, constrain_file, print_constraints as write_constraints

    if print_constraints is not None:
        printed = write_constraints(flags, print_constraints, up)
        if printed.path is None:
            typer.echo(printed.text, nl=False)
        else:
            result(printed.summary())
        return
    options = ConstrainOptions(src, flags=flags, model=model, out=out, report=report, png=png, device=device,
                               weld=weld, solver=SolveOptions(method=method, motion=motion, up=up,
                                                              allow_scale=allow_scale, max_stretch=max_stretch,
                                                              max_fold=max_fold, weight=weight, smooth=smooth,
                                                              keep_detail=not no_detail,
                                                              project_exactly=not no_project))
    if watch:
        _watch(lambda: constrain_file(options), [src] + ([flags.constraints] if flags.constraints else []))
    c = constrain_file(options)
    result(c.summary())
    verdict = c.verdict_error()
    if verdict is not None:
        raise verdict


def _watch(run, paths):
    """constrain --watch: a line per solve (time, the summary or the error); Ctrl-C ends it with 130."""
    import time

    from shapemesh.app.watch import watch

    def once():
        return f"[{time.strftime('%H:%M:%S')}] " + run().line()

    say(f"watching {', '.join(map(str, paths))} (Ctrl-C to stop)")
    try:
        n = watch(paths, once, say)
    except KeyboardInterrupt:
        say("stopped watching")
        raise typer.Exit(130)
    raise typer.Exit(0 if n else 1)  # pragma: no cover (watch returns only with solves=)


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
    from shapemesh.app.shape import ReconstructOptions, reconstruct_file

    result(reconstruct_file(ReconstructOptions(src, model=model, out=out, split=split, limit=limit, method=method,
                                               json_path=json_path, workers=workers, device=device, weld=weld),
                            progress=progress_bar).summary())


@command(app, cls=_OptionalValues, flags={"k": "-k"})
@with_constraint_flags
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
    flags=None,  # the constraint options (CONSTRAINT_OPTIONS), as constrain's; any of them implies -k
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
    from shapemesh.app.shape import ExploreOptions, explore_file

    result(explore_file(ExploreOptions(src, out, k=k, basis=basis, seed=seed, candidates=candidates,
                                       max_stretch=max_stretch, max_fold=max_fold, flags=flags, motion=motion, up=up,
                                       smooth=smooth, model=model, directions=directions, steps=steps, extent=extent,
                                       png=png, device=device, weld=weld)).summary())
