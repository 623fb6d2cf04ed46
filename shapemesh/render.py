"""Figures: shaded quad meshes, film strips, comparisons and loss curves.

Everything here draws on a bare :class:`matplotlib.figure.Figure` with the Agg
canvas, never through ``pyplot``: no window opens, no global figure state leaks
between calls, and the module works on a headless server or inside a test run.

The look is shared by every figure so that panels from different commands can
sit side by side in a paper: an orthographic (axonometric) view at elev 30,
azim -60, equal scale on all three axes, axes hidden, faces shaded by a light
fixed to the camera and coloured through one soft blue ramp, thin dark edges.

Every writer saves through :func:`shapemesh.fileio.atomic_path`, so a failed
call (bad input, full disk, Ctrl-C) never leaves a half-written or empty PNG
and never destroys an existing one. Inputs are checked before any drawing.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import LinearSegmentedColormap, Normalize, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from shapemesh.geometry.align import vertex_mse
from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path

__all__ = [
    "RenderInputError",
    "draw_mesh",
    "face_normals",
    "render_mesh",
    "render_grid",
    "render_strip",
    "render_comparison",
    "plot_losses",
]

DEFAULT_VIEW = (30.0, -60.0)
BASE_COLOR = "#86a9cf"       # soft steel blue: reads as a material, prints well in grey
EDGE_COLOR = "#1e2a38"
TARGET_COLOR = "#2ca02c"     # thesis convention: targets green ...
POINT_COLOR = "#d62728"      # ... the constrained vertices red, where each stage puts them
PLANE_COLOR = "#2ca02c"
_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}
# Fraction of the widest side below which an axis is padded out, so a flat
# mesh still gets a (thin) box instead of a degenerate zero-height one.
_MIN_SPAN = 1e-2


class RenderInputError(ShapemeshError, ValueError):
    """Arrays or options a figure cannot be drawn from.

    A :class:`ShapemeshError` so the CLI reports it in one line, and a
    :class:`ValueError` so library callers can catch it the usual way.
    """


# --------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------

def _check_faces(F, nv: int | None = None) -> np.ndarray:
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] not in (3, 4) or F.shape[0] == 0:
        raise RenderInputError(f"faces must be an (nf, 4) integer array, got shape {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        raise RenderInputError(f"faces must be integers, got dtype {F.dtype}")
    if nv is not None and (F.min() < 0 or F.max() >= nv):
        raise RenderInputError(
            f"face indices must lie in 0..{nv - 1}, got {F.min()}..{F.max()}")
    return F.astype(np.int64, copy=False)


def _check_vertices(V, what: str = "vertices") -> np.ndarray:
    try:
        V = np.asarray(V, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RenderInputError(f"{what} must be an (nv, 3) float array: {exc}") from None
    if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] == 0:
        raise RenderInputError(f"{what} must be an (nv, 3) array, got shape {V.shape}")
    if not np.isfinite(V).all():
        raise RenderInputError(f"{what} contain NaN or infinite values")
    _check_range(V, what)
    return V


def _check_range(V: np.ndarray, what: str) -> None:
    """Coordinates beyond MAX_COORDINATE overflow the view's products (a LinAlgError, or a blank figure)."""
    from shapemesh.mesh.obj import MAX_COORDINATE

    if V.size and np.abs(V).max() > MAX_COORDINATE:
        raise RenderInputError(f"{what} have coordinates out of range (above {MAX_COORDINATE:g} in size)")


def _check_mesh(V, F) -> tuple[np.ndarray, np.ndarray]:
    V = _check_vertices(V)
    return V, _check_faces(F, len(V))


def _check_batch(meshes, F, what: str = "meshes") -> tuple[np.ndarray, np.ndarray]:
    """A list of (nv,3) arrays or an (N,nv,3) array -> (N,nv,3) float array."""
    try:
        Vs = np.asarray(meshes, dtype=float)
    except (TypeError, ValueError):
        raise RenderInputError(
            f"{what} must share one vertex count (a list of (nv, 3) arrays "
            "or an (N, nv, 3) array)") from None
    if Vs.ndim == 2:  # one mesh given where several were expected: be kind
        Vs = Vs[None]
    if Vs.ndim != 3 or Vs.shape[2] != 3 or Vs.shape[0] == 0 or Vs.shape[1] == 0:
        raise RenderInputError(f"{what} must be an (N, nv, 3) array, got shape {Vs.shape}")
    if not np.isfinite(Vs).all():
        raise RenderInputError(f"{what} contain NaN or infinite values")
    _check_range(Vs, what)
    return Vs, _check_faces(F, Vs.shape[1])


def _check_points(P, what: str) -> np.ndarray | None:
    if P is None:
        return None
    P = np.asarray(P, dtype=float)
    if P.ndim == 1 and P.shape == (3,):
        P = P[None]
    if P.ndim != 2 or P.shape[1] != 3:
        raise RenderInputError(f"{what} must be a (k, 3) array, got shape {P.shape}")
    if not np.isfinite(P).all():
        raise RenderInputError(f"{what} contain NaN or infinite values")
    return P


def _check_titles(titles, n: int, what: str = "titles") -> list[str | None]:
    if titles is None:
        return [None] * n
    titles = list(titles)
    if len(titles) != n:
        raise RenderInputError(f"{what}: expected {n}, got {len(titles)}")
    return titles


def _check_view(view) -> tuple[float, float]:
    try:
        elev, azim = (float(a) for a in view)
    except (TypeError, ValueError):
        raise RenderInputError(f"view must be (elev, azim) in degrees, got {view!r}") from None
    return elev, azim


