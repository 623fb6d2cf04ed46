"""gen, featurize and render: making datasets, featurizing meshes, drawing them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemesh.app.common import Progress, check_output, file_kind, no_progress, weld_for
from shapemesh.app.types import Options, Result
from shapemesh.data.featurize import MeshFeatures, featurize_dataset, featurize_obj
from shapemesh.data.generate import GenSettings, write_dataset
from shapemesh.data.store import open_dataset, write_features, write_meshes
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import WriteError, atomic_path
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.obj import MAX_COORDINATE, read_obj


@dataclass(frozen=True)
class GenOptions(Options):
    """gen's options: where to write, and the dataset's settings.

    Attributes
    ----------
    settings : GenSettings
        The size, count, split, seed and deformation (:class:`~shapemesh.data.generate.GenSettings`).
    out : Path, optional
        The dataset (.h5) [default: :func:`default_dataset_name`, in the working folder, which may replace
        only a dataset gen made].
    """

    settings: GenSettings
    out: Path | None = None

    def check(self) -> "GenOptions":
        self.settings.check()
        return self


@dataclass
class Generated(Result):
    """What :func:`generate` wrote: ``count`` meshes of ``settings.size`` (``label``), ``settings.val`` of them val."""

    out: Path
    settings: GenSettings
    label: str

    def summary(self) -> str:
        count, val = self.settings.count, self.settings.val
        return (f"wrote {self.out}: {count} meshes of {self.label} quads (rows x columns), {count - val} train, "
                f"{val} val")

    def to_json(self) -> dict:
        return {"out": str(self.out), "size": self.label, "count": self.settings.count, "val": self.settings.val}


def default_dataset_name(size: GridSize) -> Path:
    """gen's output without -o: ``grids16.h5`` for 16 x 16 quads, ``grids7x12.h5`` for a rectangle (as labelled)."""
    return Path(f"grids{GridSize.of(size).short}.h5")


def _refuse_replacing_another_dataset(dst: Path) -> None:
    """gen's default name may replace only a dataset gen made (one with its settings), never another file."""
    if not (dst.exists() or dst.is_symlink()):
        return
    try:
        with open_dataset(dst, check_features=False) as ds:
            ours = "n_modes_used" in ds.settings and "source" not in ds.settings
            what = f"a dataset of {ds.count} mesh{'es' * (ds.count != 1)}"
    except ShapemeshError:
        ours, what = False, "not a shapemesh dataset"
    if not ours:
        raise ShapemeshError(f"{dst} exists and was not made by 'shapemesh gen' ({what}): refusing to replace a file "
                             "you did not name (give -o OUT.h5, or remove it)")


def generate(options: GenOptions, progress: Progress = no_progress) -> Generated:
    """Generate a dataset of grids deformed by smooth Laplacian eigenmodes (or shell surfaces) (gen).

    Parameters
    ----------
    options : GenOptions
    progress : Progress

    Returns
    -------
    Generated
    """
    s, out = options.check().settings, options.out
    count = s.count
    if out is None:
        out = default_dataset_name(s.size)
        _refuse_replacing_another_dataset(out)
    out = Path(out)
    check_output(out, force_suffix=(".h5", ".hdf5"), makes="dataset")
    label = s.size.label  # the longer side along x: 7x12 for size (12, 7)
    with progress(count, f"gen {label}") as advance:
        write_dataset(out, s, progress=advance)
    return Generated(out=out, settings=s, label=label)


@dataclass(frozen=True)
class FeaturizeOptions(Options):
    """featurize's options.

    Attributes
    ----------
    src : Path
        A dataset (.h5) or a quad mesh (.obj).
    out : Path, optional
        The output .h5 [default: the dataset itself, in place; for an OBJ the same name with .h5, which may
        replace only an earlier featurize of that OBJ].
    weld : float, optional
        Merge an OBJ's vertices closer than this first.
    float64 : bool
        Store float64 features (default float32).
    """

    src: Path
    out: Path | None = None
    weld: float | None = None
    float64: bool = False


