"""The whole ``constrain`` job: a free rigid motion, the shape change, an exact projection, a verdict.

1. *Rigid motion.* Lengths and angles don't see rigid motions, so the
   motion of the input that best meets the constraints comes first, for
   free (:func:`~shapemesh.constrain.rigid.fit_motion`), of the kind the
   user allows: by default 'upright' (translations and turns about the up
   axis, z unless ``up`` says otherwise: a designer's frame has gravity, and
   a shell is not tipped onto its side to put an arch on the ground).
   Constraints that such a motion can meet are met by one, exactly.
2. *Shape change*, by one of two methods:

   - ``project``: the exact projection from the (moved) input itself: keep
     its lengths and angles, change smoothly, meet the constraints exactly;
   - ``latent``: the thesis's latent-space L-BFGS (the rigid motion free
     there too), then the projection from the latent mesh.

3. *Verdict.* The result is measured against the input, rigid motions aside
   (:func:`~shapemesh.constrain.distortion.distortion`): beyond
   ``max_stretch`` on any edge, or ``max_fold`` on any fold (both diagonal
   splits of every quad, every edge between two quads), it is "distorted",
   never "met". The report gives the tilt of the up axis.

Everything runs in the user's frame and numbering; the latent search alone
works in the model's frame, in a grid numbering chosen from the shape (the
symmetry of the grid whose features the autoencoder reconstructs best), so
the result does not depend on how the file numbers its vertices.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from shapemesh.constrain.constraints import Constraints
from shapemesh.constrain.distortion import MAX_FOLD, MAX_STRETCH, STRETCH_TOLERANCE, distortion, mesh_edges
from shapemesh.constrain.guided import project_design
from shapemesh.constrain.kinds import Design
from shapemesh.constrain.latent import WEIGHT, latent_search
from shapemesh.constrain.project import ANCHOR, ANCHOR_HELD, SMOOTH, project
from shapemesh.constrain.rigid import MOTION, UP, Motion, fit_motion, tilt_degrees, up_vector
from shapemesh.errors import ParameterError, ShapemeshError, mention, plain
from shapemesh.geometry.align import proper_rotation
from shapemesh.geometry.features import compute_features
from shapemesh.mesh.grid import GridSize, grid_faces, line_triples
from shapemesh.mesh.topology import GridMap, recognise_grid

# The two pipelines constrain_mesh runs. The command's 'auto' (the default, from the scenario set of
# benchmarks/bench_constrain.py, docs/results.md, "Does the learned space earn its place?": the
# projection from the input keeps the shape best on raised crowns, planes and sides, and in 0.02-0.2
# s; the learned space bends a squeezed mesh better, edge ratios 0.87-1.02 where the projection
# stretched to 1.55) is the application's: it runs the projection and, only when that distorts and a
# model is at hand, the latent pipeline too, keeping :func:`better` of the two.
PIPELINES = ("project", "latent")
# A residual below this fraction of the bounding-box diagonal counts as met
# (the projection gives round-off, ~1e-16).
MET = 1e-9
# The kinds beyond points and planes hold to this fraction of the mean edge length (the general
# projection ends at round-off, ~1e-15); a kind left beyond it could not be met: "infeasible".
MET_EDGE = 1e-9


class Distorted(ShapemeshError):
    """The constraints were met, but only by stretching beyond ``max_stretch`` or folding beyond ``max_fold``."""

    exit_code = 3


class Infeasible(ShapemeshError):
    """The constraints contradict each other: some kind could not be met (the output is written all the same)."""

    exit_code = 3


@dataclass
class ConstrainResult:
    """A constrained mesh and what it took.

    Attributes
    ----------
    V : (nv, 3) array
        The result, in the input's coordinates and numbering.
    V_latent : (nv, 3) array or None
        The latent search's mesh (method 'latent'), same frame.
    report : dict
        Plain values: method, per-constraint residuals per stage, the rigid
        motion, the distortion against the input, ``status`` ('met',
        'distorted' or 'approximate': not met exactly, as without the
        projection), times.
    """

    V: np.ndarray
    V_latent: np.ndarray | None
    report: dict

    @property
    def status(self) -> str:
        return self.report["status"]

    def verdict(self, report: str | None = None) -> str | None:
        """One line on what is wrong with the result, or None when it is met within tolerance.

        ``report`` is the JSON report's path, when one was written: the line points to it. Parameters
        it names are named (``report FILE writes every measure``); :meth:`failure`'s error says them
        as flags on the command line.
        """
        line = self._line(report)
        return None if line is None else plain(line)

    def failure(self, report: str | None = None) -> ShapemeshError | None:
        """A distorted or infeasible result's error (:class:`Distorted`, :class:`Infeasible`; exit 3), else None.

        Its message is the :meth:`verdict`.
        """
        error = {"distorted": Distorted, "infeasible": Infeasible}.get(self.status)
        return None if error is None else error(self._line(report))

    def _line(self, report: str | None) -> str | None:
        d = self.report["distortion"]
        if self.status == "distorted":
            i, j = d["worst_edge"]
            grow = "stretched" if d["worst_edge_ratio"] > 1 else "shrunk"
            what = []
            if d["stretch"] > self.report["max_stretch"] * (1 + STRETCH_TOLERANCE):
                what.append(f"edge {i}-{j} {grow} by a factor of {d['stretch']:.3g} (limit "
                            f"{self.report['max_stretch']:g})")
            if d["fold_max_degrees"] > self.report["max_fold"]:
                p, q, a, b = d["worst_fold"]
                where = "across the quad's diagonal" if d["worst_fold_at"] == "diagonal" else "across the quads' edge"
                what.append(f"the fold at {p}-{q} {where} (triangles {p}-{q}-{a}, {q}-{p}-{b}) changed by "
                            f"{d['fold_max_degrees']:.1f} deg (limit {self.report['max_fold']:g})")
            hint = ""
            if self.report.get("stretch_tried", {}).get("latent", 0) is None:
                n = self.report["mesh"]["grid"]
                hint = (f"; the learned space was not tried: no {n} model (shapemesh models build --size {n}, "
                        f"or {mention('model')} AE.pt)")
            return (f"constraints met only by distorting the mesh: {' and '.join(what)}; the output is written; "
                    + (f"{report}'s 'distortion' has every measure" if report else
                       f"{mention('report')} FILE writes every measure")
                    + f"; or relax the constraints{hint}")
        if self.status == "infeasible":
            f = self.report["infeasible"]
            where = ", ".join(f"{k.replace('_', ' ')} {'-'.join(map(str, v)) if isinstance(v, list) else v}"
                              for k, v in f["where"].items())
            return (f"infeasible: the constraints cannot all hold; '{f['kind']}' is left at {f['residual']:.3g} "
                    f"({f['residual_over_mean_edge']:.2e} of the mean edge, at {where}); the output is written; "
                    + (f"{report}'s 'residuals' has every kind's" if report else
                       f"{mention('report')} FILE writes every kind's")
                    + "; or drop a constraint")
        if self.status == "approximate":
            return (f"constraints met only approximately: residual up to "
                    f"{self.report['residual_max_over_diagonal']:.2e} of the diagonal")
        return None


def _stage(constraints: Constraints, V_in: np.ndarray, W: np.ndarray, diag: float, grid: GridMap) -> dict:
    r = constraints.residual(W)
    d = np.linalg.norm(W - V_in, axis=1)
    items = [{"constraint": it["label"], "kind": it["kind"], "vertex": it["vertex"],
              "target": (it["point"].tolist() if it["kind"] == "point" else None),
              "plane": (None if it["kind"] == "point" else [*it["plane"][0].tolist(), it["plane"][1]]),
              "achieved": W[it["vertex"]].tolist(), "residual": float(ri)}
             for it, ri in zip(constraints.items, r)]
    top = float(r.max(initial=0.0))
    return {"constraints": items, "residual_max": top, "residual_mean": float(r.mean()) if len(r) else 0.0,
            "residual_max_over_diagonal": top / diag, "moved_max": float(d.max()),
            "moved_rms": float(np.sqrt((d ** 2).mean())), "roughness": roughness(grid.to_canonical(W), grid.size)}


def refuse_degenerate(constraints: Constraints, diag: float, reach: float = 0.0) -> None:
    """Refuse constraints no mesh can meet to tolerance: targets beyond double precision's reach, two vertices
    fixed to one point.

    A target ``d`` from the origin is resolved to ``d * 2^-52``; beyond the tolerance of the verdict (``MET *
    diag`` plus the round-off of the mesh's own coordinates, up to ``reach`` in magnitude) no result can meet it
    (a plane ``1e-20 x = 1`` is the plane ``x = 1e20``, where steps are 16 km).
    """
    far = np.abs(constraints.offset)
    k = int(np.argmax(far))
    eps = np.finfo(float).eps
    if far[k] * eps > MET * diag + 8 * eps * reach:
        label = constraints.items[constraints.item[k]].get("label", f"constraint {constraints.item[k]}")
        raise ShapemeshError(f"'{label}': its target lies {far[k]:.3g} from the origin, where coordinates are "
                             f"resolved only to {far[k] * eps:.2g}, coarser than the tolerance "
                             f"({MET:g} of the mesh's diagonal {diag:.3g}); bring the target nearer the mesh")
    verts, A, b, rows = constraints.by_vertex()
    if len(verts) < 2:
        return
    full = np.linalg.svd(A, compute_uv=False)[:, -1] > 1e-9 if A.shape[1] >= 3 else np.zeros(len(verts), bool)
    if full.sum() < 2:
        return
    at = np.einsum("mck,mk->mc", np.linalg.pinv(A[full]), b[full])
    from scipy.spatial import cKDTree

    pairs = cKDTree(at).query_pairs(MET * diag, output_type="ndarray")
    if len(pairs):
        i, j = (int(verts[full][k]) for k in pairs[0])
        p = at[pairs[0][0]]
        labels = [constraints.items[constraints.item[rows[full][k][0]]].get("label", "") for k in pairs[0]]
        raise ShapemeshError(f"contradictory constraints: vertices {i} and {j} are both fixed to "
                             f"({p[0]:g}, {p[1]:g}, {p[2]:g}) ('{labels[0]}', '{labels[1]}'): two vertices of a mesh "
                             "cannot be at one point")


def rigid_part(V_in: np.ndarray, V_out: np.ndarray) -> Motion:
    """The rigid motion that best maps ``V_in`` onto ``V_out`` (least squares), about ``V_in``'s centroid."""
    c, m = V_in.mean(0), V_out.mean(0)
    R = proper_rotation((V_in - c).T @ (V_out - m))
    return Motion(R, m - c, 1.0, c)


def roughness(V: np.ndarray, size: GridSize) -> float:
    """RMS second difference along grid rows and columns over the mean edge length.

    A straight, evenly spaced grid line scores 0; a kink adds its turning.
    ``V`` in canonical numbering of a grid of ``size``, ((M+1)(N+1), 3).
    """
    t = line_triples(size)
    d2 = V[t[:, 0]] - 2 * V[t[:, 1]] + V[t[:, 2]]
    h = np.linalg.norm(V[t[:, 1]] - V[t[:, 0]], axis=1).mean()
    return float(np.sqrt((d2 ** 2).sum(1).mean()) / h)


def constrain_mesh(V: np.ndarray, F: np.ndarray, model, constraints: Constraints, *, method: str = "project",
                   weight: float = WEIGHT, project_exactly: bool = True, anchor: float | None = None,
                   smooth: float = SMOOTH, keep_detail: bool = True, motion: str = MOTION,
                   allow_scale: bool = False, max_stretch: float = MAX_STRETCH, max_fold: float = MAX_FOLD,
                   max_iter: int = 200, grid: GridMap | None = None, up=UP, design: Design | None = None,
                   start: np.ndarray | None = None, tol: float | None = None) -> ConstrainResult:
    """Constrain a user's grid mesh: free rigid motion, then the shape change, then exactness.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh, in the user's frame and numbering (an n x n grid).
    model : LoadedModel or None
        An autoencoder (its integrator embedded), for ``method='latent'``; the
        projection uses none.
    constraints : Constraints
        In the user's coordinates and numbering.
    method : {'project', 'latent'}
        The shape change (:data:`PIPELINES`): the projection from the input;
        or the latent search followed by the projection. (The command's
        'auto', both where the first distorts, is the application's:
        :func:`better` picks.)
    weight : float
        The latent search's ``w``.
    project_exactly : bool
        Run the projection after the latent search (method 'latent').
    anchor, smooth : float
        The projection's weights (:func:`~shapemesh.constrain.project.project`);
        ``anchor`` by default ``ANCHOR`` where a motion is free, else
        (``motion='none'``) ``ANCHOR_HELD``.
    keep_detail : bool
        Latent search over the input moved by the learned change (True) or
        over the decoded shapes themselves (the thesis).
    motion : {'upright', 'rigid', 'translation', 'none'}
        What the mesh may do for free: 'upright' (the default) translations
        and turns about ``up``; 'rigid' any rotation too; 'translation';
        'none' holds it where it is (no rigid motion, the projection's
        included).
    allow_scale : bool
        Also a free uniform scale (the distortion is then measured against
        the scaled input).
    max_stretch : float
        The edge-length ratio (or its inverse) beyond which the result is
        'distorted' (beyond round-off: ``max_stretch (1 + 1e-9)``).
    max_fold : float
        The change of any fold, in degrees, beyond which it is 'distorted'.
    grid : GridMap, optional
        The mesh's recognised numbering, if already known (:attr:`UserMesh.grid`).
    up : {'x', 'y', 'z'} or (3,) array
        The vertical of the mesh's frame.
    design : Design, optional
        Every kind beyond points and planes (:func:`~shapemesh.constrain.kinds.resolve`; its
        ``linear`` part is ``constraints``). With any of them (or a soft term) the projection is
        :func:`~shapemesh.constrain.guided.project_design`; the latent search sees the linear rows
        only, and the projection after it meets every kind.
    start : (nv, 3) array, optional
        A warm start for the projection (a drag step from the previous solution).
    tol : float, optional
        The projection's stop (:func:`~shapemesh.constrain.project.project`'s ``tol``, default 1e-7; points
        and planes only, the guided projection keeps its own): a live drag's intermediate steps take a
        looser one (the constraints are met exactly all the same).
    """
    # The values themselves (weight, smooth, max_stretch, max_fold, motion) are checked once, by the
    # caller's options (shapemesh.app.shape.SolveOptions); a method this function has no pipeline for
    # would otherwise run the projection under another name.
    if method not in PIPELINES:
        raise ParameterError("method", f"must be one of {', '.join(PIPELINES)} (got {method!r})")
    up_vec = up_vector(up)
    if anchor is None:
        anchor = ANCHOR_HELD if motion == "none" else ANCHOR
    V = np.asarray(V, dtype=np.float64)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    if len(constraints):
        constraints.check(len(V), diag)
        refuse_degenerate(constraints, diag, float(np.abs(V).max()))
    t_all = time.perf_counter()
    if grid is None:
        grid = recognise_grid(F, len(V), V)
    first = fit_motion(V, constraints, kind=motion, allow_scale=allow_scale, up=up_vec)
    V1 = first(V)
    report = {"mesh": {"vertices": len(V), "grid": grid.label, "bbox_diagonal": diag},
              "method": method, "motion": motion, "up": up if isinstance(up, str) else up_vec.tolist(),
              "allow_scale": allow_scale, "max_stretch": max_stretch, "max_fold": max_fold}
    V_latent = None
    Y = V1
    if method == "latent":
        if model is None or model.kind != "autoencoder":
            raise ShapemeshError("method 'latent' needs an autoencoder model")
        grid.oriented_for(model.size)  # refused here, before the search, with both sizes named
        V_latent, report["latent"] = _latent(V1, F, model, grid, constraints, weight=weight,
                                             keep_detail=keep_detail, motion=motion, up=up_vec,
                                             max_iter=max_iter)
        report["latent"].update(_stage(constraints, V, V_latent, diag, grid))
        report["weight"], report["keep_detail"] = weight, keep_detail
        Y = V_latent
    V_out = Y
    if method == "project" or project_exactly:
        t = time.perf_counter()
        lines = grid.perm[line_triples(grid.size)]
        general = design is not None and design.nonlinear
        if general:
            P = project_design(Y, F, design, anchor=anchor, smooth=smooth, lines=lines, motion=motion, up=up_vec,
                               start=None if method == "latent" else start)
        else:
            P = project(Y, F, constraints, anchor=anchor, smooth=smooth, lines=lines, motion=motion, up=up_vec,
                        start=None if method == "latent" else start, **({} if tol is None else {"tol": tol}))
        V_out = P.V
        report["projection"] = {"iterations": P.iterations, "seconds": time.perf_counter() - t, "smooth": smooth,
                                "anchor": anchor, "feature_rms": P.feature_rms,
                                **_stage(constraints, V, V_out, diag, grid)}
        if general:
            report["projection"].update(solver="guided", newton_steps=P.newton_steps, row_residual=P.row_residual)
    if not np.isfinite(V_out).all():
        raise ShapemeshError("the constrained mesh came out with non-finite coordinates: the constraints are too "
                             "far from the mesh or degenerate for it; move them closer")
    n, Fc = grid.size, grid_faces(grid.size)
    Vc, Wc = grid.to_canonical(V), grid.to_canonical(V_out)
    dist = distortion(Vc, Wc, Fc, scale=first.scale)
    dist["worst_edge"] = [int(grid.perm[k]) for k in dist["worst_edge"]]  # the user's vertex indices
    dist["worst_fold"] = [int(grid.perm[k]) for k in dist["worst_fold"]]
    report["distortion"] = dist
    moved = rigid_part(V, V_out)
    report["rigid_motion"] = moved.report() | {"scale": first.scale, "tilt_degrees": tilt_degrees(moved.R, up_vec)}
    report["input_roughness"], report["roughness"] = roughness(Vc, n), roughness(Wc, n)
    residual = float(constraints.residual(V_out).max(initial=0.0))
    report["residual_max_over_diagonal"] = residual / diag
    too_far = dist["stretch"] > max_stretch * (1 + STRETCH_TOLERANCE) or dist["fold_max_degrees"] > max_fold
    status = ("distorted" if too_far else
              "approximate" if residual > MET * diag + 8 * np.finfo(float).eps * np.abs(V_out).max()
              else "met")
    if design is not None:
        report["residuals"], worst = residuals_by_kind(design, V_out, F)
        if design.mirror_symmetry:
            report["mirror"] = design.mirror_symmetry
        if worst is not None and (method == "project" or project_exactly):
            report["infeasible"] = worst
            status = "infeasible"
    report["status"] = status
    report["seconds"] = time.perf_counter() - t_all
    return ConstrainResult(V=V_out, V_latent=V_latent, report=report)


# The order of the statuses when two results are compared: met over distorted, then the rest.
RANK = {"met": 0, "distorted": 1, "approximate": 2, "infeasible": 3}


def better(first: ConstrainResult, second: ConstrainResult) -> ConstrainResult:
    """The better of two results of the same constraints: the better status first (:data:`RANK`: met over
    distorted), then the smaller stretch; ``first`` where they tie."""
    def key(r):
        return RANK[r.status], r.report["distortion"]["stretch"]

    return second if key(second) < key(first) else first


def residuals_by_kind(design: Design, V: np.ndarray, F: np.ndarray) -> tuple[dict, dict | None]:
    """The largest residual of each hard kind, and the worst kind beyond :data:`MET_EDGE` (None if all hold).

    Returns
    -------
    residuals : dict
        kind -> ``max`` (length units), ``max_over_mean_edge``, ``met``, ``where``, ``constraints`` (labels).
    worst : dict or None
        ``kind``, ``residual``, ``residual_over_mean_edge``, ``where``, ``constraints``.
    """
    E = mesh_edges(F)
    L = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    out, worst = {}, None
    # Beyond the tolerance, by the coordinates' own round-off (a mesh far from the origin).
    floor = MET_EDGE * L + 8 * np.finfo(float).eps * float(np.abs(V).max(initial=0.0))
    for kind, m in design.measure(V).items():
        labels = design.labels.get(kind, [])
        if kind in ("point", "plane"):
            labels = sorted({it["label"] for it in design.linear.items if it["kind"] == kind})
        met = m["max"] <= floor
        out[kind] = {**m, "max_over_mean_edge": m["max"] / L, "met": bool(met), "constraints": labels}
        if not met and (worst is None or m["max"] / L > worst["residual_over_mean_edge"]):
            worst = {"kind": kind, "residual": m["max"], "residual_over_mean_edge": m["max"] / L,
                     "where": m["where"], "constraints": labels}
    return out, worst


def _latent(V1, F, model, grid, constraints, *, weight, keep_detail, motion, up, max_iter):
    """The latent search from ``V1`` (user frame), back in the user's frame: (V, report)."""
    from shapemesh.nn.autoencoder import decoder_to_vertices, encode_features, integrator_of
    from shapemesh.shape_space import best_numbering  # torch: only where a model is used

    t = time.perf_counter()
    ug = best_numbering(model, V1, F, grid)
    z0 = encode_features(model, compute_features(ug.model_vertices, model.layout)[None])[0]
    rows = constraints.renumbered(ug.grid.inverse).moved(ug.scale, ug.R, ug.t)
    decode = decoder_to_vertices(model, integrator_of(model))
    ls = latent_search(lambda z: decode(z)[1], z0, ug.model_vertices, rows.vertex, rows.normal, rows.offset,
                       weight=weight, keep_detail=keep_detail, rigid=motion in ("rigid", "upright"),
                       motion="upright" if motion == "upright" else "rigid", up=ug.R @ up, max_iter=max_iter)
    return ug.to_user_mesh(ls.V), {"iterations": ls.iterations, "evaluations": ls.evaluations, "cost": ls.cost,
                                   "seconds": time.perf_counter() - t}