def _check_format(path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in _FORMATS:
        raise RenderInputError(
            f"cannot write {path}: expected a .png (or .pdf, .svg) file name")
    return _FORMATS[suffix]


def _check_size(size, dpi) -> tuple[tuple[float, float], float]:
    try:
        w, h = (float(s) for s in size)
        dpi = float(dpi)
    except (TypeError, ValueError):
        raise RenderInputError(f"size must be (width, height) in inches, got {size!r}") from None
    if not (w > 0 and h > 0 and dpi > 0):
        raise RenderInputError(f"size and dpi must be positive, got {size!r} at {dpi}")
    return (w, h), dpi


# --------------------------------------------------------------------------
# drawing primitives
# --------------------------------------------------------------------------

def _shade_ramp(color) -> LinearSegmentedColormap:
    """Dark-to-light ramp through ``color``: what a lit matte surface of it shows."""
    c = np.array(to_rgb(color))
    dark = 0.42 * c + 0.58 * np.array(to_rgb("#1b2636"))
    light = 0.35 * c + 0.65 * np.ones(3)
    return LinearSegmentedColormap.from_list("shade", [dark, c, light])


def face_normals(V, F) -> np.ndarray:
    """Unit normals of polygonal faces by Newell's method.

    Newell's sum is the vector area of the polygon, so it is well defined for
    non-planar quads (the usual case here) and does not depend on which corner
    a cross product would start from.

    Parameters
    ----------
    V : (nv,3) float array
    F : (nf,k) int array

    Returns
    -------
    N : (nf,3) float array
        Unit normals; zero rows for degenerate faces.
    """
    P = V[F]                                   # (nf, k, 3)
    N = np.cross(P, np.roll(P, -1, axis=1)).sum(axis=1)
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)


def _light_direction(elev: float, azim: float) -> np.ndarray:
    """A key light up and to the left of the camera, in world coordinates.

    Tied to the camera rather than the world so every view of every mesh is lit
    the same way on the page. It is fairly low (15 degrees above the camera,
    45 to its left): a light from overhead or from the eye meets every face of
    a gently curved shell at nearly the same angle and flattens it.
    """
    e = np.radians(np.clip(elev + 15.0, -80.0, 80.0))
    a = np.radians(azim - 45.0)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def draw_mesh(ax, V, F, *, color=None, alpha: float = 1.0, edgecolor=EDGE_COLOR,
              shade: bool = True, linewidth: float | None = None, face_colors=None) -> Poly3DCollection:
    """Draw a quad mesh into an existing 3D axes.

    Set the axes' view (``ax.view_init``) first: the light follows the camera.
    Limits and aspect are left to the caller.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
        Target axes.
    V : (nv,3) float array
        Vertex positions.
    F : (nf,4) int array
        Quad indices into V (triangles, (nf,3), are accepted too).
    color : matplotlib colour, optional
        Base face colour; the default is the package's soft blue.
    alpha : float
        Face opacity.
    edgecolor : matplotlib colour or None
        Edge colour; None draws no edges.
    shade : bool
        Lambertian shading by face normal; False paints one flat colour.
    linewidth : float, optional
        Edge width in points; by default thinner for denser meshes so a 16x16
        grid does not turn into a black net.
    face_colors : (nf, 3 or 4) float array, optional
        A colour per face (a measured value through a colour map), shaded
        lightly so the form still reads; replaces ``color``.

    Returns
    -------
    coll : Poly3DCollection
        The added collection.
    """
    V, F = _check_mesh(V, F)
    base = BASE_COLOR if color is None else color
    if face_colors is not None:
        fc = np.asarray(face_colors, float)[:, :3]
        if shade:
            N = face_normals(V, F)
            L = _light_direction(getattr(ax, "elev", DEFAULT_VIEW[0]), getattr(ax, "azim", DEFAULT_VIEW[1]))
            fc = fc * (0.7 + 0.3 * np.abs(N @ L))[:, None]
        facecolors = np.column_stack([fc, np.full(len(F), alpha)])
    elif shade:
        N = face_normals(V, F)
        L = _light_direction(getattr(ax, "elev", DEFAULT_VIEW[0]),
                             getattr(ax, "azim", DEFAULT_VIEW[1]))
        # Two-sided: a grid has no inside, and its underside shows in many views.
        lambert = np.abs(N @ L)
        # A fixed S-curve, steepest around the value a flat face gets (about
        # 0.7), so the mild curvature of a shell reads without a per-mesh
        # stretch that would make panels incomparable; steep faces still use
        # the whole ramp.
        intensity = 0.5 + 0.5 * np.tanh(3.0 * (lambert - 0.65))
        facecolors = _shade_ramp(base)(intensity)
        facecolors[:, 3] = alpha
    else:
        facecolors = np.tile((*to_rgb(base), alpha), (len(F), 1))
    if linewidth is None:
        linewidth = 0.6 if len(F) <= 64 else 0.4 if len(F) <= 256 else 0.25
    coll = Poly3DCollection(V[F], facecolors=facecolors,
                            edgecolors=edgecolor if edgecolor is not None else "none",
                            linewidths=linewidth if edgecolor is not None else 0.0)
    ax.add_collection3d(coll)
    return coll


def _bounds(*arrays) -> tuple[np.ndarray, np.ndarray]:
    """Box around every given (..., 3) array (None entries skipped)."""
    pts = _stack(*arrays)
    return pts.min(axis=0), pts.max(axis=0)


def _stack(*arrays) -> np.ndarray:
    """All given (..., 3) arrays (None entries skipped) as one (k,3) array."""
    return np.concatenate([np.asarray(a, float).reshape(-1, 3) for a in arrays if a is not None])


