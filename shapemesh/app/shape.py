"""interp, constrain, reconstruct and explore: new shapes from a user's meshes and the learned shape space.

Each command has a frozen options dataclass (checked once, :meth:`~shapemesh.app.types.Options.check`) and
a result dataclass (``summary()``, the line the CLI prints; ``to_json()``). Each function reads the user's
mesh once (:class:`~shapemesh.user_mesh.UserMesh`: its grid recognised once), resolves the model (``model``
or the model store's for the grid size: the library receives a loaded model, or None), calls the library
and writes the outputs in the user's frame and numbering.

torch and h5py are imported where a model or a dataset is used (the learned space, the model files, the
HDF5 store), so ``constrain --method project`` and ``explore --basis tangent`` load neither.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from shapemesh.app.common import (Progress, cap_workers, check_count, check_output, check_panels, no_progress,
                                  weld_for, write_json)
from shapemesh.app.constraint_flags import flags_to_constraints, flags_to_set
from shapemesh.app.types import Options, Result, jsonable
from shapemesh.user_mesh import UserMesh
from shapemesh.constrain import (MAX_FOLD, MAX_STRETCH, MOTION, MOTIONS, PIPELINES, SMOOTH, WEIGHT, Constraints,
                                 Infeasible, better, constrain_mesh)
from shapemesh.constrain.document import CloseTo, ConstraintSet, dump_constraints, load_constraints, read_document
from shapemesh.constrain.kinds import resolve
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import check_writable, existing_file, made_by, refuse_replacing_unmade
from shapemesh.interp import Interpolation, interpolate, jump_ratio, length_deviation
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.topology import recognise_grid
from shapemesh.store import default_autoencoder, default_integrator, find_entry

# constrain's methods: the library's two pipelines, and 'auto' (the default: the projection, and where it
# distorts and a model is at hand the latent pipeline too, keeping the better; :func:`solve`).
METHODS = ("auto", *PIPELINES)


def load_any_model(path: Path | None, device: str):
    """An integrator or an autoencoder model file (a LoadedModel), or None."""
    if path is None:
        return None
    from shapemesh.nn.checkpoint import load_model  # torch: only where a model is used
    from shapemesh.nn.device import resolve_device

    return load_model(path, resolve_device(device))


def default_model(size: GridSize | None, device: str):
    """The model store's autoencoder for grids of ``size`` (a one-line error if there is none)."""
    return load_any_model(default_autoencoder(size), device)


def checked_autoencoder(model: Path | None, size: GridSize | None, device: str, needed_by: str):
    """``model`` (or the store's for grids of ``size``), checked to be an autoencoder for that size
    (or its transpose: an M x N model reads an N x M mesh with rows and columns exchanged)."""
    net = load_any_model(model, device) if model is not None else default_model(size, device)
    if net.kind != "autoencoder":  # the store's file, where no --model was given (not "None")
        raise ShapemeshError(f"{model if model is not None else net.path} is an {net.kind} model; {needed_by} needs "
                             "an autoencoder "
                             "(shapemesh train autoencoder DATA.h5 --integrator INT.pt -o AE.pt)")
    if net.size != size and (size is None or not size.fits(net.size)):
        raise ShapemeshError(f"the mesh is a {GridSize.label_of(size)} grid but the model was trained on "
                             f"{GridSize.label_of(net.size)} grids")
    return net


@dataclass(frozen=True)
class StoreModel:
    """The model store's autoencoder for grids of ``size``, as 'auto' finds it: loaded (and checked) only where
    the projection distorts, and None where the store has none (the projection alone then)."""

    size: GridSize
    device: str = "auto"

    def load(self):
        if find_entry(self.size) is None:
            return None
        return checked_autoencoder(None, self.size, self.device, "--method auto")


def refuse_overwriting_inputs(out: Path, names: list[str], command: str, *inputs) -> None:
    """interp and explore write many files into ``out``: none may be an input (``interp st/step_000.obj ... -o
    st``), nor a file that an earlier run of the same command did not write (a user's own step_001.obj or
    interp.json), and ``out`` must be writable. Every file they write carries the command's mark
    (:func:`~shapemesh.fileio.made_by`: an OBJ's first line ``# shapemesh COMMAND``, the JSON's ``written_by``,
    the PNG's ``Software``)."""
    if not out.is_dir():
        return
    check_writable(out / names[-1])
    given = {Path(i).resolve(): i for i in inputs if i is not None and Path(i).exists()}
    for name in names:
        target = (out / name).resolve()
        if target in given:
            raise ShapemeshError(f"output {out / name} is also an input ({given[target]}): choose another -o folder")
        if (target.exists() or (out / name).is_symlink()) and not made_by(target, command):
            raise ShapemeshError(f"output {out / name} exists and was not written by 'shapemesh {command}': "
                                 "choose another -o folder")


def _output_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ShapemeshError(f"-o {out} exists and is not a folder")


@dataclass(frozen=True)
class InterpOptions(Options):
    """``interp``: from mesh ``a`` to mesh ``b`` in ``steps`` steps, written into the folder ``out``.

    Attributes
    ----------
    a, b : path
        The two meshes (.obj grids of the same size, in any numbering and frame).
    out : path
        The output folder.
    model : path, optional
        Integration network or autoencoder [default: the model store's for A's grid size, when
        ``method`` 'net' or ``space`` 'latent' needs one].
    steps, space, method, match
        As :func:`shapemesh.interp.interpolate`'s ('net+gn' without a model is 'gn').
    png : bool
        Also draw OUT/strip.png.
    device : str
    weld : float, optional
        The welding tolerance [default: none for an OBJ].
    """

    a: Path
    b: Path
    out: Path
    model: Path | None = None
    steps: int = 8
    space: str = "features"
    method: str = "gn"
    match: str = "auto"
    png: bool = False
    device: str = "auto"
    weld: float | None = None

    def check(self):
        if self.steps < 2:
            raise ParameterError("steps", f"must be at least 2 (A and B themselves), got {self.steps}")
        return self


