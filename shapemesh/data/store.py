"""The HDF5 dataset schema: the one place that knows its names.

A dataset file holds

* ``vertices`` (N, V, 3) float64 and ``faces`` (F, 4) int32;
* ``split/train`` and ``split/val``: index arrays into the meshes;
* after featurize: ``features`` (N, D) float32 (float64 with ``featurize --float64``) with ``layout/pairs`` (P, 2) and
  ``layout/hinges`` (H, 4) int32 (see :mod:`shapemesh.geometry.features`);
* attributes ``schema_version``, ``size`` (grid size: ``n`` for n x n quads,
  the pair ``[M, N]`` for M rows and N columns, 0 for a mesh that is not a
  grid; see :mod:`shapemesh.mesh.grid`) and ``settings`` (the generator's settings, a JSON string).

Every write goes to a temporary file that is renamed into place. Data kept
outside the file (HDF5 external storage, virtual datasets) is refused on
reading: a dataset's bytes could otherwise come from any file on the machine.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path, existing_file, human_size, reserve_space
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize
from shapemesh.mesh.topology import check_quad_mesh

SCHEMA_VERSION = 1
# Per-mesh arrays that commands store beside ``vertices`` (their one spelling; read
# them through the Dataset properties of the same names):
PER_MESH = ("source_index", "residual", "error")  # integrate, reconstruct: the source mesh of each output
# mesh, its integration residual, its reconstruction error
GRID_PERM = "grid/perm"  # a featurized OBJ grid: the input index of each canonical vertex
CHUNK_MESHES = 1024  # meshes per HDF5 chunk and per streamed block, at most
BLOCK_BYTES = 64 * 2 ** 20  # and at most about this many bytes of them (big grids)


def block_meshes(bytes_per_mesh: int) -> int:
    """Meshes per HDF5 chunk and per streamed block: ``CHUNK_MESHES``, or fewer where
    that many would exceed ``BLOCK_BYTES`` (a 128x128 grid's features are 1 MB a mesh:
    1024 of them a block took gigabytes in featurize)."""
    return int(np.clip(BLOCK_BYTES // max(int(bytes_per_mesh), 1), 1, CHUNK_MESHES))

# HDF5 prints its own error stack to stderr besides raising; the exception
# (turned into one line by the CLI) says all of it.
h5py._errors.silence_errors()
_close_failed = False
_abandoned: list = []  # HDF5 objects of a file whose write failed: freeing them can crash HDF5


def close_failed() -> bool:
    """Whether an HDF5 file being written could not be closed (its last flush failed: a full disk).

    HDF5 keeps such a file open and crashes closing it again at exit; the CLI
    then ends the process at once (see :func:`shapemesh.cli._exit`).
    """
    return _close_failed


@contextlib.contextmanager
def _writing(path, mode: str):
    """``h5py.File(path, mode)``, closed exactly once, whatever fails."""
    global _close_failed
    h5 = h5py.File(path, mode)
    try:
        yield h5
    except BaseException as e:
        if isinstance(e, OSError):  # h5py's failed write: HDF5's state of the file is not to be trusted
            _abandon(h5)
        else:
            try:
                h5.close()
            except Exception:  # the error already on its way says what went wrong
                _abandon(h5)
        raise
    try:
        h5.close()
    except BaseException:
        _abandon(h5)
        raise


def _abandon(*objects) -> None:
    """Never free (nor close again) the HDF5 objects of a file whose write failed.

    HDF5 keeps such a file open, and freeing its objects or closing it a second
    time crashes the process (a segmentation fault): they are kept until the
    process ends, which the CLI then does at once.
    """
    global _close_failed
    _close_failed = True
    _abandoned.extend(objects)


class Dataset:
    """Read access to a dataset file; open with :func:`open_dataset`.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: Path, h5: h5py.File):
        self.path = path
        self.h5 = h5

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.h5.close()

    @property
    def count(self) -> int:
        return int(self.h5["vertices"].shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.h5["vertices"].shape[1])

    @property
    def size(self) -> GridSize | None:
        """Grid size, None for a mesh that is not a grid (the attribute's 0)."""
        return GridSize.from_file(self.h5.attrs["size"])

    @property
    def faces(self) -> np.ndarray:
        return self.h5["faces"][()].astype(np.int64)

    @property
    def settings(self) -> dict:
        return json.loads(self.h5.attrs.get("settings", "{}"))

    @property
    def align(self) -> str:
        """The canonical frame of the meshes ('grid' or 'pca'; 'grid' when the settings do not say)."""
        return str(self.settings.get("align", "grid"))

    @property
    def grid_perm(self) -> np.ndarray | None:
        """A featurized OBJ grid's canonical numbering (``perm[c]``: the input index of canonical vertex
        ``c``), or None: the features are then in the file's own numbering, not the canonical grid's."""
        return self.h5[GRID_PERM][()].astype(np.int64) if GRID_PERM in self.h5 else None

    @property
    def source_index(self) -> np.ndarray | None:
        """For the output of integrate or reconstruct: the source dataset's index of each mesh."""
        return self._per_mesh("source_index")

    @property
    def residual(self) -> np.ndarray | None:
        """For the output of integrate by gn: each mesh's integration residual."""
        return self._per_mesh("residual")

    @property
    def error(self) -> np.ndarray | None:
        """For the output of reconstruct: each mesh's reconstruction error (over its diagonal)."""
        return self._per_mesh("error")

    def kinds(self, idx) -> list[str] | None:
        """What meshes ``idx`` are ('eigen', 'hypar', 'barrel', ...: gen's family), or None for a file that does
        not say (made before gen stored it, or not by gen)."""
        if "kind" not in self.h5:
            return None
        names = json.loads(self.h5["kind"].attrs["names"])
        k = self.h5["kind"][()][np.asarray(idx, dtype=np.int64)]
        return [names[int(i) + 1] for i in k]

    def _per_mesh(self, name: str) -> np.ndarray | None:
        return self.h5[name][()] if name in self.h5 else None

    @property
    def has_features(self) -> bool:
        return "features" in self.h5

    def split(self, name: str) -> np.ndarray:
        """Indices of split ``name`` ('train', 'val' or 'all')."""
        if name == "all":
            return np.arange(self.count)
        if f"split/{name}" not in self.h5:
            raise ShapemeshError(f"{self.path} has no split {name!r} (it has: "
                                 f"{', '.join(sorted(self.h5.get('split', {}).keys())) or 'none'})")
        return self.h5[f"split/{name}"][()].astype(np.int64)

    def vertices(self, idx=None) -> np.ndarray:
        """(k, V, 3) float64 vertices of meshes ``idx`` (all when None)."""
        return _read_rows(self.h5["vertices"], idx).astype(np.float64)

    def layout(self) -> FeatureLayout:
        self._need_features()
        return FeatureLayout(self.h5["layout/pairs"][()].astype(np.int32),
                             self.h5["layout/hinges"][()].astype(np.int32))

    def features(self, idx=None) -> np.ndarray:
        """(k, D) features of meshes ``idx`` (all when None): float32, or float64 if featurized so."""
        self._need_features()
        return _read_rows(self.h5["features"], idx)

    def _need_features(self):
        if not self.has_features:
            raise ShapemeshError(f"{self.path} has no features yet: run 'shapemesh featurize {self.path}' first")