def _set_box(ax, lo, hi) -> np.ndarray:
    """Equal scale on x, y and z: limits from the box, box aspect from its sides.

    Returns
    -------
    centre : (3,) float array
        Centre of the box, the point the view is built around.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    span = hi - lo
    widest = span.max() if span.max() > 0 else 1.0
    span = np.maximum(span, _MIN_SPAN * widest)
    centre = (lo + hi) / 2
    lo, hi = centre - span / 2, centre + span / 2
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    return centre


def _project(ax, P) -> np.ndarray:
    """(k,3) world points -> (k,2) figure pixels, with the axes' current view."""
    ax.apply_aspect()
    xs, ys, _ = proj3d.proj_transform(*np.asarray(P, float).T, ax.get_proj())
    return ax.transData.transform(np.column_stack([xs, ys]))


class _Panel:
    """One 3D view: a rectangle of the figure and the axes that draws into it.

    matplotlib squeezes a 3D axes into a square and sizes its box so that any
    rotation fits, which leaves a flat mesh small in a wide panel. So the axes
    is made larger than its panel and, once the content is known, zoomed and
    moved until the projected content fills the panel (:func:`_fit_panels`).
    """

    def __init__(self, fig: Figure, rect, view, *, title=None, title_size=9.0,
                 axes: bool = False):
        W, H = fig.bbox.width, fig.bbox.height
        x, y, w, h = rect
        band = 0.0
        if title:
            lines = str(title).count("\n") + 1
            band = (lines * 1.25 + 0.5) * title_size * fig.dpi / 72
            fig.text(x + w / 2, y + h - 0.3 * title_size * fig.dpi / 72 / H, title,
                     ha="center", va="top", fontsize=title_size, color="#222222",
                     linespacing=1.15)
        self.fig = fig
        self.inner = np.array([x * W, y * H, w * W, max(h * H - band, 1.0)])
        self.axes = axes
        # Room to move the axes while its clip square still covers the panel.
        side = 2.0 * max(self.inner[2], self.inner[3])
        cx, cy = self.inner[0] + self.inner[2] / 2, self.inner[1] + self.inner[3] / 2
        self.ax = fig.add_axes(self._square(cx, cy, side), projection="3d",
                               proj_type="ortho", computed_zorder=False)
        self.side = side
        # The oversized axes overlap their neighbours: an opaque background
        # would paint over the panel drawn before.
        self.ax.patch.set_visible(False)
        self.ax.view_init(elev=view[0], azim=view[1])
        if axes:
            self.ax.tick_params(labelsize=6, pad=0)
            for axis, bins in ((self.ax.xaxis, 4), (self.ax.yaxis, 4), (self.ax.zaxis, 2)):
                # Few ticks: with equal scale the z axis of a shell is short.
                axis.set_major_locator(MaxNLocator(bins))
                axis.set_pane_color((1, 1, 1, 0))
            for name in "xyz":
                getattr(self.ax, f"set_{name}label")(name, fontsize=7, labelpad=2)
        else:
            self.ax.set_axis_off()

    def _square(self, cx, cy, side):
        W, H = self.fig.bbox.width, self.fig.bbox.height
        return [(cx - side / 2) / W, (cy - side / 2) / H, side / W, side / H]


def _fit_panels(panels, boxes, contents, *, shared: bool, margin: float = 0.06) -> None:
    """Zoom and move each panel's axes so its projected content fills the panel.

    Parameters
    ----------
    panels : list of _Panel
    boxes : list of ((3,), (3,)) float arrays
        Per panel, the box that sets limits and aspect.
    contents : list of (k,3) float arrays
        Per panel, the points that must be visible.
    shared : bool
        One zoom and one offset for all panels (their boxes must be equal), so
        sizes and positions compare across panels.
    margin : float
        Free border, as a fraction of the panel side.
    """
    rel, offsets = [], []
    W, H = panels[0].fig.bbox.width, panels[0].fig.bbox.height
    for panel, (lo, hi), pts in zip(panels, boxes, contents):
        centre = _set_box(panel.ax, lo, hi)
        if panel.axes:   # ticks and labels hang off the box: keep its corners in view
            corners = np.array([[a, b, c] for a in panel.ax.get_xlim3d()
                                for b in panel.ax.get_ylim3d() for c in panel.ax.get_zlim3d()])
            pts = np.vstack([pts, corners])
        px = _project(panel.ax, np.vstack([centre, pts]))
        # Zoom scales the picture about the projected box centre, which sits
        # at a fixed offset from the axes centre: measure both at zoom 1.
        rel.append(px[1:] - px[0])
        x, y, w, h = panel.ax.get_position().bounds
        offsets.append(px[0] - [(x + w / 2) * W, (y + h / 2) * H])
    if shared:
        rel = [np.vstack(rel)] * len(panels)
    fits = []
    for panel, r in zip(panels, rel):
        lo, hi = r.min(axis=0), r.max(axis=0)
        room = 1 - 2 * (margin + (0.08 if panel.axes else 0.0))
        zoom = min(room * panel.inner[2] / max(hi[0] - lo[0], 1e-9),
                   room * panel.inner[3] / max(hi[1] - lo[1], 1e-9))
        fits.append((zoom, (lo + hi) / 2))
    if shared:
        zoom = min(f[0] for f in fits)
        fits = [(zoom, mid) for _, mid in fits]
    for panel, (zoom, mid), offset in zip(panels, fits, offsets):
        # Put the middle of the zoomed content on the middle of the panel.
        target = panel.inner[:2] + panel.inner[2:] / 2 - zoom * mid
        cx, cy = target - offset
        _rezoom(panel.ax, zoom)
        panel.ax.set_position(panel._square(cx, cy, panel.side))


def _rezoom(ax, zoom: float) -> None:
    """Box aspect from the current limits, at ``zoom``."""
    spans = [np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d())]
    ax.set_box_aspect(spans, zoom=zoom)