@dataclass
class Interpolated(Result):
    """What :func:`interpolate_files` wrote into ``out``: the steps (``r``), interp.json (``record``)."""

    out: Path
    r: Interpolation
    record: dict
    deviation: np.ndarray
    jumps: dict
    png: Path | None

    def summary(self) -> str:
        steps, r = self.record["steps"], self.r
        return (f"wrote {steps} steps to {self.out}/ in {r.seconds:.2f} s ({1e3 * r.seconds / steps:.1f} ms per "
                f"step); max length deviation from the straight line {self.deviation.max():.2e} of the mean "
                f"length; worst step {self.jumps['ours']:.2f} x the mean (vertex blend "
                f"{self.jumps['vertex_blend']:.2f})" + (f"; {self.png}" if self.png else ""))

    def to_json(self) -> dict:
        """interp.json's record, and the files written."""
        return jsonable({**self.record, "out": self.out, "png": self.png})


def interpolate_files(options: InterpOptions) -> Interpolated:
    """Interpolate from mesh A to mesh B; write OUT/step_000.obj ... (A's numbering), OUT/interp.json and,
    with ``png``, OUT/strip.png.

    Parameters
    ----------
    options : InterpOptions

    Returns
    -------
    Interpolated
    """
    o = options.check()
    a, b, out = Path(o.a), Path(o.b), Path(o.out)
    steps, space, method, match, png, model, device, weld = (o.steps, o.space, o.method, o.match, o.png, o.model,
                                                             o.device, o.weld)
    _output_folder(out)
    check_count("steps", steps, steps, 0)  # the files, before their names are listed (1e8 of them: 20 s, 1.5 GB)
    if png:
        check_panels("steps", steps, 2 * steps)  # ours above the vertex blend
    refuse_overwriting_inputs(out, [f"step_{k:03d}.obj" for k in range(steps)] + (["strip.png"] if png else [])
                              + ["interp.json"], "interp", a, b, model)
    A = UserMesh.read(a, weld_for(a, weld))
    check_count("steps", steps, steps, len(A.V))  # before B is read and any work: 1e8 steps ran out of memory
    B = UserMesh.read(b, weld_for(b, weld))
    if method == "net+gn" and model is None:
        method = "gn"  # the same here (continuation), and it needs no model
    net = load_any_model(model, device)
    if net is None and (space == "latent" or method != "gn"):  # the model store's, for A's grid size
        n = A.require_grid().size
        net = load_any_model(default_autoencoder(n) if space == "latent" else default_integrator(n), device)
    r = interpolate(A.V, A.F, B.V, B.F, steps=steps, space=space, method=method, model=net, match=match,
                    grids=(A.grid, B.grid))
    out.mkdir(parents=True, exist_ok=True)
    for k, V in enumerate(r.V):
        write_obj(out / f"step_{k:03d}.obj", V, A.F, header=f"shapemesh interp t={r.t[k]:.6g} ({space}, {method})")
    dev = length_deviation(r.V, A.F, r.t)
    jumps = {"ours": jump_ratio(r.V) if steps > 2 else 1.0,
             "vertex_blend": jump_ratio(r.V_vertex) if steps > 2 else 1.0}
    # "written_by" first: the mark that lets a later run replace this file, and no user's (fileio.made_by).
    summary = {"written_by": "shapemesh interp", "a": str(a), "b": str(b), "space": space, "method": method, "steps": steps, "t": r.t.tolist(),
               "match": r.match, "b_index": r.b_index.tolist(), "jump_ratio": jumps,
               "seconds": r.seconds, "ms_per_step": 1e3 * r.seconds / steps,
               "length_deviation": dev.tolist(),
               "vertex_blend_length_deviation": length_deviation(r.V_vertex, A.F, r.t).tolist(),
               "residual": None if r.residual is None else np.asarray(r.residual, float).tolist()}
    write_json(out / "interp.json", summary)
    if png:
        from shapemesh.render import render_strip  # matplotlib: only to draw

        # Where the two paths differ is what the picture is for: the blend's faces coloured by how far they
        # are from ours (both in A's frame and numbering), so a difference too small to see still shows.
        diag = float(np.linalg.norm(np.ptp(A.V, axis=0)))
        apart = 100 * np.linalg.norm(np.asarray(r.V_vertex) - np.asarray(r.V), axis=2) / diag
        render_strip(None, A.F, out / "strip.png", rows=[r.V, r.V_vertex],
                     row_labels=[f"{space} ({method})", "vertex blend (thesis)"],
                     titles=[f"t = {x:.2f}" for x in r.t], differences=[None, apart],
                     difference_label="distance from the row above\n(% of the diagonal)")
    return Interpolated(out=out, r=r, record=summary, deviation=dev, jumps=jumps,
                        png=out / "strip.png" if png else None)


@dataclass(frozen=True)
class SolveOptions(Options):
    """How a mesh is constrained: constrain's solver options (the service's and explore's too).

    Attributes
    ----------
    method : {'auto', 'project', 'latent'}
        'project' and 'latent' are the library's pipelines (:func:`~shapemesh.constrain.constrain_mesh`);
        'auto' runs the projection and, where it distorts and a model is at hand, the latent one too,
        keeping the better (:func:`~shapemesh.constrain.better`).
    motion : {'upright', 'rigid', 'translation', 'none'}
        What the mesh may do for free.
    up : {'x', 'y', 'z'}, optional
        The vertical [default: the constraints document's ``up``].
    allow_scale : bool
        Also a free uniform scale.
    max_stretch, max_fold : float
        The verdict's limits (an edge-length ratio >= 1; degrees of fold change >= 0).
    weight : float
        The latent search's ``w`` (> 0).
    smooth : float
        The projection's weight of a smooth change (>= 0).
    keep_detail, project_exactly : bool
        The latent pipeline's (the command's ``--no-detail``, ``--no-project`` negate them).
    """

    method: str = "auto"
    motion: str = MOTION
    up: str | None = None
    allow_scale: bool = False
    max_stretch: float = MAX_STRETCH
    max_fold: float = MAX_FOLD
    weight: float = WEIGHT
    smooth: float = SMOOTH
    keep_detail: bool = True
    project_exactly: bool = True

    def check(self):
        if self.method not in METHODS:
            raise ParameterError("method", f"must be one of {', '.join(METHODS)} (got {self.method!r})")
        if self.motion not in MOTIONS:
            raise ParameterError("motion", f"must be one of {', '.join(MOTIONS)} (got {self.motion!r})")
        for name, ok, what in (("weight", self.weight > 0, "a positive number"),
                               ("smooth", self.smooth >= 0, "a number >= 0"),
                               ("max_stretch", self.max_stretch >= 1, "a number >= 1"),
                               ("max_fold", self.max_fold >= 0, "a number of degrees >= 0")):
            value = getattr(self, name)
            if not (ok and np.isfinite(value)):
                raise ParameterError(name, f"must be {what} (got {value})")
        if self.up is not None and self.up not in ("x", "y", "z"):
            raise ParameterError("up", f"must be one of x, y, z (got {self.up!r})")
        return self