@dataclass
class Featurized(Result):
    """What :func:`featurize` wrote.

    Attributes
    ----------
    out : Path
    count : int
        Meshes featurized.
    layout : FeatureLayout
    mesh : MeshFeatures or None
        For an OBJ input: the mesh and its features.
    src : Path or None
        The input.
    float64 : bool
        Whether the features were stored as float64.
    """

    out: Path
    count: int
    layout: FeatureLayout
    mesh: MeshFeatures | None = None
    src: Path | None = None
    float64: bool = False

    def summary(self) -> str:
        L = self.layout
        if self.mesh is None:
            return (f"wrote {self.out}: {self.count} x {L.dim} {'float64' if self.float64 else 'float32'} features "
                    f"({L.n_lengths} lengths, {L.n_angles} angles)")
        m = self.mesh
        grid = f"a {m.grid.label} grid (rows x columns)" if m.grid else "not a grid"
        return (f"wrote {self.out}: {L.dim} features ({L.n_lengths} lengths, {L.n_angles} angles) "
                f"of {self.src.name} ({len(m.V)} vertices, {len(m.F)} quads, {grid})")

    def to_json(self) -> dict:
        L = self.layout
        return {"out": str(self.out), "count": self.count, "features": L.dim, "lengths": L.n_lengths,
                "angles": L.n_angles, "dtype": "float64" if self.float64 else "float32",
                "grid": None if self.mesh is None or self.mesh.grid is None else self.mesh.grid.label}


def featurize(options: FeaturizeOptions, progress: Progress = no_progress) -> Featurized:
    """Edge lengths and dihedral angles of every mesh of a dataset, or of an OBJ quad mesh, into an .h5 (featurize).

    Parameters
    ----------
    options : FeaturizeOptions
    progress : Progress

    Returns
    -------
    Featurized
    """
    options.check()
    src, out, weld, float64 = Path(options.src), options.out, options.weld, options.float64
    out = None if out is None else Path(out)
    kind = file_kind(src)
    weld_for(src, weld)
    if kind == "h5":
        with open_dataset(src, check_features=False) as ds:  # featurize replaces them
            count = ds.count
        dst = out or src
        in_place = dst.exists() and dst.resolve() == src.resolve()
        check_output(dst, force_suffix=(".h5", ".hdf5"), makes=None if in_place else "dataset")
        with progress(count, "featurize") as advance:
            layout = featurize_dataset(src, dst, progress=advance, float64=float64)
        return Featurized(out=dst, count=count, layout=layout, src=src, float64=float64)
    if kind == "obj":
        dst = out or src.with_suffix(".h5")
        check_output(dst, src, force_suffix=(".h5", ".hdf5"), makes="dataset")
        if out is None:
            _refuse_replacing_another_file(dst, src)
        m = featurize_obj(src, weld)
        write_obj_features(dst, m, src, float64)
        return Featurized(out=dst, count=1, layout=m.layout, mesh=m, src=src, float64=float64)
    what = "a training checkpoint" if kind == "ckpt" else "a model file"
    raise ShapemeshError(f"{src}: featurize reads a dataset (.h5) or a quad mesh (.obj), not {what}")


def _refuse_replacing_another_file(dst: Path, src: Path) -> None:
    """The default output of ``featurize M.obj`` is M.h5: it may replace only an earlier ``featurize M.obj``'s.

    A dataset of that name (the one ``gen`` made, say) is not the user's to lose for a name they never typed.
    """
    if not dst.exists():
        return
    try:
        with open_dataset(dst, check_features=False) as ds:
            ours = ds.count == 1 and Path(str(ds.settings.get("source", ""))).name == src.name
            what = f"a dataset of {ds.count} mesh{'es' * (ds.count != 1)}"
    except ShapemeshError:
        ours, what = False, "not a shapemesh dataset"
    if not ours:
        raise ShapemeshError(f"{dst} exists and is not the output of an earlier 'featurize {src.name}' ({what}): "
                             f"give -o OUT.h5 to write the features elsewhere, or remove {dst}")