def _figure(size, dpi) -> Figure:
    fig = Figure(figsize=size, dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path, fmt: str, dpi: float) -> Path:
    path = Path(path)
    # A user's matplotlibrc with savefig.bbox: tight would change the pixel size.
    with matplotlib.rc_context({"savefig.bbox": "standard"}), atomic_path(path) as tmp:
        # The mark of a shapemesh picture (fileio.made_by): a side file may replace only its own kind.
        meta = {"Software": "shapemesh"} if fmt == "png" else None
        fig.savefig(tmp, format=fmt, dpi=dpi, facecolor="white", metadata=meta)
    return path


def _panel_px(panel, dpi):
    """Panel size rounded to whole pixels, so grids come out at exact sizes."""
    return tuple(round(p * dpi) / dpi for p in panel)


# --------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------

def _plane_quad(axis, value: float, lo, hi) -> np.ndarray:
    """(4,3) rectangle of the plane ``axis = value`` (or ``normal . x = value``) across the box lo..hi."""
    if isinstance(axis, str):
        k = "xyz".index(axis)
        u, w = [i for i in range(3) if i != k]
        Q = np.zeros((4, 3))
        Q[:, k] = value
        Q[:, u] = [lo[u], hi[u], hi[u], lo[u]]
        Q[:, w] = [lo[w], lo[w], hi[w], hi[w]]
        return Q
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    centre = (lo + hi) / 2
    centre = centre + (value - n @ centre) * n           # the box centre's foot on the plane
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    h = 0.5 * float(np.linalg.norm(hi - lo))
    return centre + h * np.array([-u - w, u - w, u + w, -u + w])


def _check_planes(planes) -> list[tuple[object, float]]:
    """Planes as ('x'|'y'|'z', value) or ((a, b, c), d) for a x + b y + c z = d."""
    out = []
    for plane in planes or []:
        try:
            axis, value = plane
            value = float(value)
            if isinstance(axis, str):
                axis = axis.lower()
                ok = axis in ("x", "y", "z")
            else:
                axis = tuple(float(a) for a in axis)
                ok = len(axis) == 3 and all(map(math.isfinite, axis)) and any(axis)
        except (TypeError, ValueError):
            raise RenderInputError(f"a plane is (axis, value) or (normal, offset), got {plane!r}") from None
        if not ok or not math.isfinite(value):
            raise RenderInputError(f"a plane is ('x'|'y'|'z', finite value) or ((a, b, c), d), got {plane!r}")
        out.append((axis, value))
    return out


def render_mesh(V, F, path, *, title: str | None = None, points=None, targets=None,
                planes=None, view=DEFAULT_VIEW, size=(6, 5), dpi: float = 150,
                color=None, axes: bool = False) -> Path:
    """Render one mesh, optionally with constraint markers and planes, to a PNG.

    Parameters
    ----------
    V : (nv,3) float array
        Vertex positions.
    F : (nf,4) int array
        Quad indices into V.
    path : str or os.PathLike
        Output file (.png; .pdf and .svg also work). Written atomically.
    title : str, optional
        Figure title.
    points : (k,3) float array, optional
        Achieved positions of constrained vertices, drawn red.
    targets : (k,3) float array, optional
        Target positions, drawn green. When ``points`` has the same k, a
        dashed line joins each point to its target so the miss is visible.
    planes : list of (axis, value), optional
        Planes ``axis = value`` (axis 'x', 'y' or 'z') drawn as translucent
        green rectangles across the mesh's bounding box.
    view : (elev, azim)
        Camera angles in degrees.
    size : (width, height)
        Figure size in inches; the PNG is ``size * dpi`` pixels.
    dpi : float
        Pixels per inch.
    color : matplotlib colour, optional
        Base face colour.
    axes : bool
        Show axes, ticks and labels (hidden by default).

    Returns
    -------
    path : Path
        The written file.
    """
    V, F = _check_mesh(V, F)
    points = _check_points(points, "points")
    targets = _check_points(targets, "targets")
    planes = _check_planes(planes)
    view = _check_view(view)
    size, dpi = _check_size(size, dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    panel = _Panel(fig, [0.0, 0.0, 1.0, 1.0], view, title=title, title_size=11, axes=axes)
    draw_mesh(panel.ax, V, F, color=color)
    quads = _plane_quads(planes, V, points, targets)
    handles = _draw_markers(panel.ax, points, targets, quads, planes=planes)
    if handles:
        fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False,
                   borderaxespad=0.8, handletextpad=0.3)
    lo, hi = _bounds(V, points, targets, *quads)
    _fit_panels([panel], [(lo, hi)], [_stack(V, points, targets, *quads)], shared=False)
    return _save(fig, path, fmt, dpi)


def _plane_quads(planes, *arrays) -> list[np.ndarray]:
    """Rectangles for planes ``axis = value`` spanning the box of ``arrays``, a little wider."""
    if not planes:
        return []
    lo, hi = _bounds(*arrays)
    margin = 0.06 * (hi - lo).max()
    return [_plane_quad(axis, value, lo - margin, hi + margin) for axis, value in planes]


def plane_label(axis, value: float) -> str:
    """A plane as a user writes it: ``x = -1.2``, or ``x + y = 2.5`` for ``((1, 1, 0), 2.5)``."""
    if isinstance(axis, str):
        return f"{axis} = {value:g}"
    terms = []
    for c, name in zip(axis, "xyz"):
        if c == 0:
            continue
        sign = "-" if c < 0 else "+"
        mag = "" if abs(c) == 1 else f"{abs(c):g} "
        terms.append(f"{sign} {mag}{name}")
    text = " ".join(terms)
    text = text[2:] if text.startswith("+ ") else "-" + text[2:]
    return f"{text} = {value:g}"