@dataclass(frozen=True)
class ConstraintFlags:
    """The constraints as the command line gives them (constrain's and explore's): a constraints file and
    the flags' text, in their spellings (:mod:`shapemesh.app.constraint_flags` reads them).

    Attributes
    ----------
    constraints : path, optional
        A constraints file (docs/formats.md), joined with the flags (the file's entries first).
    fix_point, move_point, fix_plane : tuple of str
        ``I=x,y,z``, ``I=dx,dy,dz``, ``x=0:row=0``
        (:func:`~shapemesh.app.constraint_flags.points_and_planes`), with ``row``, ``column``, ``vertices``
        for a plane without its own selection.
    hold, planar, edge_length, edge_ratio, on_curve, keep_boundary, mirror, close_to, fairness
        The other kinds (:func:`~shapemesh.app.constraint_flags.flags_to_set`).
    """

    constraints: Path | None = None
    fix_point: tuple[str, ...] = ()
    move_point: tuple[str, ...] = ()
    fix_plane: tuple[str, ...] = ()
    row: int | None = None
    column: int | None = None
    vertices: str | None = None
    hold: tuple[str, ...] = ()
    planar: tuple[str, ...] = ()
    edge_length: tuple[str, ...] = ()
    edge_ratio: tuple[str, ...] = ()
    on_curve: tuple[str, ...] = ()
    keep_boundary: bool = False
    mirror: tuple[str, ...] = ()
    close_to: tuple[str, ...] = ()
    fairness: float | None = None

    @property
    def given(self) -> bool:
        """Whether any constraint is given (a file or a flag)."""
        return any(getattr(self, f.name) not in (None, False, (), []) for f in fields(self))

    def document(self, up: str | None = None) -> ConstraintSet:
        """Every entry, the file's first (``up``: the set's vertical, else the file's, else z)."""
        return constraint_set(**self._kinds(), up=up)

    def rest(self, up: str | None = None) -> ConstraintSet:
        """The file's entries and the flags' beyond points and planes (those keep their own messages:
        :meth:`linear`)."""
        kinds = self._kinds()
        for name in ("fix_point", "move_point", "fix_plane", "row", "column", "vertices"):
            kinds.pop(name)
        return constraint_set(**kinds, up=up)

    def linear(self, V: np.ndarray, grid) -> Constraints:
        """The flags' points and planes on the mesh ``V`` (its grid ``grid``), as linear rows."""
        f = self
        return flags_to_constraints(V, grid, fix_point=f.fix_point, move_point=f.move_point, fix_plane=f.fix_plane,
                                    row=f.row, column=f.column, vertices=f.vertices)

    def title(self) -> str:
        """The points and planes as a reader says them (a picture's title)."""
        return constraints_title(self.fix_point, self.move_point, self.fix_plane, self.row, self.column,
                                 self.vertices)

    def _kinds(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class ConstrainOptions(Options):
    """``constrain``: the mesh, its constraints, how to solve, what to write.

    Attributes
    ----------
    src : path
        The mesh (.obj grid, any numbering and frame).
    flags : ConstraintFlags
        The constraints.
    solver : SolveOptions
        The method and its settings.
    model : path, optional
        Autoencoder for 'latent' and 'auto' [default: the model store's for the grid size].
    out : path, optional
        The output OBJ [default: SRC.constrained.obj].
    report : path, optional
        Where to write the JSON report.
    png : path or bool
        Where to draw the stages; True: beside ``out``, with .png.
    device : str
    weld : float, optional
    """

    src: Path
    flags: ConstraintFlags = ConstraintFlags()
    solver: SolveOptions = SolveOptions()
    model: Path | None = None
    out: Path | None = None
    report: Path | None = None
    png: Path | bool | None = None
    device: str = "auto"
    weld: float | None = None

    def check(self):
        s = self.solver.check()
        if s.method != "latent" and not (s.keep_detail and s.project_exactly):
            raise ShapemeshError("--no-detail and --no-project go with --method latent")
        if s.method == "project" and self.model is not None:
            raise ShapemeshError("--model goes with --method latent or auto; --method project uses no model")
        return self


@dataclass
class Constrained(Result):
    """A constrained mesh: the result ``r`` (a ConstrainResult) and, from :func:`constrain_file`, what it wrote.

    ``V`` (nv, 3) is in the mesh's own numbering and frame, ``status`` one of 'met', 'distorted',
    'infeasible' (or 'approximate' without the projection), ``report`` a JSON-able dict.
    """

    out: Path | None
    r: object
    constraints: Constraints
    report_path: Path | None = None
    png: Path | None = None
    design: object = None

    @property
    def V(self) -> np.ndarray:
        return self.r.V

    @property
    def status(self) -> str:
        return self.r.status

    @property
    def report(self) -> dict:
        return self.r.report

    def line(self) -> str:
        """What was met, how the shape fared, the rigid motion taken (a ``--watch`` solve's line)."""
        rep = self.report
        d, m = rep["distortion"], rep["rigid_motion"]
        moved = (f"translation {np.linalg.norm(m['translation']):.3g}, rotation {m['rotation_degrees']:.1f} deg, "
                 f"tilt {m['tilt_degrees']:.1f} deg")
        kinds = rep.get("residuals") or {}
        residual = (f"residual {rep['residual_max_over_diagonal']:.1e} of the diagonal"
                    if set(kinds) <= {"point", "plane"} else
                    "residuals " + ", ".join(f"{k} {v['max_over_mean_edge']:.1e}" for k, v in kinds.items())
                    + " of the mean edge")
        return (f"wrote {self.out}: {self.status} ({rep['method']}); {residual}; edge ratios "
                f"{d['edge_ratio_min']:.3f}..{d['edge_ratio_max']:.3f}, fold change up to "
                f"{d['fold_max_degrees']:.1f} deg, bending energy {d['bending_energy_before']:.3g} -> "
                f"{d['bending_energy_after']:.3g}; rigid motion: {moved}; {rep['seconds']:.2f} s")

    def summary(self) -> str:
        given = len(self.constraints) or (self.design is not None and self.design.nonlinear)
        return (self.line() + (f"; {self.report_path}" if self.report_path else "")
                + (f"; {self.png}" if self.png else "")
                + ("" if given else " (no constraints given: the output is the input)"))

    def verdict_error(self) -> ShapemeshError | None:
        """The verdict as the error the command exits with (code 3): distorted or infeasible; None if met."""
        return self.r.failure(str(self.report_path) if self.report_path else None)

    def to_json(self) -> dict:
        return jsonable({"out": self.out, "status": self.status, "report_path": self.report_path, "png": self.png,
                         "report": self.report})


def with_references(cs: ConstraintSet, nv: int) -> ConstraintSet:
    """``cs`` with every ``close-to`` reference file read into its vertices (checked: the same vertex count)."""
    items = []
    for c in cs.items:
        if isinstance(c, CloseTo) and c.vertices is None:
            ref = read_obj(existing_file(Path(c.reference)))
            if len(ref.V) != nv:
                raise ShapemeshError(f"{c.label}: the reference {c.reference} has {len(ref.V)} vertices, the mesh "
                                     f"{nv}: closeness is vertex to vertex, in the file's numbering")
            c = replace(c, vertices=tuple(map(tuple, np.asarray(ref.V, float))))
        items.append(c)
    return ConstraintSet(up=cs.up, items=items)


def solve(V, F, document, options: SolveOptions | None = None, *, model=None, start=None, grid=None,
          linear: Constraints | None = None, tol: float | None = None, **settings) -> Constrained:
    """Constrain a mesh by a constraints document: the one call the CLI and the service share.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh, in its own numbering and frame (a grid).
    document : dict or ConstraintSet
        A constraints document (docs/formats.md, "Constraints file"); ``close-to`` references are
        read here (paths relative to the working folder; :func:`~shapemesh.constrain.document.load_constraints`
        makes a file's relative to the file).
    options : SolveOptions, optional
        The method and its settings [default: ``SolveOptions()``, 'auto'].
    **settings
        Fields of :class:`SolveOptions` to change (``method="project"``, ``motion="rigid"``, ...).
    model : LoadedModel, StoreModel or None
        An autoencoder for 'latent' and 'auto'; a :class:`StoreModel` is loaded only where it is used
        ('auto': only where the projection distorts).
    start : (nv, 3) array, optional
        A warm start (a drag step from the previous solution).
    tol : float, optional
        The projection's stop, for a live drag's intermediate steps (:func:`constrain_mesh`'s).
    grid : GridMap, optional
        The mesh's grid, if already recognised.
    linear : Constraints, optional
        Points and planes already built (the command line's), joined to the document's.

    Returns
    -------
    Constrained
        ``.V``, ``.status`` ('met', 'distorted', 'infeasible'), ``.report``.
    """
    o = (options or SolveOptions()).replace(**settings)
    cs = read_document(document)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if grid is None:
        grid = recognise_grid(F, len(V), V)
    design = resolve(with_references(cs, len(V)), V, F, grid, linear=linear)
    kw = dict(weight=o.weight, smooth=o.smooth, project_exactly=o.project_exactly, keep_detail=o.keep_detail,
              motion=o.motion, allow_scale=o.allow_scale, max_stretch=o.max_stretch, max_fold=o.max_fold, grid=grid,
              up=o.up or cs.up, design=design, start=start, tol=tol)
    if o.method == "auto":
        r = solve_auto(V, F, model, design.linear, **kw)
    else:
        net = (model.load() if isinstance(model, StoreModel) else model) if o.method == "latent" else None
        r = constrain_mesh(V, F, net, design.linear, method=o.method, **kw)
    if not np.isfinite(r.V).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: the targets are too far "
                             "from the mesh for the model; move them closer")
    r.report["constraints_document"] = cs.to_document()
    return Constrained(out=None, r=r, constraints=design.linear, design=design)