def write_obj_features(dst, m: MeshFeatures, src, float64: bool = False) -> None:
    """One featurized OBJ as a dataset of one mesh, in the file's numbering (``grid/perm``: its grid numbering)."""
    with atomic_path(dst) as tmp:
        tmp_h5 = tmp.with_name(tmp.name + ".h5")
        try:
            write_meshes(tmp_h5, m.V[None], m.F, size=m.grid.size if m.grid else None,
                         settings={"source": str(src)}, grid_perm=m.grid.perm if m.grid else None)
            dtype = np.float64 if float64 else np.float32
            write_features(tmp_h5, tmp, m.layout, [(0, m.features[None].astype(dtype))], dtype=dtype)
        except WriteError as e:  # the user knows the output, not the temporary file made on the way
            raise WriteError(str(e).replace(str(tmp_h5), str(dst)).replace(str(tmp), str(dst))) from None
        finally:
            tmp_h5.unlink(missing_ok=True)


@dataclass(frozen=True)
class RenderOptions(Options):
    """render's options.

    Attributes
    ----------
    file : Path
        An OBJ mesh or a dataset (.h5).
    out : Path
        The PNG.
    index : tuple of int, optional
        A dataset's meshes to draw [default: the first ``count``].
    count : int
        How many of a dataset's meshes to draw without ``index`` (at least 1).
    title : str, optional
        The figure's title.
    weld : float, optional
        Merge an OBJ's vertices closer than this first.
    """

    file: Path
    out: Path
    index: tuple[int, ...] | None = None
    count: int = 8
    title: str | None = None
    weld: float | None = None


@dataclass
class Rendered(Result):
    """What :func:`render` drew: the PNG."""

    out: Path

    def summary(self) -> str:
        return f"wrote {self.out}"


def render(options: RenderOptions) -> Rendered:
    """Draw an OBJ mesh, or meshes of a dataset (``index``, else the first ``count``), to a PNG (render)."""
    from shapemesh import render as R  # matplotlib: only to draw

    options.check()
    file, out, index, count = Path(options.file), Path(options.out), options.index, options.count
    title, weld = options.title, options.weld
    check_output(out, file, force_suffix=(".png",))
    kind = file_kind(file)
    weld_for(file, weld)
    if kind == "obj":
        mesh = read_obj(file, weld)
        R.render_mesh(mesh.V, mesh.quads(), out, title=title or file.name)
    elif kind == "h5":
        if count < 1:
            raise ParameterError("count", f"must be at least 1 (got {count})")
        with open_dataset(file) as ds:
            idx = list(index) if index else list(range(min(count, ds.count)))
            V = ds.vertices(idx)
            F = ds.faces
            kinds = ds.kinds(idx)
        with np.errstate(invalid="ignore"):
            far = ~(np.abs(V) <= MAX_COORDINATE).all(axis=(1, 2))
        if far.any():
            k = int(np.flatnonzero(far)[0])
            what = ("NaN or infinite coordinates" if not np.isfinite(V[k]).all()
                    else f"coordinates out of range (above {MAX_COORDINATE:g} in size)")
            raise ShapemeshError(f"{file}: mesh {idx[k]} has {what}")
        names = {"eigen": "eigenmodes", "barrel": "barrel vault"}  # gen's family names, in a reader's words
        titles = [f"mesh {i}" if kinds is None else f"{i}: {names.get(k, k)}" for i, k in
                  zip(idx, kinds or [None] * len(idx))]
        R.render_grid(V, F, out, titles=titles, ncols=min(4, len(idx)), title=title)
    else:
        raise ShapemeshError(f"{file}: render draws .obj meshes and .h5 datasets")
    return Rendered(out=out)