def _draw_markers(ax, points, targets, quads, pointed=None, planes=None,
                  points_label: str = "constrained vertices") -> list:
    """Planes (translucent green), targets (green), the constrained vertices (red); the points
    ``pointed`` (default ``points``, when as many as the targets) joined to their
    targets by dashed lines; returns the legend handles (a plane's names its equation)."""
    handles = []
    if quads:
        ax.add_collection3d(Poly3DCollection(
            quads, facecolors=(*to_rgb(PLANE_COLOR), 0.16),
            edgecolors=(*to_rgb(PLANE_COLOR), 0.7), linewidths=0.8, zorder=2))
    if pointed is None and points is not None and targets is not None and len(points) == len(targets):
        pointed = points
    if pointed is not None and targets is not None and len(pointed) == len(targets):
        for p, t in zip(pointed, targets):
            ax.plot(*np.stack([p, t]).T, color="#555555", lw=0.7, ls=(0, (2, 1.5)), zorder=3)
    marker = dict(s=30, depthshade=False, edgecolors="white", linewidths=0.6, zorder=4)
    if targets is not None:
        ax.scatter(*targets.T, c=TARGET_COLOR, marker="o", **marker)
        handles.append(Line2D([], [], ls="", marker="o", color=TARGET_COLOR,
                              markeredgecolor="white", label="target"))
    if points is not None:
        ax.scatter(*points.T, c=POINT_COLOR, marker="o", **marker)
        handles.append(Line2D([], [], ls="", marker="o", color=POINT_COLOR,
                              markeredgecolor="white", label=points_label))
    if quads:
        names = [plane_label(*p) for p in planes] if planes else []
        handles.append(Line2D([], [], ls="", marker="s", markersize=8, color=(*to_rgb(PLANE_COLOR), 0.3),
                              label=("plane " + ", ".join(names)) if names else "plane"))
    return handles


def _nice(x: float) -> float:
    """The round number (1, 2 or 5 times a power of ten) nearest below ``x``."""
    p = 10 ** math.floor(math.log10(x))
    return max(m * p for m in (1, 2, 5) if m * p <= x)