def solve_auto(V, F, model, constraints: Constraints, *, grid, **kw):
    """'auto': the projection; only where it distorts and a model is at hand, the latent pipeline too, keeping
    :func:`~shapemesh.constrain.better` of the two.

    ``model`` is a LoadedModel, a :class:`StoreModel` (loaded here, only then) or None; one for another grid
    size than the mesh's is not tried. The report adds ``method_asked`` ('auto') and ``stretch_tried`` (each
    pipeline's stretch; ``latent`` None where no model was at hand), and ``seconds`` counts both.
    """
    t_all = time.perf_counter()
    first = constrain_mesh(V, F, None, constraints, method="project", grid=grid, **kw)
    tried = {"project": first.report["distortion"]["stretch"]}
    best = first
    if first.status == "distorted":
        net = model.load() if isinstance(model, StoreModel) else model
        if net is not None and net.kind == "autoencoder" and grid.oriented(net.size) is not None:
            second = constrain_mesh(V, F, net, constraints, method="latent", grid=grid, **kw)
            tried["latent"] = second.report["distortion"]["stretch"]
            best = better(first, second)
        else:
            tried["latent"] = None  # no model for this grid: the learned space was not tried
    best.report.update(method_asked="auto", stretch_tried=tried, seconds=time.perf_counter() - t_all)
    return best


def constraint_set(*, constraints=None, fix_point=None, move_point=None, fix_plane=None, row=None, column=None,
                   vertices=None, up: str | None = None, **flags) -> ConstraintSet:
    """The constraints file (``constraints``, a path) joined with the flags' entries (file first); ``up``, when
    given, is the set's vertical (else the file's, else z)."""
    cs = flags_to_set(fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row, column=column,
                      vertices=vertices, **flags)
    if constraints is not None:
        f = load_constraints(constraints)
        return ConstraintSet(up=up or f.up, items=[*f.items, *cs.items])
    return ConstraintSet(up=up or "z", items=cs.items)


@dataclass
class PrintedConstraints(Result):
    """``--print-constraints``: the constraints document's JSON ``text``, written to ``path`` (as given; None:
    stdout's)."""

    text: str
    path: str | None

    def summary(self) -> str:
        return f"wrote {self.path}"


def print_constraints(flags: ConstraintFlags, path=None, up: str | None = None) -> PrintedConstraints:
    """``--print-constraints``: the document of the constraints given, written to ``path`` ('-' or None: returned
    only). Nothing else is checked: the flags alone make the document."""
    cs = flags.document(up)
    if path not in (None, "-"):
        check_output(path, force_suffix=(".json",))
    text = dump_constraints(cs, None if path in (None, "-") else path)
    return PrintedConstraints(text=text, path=None if path in (None, "-") else str(path))


