"""interp, constrain, reconstruct and explore: new shapes from a user's meshes and the learned shape space.

Each function reads the user's mesh once (:class:`~shapemesh.user_mesh.UserMesh`: its grid recognised
once), finds the model (``model`` or the model store's for the grid size), calls the library and writes
the outputs in the user's frame and numbering.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from shapemesh.app.common import (Progress, cap_workers, check_count, check_output, check_panels, no_progress,
                                  weld_for, write_json)
from shapemesh.user_mesh import UserMesh
from shapemesh.constrain import METHODS as CONSTRAIN_METHODS
from shapemesh.constrain import MAX_FOLD, MOTION, MOTIONS, SMOOTH, Constraints, build_constraints, constrain_mesh
from shapemesh.constrain.document import CloseTo, ConstraintSet, dump_constraints, load_constraints, read_document
from shapemesh.constrain.kinds import resolve
from shapemesh.data.store import open_dataset, write_meshes
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import check_writable, existing_file, made_by, refuse_replacing_unmade
from shapemesh.interp import Interpolation, interpolate, jump_ratio, length_deviation
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.topology import recognise_grid
from shapemesh.nn.checkpoint import check_layout, load_model
from shapemesh.nn.device import resolve_device
from shapemesh.shape_space import BASES, reconstruct_dataset, reconstruct_mesh
from shapemesh.shape_space import explore as walk
from shapemesh.store import default_autoencoder, default_integrator, find_entry


def load_any_model(path: Path | None, device: str):
    """An integrator or an autoencoder model file (a LoadedModel), or None."""
    if path is None:
        return None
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


def autoencoder_for(model: Path | None, method: str, size: GridSize, device: str):
    """What ``constrain_mesh`` takes as its model: a loaded autoencoder, or a loader called only when needed.

    ``method`` 'latent' (or a ``model`` given) loads and checks it now, before any work; 'auto' without
    a model loads the store's only if the projection distorts, and does without when the store has none.
    """
    def load():
        if model is None and method == "auto" and find_entry(size) is None:
            return None  # auto without a model: the projection alone
        return checked_autoencoder(model, size, device, f"--method {method}")

    return load() if method == "latent" or model is not None else load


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


@dataclass
class Interpolated:
    """What :func:`interpolate_files` wrote into ``out``: the steps (``r``), the summary (interp.json)."""

    out: Path
    r: Interpolation
    summary: dict
    deviation: np.ndarray
    jumps: dict
    png: Path | None


def interpolate_files(a, b, out, *, model=None, steps: int = 8, space: str = "features", method: str = "gn",
                      match: str = "auto", png: bool = False, device: str = "auto",
                      weld: float | None = None) -> Interpolated:
    """Interpolate from mesh A to mesh B; write OUT/step_000.obj ... (A's numbering), OUT/interp.json and,
    with ``png``, OUT/strip.png.

    Parameters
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

    Returns
    -------
    Interpolated
    """
    a, b, out = Path(a), Path(b), Path(out)
    if steps < 2:
        raise ParameterError("steps", f"must be at least 2 (A and B themselves), got {steps}")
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
    return Interpolated(out=out, r=r, summary=summary, deviation=dev, jumps=jumps,
                        png=out / "strip.png" if png else None)


@dataclass
class Constrained:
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


def _check_options(method, motion, weight, smooth, max_stretch, max_fold):
    if method not in CONSTRAIN_METHODS:
        raise ParameterError("method", f"must be one of {', '.join(CONSTRAIN_METHODS)} (got {method!r})")
    if motion not in MOTIONS:
        raise ParameterError("motion", f"must be one of {', '.join(MOTIONS)} (got {motion!r})")
    for name, value, ok, what in (("weight", weight, weight > 0, "a positive number"),
                                  ("smooth", smooth, smooth >= 0, "a number >= 0"),
                                  ("max_stretch", max_stretch, max_stretch >= 1, "a number >= 1"),
                                  ("max_fold", max_fold, max_fold >= 0, "a number of degrees >= 0")):
        if not (ok and np.isfinite(value)):
            raise ParameterError(name, f"must be {what} (got {value})")


def solve(V, F, document, *, model=None, method: str = "auto", start=None, grid=None, max_stretch: float = 1.25,
          max_fold: float = MAX_FOLD, motion: str = MOTION, up: str | None = None, smooth: float = SMOOTH,
          weight: float = 1e4, allow_scale: bool = False, keep_detail: bool = True, project_exactly: bool = True,
          linear: Constraints | None = None, tol: float | None = None) -> Constrained:
    """Constrain a mesh by a constraints document: the one call the CLI and the service share.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh, in its own numbering and frame (a grid).
    document : dict or ConstraintSet
        A constraints document (docs/formats.md, "Constraints file"); ``close-to`` references are
        read here (paths relative to the working folder; :func:`~shapemesh.constrain.document.load_constraints`
        makes a file's relative to the file).
    model : LoadedModel, callable() -> LoadedModel, or None
        An autoencoder for 'latent' and 'auto' (a callable is called only when needed).
    method : {'auto', 'project', 'latent'}
    start : (nv, 3) array, optional
        A warm start (a drag step from the previous solution).
    tol : float, optional
        The projection's stop, for a live drag's intermediate steps (:func:`constrain_mesh`'s).
    grid : GridMap, optional
        The mesh's grid, if already recognised.
    max_stretch, max_fold : float
        The verdict's limits (an edge-length ratio; degrees of fold change).
    up : {'x', 'y', 'z'}, optional
        The vertical [default: the document's ``up``].
    motion, smooth, weight, allow_scale, keep_detail, project_exactly
        As :func:`~shapemesh.constrain.constrain_mesh`'s.
    linear : Constraints, optional
        Points and planes already built (the command line's), joined to the document's.

    Returns
    -------
    Constrained
        ``.V``, ``.status`` ('met', 'distorted', 'infeasible'), ``.report``.
    """
    _check_options(method, motion, weight, smooth, max_stretch, max_fold)
    cs = read_document(document)
    if up is not None and up not in ("x", "y", "z"):
        raise ParameterError("up", f"must be one of x, y, z (got {up!r})")
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if grid is None:
        grid = recognise_grid(F, len(V), V)
    design = resolve(with_references(cs, len(V)), V, F, grid, linear=linear)
    r = constrain_mesh(V, F, model, design.linear, method=method, weight=weight, smooth=smooth,
                       project_exactly=project_exactly, keep_detail=keep_detail, motion=motion,
                       allow_scale=allow_scale, max_stretch=max_stretch, max_fold=max_fold, grid=grid,
                       up=up or cs.up, design=design, start=start, tol=tol)
    if not np.isfinite(r.V).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: the targets are too far "
                             "from the mesh for the model; move them closer")
    r.report["constraints_document"] = cs.to_document()
    return Constrained(out=None, r=r, constraints=design.linear, design=design)


def constraint_set(*, constraints=None, fix_point=None, move_point=None, fix_plane=None, row=None, column=None,
                   vertices=None, up: str | None = None, **flags) -> ConstraintSet:
    """The constraints file (``constraints``, a path) joined with the flags' entries (file first); ``up``, when
    given, is the set's vertical (else the file's, else z)."""
    from shapemesh.app.constraint_flags import flags_to_set

    cs = flags_to_set(fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row, column=column,
                      vertices=vertices, **flags)
    if constraints is not None:
        f = load_constraints(constraints)
        return ConstraintSet(up=up or f.up, items=[*f.items, *cs.items])
    return ConstraintSet(up=up or "z", items=cs.items)


def print_constraints(cs: ConstraintSet, path=None) -> str:
    """``--print-constraints``: the document's JSON text, written to ``path`` ('-' or None: returned only)."""
    if path not in (None, "-"):
        check_output(path, force_suffix=(".json",))
    return dump_constraints(cs, None if path in (None, "-") else path)


def constrain_file(src, *, fix_point=None, move_point=None, fix_plane=None, row: int | None = None,
                   column: int | None = None, vertices: str | None = None, constraints=None, hold=None,
                   planar=None, edge_length=None, edge_ratio=None, on_curve=None, keep_boundary: bool = False,
                   mirror=None, close_to=None, fairness: float | None = None, method: str = "auto", model=None,
                   motion: str = MOTION, allow_scale: bool = False, max_stretch: float = 1.25,
                   weight: float = 1e4, smooth: float = SMOOTH, no_detail: bool = False, no_project: bool = False,
                   out=None, report=None, png=None, device: str = "auto",
                   weld: float | None = None, up: str | None = None, max_fold: float = MAX_FOLD) -> Constrained:
    """Constrain a mesh file (points, planes, planar faces, edge bounds, curves, symmetry, soft terms); write the
    OBJ (and a JSON report, a PNG).

    Parameters
    ----------
    src : path
        The mesh (.obj grid, any numbering and frame).
    fix_point, move_point, fix_plane : list of str, optional
        The constraints as text (``I=x,y,z``, ``I=dx,dy,dz``, ``x=0:row=0``; see
        :func:`~shapemesh.constrain.build_constraints`), with ``row``, ``column``, ``vertices``.
    constraints : path, optional
        A constraints file (docs/formats.md), joined with the flags.
    hold, planar, edge_length, edge_ratio, on_curve, keep_boundary, mirror, close_to, fairness
        The other kinds as typed (:mod:`shapemesh.app.constraint_flags`).
    up : {'x', 'y', 'z'}, optional
        The vertical [default: the constraints file's ``up``, else z].
    method, motion, allow_scale, max_stretch, max_fold, weight, smooth
        As :func:`~shapemesh.constrain.constrain_mesh`'s; ``no_detail``, ``no_project`` negate its
        ``keep_detail`` and ``project_exactly``.
    model : path, optional
        Autoencoder for 'latent' and 'auto' [default: the model store's for the grid size].
    out : path, optional
        The output OBJ [default: SRC.constrained.obj].
    report : path, optional
        Where to write the JSON report.
    png : path or True, optional
        Where to draw the stages; True: beside ``out``, with .png.

    Returns
    -------
    Constrained
        Its ``status`` is 'distorted' when the constraints were met only by distorting beyond
        ``max_stretch``, 'infeasible' when some kind could not be met (the outputs are written all the same).
    """
    src = Path(src)
    _check_options(method, motion, weight, smooth, max_stretch, max_fold)
    if up is not None and up not in ("x", "y", "z"):
        raise ParameterError("up", f"must be one of x, y, z (got {up!r})")
    if method != "latent" and (no_detail or no_project):
        raise ShapemeshError("--no-detail and --no-project go with --method latent")
    if method == "project" and model is not None:
        raise ShapemeshError("--model goes with --method latent or auto; --method project uses no model")
    # Points and planes of the flags keep their own messages; every other entry is resolved with the file's.
    rest = constraint_set(constraints=constraints, hold=hold, planar=planar, edge_length=edge_length,
                          edge_ratio=edge_ratio, on_curve=on_curve, keep_boundary=keep_boundary, mirror=mirror,
                          close_to=close_to, fairness=fairness, up=up)
    if out is None:  # a default name: it may replace only an earlier constrain's output
        out = refuse_replacing_unmade(src.with_name(src.stem + ".constrained.obj"), "constrain", "give -o OUT.obj")
    out = Path(out)
    check_output(out, src, force_suffix=(".obj", ".3dm"))
    if png is True:
        png = out.with_suffix(".png")
    if report:
        check_output(report, src, force_suffix=(".json",))
    if png:
        check_output(png, src, force_suffix=(".png",))
    user = UserMesh.read(src, weld_for(src, weld))
    grid = user.require_grid()
    C = build_constraints(user.V, grid, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                          column=column, vertices=vertices)
    autoencoder = autoencoder_for(model, method, grid.size, device)
    c = solve(user.V, user.F, rest, model=autoencoder, method=method, grid=grid, max_stretch=max_stretch,
              motion=motion, smooth=smooth, weight=weight, allow_scale=allow_scale, keep_detail=not no_detail,
              project_exactly=not no_project, linear=C, max_fold=max_fold)
    r = c.r
    r.report["constraints_document"] = constraint_set(
        constraints=constraints, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
        column=column, vertices=vertices, hold=hold, planar=planar, edge_length=edge_length, edge_ratio=edge_ratio,
        on_curve=on_curve, keep_boundary=keep_boundary, mirror=mirror, close_to=close_to,
        fairness=fairness, up=up).to_document()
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
        if r.V_latent is None or not no_project:
            stages[f"result ({r.status})"] = r.V
        render_constrained(stages, user.F, png, index=C.index, targets=targets if len(targets) else None,
                           points_index=index, planes=[_drawn_plane(n, d) for n, d in C.planes] or None,
                           title=constraints_title(fix_point, move_point, fix_plane, row, column, vertices))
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


@dataclass
class Reconstructed:
    """What :func:`reconstruct_file` measured (``summary``, as in its JSON) and wrote (``out``, ``json_path``)."""

    summary: dict
    error: np.ndarray
    out: Path | None = None
    json_path: Path | None = None
    mesh: object = field(default=None)  # the MeshReconstruction of an OBJ input


def reconstruct_file(src, *, model=None, out=None, split: str = "val", limit: int | None = None,
                     method: str = "net+gn", json_path=None, workers: int = 1, device: str = "auto",
                     weld: float | None = None, progress: Progress = no_progress) -> Reconstructed:
    """Send meshes through the learned shape space (encode, decode, integrate) and measure how far they come back.

    Parameters
    ----------
    src : path
        A featurized dataset (.h5) or a grid mesh (.obj, any numbering and frame).
    model : path, optional
        Autoencoder [default: the model store's for the grid size].
    out : path, optional
        Write the reconstructions: .obj for a mesh, .h5 for a dataset (with ``error`` per mesh).
    split, limit
        A dataset's meshes.
    method : {'net+gn', 'net'}
    json_path : path, optional
        Write the summary (errors per mesh) as JSON.

    Returns
    -------
    Reconstructed
        ``error``: (meshes,) RMS vertex distance after the best rigid alignment over the bounding-box diagonal.
    """
    src = Path(src)
    if method not in ("net+gn", "net"):
        raise ParameterError("method", f"must be net+gn or net (got {method!r})")
    if limit is not None and limit < 1:
        raise ParameterError("limit", f"must be at least 1 (got {limit})")
    if workers < 1:
        raise ParameterError("workers", f"must be at least 1 (got {workers})")
    is_obj = src.suffix.lower() == ".obj"
    weld = weld_for(src, weld)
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
        if split not in ("val", "train", "all"):
            raise ParameterError("split", f"must be val, train or all (got {split!r})")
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
    return Reconstructed(summary=summary, error=err, out=None if out is None else Path(out),
                         json_path=None if json_path is None else Path(json_path), mesh=mesh)


@dataclass
class Explored:
    """What :func:`explore_file` wrote into ``out``: ``names[k][j]``, direction k's step j; the walk ``r``."""

    out: Path
    r: object
    names: list[list[str]]
    summary: dict
    png: Path | None


def explore_file(src, out, *, model=None, directions: int = 4, steps: int = 3, extent: float = 2.0,
                 basis: str = "data", png: bool = False, device: str = "auto",
                 weld: float | None = None) -> Explored:
    """Walk the main directions of the learned shape space around a design; write OUT/dK_+S.obj, explore.json
    (and, with ``png``, explore.png).

    Parameters
    ----------
    src : path
        The design (.obj grid, any numbering and frame).
    out : path
        The output folder.
    model : path, optional
        Autoencoder [default: the model store's for the grid size].
    directions, steps, extent, basis
        As :func:`shapemesh.shape_space.explore`'s (``directions`` below the model's latent size).

    Returns
    -------
    Explored
    """
    src, out = Path(src), Path(out)
    if basis not in BASES:
        raise ParameterError("basis", f"must be one of {', '.join(BASES)} (got {basis!r})")
    if directions < 1:
        raise ParameterError("directions", f"must be at least 1 (got {directions})")
    if steps < 1:
        raise ParameterError("steps", f"must be at least 1 (got {steps})")
    if not (np.isfinite(extent) and extent > 0):
        raise ParameterError("extent", f"must be a positive number (got {extent})")
    _output_folder(out)
    user = UserMesh.read(src, weld_for(src, weld))
    net = checked_autoencoder(model, user.require_grid(hint=False).size, device, "explore")
    if directions >= net.config.latent:
        raise ParameterError("directions", f"must be below the model's latent size {net.config.latent} (got "
                             f"{directions})")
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
    return Explored(out=out, r=r, names=names, summary=summary, png=out / "explore.png" if png else None)


@dataclass
class ExploredAlternatives:
    """What :func:`explore_alternatives` wrote into ``out``: alt_01.obj ... (``names``), design.obj, explore.json,
    explore.png; ``alternatives`` the library's result, ``centre`` the constrained design."""

    out: Path
    alternatives: object
    centre: Constrained
    names: list[str]
    summary: dict
    png: Path | None


EXPLORE_BASES = ("data", "jacobian", "tangent")


def explore_alternatives(src, out, *, k: int = 8, basis: str = "tangent", seed: int = 0, directions: int = 8,
                         candidates: int = 32, max_stretch: float = 1.25, max_fold: float = 20.0, constraints=None, fix_point=None,
                         move_point=None, fix_plane=None, row: int | None = None, column: int | None = None,
                         vertices: str | None = None, hold=None, planar=None, edge_length=None, edge_ratio=None,
                         on_curve=None, keep_boundary: bool = False, mirror=None, close_to=None,
                         fairness: float | None = None, motion: str = MOTION, up: str | None = None,
                         smooth: float = SMOOTH, model=None,
                         png: bool = True, device: str = "auto", weld: float | None = None) -> ExploredAlternatives:
    """K alternatives around a design that all meet its hard constraints; write OUT/alt_01.obj ..., OUT/design.obj
    (the design constrained: the centre), OUT/explore.json (each one's distortion report) and OUT/explore.png.

    Parameters
    ----------
    src : path
        The design (.obj grid, any numbering and frame).
    out : path
        The output folder.
    k : int
        How many alternatives.
    basis : {'tangent', 'data', 'jacobian'}
        'tangent': the least shape-energy directions inside the constraints' tangent space (no model);
        'data', 'jacobian': the learned space's (:func:`shapemesh.shape_space.latent_directions`).
    seed : int
        The random combinations' seed.
    directions : int
        How many directions to combine.
    candidates : int
        How many random combinations to project and choose from (spread over four step sizes).
    max_stretch : float
        Drop candidates that stretch or shrink an edge of the design by more than this factor.
    max_fold : float
        Drop candidates that turn a hinge of the design (a quad's diagonal fold, an edge between quads) by more
        than this many degrees.
    constraints, fix_point, ..., fairness
        The constraints, as :func:`constrain_file` takes them.
    motion, up, smooth
        As :func:`constrain_file`'s (the free motions, the vertical, the shape energy's smoothness weight).
    model : path, optional
        Autoencoder for the learned bases [default: the model store's for the grid size].

    Returns
    -------
    ExploredAlternatives
    """
    from shapemesh.constrain.explore import explore_design

    src, out = Path(src), Path(out)
    if basis not in EXPLORE_BASES:
        raise ParameterError("basis", f"must be one of {', '.join(EXPLORE_BASES)} (got {basis!r})")
    for name, value in (("k", k), ("directions", directions)):
        if value < 1:
            raise ParameterError(name, f"must be at least 1 (got {value})")
    if candidates < k:
        raise ParameterError("candidates", f"must be at least k = {k} (got {candidates})")
    if not (np.isfinite(max_stretch) and max_stretch >= 1):
        raise ParameterError("max_stretch", f"must be a number >= 1 (got {max_stretch})")
    if basis == "tangent" and model is not None:
        raise ShapemeshError("--model goes with --basis data or jacobian; --basis tangent uses no model")
    _check_options("project", motion, 1e4, smooth, max_stretch, max_fold)
    _output_folder(out)
    names = [f"alt_{i + 1:02d}.obj" for i in range(k)]
    refuse_overwriting_inputs(out, names + ["design.obj"] + (["explore.png"] if png else []) + ["explore.json"],
                              "explore", src, model, constraints)
    rest = constraint_set(constraints=constraints, hold=hold, planar=planar, edge_length=edge_length,
                          edge_ratio=edge_ratio, on_curve=on_curve, keep_boundary=keep_boundary, mirror=mirror,
                          close_to=close_to, fairness=fairness, up=up)
    user = UserMesh.read(src, weld_for(src, weld))
    grid = user.require_grid()
    C = build_constraints(user.V, grid, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                          column=column, vertices=vertices)
    net = None
    if basis != "tangent":
        net = checked_autoencoder(model, grid.size, device, f"explore --basis {basis}")
        if directions >= net.config.latent:
            raise ParameterError("directions", f"must be below the model's latent size {net.config.latent} (got "
                                 f"{directions})")
    centre = solve(user.V, user.F, rest, method="project", grid=grid, max_stretch=max_stretch, max_fold=max_fold,
                   motion=motion, up=rest.up, smooth=smooth, linear=C)
    if centre.status == "infeasible":
        from shapemesh.constrain import Infeasible

        line = centre.r.verdict()  # constrain's line, less what it says of constrain's output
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
               "constraints_document": constraint_set(
                   constraints=constraints, fix_point=fix_point, move_point=move_point, fix_plane=fix_plane, row=row,
                   column=column, vertices=vertices, hold=hold, planar=planar, edge_length=edge_length,
                   edge_ratio=edge_ratio, on_curve=on_curve, keep_boundary=keep_boundary, mirror=mirror,
                   close_to=close_to, fairness=fairness, up=up).to_document(),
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
    return ExploredAlternatives(out=out, alternatives=alt, centre=centre, names=names, summary=summary,
                                png=out / "explore.png" if png else None)
