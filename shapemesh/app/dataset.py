"""gen, featurize and render: making datasets, featurizing meshes, drawing them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemesh.app.common import Progress, check_output, file_kind, no_progress, weld_for
from shapemesh.data.featurize import MeshFeatures, featurize_dataset, featurize_obj
from shapemesh.data.generate import GenSettings, write_dataset
from shapemesh.data.store import open_dataset, write_features, write_meshes
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import WriteError, atomic_path
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.obj import MAX_COORDINATE, read_obj


@dataclass
class Generated:
    """What :func:`generate_file` wrote: ``count`` meshes of ``settings.size`` (``label``), ``settings.val`` of them val."""

    out: Path
    settings: GenSettings
    label: str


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


def generate_file(out=None, *, size: GridSize, count: int, progress: Progress = no_progress, **settings) -> Generated:
    """Generate a dataset of grids deformed by smooth Laplacian eigenmodes (or shell surfaces) at ``out`` (.h5).

    Parameters
    ----------
    out : path, optional
        The dataset (.h5) [default: :func:`default_dataset_name`, in the working folder, which may replace
        only a dataset gen made].
    size : GridSize
        Grid size (or ``n``, ``(M, N)``, :meth:`GridSize.of`; generated with the longer side along x).
    count : int
        Number of meshes.
    progress : Progress
    **settings
        The other fields of :class:`~shapemesh.data.generate.GenSettings`
        (val, seed, modes, amplitude, inplane, decay, lam, align, family, detail).

    Returns
    -------
    Generated
    """
    s = GenSettings(size=size, count=count, **settings).check()
    if out is None:
        out = default_dataset_name(s.size)
        _refuse_replacing_another_dataset(out)
    out = Path(out)
    check_output(out, force_suffix=(".h5", ".hdf5"), makes="dataset")
    label = s.size.label  # the longer side along x: 7x12 for size (12, 7)
    with progress(count, f"gen {label}") as advance:
        write_dataset(out, s, progress=advance)
    return Generated(out=out, settings=s, label=label)


@dataclass
class Featurized:
    """What :func:`featurize_file` wrote.

    Attributes
    ----------
    out : Path
    count : int
        Meshes featurized.
    layout : FeatureLayout
    mesh : MeshFeatures or None
        For an OBJ input: the mesh and its features.
    """

    out: Path
    count: int
    layout: FeatureLayout
    mesh: MeshFeatures | None = None


def featurize_file(src, out=None, *, weld: float | None = None, float64: bool = False,
                   progress: Progress = no_progress) -> Featurized:
    """Edge lengths and dihedral angles of every mesh of a dataset, or of an OBJ quad mesh, into an .h5.

    Parameters
    ----------
    src : path
        A dataset (.h5) or a quad mesh (.obj).
    out : path, optional
        The output .h5 [default: the dataset itself, in place; for an OBJ the same name with .h5, which may
        replace only an earlier featurize of that OBJ].
    weld : float, optional
        Merge an OBJ's vertices closer than this first.
    float64 : bool
        Store float64 features (default float32).

    Returns
    -------
    Featurized
    """
    src = Path(src)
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
        return Featurized(out=dst, count=count, layout=layout)
    if kind == "obj":
        dst = out or src.with_suffix(".h5")
        check_output(dst, src, force_suffix=(".h5", ".hdf5"), makes="dataset")
        if out is None:
            _refuse_replacing_another_file(dst, src)
        m = featurize_obj(src, weld)
        write_obj_features(dst, m, src, float64)
        return Featurized(out=dst, count=1, layout=m.layout, mesh=m)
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


def render_file(file, out, *, index=None, count: int = 8, title: str | None = None,
                weld: float | None = None) -> Path:
    """Draw an OBJ mesh, or meshes of a dataset (``index``, else the first ``count``), to a PNG at ``out``."""
    from shapemesh import render as R  # matplotlib: only to draw

    file, out = Path(file), Path(out)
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
    return out