def _read_rows(dset, idx):
    if idx is None:
        return dset[()]
    idx = np.asarray(idx, dtype=np.int64)
    if idx.size == 0:
        return np.empty((0,) + dset.shape[1:], dset.dtype)
    if idx.min() < 0 or idx.max() >= dset.shape[0]:
        raise ShapemeshError(f"mesh index out of range: the file holds {dset.shape[0]} meshes")
    # h5py wants increasing indices; read sorted unique rows, then undo the order.
    uniq, inverse = np.unique(idx, return_inverse=True)
    return dset[uniq][inverse]


def open_dataset(path: str | os.PathLike, *, check_features: bool = True) -> Dataset:
    """Open and validate a dataset file.

    Parameters
    ----------
    path : path
    check_features : bool
        Also validate the features and their layout. ``featurize`` opens with
        False: it replaces them, so damaged ones must not stop it.

    Raises
    ------
    ShapemeshError
        Missing file, not HDF5, truncated, another schema version, or missing
        the datasets every file has.
    """
    path = existing_file(path, "dataset file")
    if not h5py.is_hdf5(path):
        raise ShapemeshError(f"{path} is not an HDF5 file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as e:
        raise ShapemeshError(f"{path} cannot be opened as HDF5 (truncated or damaged?): {e}") from None
    try:
        version = h5.attrs.get("schema_version")
        if version is None:
            raise ShapemeshError(f"{path} is not a shapemesh dataset (no schema_version attribute)")
        if int(version) != SCHEMA_VERSION:
            raise ShapemeshError(f"{path} has schema version {int(version)}; this shapemesh reads "
                                 f"version {SCHEMA_VERSION}: regenerate it with 'shapemesh gen'")
        _validate(path, h5, check_features)
    except ShapemeshError:
        h5.close()
        raise
    except (OSError, KeyError, ValueError, TypeError) as e:
        h5.close()
        raise ShapemeshError(f"{path} is damaged or truncated: {e}") from None
    return Dataset(path, h5)


def _validate(path: Path, h5: h5py.File, check_features: bool = True) -> None:
    """Refuse a file that does not follow the schema, before any job starts on it.

    Only what is small is read (faces, split, layout, attributes): a foreign
    or hand-edited file fails here with its name in the message, not with an
    IndexError halfway through a job.
    """
    def bad(what: str):
        return ShapemeshError(f"{path} is not a valid shapemesh dataset: {what}")

    for name in ("vertices", "faces"):
        if name not in h5:
            raise ShapemeshError(f"{path} is not a shapemesh dataset (no '{name}')")
    _refuse_outside_storage(path, h5)
    V, F = h5["vertices"], h5["faces"]
    if V.ndim != 3 or V.shape[2] != 3 or F.ndim != 2 or F.shape[1] != 4:
        raise ShapemeshError(f"{path}: 'vertices' must be (N, V, 3) and 'faces' (F, 4)")
    if V.dtype.kind != "f" or F.dtype.kind not in "iu":
        raise bad(f"'vertices' must hold floats and 'faces' integers (they hold {V.dtype} and {F.dtype})")
    if V.shape[0] == 0:
        raise bad("it holds no meshes")
    N, nv = V.shape[0], V.shape[1]
    try:
        check_quad_mesh(F[()], nv)
    except ShapemeshError as e:
        raise bad(f"its faces do not fit its {nv} vertices ({e})") from None
    if "size" not in h5.attrs:
        raise bad("no 'size' attribute")
    try:
        size = GridSize.from_file(h5.attrs["size"])
    except ValueError:
        raise bad(f"its 'size' attribute {h5.attrs['size']!r} is not n, [M, N] or 0") from None
    if size and (min(size) < 1 or nv != size.n_vertices or F.shape[0] != size.n_faces):
        raise bad(f"size {size.label} but {nv} vertices and {F.shape[0]} faces")
    try:
        settings = json.loads(h5.attrs.get("settings", "{}"))
    except (json.JSONDecodeError, TypeError):
        raise bad("its 'settings' attribute is not JSON") from None
    if not isinstance(settings, dict):
        raise bad("its 'settings' attribute is not a JSON object")
    for name in ("train", "val"):
        if f"split/{name}" in h5:
            idx = h5[f"split/{name}"][()]
            if idx.ndim != 1 or idx.dtype.kind not in "iu" or (idx.size and (idx.min() < 0 or idx.max() >= N)):
                raise bad(f"split/{name} must list mesh indices in 0..{N - 1}")
    if check_features and "features" in h5:
        if "layout/pairs" not in h5 or "layout/hinges" not in h5:
            raise ShapemeshError(f"{path} has features but no layout: run 'shapemesh featurize' again")
        X, P, H = h5["features"], h5["layout/pairs"], h5["layout/hinges"]
        if P.ndim != 2 or P.shape[1] != 2 or H.ndim != 2 or H.shape[1] != 4:
            raise bad("layout/pairs must be (P, 2) and layout/hinges (H, 4)")
        if X.ndim != 2 or X.shape != (N, P.shape[0] + H.shape[0]) or X.dtype.kind != "f":
            raise bad(f"'features' must be ({N}, {P.shape[0] + H.shape[0]}) floats, one row per mesh "
                      f"(it is {X.shape} {X.dtype}): run 'shapemesh featurize' again")
        for name, A in (("pairs", P[()]), ("hinges", H[()])):
            if A.size and (A.min() < 0 or A.max() >= nv):
                raise bad(f"layout/{name} refers to vertices outside 0..{nv - 1}")
    # Touch the last chunk so a truncated file fails here, not halfway through a job.
    V[N - 1]


# What a dataset file may declare: no more objects than this, nested no deeper, and no chunk larger (ours are
# at most ~64 MB: block_meshes). Deflate compresses at most 1032:1, so a filtered dataset declaring more than
# this times its stored bytes is no compressed data but a declaration: reading it would cost what it declares.
MAX_OBJECTS = 10_000
MAX_DEPTH = 16
MAX_CHUNK_BYTES = 256 << 20
MAX_RATIO = 1100
SLACK_BYTES = 1 << 20


def _refuse_outside_storage(path: Path, h5: h5py.File) -> None:
    """Refuse what a file declares but does not hold, before anything is read from it.

    Datasets whose bytes live in other files (external storage, virtual datasets): such a file could make any
    readable file on the machine (/etc/passwd, say) look like vertices, and featurize would copy it into a
    dataset. And declared geometry the file's size cannot back (a 316 KB file declaring 3e8 rows of
    split/train took 9 s and 2.35 GB to read): each dataset's declared bytes against the file's size (its
    stored bytes times :data:`MAX_RATIO` where it is compressed), its chunks against :data:`MAX_CHUNK_BYTES`,
    and the groups' count and nesting.
    """
    found = []

    def visit(name, obj):
        if len(found) >= MAX_OBJECTS:
            return True  # stops the visit
        if name.count("/") >= MAX_DEPTH:
            raise ShapemeshError(f"{path} is refused: its groups nest deeper than {MAX_DEPTH} levels ({name[:80]}...)")
        found.append((name, obj if isinstance(obj, h5py.Dataset) else None))
        return None

    if h5.visititems(visit):
        raise ShapemeshError(f"{path} is refused: it holds over {MAX_OBJECTS} groups and datasets (a dataset has a "
                             "handful)")
    file_bytes = os.path.getsize(path)
    for name, d in found:
        if d is None:
            continue
        if d.external:
            raise ShapemeshError(f"{path} is refused: its dataset '{name}' keeps its data in another file "
                                 f"({os.fsdecode(d.external[0][0])}, HDF5 external storage)")
        if d.is_virtual:
            raise ShapemeshError(f"{path} is refused: its dataset '{name}' is a virtual dataset, made of data in "
                                 "other files")
        item = d.dtype.itemsize
        declared = math.prod(d.shape or ()) * item if d.shape is not None else 0
        filtered = d.id.get_create_plist().get_nfilters() > 0
        room = (MAX_RATIO * d.id.get_storage_size() if filtered else file_bytes) + SLACK_BYTES
        if declared > room:
            raise ShapemeshError(f"{path} is refused: its dataset '{name}' declares {d.shape} ({human_size(declared)}) "
                                 f"but the file holds {human_size(file_bytes)}")
        if d.chunks is not None and math.prod(d.chunks) * item > MAX_CHUNK_BYTES:
            raise ShapemeshError(f"{path} is refused: its dataset '{name}' has chunks of {d.chunks} "
                                 f"({human_size(math.prod(d.chunks) * item)}; at most {human_size(MAX_CHUNK_BYTES)})")


def dataset_kind(path) -> tuple[str | None, str]:
    """What an existing .h5 file is, for refusing to replace a file of another kind.

    Returns
    -------
    kind : 'dataset', 'integrated' or None
        A dataset (``gen``, ``featurize``), meshes written by ``integrate``, or
        neither.
    description : str
        A noun phrase, for a message (e.g. 'a shapemesh dataset of 6000 meshes').
    """
    path = Path(path)
    if not h5py.is_hdf5(path):
        return None, "a file that is not HDF5"
    try:
        with h5py.File(path, "r") as h5:
            if "schema_version" not in h5.attrs or "vertices" not in h5:
                return None, "an HDF5 file that is no shapemesh dataset"
            count = h5["vertices"].shape[0] if h5["vertices"].ndim else 0
            settings = json.loads(h5.attrs.get("settings", "{}"))
    except (OSError, KeyError, ValueError, TypeError):
        return None, "a damaged HDF5 file"
    if isinstance(settings, dict) and "integrated_from" in settings:
        return "integrated", f"a file of {count} mesh{'es' * (count != 1)} from 'shapemesh integrate'"
    return "dataset", f"a shapemesh dataset of {count} mesh{'es' * (count != 1)}"


class DatasetWriter:
    """Stream meshes into a new dataset file, atomically.

    >>> with DatasetWriter(path, count, faces, size=n, settings={...}) as w:  # doctest: +SKIP
    ...     w.write(start, V_block)
    ...     w.set_split(train_idx, val_idx)

    The file appears at ``path`` only when the block exits without error.
    """

    def __init__(self, path, count: int, faces: np.ndarray, *, size: GridSize | None, settings: dict):
        self.path = Path(path)
        self.count = count
        self.faces = np.asarray(faces, dtype=np.int32)
        self.size = GridSize.optional(size)  # an int n or a pair too; None or 0: no grid
        self.settings = settings
        self._ctx = None

    def __enter__(self):
        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        try:
            nv = int(self.faces.max()) + 1
            # Room for the whole file, and the first block for real, before any work.
            reserve_space(tmp, self.count * nv * 24 + self.faces.nbytes + self.count * 16,
                          first=min(block_meshes(nv * 24), self.count) * nv * 24)
            self._file = _writing(tmp, "w")
            self.h5 = self._file.__enter__()
            self.h5.attrs["schema_version"] = SCHEMA_VERSION
            self.h5.attrs["size"] = GridSize.file_form(self.size)
            self.h5.attrs["settings"] = json.dumps(self.settings, sort_keys=True)
            self.h5["faces"] = self.faces
            self.vertices = self.h5.create_dataset(
                "vertices", (self.count, nv, 3), dtype="f8",
                chunks=(min(block_meshes(nv * 24), max(self.count, 1)), nv, 3))
        except BaseException:
            if hasattr(self, "_file"):
                with contextlib.suppress(BaseException):
                    self._file.__exit__(*sys.exc_info())
            if not self._ctx.__exit__(*sys.exc_info()):
                raise
        return self

    def write(self, start: int, V: np.ndarray) -> None:
        """Write meshes ``start .. start + len(V) - 1``: ``V`` (k, nv, 3)."""
        self.vertices[start:start + len(V)] = V

    def set_split(self, train: np.ndarray, val: np.ndarray) -> None:
        self.h5["split/train"] = np.asarray(train, dtype=np.int64)
        self.h5["split/val"] = np.asarray(val, dtype=np.int64)

    def set_kinds(self, kinds: np.ndarray, names) -> None:
        """What each mesh is, ``(count,)`` int8: ``names[k + 1]`` for ``k`` (-1: ``names[0]``, e.g. 'eigen')."""
        kinds = np.asarray(kinds, dtype=np.int8)
        if len(kinds) != self.count:
            raise ValueError(f"kinds has {len(kinds)} entries for {self.count} meshes")
        self.h5["kind"] = kinds
        self.h5["kind"].attrs["names"] = json.dumps(list(names))

    def set_per_mesh(self, *, source_index=None, residual=None, error=None, grid_perm=None) -> None:
        """Store the arrays of :data:`PER_MESH` that are given (each ``(count,)``), and a featurized OBJ's
        ``grid_perm`` (``(V,)``)."""
        for name, arr in (("source_index", source_index), ("residual", residual), ("error", error)):
            if arr is not None:
                arr = np.asarray(arr)
                if len(arr) != self.count:
                    raise ValueError(f"{name} has {len(arr)} entries for {self.count} meshes")
                self.h5[name] = arr
        if grid_perm is not None:
            self.h5[GRID_PERM] = np.asarray(grid_perm, dtype=np.int64)

    def __exit__(self, *exc):
        try:
            if exc[0] is not None and issubclass(exc[0], OSError):
                _abandon(self.vertices)
            self._file.__exit__(*exc)
        except BaseException:
            _abandon(self.vertices)
            if not self._ctx.__exit__(*sys.exc_info()):
                raise
            return False
        return self._ctx.__exit__(*exc)


def write_features(src, dst, layout: FeatureLayout, blocks, dtype=np.float32) -> None:
    """Add (or replace) features in a dataset, writing ``dst`` atomically.

    Parameters
    ----------
    src, dst : paths
        ``dst`` may equal ``src`` (in place: a copy is featurized, then renamed).
    layout : FeatureLayout
    blocks : iterable of (start, (k, D) array)
        Feature blocks covering every mesh once, streamed so the whole feature
        matrix never has to be in memory.
    """
    with open_dataset(src, check_features=False) as ds:
        count = ds.count
    with atomic_path(dst) as tmp:
        item = np.dtype(dtype).itemsize  # float32 (the default) or float64
        reserve_space(tmp, os.path.getsize(src) + count * layout.dim * item)
        shutil.copyfile(src, tmp)
        with _writing(tmp, "r+") as h5:
            for name in ("features", "layout"):
                if name in h5:
                    del h5[name]
            h5["layout/pairs"] = layout.pairs.astype(np.int32)
            h5["layout/hinges"] = layout.hinges.astype(np.int32)
            dset = h5.create_dataset("features", (count, layout.dim), dtype=np.dtype(dtype),
                                     chunks=(min(block_meshes(layout.dim * item), max(count, 1)), layout.dim))
            written = 0
            for start, X in blocks:
                dset[start:start + len(X)] = X
                written += len(X)
            if written != count:
                raise RuntimeError(f"wrote features for {written} of {count} meshes")


def write_meshes(path, V: np.ndarray, faces: np.ndarray, *, size: GridSize | None = None, settings: dict | None = None,
                 **per_mesh) -> None:
    """Write a small batch of meshes (e.g. integration results) as a dataset file.

    Parameters
    ----------
    V : (N, nv, 3) array
    faces : (F, 4) int array
    size : GridSize, optional
        The grid size (an int or a pair too, :meth:`GridSize.of`); None or 0 for meshes that are no grid.
    **per_mesh
        ``source_index``, ``residual``, ``error`` ((N,) arrays) and ``grid_perm``
        (:meth:`DatasetWriter.set_per_mesh`), stored beside ``vertices``.
    """
    V = np.asarray(V, dtype=np.float64)
    with DatasetWriter(path, len(V), faces, size=size, settings=settings or {}) as w:
        w.write(0, V)
        w.set_split(np.arange(len(V)), np.arange(0))
        w.set_per_mesh(**per_mesh)