def constrain_file(options: ConstrainOptions) -> Constrained:
    """Constrain a mesh file (points, planes, planar faces, edge bounds, curves, symmetry, soft terms); write the
    OBJ (and a JSON report, a PNG).

    Parameters
    ----------
    options : ConstrainOptions

    Returns
    -------
    Constrained
        Its ``status`` is 'distorted' when the constraints were met only by distorting beyond
        ``max_stretch``, 'infeasible' when some kind could not be met (the outputs are written all the same);
        :meth:`Constrained.verdict_error` is then the error the command exits with.
    """
    o = options.check()
    src, s, flags, model, report, png = Path(o.src), o.solver, o.flags, o.model, o.report, o.png
    # Points and planes of the flags keep their own messages; every other entry is resolved with the file's.
    rest = flags.rest(s.up)
    if o.out is None:  # a default name: it may replace only an earlier constrain's output
        out = refuse_replacing_unmade(src.with_name(src.stem + ".constrained.obj"), "constrain", "give -o OUT.obj")
    else:
        out = o.out
    out = Path(out)
    check_output(out, src, force_suffix=(".obj", ".3dm"))
    if png is True:
        png = out.with_suffix(".png")
    if report:
        check_output(report, src, force_suffix=(".json",))
    if png:
        check_output(png, src, force_suffix=(".png",))
    user = UserMesh.read(src, weld_for(src, o.weld))
    grid = user.require_grid()
    C = flags.linear(user.V, grid)
    # The model, resolved here: the file (or the store's) loaded and checked now, before any work, where
    # 'latent' needs it or one was named; 'auto' without one loads the store's only if the projection distorts.
    if s.method == "latent" or model is not None:
        net = checked_autoencoder(model, grid.size, o.device, f"--method {s.method}")
    else:
        net = StoreModel(grid.size, o.device) if s.method == "auto" else None
    c = solve(user.V, user.F, rest, s, model=net, grid=grid, linear=C)
    r = c.r
    r.report["constraints_document"] = flags.document(s.up).to_document()
    if model is not None or r.report["method"] == "latent":
        r.report["model"] = str(model) if model is not None else "model store"
    write_obj(out, r.V, user.F, header=f"shapemesh constrain {src.name} ({r.status})")
    if report:
        write_json(report, r.report)
    if png:
        from shapemesh.render import render_constrained  # matplotlib: only to draw

        C = c.constraints
        index, targets = C.points
        stages = {"input": user.V}
        if r.V_latent is not None:
            stages["latent search"] = r.V_latent
        if r.V_latent is None or s.project_exactly:
            stages[f"result ({r.status})"] = r.V
        render_constrained(stages, user.F, png, index=C.index, targets=targets if len(targets) else None,
                           points_index=index, planes=[_drawn_plane(n, d) for n, d in C.planes] or None,
                           title=flags.title())
    return Constrained(out=out, r=r, constraints=c.constraints, report_path=report, png=png, design=c.design)


def _step_title(s: float, steps: int, extent: float, basis: str) -> str:
    """An explore column's title: step ``s`` of ``steps`` in the direction's units (``extent`` at the last)."""
    if s == 0:
        return "the design"
    value = s / steps * extent
    return f"{value:+.2g} sd" if basis == "data" else f"{5 * value:+.2g}% of the side"


def constraints_title(fix_point=None, move_point=None, fix_plane=None, row=None, column=None,
                      vertices=None, width: int = 70) -> str:
    """The constraints as a reader says them, for a picture's title: ``column 0 onto the plane x = -1.2``,
    ``vertex 40 moved by (0, 0, 0.5)``; wrapped at ``width`` characters."""
    import textwrap

    from shapemesh.render import plane_label

    parts = []
    for text in fix_plane or []:
        plane, _, sel = text.partition(":")
        if sel:
            what, _, which = sel.partition("=")
        else:
            what, which = next(((w, str(v)) for w, v in (("row", row), ("column", column), ("vertices", vertices))
                                if v is not None), ("vertices", "given"))
        lhs, _, rhs = plane.partition("=")
        try:
            axis = lhs.strip().lower() if lhs.strip().lower() in ("x", "y", "z") else \
                tuple(float(c) for c in lhs.split(","))
            equation = plane_label(axis, float(rhs))
        except ValueError:
            equation = plane
        parts.append(f"{what} {which} onto the plane {equation}")
    held = [t.partition("=") for t in fix_point or []]
    if len(held) > 2:
        parts.append(f"vertices {', '.join(i for i, _, _ in held)} held at points")
    else:
        parts += [f"vertex {i} at ({p.replace(',', ', ')})" for i, _, p in held]
    parts += [f"vertex {i} moved by ({d.replace(',', ', ')})" for i, _, d in (t.partition("=")
                                                                             for t in move_point or [])]
    return "\n".join(textwrap.wrap("; ".join(parts) or "no constraints", width))


def _drawn_plane(normal: np.ndarray, offset: float):
    """A plane as the renderer takes it: ('x', value) for an axis plane, else (normal, offset)."""
    k = np.flatnonzero(np.abs(normal) == 1.0)
    return ("xyz"[k[0]], offset * normal[k[0]]) if len(k) else (tuple(normal), offset)


@dataclass(frozen=True)
class ReconstructOptions(Options):
    """``reconstruct``: meshes sent through the learned shape space.

    Attributes
    ----------
    src : path
        A featurized dataset (.h5) or a grid mesh (.obj, any numbering and frame).
    model : path, optional
        Autoencoder [default: the model store's for the grid size].
    out : path, optional
        Write the reconstructions: .obj for a mesh, .h5 for a dataset (with ``error`` per mesh).
    split : {'val', 'train', 'all'}, limit : int, optional
        A dataset's meshes.
    method : {'net+gn', 'net'}
    json_path : path, optional
        Write the summary (errors per mesh) as JSON.
    workers : int
        Processes for Gauss-Newton (at most the cores and the meshes).
    device : str
    weld : float, optional
    """

    src: Path
    model: Path | None = None
    out: Path | None = None
    split: str = "val"
    limit: int | None = None
    method: str = "net+gn"
    json_path: Path | None = None
    workers: int = 1
    device: str = "auto"
    weld: float | None = None

    @property
    def is_obj(self) -> bool:
        return Path(self.src).suffix.lower() == ".obj"

    def check(self):
        if self.method not in ("net+gn", "net"):
            raise ParameterError("method", f"must be net+gn or net (got {self.method!r})")
        if self.limit is not None and self.limit < 1:
            raise ParameterError("limit", f"must be at least 1 (got {self.limit})")
        if self.workers < 1:
            raise ParameterError("workers", f"must be at least 1 (got {self.workers})")
        if not self.is_obj and self.split not in ("val", "train", "all"):  # a mesh has no split
            raise ParameterError("split", f"must be val, train or all (got {self.split!r})")
        return self