def _draw_axes_key(ax, lo, hi) -> np.ndarray:
    """Three arrows x, y, z of one round length, just outside the box's low corner (clear of a plane drawn
    at the box's side), and their length: the axes' directions and the scale in one key. Returns its points
    (corner, tips, label), to keep in view."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    L = _nice(0.25 * float((hi - lo).max()))
    o = lo - 0.4 * L * np.array([1.0, 1.0, 0.0])
    tips = o + L * np.eye(3)
    for tip, name in zip(tips, "xyz"):
        ax.plot(*np.stack([o, tip]).T, color="#333333", lw=1.0, zorder=5)
        ax.text(*(o + 1.2 * (tip - o)), name, fontsize=7, color="#333333", ha="center", va="center", zorder=5)
    below = o - 0.8 * L * np.array([0.0, 0.0, 1.0])
    ax.text(*below, f"arrows: {L:g} long", fontsize=6, color="#333333", ha="left", va="center", zorder=5)
    return np.vstack([o, o + 1.25 * L * np.eye(3), below, below + [L, 0, 0]])


def render_constrained(stages: Mapping[str, object], F, path, *, index, targets=None, planes=None,
                       points_index=None, view=DEFAULT_VIEW, panel=(3.2, 3.0), dpi: float = 150,
                       title: str | None = None) -> Path:
    """Stages of a constrained edit side by side (input, latent search, projection).

    Every panel shares one box and shows the targets green and where the
    constrained vertices are in that stage red, as the thesis's Figures
    6.10-6.18 do; planes are named by their equations in the legend, and the
    first panel carries an axes key (x, y, z arrows of one round length,
    labelled with it) for the directions and the scale.

    Parameters
    ----------
    stages : dict of str -> (nv,3) float array
        Panel title -> vertex positions, in column order.
    F : (nf,4) int array
        Quad indices shared by every stage.
    path : str or os.PathLike
        Output file, written atomically.
    index : (k,) int array
        The constrained vertices; ``V[index]`` is drawn red in each panel.
    targets : (k',3) float array, optional
        Point targets, drawn green.
    planes : list of (axis, value) or (normal, offset), optional
        Target planes.
    points_index : (k',) int array, optional
        The vertices that ``targets`` belong to (joined to them by dashed
        lines); default: ``index``, when it has as many entries.
    view, panel, dpi, title :
        As for :func:`render_strip`.

    Returns
    -------
    path : Path
    """
    names = list(stages)
    if not names:
        raise RenderInputError("render_constrained needs at least one stage")
    Vs, F = _check_batch([stages[k] for k in names], F, "stages")
    index = np.asarray(index, dtype=np.int64).reshape(-1)
    if index.size and (index.min() < 0 or index.max() >= Vs.shape[1]):
        raise RenderInputError(f"index out of range for meshes of {Vs.shape[1]} vertices")
    targets = _check_points(targets, "targets")
    planes = _check_planes(planes)
    view = _check_view(view)
    head = 0.25 + 0.2 * (str(title).count("\n") + 1) if title else 0.0
    pw, ph = _panel_px(panel, dpi)
    size, dpi = _check_size((pw * len(names), ph + head), dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    rects = _panel_grid(1, len(names), top_pad=head / size[1])[0]
    quads = _plane_quads(planes, Vs, targets)
    lo, hi = _bounds(Vs, targets, *quads)
    panels, handles, keys = [], [], []
    for k, (rect, name, V) in enumerate(zip(rects, names, Vs)):
        panels.append(_Panel(fig, rect, view, title=name))
        draw_mesh(panels[-1].ax, V, F)
        pointed = None if points_index is None else V[np.asarray(points_index, dtype=np.int64)]
        handles = _draw_markers(panels[-1].ax, V[index], targets, quads, pointed, planes)
        # the axes and the scale once, in the first panel (all panels share one box and zoom)
        keys.append(_draw_axes_key(panels[-1].ax, lo, hi) if k == 0 else None)
    if handles:
        fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False,
                   borderaxespad=0.5, handletextpad=0.3, ncol=len(handles))
    _fit_panels(panels, [(lo, hi)] * len(panels), [_stack(V, targets, key, *quads) for V, key in zip(Vs, keys)],
                shared=True)
    _suptitle(fig, title, head)
    return _save(fig, path, fmt, dpi)


def _suptitle(fig: Figure, title, head: float) -> None:
    """Figure title centred in the top band of ``head`` inches."""
    if title:
        fig.text(0.5, 1 - 0.5 * head / fig.get_figheight(), title, ha="center",
                 va="center", fontsize=11, color="#222222")


def _row_label(fig: Figure, rect, label, label_w: float) -> None:
    """Row label, rotated, centred in the ``label_w`` inch band left of ``rect``."""
    if label:
        x, y, w, h = rect
        fig.text(0.5 * label_w / fig.get_figwidth(), y + h / 2, label, rotation=90,
                 ha="center", va="center", fontsize=9, color="#222222")


def _panel_grid(nrows, ncols, *, left=0.0, top_pad=0.0):
    """Panel rectangles (x, y, w, h) for an nrows x ncols grid, in figure fractions."""
    w = (1.0 - left) / ncols
    h = (1.0 - top_pad) / nrows
    return [[[left + c * w, 1.0 - top_pad - (r + 1) * h, w, h] for c in range(ncols)]
            for r in range(nrows)]


def render_grid(meshes, F, path, *, titles=None, ncols: int = 4, view=DEFAULT_VIEW,
                same_limits: bool = True, size=None, panel=(2.6, 2.2), dpi: float = 150,
                title: str | None = None, color=None) -> Path:
    """Render several meshes of one connectivity as a grid of panels.

    Parameters
    ----------
    meshes : (N,nv,3) float array or list of N (nv,3) arrays
        Vertex positions; all share ``F``.
    F : (nf,4) int array
        Quad indices.
    path : str or os.PathLike
        Output file, written atomically.
    titles : list of N str, optional
        Panel titles.
    ncols : int
        Panels per row (fewer if N is smaller).
    view : (elev, azim)
        Camera angles in degrees, shared by all panels.
    same_limits : bool
        One box for all panels, so sizes compare across panels; False fits
        each mesh to its own panel.
    size : (width, height), optional
        Figure size in inches; by default ``panel`` times the grid shape.
    panel : (width, height)
        Inches per panel when ``size`` is not given.
    dpi : float
        Pixels per inch.
    title : str, optional
        Figure title above the grid.
    color : matplotlib colour, optional
        Base face colour.

    Returns
    -------
    path : Path
    """
    Vs, F = _check_batch(meshes, F)
    N = len(Vs)
    titles = _check_titles(titles, N)
    view = _check_view(view)
    if int(ncols) < 1:
        raise RenderInputError(f"ncols must be at least 1, got {ncols}")
    ncols = min(int(ncols), N)
    nrows = math.ceil(N / ncols)
    head = 0.35 if title else 0.0
    if size is None:
        pw, ph = _panel_px(panel, dpi)
        size = (pw * ncols, ph * nrows + head)
    size, dpi = _check_size(size, dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    rects = _panel_grid(nrows, ncols, top_pad=head / size[1])
    panels = []
    for k, V in enumerate(Vs):
        panels.append(_Panel(fig, rects[k // ncols][k % ncols], view, title=titles[k]))
        draw_mesh(panels[-1].ax, V, F, color=color)
    shared = _bounds(Vs)
    _fit_panels(panels, [shared if same_limits else _bounds(V) for V in Vs], list(Vs),
                shared=same_limits)
    _suptitle(fig, title, head)
    return _save(fig, path, fmt, dpi)


def render_strip(meshes, F, path, *, titles=None, rows=None, row_labels=None,
                 view=DEFAULT_VIEW, size=None, panel=(2.0, 1.5), dpi: float = 150,
                 title: str | None = None, color=None, differences=None,
                 difference_label: str = "difference") -> Path:
    """Render a film strip: sequences of meshes side by side, one view, one box.

    Parameters
    ----------
    meshes : (K,nv,3) float array or list of K (nv,3) arrays, or None
        One sequence (an interpolation, say), drawn as one row. None when
        ``rows`` is given.
    F : (nf,4) int array
        Quad indices shared by every mesh.
    path : str or os.PathLike
        Output file, written atomically.
    titles : list of K str, optional
        Column titles (for example the interpolation parameter).
    rows : list of R sequences of (nv,3) arrays, optional
        Several sequences as stacked rows (feature-space interpolation above
        vertex-space interpolation); they may differ in length.
    row_labels : list of R str, optional
        Labels written to the left of the rows.
    view : (elev, azim)
        Camera angles in degrees.
    size : (width, height), optional
        Figure size in inches; by default from ``panel`` and the strip shape.
    panel : (width, height)
        Inches per frame when ``size`` is not given.
    dpi : float
        Pixels per inch.
    title : str, optional
        Figure title.
    color : matplotlib colour, optional
        Base face colour.
    differences : list of R entries, None or (K, nv) float arrays, optional
        Per row, a value per vertex of each frame (how far it is from the row
        above, say): that row's faces are coloured by it (the mean of their
        corners), on one scale from 0 to the largest value, with a colour bar
        labelled ``difference_label``.

    Returns
    -------
    path : Path
    """
    if rows is None:
        if meshes is None:
            raise RenderInputError("render_strip needs meshes or rows")
        rows = [meshes]
    elif meshes is not None:
        raise RenderInputError("render_strip takes meshes or rows, not both")
    if len(rows) == 0:
        raise RenderInputError("render_strip needs at least one row")
    checked = [_check_batch(r, F, f"row {i}") for i, r in enumerate(rows)]
    seqs, F = [c[0] for c in checked], checked[0][1]
    if len({s.shape[1] for s in seqs}) != 1:
        raise RenderInputError("all rows must have the same vertex count")
    K = max(len(s) for s in seqs)
    R = len(seqs)
    titles = _check_titles(titles, K)
    labels = _check_titles(row_labels, R, "row_labels")
    view = _check_view(view)
    diffs = list(differences) if differences is not None else [None] * R
    if len(diffs) != R:
        raise RenderInputError(f"differences: expected {R} entries, got {len(diffs)}")
    diffs = [None if d is None else np.asarray(d, float) for d in diffs]
    for r, d in enumerate(diffs):
        if d is not None and (d.shape != seqs[r].shape[:2] or not np.isfinite(d).all()):
            raise RenderInputError(f"differences[{r}]: expected finite values of shape {seqs[r].shape[:2]}")
    vmax = max([float(d.max()) for d in diffs if d is not None] + [0.0]) or 1.0
    bar_w = 0.9 if any(d is not None for d in diffs) else 0.0
    head = 0.35 if title else 0.0
    label_w = 0.35 if any(labels) else 0.0
    if size is None:
        pw, ph = _panel_px(panel, dpi)
        size = (pw * K + label_w + bar_w, ph * R + head)
    size, dpi = _check_size(size, dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    rects = _panel_grid(R, K, left=label_w / size[0], top_pad=head / size[1])
    if bar_w:  # the panels keep their inches; the colour bar takes a band at the right
        scale = (size[0] - bar_w - label_w) / (size[0] - label_w)
        rects = [[[label_w / size[0] + (x - label_w / size[0]) * scale, y, w * scale, h] for x, y, w, h in row]
                 for row in rects]
    cmap = matplotlib.colormaps["YlOrRd"]
    panels, contents = [], []
    for r, seq in enumerate(seqs):
        for k, V in enumerate(seq):
            # Every row keeps a title band when there are titles, so all
            # frames have the same height and one zoom fits them all.
            text = titles[k] if r == 0 else (" " if titles[k] else None)
            panels.append(_Panel(fig, rects[r][k], view, title=text, title_size=8))
            fc = None
            if diffs[r] is not None and k < len(diffs[r]):
                fc = cmap(0.1 + 0.9 * diffs[r][k][F].mean(axis=1) / vmax)
            draw_mesh(panels[-1].ax, V, F, color=color, face_colors=fc)
            contents.append(V)
        _row_label(fig, rects[r][0], labels[r], label_w)
    if bar_w:
        bar_cmap = LinearSegmentedColormap.from_list("bar", cmap(np.linspace(0.1, 1.0, 64)))
        W = size[0]
        cax = fig.add_axes([1 - 0.72 * bar_w / W, 0.15, 0.12 * bar_w / W, 0.7 * (1 - head / size[1])])
        cb = fig.colorbar(ScalarMappable(Normalize(0, vmax), bar_cmap), cax=cax)
        cb.ax.tick_params(labelsize=6)
        cb.set_label(difference_label, fontsize=7)
    # One box, zoom and offset for the whole strip: shapes, sizes and drift compare.
    shared = _bounds(*seqs)
    _fit_panels(panels, [shared] * len(panels), contents, shared=True)
    _suptitle(fig, title, head)
    return _save(fig, path, fmt, dpi)


def render_comparison(truth, others: Mapping[str, object], F, path, *,
                      view=DEFAULT_VIEW, size=None, panel=(2.6, 2.5), dpi: float = 150,
                      title: str | None = None, truth_label: str = "ground truth",
                      row_labels=None) -> Path:
    """Ground truth beside its reconstructions, each titled with its vertex MSE.

    Parameters
    ----------
    truth : (nv,3) float array, or (N,nv,3) for N examples as N rows
        Ground-truth vertex positions.
    others : dict of str -> array shaped like ``truth``
        Reconstructions by method name, in column order.
    F : (nf,4) int array
        Quad indices shared by all meshes.
    path : str or os.PathLike
        Output file, written atomically.
    view : (elev, azim)
        Camera angles in degrees.
    size : (width, height), optional
        Figure size in inches; by default from ``panel``.
    panel : (width, height)
        Inches per panel when ``size`` is not given.
    dpi : float
        Pixels per inch.
    title : str, optional
        Figure title.
    truth_label : str
        Title of the ground-truth column.
    row_labels : list of N str, optional
        Labels for the examples.

    Returns
    -------
    path : Path
    """
    single = np.ndim(truth) == 2
    T, F = _check_batch(truth, F, "truth")
    if not isinstance(others, Mapping) or not others:
        raise RenderInputError("others must be a non-empty dict of name -> vertices")
    recon = {}
    for name, V in others.items():
        Vb, _ = _check_batch(V, F, f"reconstruction {name!r}")
        if Vb.shape != T.shape:
            raise RenderInputError(
                f"reconstruction {name!r} has shape {Vb.shape[1:] if single else Vb.shape}, "
                f"truth has {T.shape[1:] if single else T.shape}")
        recon[str(name)] = Vb
    N, C = len(T), 1 + len(recon)
    labels = _check_titles(row_labels, N, "row_labels")
    view = _check_view(view)
    head = 0.35 if title else 0.0
    label_w = 0.35 if any(labels) else 0.0
    if size is None:
        pw, ph = _panel_px(panel, dpi)
        size = (pw * C + label_w, ph * N + head)
    size, dpi = _check_size(size, dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    rects = _panel_grid(N, C, left=label_w / size[0], top_pad=head / size[1])
    for i in range(N):
        cells = [(truth_label + "\n ", T[i])]   # blank line: bands match the MSE titles
        cells += [(f"{name}\nMSE {float(vertex_mse(V[i], T[i])):.3g}", V[i])
                  for name, V in recon.items()]
        panels = []
        for c, (text, V) in enumerate(cells):
            panels.append(_Panel(fig, rects[i][c], view, title=text))
            draw_mesh(panels[-1].ax, V, F)
        # One box per example across its row: a reconstruction that drifts or
        # shrinks shows as such instead of being re-fitted to fill its panel.
        box = _bounds(*(V for _, V in cells))
        _fit_panels(panels, [box] * C, [V for _, V in cells], shared=True)
        _row_label(fig, rects[i][0], labels[i], label_w)
    _suptitle(fig, title, head)
    return _save(fig, path, fmt, dpi)


# --------------------------------------------------------------------------
# loss curves
# --------------------------------------------------------------------------

def _read_loss_csv(path) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise RenderInputError(f"loss file not found: {path}")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise RenderInputError(f"{path}: empty loss file") from None
        if "train_loss" not in header:
            raise RenderInputError(
                f"{path}: expected a header epoch,train_loss,val_loss, got {','.join(header)}")
        cols: dict[str, list[float]] = {h: [] for h in header}
        for lineno, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise RenderInputError(
                    f"{path}:{lineno}: {len(row)} fields, header has {len(header)}")
            for h, cell in zip(header, row):
                try:
                    cols[h].append(float(cell) if cell.strip() else math.nan)
                except ValueError:
                    raise RenderInputError(f"{path}:{lineno}: not a number in {h}: {cell!r}") from None
    return {h: np.asarray(v) for h, v in cols.items()}


def _curve(spec, name: str):
    """One run as (epochs, train, val-or-None) float arrays."""
    if isinstance(spec, (str, os.PathLike)):
        spec = _read_loss_csv(spec)
    if isinstance(spec, Mapping):
        if "train_loss" not in spec:
            raise RenderInputError(f"{name}: a loss dict needs 'train_loss' (and 'val_loss')")
        train = np.asarray(spec["train_loss"], float)
        val = spec.get("val_loss")
        epochs = spec.get("epoch", np.arange(1, len(train) + 1))
    elif isinstance(spec, Sequence) and len(spec) in (2, 3):
        epochs, train = spec[0], np.asarray(spec[1], float)
        val = spec[2] if len(spec) == 3 else None
    else:
        raise RenderInputError(f"{name}: expected a CSV path, a dict of lists or (epochs, train, val)")
    epochs = np.asarray(epochs, float)
    val = None if val is None else np.asarray(val, float)
    for label, arr in (("train", train), ("val", val)):
        if arr is not None and (arr.ndim != 1 or len(arr) != len(epochs)):
            raise RenderInputError(
                f"{name}: {label} losses have shape {arr.shape}, epochs {epochs.shape}")
    if len(epochs) == 0:
        raise RenderInputError(f"{name}: no epochs")
    return epochs, train, val


def plot_losses(csv_or_dict, path, *, title: str | None = None, size=(6, 4),
                dpi: float = 150, logy: bool = True, ylabel: str = "MSE loss") -> Path:
    """Training and validation loss curves, log y axis.

    Parameters
    ----------
    csv_or_dict : path, dict or dict of runs
        One run as a CSV file with header ``epoch,train_loss,val_loss[,...]``
        (empty cells are gaps) or a dict of lists with those keys (``epoch``
        optional); or several runs as a dict name -> run, each run a CSV path,
        such a dict, or a tuple (epochs, train, val).
    path : str or os.PathLike
        Output file, written atomically.
    title : str, optional
        Axes title.
    size : (width, height)
        Figure size in inches.
    dpi : float
        Pixels per inch.
    logy : bool
        Logarithmic loss axis (non-positive values are left out).
    ylabel : str
        Label of the loss axis.

    Returns
    -------
    path : Path
    """
    if isinstance(csv_or_dict, Mapping) and "train_loss" not in csv_or_dict:
        if not csv_or_dict:
            raise RenderInputError("no loss curves given")
        runs = {str(k): _curve(v, str(k)) for k, v in csv_or_dict.items()}
    else:
        runs = {"": _curve(csv_or_dict, "losses")}
    size, dpi = _check_size(size, dpi)
    fmt = _check_format(path)

    fig = _figure(size, dpi)
    ax = fig.add_subplot()
    palette = matplotlib.colormaps["tab10"].colors
    for k, (name, (epochs, train, val)) in enumerate(runs.items()):
        c = palette[k % len(palette)]
        if logy:
            train = np.where(train > 0, train, np.nan)
            val = None if val is None else np.where(val > 0, val, np.nan)
        ax.plot(epochs, train, color=c, lw=1.4, label=name or "train")
        if val is not None:
            ax.plot(epochs, val, color=c, lw=1.2, ls="--",
                    label="validation" if not name else None)
    multi = len(runs) > 1 or next(iter(runs)) != ""
    if multi:
        # Colour names the run, line style names the split: one legend for both.
        handles = [Line2D([], [], color=palette[k % len(palette)], lw=1.6, label=n)
                   for k, n in enumerate(runs)]
        handles += [Line2D([], [], color="#555555", lw=1.4, label="train"),
                    Line2D([], [], color="#555555", lw=1.2, ls="--", label="validation")]
        ax.legend(handles=handles, fontsize=8, frameon=False, ncols=2)
    else:
        ax.legend(fontsize=8, frameon=False)
    if logy and any(np.isfinite(np.where(t > 0, t, np.nan)).any() for _, t, _ in runs.values()):
        ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", color="#dddddd", lw=0.6)
    ax.grid(True, which="minor", axis="y", color="#eeeeee", lw=0.4)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if title:
        ax.set_title(title, fontsize=11)
    fig.tight_layout()
    return _save(fig, path, fmt, dpi)