@dataclass
class Reconstructed(Result):
    """What :func:`reconstruct_file` measured (``record``, as in its JSON) and wrote (``out``, ``json_path``)."""

    record: dict
    error: np.ndarray
    src: Path
    split: str | None = None
    out: Path | None = None
    json_path: Path | None = None
    mesh: object = field(default=None)  # the MeshReconstruction of an OBJ input

    def summary(self) -> str:
        if self.mesh is not None:
            r = self.mesh
            line = (f"{self.src.name}: reconstruction error {100 * r.error:.2f}% of the diagonal (RMS {r.rms:.3g}, "
                    f"largest vertex distance {r.max_distance:.3g}, in the file's units)")
        else:
            err, s = self.error, self.record
            line = (f"{s['meshes']} meshes of {self.src.name} ({self.split}): reconstruction error mean "
                    f"{100 * err.mean():.2f}%, median {100 * np.median(err):.2f}%, max {100 * err.max():.2f}% of the "
                    f"diagonal; {s['over_0.5%']} over 0.5%")
        return line + (f"; wrote {self.out}" if self.out else "") + (f"; {self.json_path}" if self.json_path else "")

    def to_json(self) -> dict:
        """The JSON record (``--json``'s), and the files written."""
        return jsonable({**self.record, "out": self.out, "json_path": self.json_path})


def reconstruct_file(options: ReconstructOptions, progress: Progress = no_progress) -> Reconstructed:
    """Send meshes through the learned shape space (encode, decode, integrate) and measure how far they come back.

    Parameters
    ----------
    options : ReconstructOptions
    progress : Progress
        The meshes' progress bar (a dataset's).

    Returns
    -------
    Reconstructed
        ``error``: (meshes,) RMS vertex distance after the best rigid alignment over the bounding-box diagonal.
    """
    from shapemesh.shape_space import reconstruct_dataset, reconstruct_mesh  # torch: the learned space

    o = options.check()
    src, model, out, split, limit, method, json_path = (Path(o.src), o.model, o.out, o.split, o.limit, o.method,
                                                        o.json_path)
    device, workers, is_obj = o.device, o.workers, o.is_obj
    weld = weld_for(src, o.weld)
    if out is not None:
        check_output(out, src, *([model] if model else []), force_suffix=(".obj",) if is_obj else (".h5", ".hdf5"))
    if json_path is not None:
        check_output(json_path, src, force_suffix=(".json",))
    mesh = None
    if is_obj:
        user = UserMesh.read(src, weld)
        net = checked_autoencoder(model, user.require_grid(hint=False).size, device, "reconstruct")
        mesh = reconstruct_mesh(user.V, user.F, net, method=method, grid=user.grid)
        summary = {"source": str(src), "model": str(model or "model store"), "method": method, "meshes": 1,
                   "error": [mesh.error], "mean_error": mesh.error, "rms": mesh.rms, "max_distance": mesh.max_distance}
        if out is not None:
            write_obj(out, mesh.V, user.F, header=f"shapemesh reconstruct {src.name}: error {100 * mesh.error:.3f}% "
                      "of the diagonal")
        err = np.array([mesh.error])
    else:
        from shapemesh.data.store import open_dataset, write_meshes  # h5py: a dataset's
        from shapemesh.nn.checkpoint import check_layout

        with open_dataset(src) as ds:
            idx = ds.split(split)[:limit]
            if len(idx) == 0:
                raise ShapemeshError(f"split {split!r} of {src} holds no meshes")
            V, X, F, size = ds.vertices(idx), ds.features(idx), ds.faces, ds.size
            layout = ds.layout()
        net = checked_autoencoder(model, size, device, "reconstruct")
        check_layout(net, layout, size, source=str(src))
        workers = cap_workers(workers, len(idx))  # at most the cores and the meshes, as integrate and eval
        with progress(len(idx), f"reconstruct ({method})") as advance:
            W, err = reconstruct_dataset(V, X, net, method=method, workers=workers, progress=advance)
        if out is not None:
            write_meshes(out, W, F, size=size, settings={"reconstructed_from": str(src), "split": split,
                                                        "method": method, "model": str(model or "model store")},
                         source_index=idx, error=err)
        summary = {"source": str(src), "model": str(model or "model store"), "method": method, "split": split,
                   "meshes": len(idx), "source_index": idx.tolist(), "error": err.tolist(),
                   "mean_error": float(err.mean()), "median_error": float(np.median(err)),
                   "max_error": float(err.max()), "over_0.5%": int((err > 0.005).sum()),
                   "over_1%": int((err > 0.01).sum())}
    if json_path is not None:
        write_json(json_path, summary)
    return Reconstructed(record=summary, error=err, src=src, split=None if is_obj else split,
                         out=None if out is None else Path(out),
                         json_path=None if json_path is None else Path(json_path), mesh=mesh)


EXPLORE_BASES = ("data", "jacobian", "tangent")


@dataclass(frozen=True)
class ExploreOptions(Options):
    """``explore``: K alternatives that all meet the constraints (:attr:`alternatives`: with ``k``, any
    constraint or ``basis`` 'tangent'), or a walk along the main directions of the learned shape space.

    Attributes
    ----------
    src : path
        The design (.obj grid, any numbering and frame).
    out : path
        The output folder.
    k : int, optional
        How many alternatives [default 8 where :attr:`alternatives`].
    basis : {'tangent', 'data', 'jacobian'}, optional
        'tangent': the least shape-energy directions inside the constraints' tangent space (no model, the
        alternatives' default); 'data', 'jacobian': the learned space's
        (:func:`shapemesh.shape_space.latent_directions`; 'data' the walk's default).
    seed : int
        The random combinations' seed (alternatives).
    candidates : int
        How many random combinations to project and choose from (spread over four step sizes).
    max_stretch, max_fold : float
        Drop candidates that stretch or shrink an edge of the design by more than this factor, or turn a
        hinge by more than this many degrees.
    flags : ConstraintFlags
        The constraints, as constrain takes them.
    motion, up, smooth
        As constrain's (the free motions, the vertical, the shape energy's smoothness weight).
    model : path, optional
        Autoencoder for the learned bases [default: the model store's for the grid size].
    directions : int, optional
        How many directions to walk [default 4] or to combine [default 8] (below the model's latent size).
    steps, extent
        The walk's steps each way and its last step (:func:`shapemesh.shape_space.explore`'s).
    png : bool
        The walk's picture (the alternatives' is always drawn).
    device : str
    weld : float, optional
    """

    src: Path
    out: Path
    k: int | None = None
    basis: str | None = None
    seed: int = 0
    candidates: int = 32
    max_stretch: float = MAX_STRETCH
    max_fold: float = MAX_FOLD
    flags: ConstraintFlags = ConstraintFlags()
    motion: str = MOTION
    up: str | None = None
    smooth: float = SMOOTH
    model: Path | None = None
    directions: int | None = None
    steps: int = 3
    extent: float = 2.0
    png: bool = False
    device: str = "auto"
    weld: float | None = None

    @property
    def alternatives(self) -> bool:
        """K alternatives (with ``k``, constraints or the tangent basis), else the walk."""
        return self.k is not None or self.flags.given or self.basis == "tangent"

    @property
    def settings(self) -> dict:
        """``k``, ``basis`` and ``directions`` with the mode's defaults."""
        if self.alternatives:
            return {"k": 8 if self.k is None else self.k, "basis": self.basis or "tangent",
                    "directions": 8 if self.directions is None else self.directions}
        return {"k": None, "basis": self.basis or "data", "directions": 4 if self.directions is None
                else self.directions}

    @property
    def solver(self) -> SolveOptions:
        """The centre's solve: constrain's projection with these limits and free motions."""
        return SolveOptions(method="project", motion=self.motion, up=self.up, max_stretch=self.max_stretch,
                            max_fold=self.max_fold, smooth=self.smooth)

    def check(self):
        d = self.settings
        basis, k, directions = d["basis"], d["k"], d["directions"]
        if self.alternatives:
            if basis not in EXPLORE_BASES:
                raise ParameterError("basis", f"must be one of {', '.join(EXPLORE_BASES)} (got {basis!r})")
        elif basis not in EXPLORE_BASES[:2]:  # the walk is the learned space's
            raise ParameterError("basis", f"must be one of {', '.join(EXPLORE_BASES[:2])} (got {basis!r})")
        for name, value in (("k", k), ("directions", directions)) if self.alternatives else (("directions", directions),):
            if value < 1:
                raise ParameterError(name, f"must be at least 1 (got {value})")
        if not self.alternatives:
            if self.steps < 1:
                raise ParameterError("steps", f"must be at least 1 (got {self.steps})")
            if not (np.isfinite(self.extent) and self.extent > 0):
                raise ParameterError("extent", f"must be a positive number (got {self.extent})")
            return self
        if self.candidates < k:
            raise ParameterError("candidates", f"must be at least k = {k} (got {self.candidates})")
        if not (np.isfinite(self.max_stretch) and self.max_stretch >= 1):
            raise ParameterError("max_stretch", f"must be a number >= 1 (got {self.max_stretch})")
        if basis == "tangent" and self.model is not None:
            raise ShapemeshError("--model goes with --basis data or jacobian; --basis tangent uses no model")
        self.solver.check()
        return self


def check_latent_directions(directions: int, net) -> None:
    """``directions`` below the model's latent size (both modes of explore)."""
    if directions >= net.config.latent:
        raise ParameterError("directions", f"must be below the model's latent size {net.config.latent} (got "
                             f"{directions})")


@dataclass
class Explored(Result):
    """What the walk of :func:`explore_file` wrote into ``out``: ``names[k][j]``, direction k's step j; the walk
    ``r``; explore.json's ``record``."""

    out: Path
    r: object
    names: list[list[str]]
    record: dict
    png: Path | None

    def summary(self) -> str:
        r, n = self.r, self.record["directions"]
        return (f"wrote {n} x {len(r.t)} meshes to {self.out}/ in {r.seconds:.2f} s; the last steps move the design "
                "by " + ", ".join(f"{100 * r.displacement[k, -1]:.1f}%" for k in range(n))
                + f" of its diagonal (the design's own reconstruction error: {100 * r.reconstruction_error:.2f}%)"
                + (f"; {self.png}" if self.png else ""))

    def to_json(self) -> dict:
        return jsonable({**self.record, "out": self.out, "png": self.png})


@dataclass
class ExploredAlternatives(Result):
    """What :func:`explore_file` wrote into ``out`` for K alternatives: alt_01.obj ... (``names``), design.obj,
    explore.json (``record``), explore.png; ``alternatives`` the library's result, ``centre`` the constrained
    design."""

    out: Path
    alternatives: object
    centre: Constrained
    names: list[str]
    record: dict
    png: Path | None

    def summary(self) -> str:
        s = self.record
        stretch = max(r["change"]["stretch"] for r in s["alternatives"])
        worst = max(max((v["max_over_mean_edge"] for v in r["residuals"].values()), default=0.0)
                    for r in s["alternatives"])
        return (f"wrote {len(self.names)} alternatives ({s['basis']}) to {self.out}/ in {s['seconds']['total']:.2f} s: "
                f"diversity {100 * s['diversity']:.2f}% of the diagonal, stretch against the design up to "
                f"{stretch:.3f}, residuals up to {worst:.1e} of the mean edge; {s['feasible']} of {s['candidates']} "
                f"candidates feasible within the limits ({s['failed']} failed); {self.out / 'explore.png'}")

    def to_json(self) -> dict:
        return jsonable({**self.record, "out": self.out, "png": self.png})


def explore_file(options: ExploreOptions) -> Explored | ExploredAlternatives:
    """Explore around a design: K alternatives that all meet its hard constraints (OUT/alt_01.obj ...,
    OUT/design.obj: the design constrained, the centre; OUT/explore.json: each one's distortion report;
    OUT/explore.png), or a walk along the main directions of the learned shape space (OUT/dK_+S.obj,
    explore.json and, with ``png``, explore.png).

    Parameters
    ----------
    options : ExploreOptions

    Returns
    -------
    ExploredAlternatives (:attr:`ExploreOptions.alternatives`) or Explored
    """
    o = options.check()
    return _alternatives(o) if o.alternatives else _walk(o)


def _walk(o: ExploreOptions) -> Explored:
    from shapemesh.shape_space import explore as walk  # torch: the learned space

    src, out, model = Path(o.src), Path(o.out), o.model
    directions, steps, extent, basis, png = o.settings["directions"], o.steps, o.extent, o.settings["basis"], o.png
    _output_folder(out)
    user = UserMesh.read(src, weld_for(src, o.weld))
    net = checked_autoencoder(model, user.require_grid(hint=False).size, o.device, "explore")
    check_latent_directions(directions, net)
    check_count("steps", steps, directions * (2 * steps + 1), len(user.V), per=2 * directions)
    if png:
        check_panels("steps", steps, directions * (2 * steps + 1))
    names = [[f"d{k + 1}_{s:+d}.obj" for s in range(-steps, steps + 1)] for k in range(directions)]
    refuse_overwriting_inputs(out, [n for row in names for n in row] + (["explore.png"] if png else [])
                              + ["explore.json"], "explore", src, model)
    r = walk(user.V, user.F, net, directions=directions, steps=steps, extent=extent, basis=basis, grid=user.grid)
    out.mkdir(parents=True, exist_ok=True)
    for k, row in enumerate(names):
        for j, name in enumerate(row):
            write_obj(out / name, r.V[k, j], user.F, header=f"shapemesh explore {src.name}: direction {k + 1}, "
                      f"step {int(r.t[j]):+d}")
    summary = {"written_by": "shapemesh explore", "source": str(src), "model": str(model or "model store"),
               "basis": basis, "directions": directions,
               "steps": r.t.tolist(), "extent": extent, "latent_directions": r.directions.tolist(),
               "latent_step": r.scale.tolist(), "displacement": r.displacement.tolist(),
               "reconstruction_error": r.reconstruction_error, "seconds": r.seconds, "files": names}
    write_json(out / "explore.json", summary)
    if png:
        from shapemesh.render import render_strip  # matplotlib: only to draw

        render_strip(None, user.F, out / "explore.png", rows=list(r.V),
                     row_labels=[f"direction {k + 1}" for k in range(directions)],
                     titles=[_step_title(s, steps, extent, basis) for s in r.t],
                     title=f"{src.name}: the shape space around it, steps in "
                           + ("standard deviations of the training data along each direction" if basis == "data"
                              else "% of the grid's side of vertex motion"))
    return Explored(out=out, r=r, names=names, record=summary, png=out / "explore.png" if png else None)


def _alternatives(o: ExploreOptions) -> ExploredAlternatives:
    from shapemesh.constrain.explore import explore_design

    src, out, model, flags, png = Path(o.src), Path(o.out), o.model, o.flags, True
    k, basis, directions = o.settings["k"], o.settings["basis"], o.settings["directions"]
    seed, candidates, max_stretch, max_fold, motion, smooth = (o.seed, o.candidates, o.max_stretch, o.max_fold,
                                                               o.motion, o.smooth)
    _output_folder(out)
    names = [f"alt_{i + 1:02d}.obj" for i in range(k)]
    refuse_overwriting_inputs(out, names + ["design.obj"] + (["explore.png"] if png else []) + ["explore.json"],
                              "explore", src, model, flags.constraints)
    rest = flags.rest(o.up)
    user = UserMesh.read(src, weld_for(src, o.weld))
    grid = user.require_grid()
    C = flags.linear(user.V, grid)
    net = None
    if basis != "tangent":
        net = checked_autoencoder(model, grid.size, o.device, f"explore --basis {basis}")
        check_latent_directions(directions, net)
    centre = solve(user.V, user.F, rest, o.solver.replace(up=rest.up), grid=grid, linear=C)
    if centre.status == "infeasible":
        # constrain's line (its message as raised: parameters still marked for the CLI to spell), less what it
        # says of constrain's output
        line = centre.r.failure().args[0]
        raise Infeasible(line.split("; the output is written")[0] + ": nothing to explore around")
    per_step = max(1, -(-candidates // 4))
    vertical = np.eye(3)["xyz".index(rest.up or "z")]
    alt = explore_design(user.V, centre.V, user.F, centre.design, grid, basis=basis, k=k, seed=seed,
                         directions=directions, per_step=per_step, max_stretch=max_stretch, max_fold=max_fold,
                         motion=motion, up=vertical, smooth=smooth, model=net)
    if len(alt.V) == 0:
        raise ShapemeshError(f"no candidate met the constraints within --max-stretch {max_stretch:g} and --max-fold "
                             f"{max_fold:g} ({alt.summary['failed']} failed, {alt.summary['over_stretched']} stretched "
                             f"and {alt.summary['over_folded']} folded beyond them): raise the limits or relax the "
                             "constraints")
    out.mkdir(parents=True, exist_ok=True)
    names = names[:len(alt.V)]
    write_obj(out / "design.obj", centre.V, user.F, header=f"shapemesh explore {src.name}: the design, constrained "
              f"({centre.status})")
    for i, (name, V) in enumerate(zip(names, alt.V)):
        write_obj(out / name, V, user.F, header=f"shapemesh explore {src.name}: alternative {i + 1} ({basis})")
    # "written_by" first: the mark that lets a later run replace this file (fileio.made_by).
    summary = {"written_by": "shapemesh explore", "source": str(src), "basis": basis, "k": k, "seed": seed,
               "directions": directions,
               "model": None if basis == "tangent" else str(model or "model store"),
               "constraints_document": flags.document(o.up).to_document(),
               "design": {"file": "design.obj", "status": centre.status, "distortion": centre.report["distortion"],
                          "residuals": centre.report.get("residuals")},
               **{key: v for key, v in alt.summary.items() if key != "basis"},
               "files": names, "alternatives": alt.reports}
    write_json(out / "explore.json", summary)
    if png:
        from shapemesh.render import render_strip  # matplotlib: only to draw

        n = len(alt.V)
        half = -(-n // 2) if n > 4 else n
        rows = [[centre.V, *alt.V[:half]]] + ([[centre.V, *alt.V[half:]]] if n > 4 else [])
        labels = [f"alt 1-{half}"] + ([f"alt {half + 1}-{n}"] if n > 4 else [])
        titles = ["design"] + [f"+{i + 1}" for i in range(half)]
        render_strip(None, user.F, out / "explore.png", rows=rows, titles=titles, row_labels=labels,
                     title=f"{src.name}: {len(alt.V)} alternatives ({basis}), diversity "
                     f"{100 * alt.summary['diversity']:.1f}% of the diagonal")
    return ExploredAlternatives(out=out, alternatives=alt, centre=centre, names=names, record=summary,
                                png=out / "explore.png" if png else None)
