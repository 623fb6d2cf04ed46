"""Wavefront OBJ reading and writing, quads kept as quads.

Our own reader because trimesh triangulates quads on load and meshio lets bad
indices through. Supported: ``v`` and ``f`` lines, ``f a/b/c``, ``a//c`` and
``a/b`` forms, 1-based and negative (relative) indices, comments, a
backslash at the end of a line continuing it on the next; ``vt``, ``vn``,
``g``, ``o``, ``s``, ``usemtl``, ``mtllib`` and other statements are skipped.
Errors name the line.

Some CAD exports (Rhino's, often) write each face with its own vertices:
:func:`weld_vertices` merges vertices closer than a tolerance (``--weld TOL``), and
:func:`unwelded_hint` says so where such a mesh is refused as no grid.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np

from shapemesh.errors import ParameterError, ShapemeshError, mention
from shapemesh.fileio import atomic_path, existing_file

_MAX_INDEX = 2 ** 62
# Dihedral angles take products of four coordinate differences: beyond this they
# overflow float64. No model of anything real comes near it (it is 1e30 metres).
MAX_COORDINATE = 1e30


@dataclass
class ObjMesh:
    """A polygon mesh as read from an OBJ file.

    Attributes
    ----------
    V : (nv, 3) float64 array
    faces : list of (k,) int64 arrays
        0-based vertex indices, as many per face as the file gives.
    source : str
        Where the mesh came from (the file's path), for messages.
    face_lines : list of int
        The line of the file each face is on, for messages.
    """

    V: np.ndarray
    faces: list = field(default_factory=list)
    source: str = ""
    face_lines: list = field(default_factory=list)

    def quads(self) -> np.ndarray:
        """The faces as an (m, 4) int64 array; a clear error if any is not a quad."""
        sizes = np.array([len(f) for f in self.faces])
        bad = np.flatnonzero(sizes != 4)
        if bad.size:
            k = sizes[bad[0]]
            kind = "a triangle" if k == 3 else f"a {k}-gon"
            where = f"{self.source}:{self.face_lines[bad[0]]}: " if self.source and self.face_lines else ""
            raise ShapemeshError(
                f"{where}face {bad[0] + 1} is {kind}: shapemesh needs a mesh of quads only "
                f"({bad.size} of {len(sizes)} faces are not quads)")
        return np.array(self.faces, dtype=np.int64).reshape(-1, 4)


# A face statement at the start of a line (after a byte-order mark or blanks): one C-speed scan of the bytes
# tells a big file without any from one with, before millions of vertex lines are parsed (a small file is
# parsed whole: a malformed line there gets its own message).
_FACE_LINE = re.compile(rb"(?:^|[\r\n])(?:\xef\xbb\xbf)?[ \t]*f[ \t\\]")
SCAN_FIRST_BYTES = 1 << 20


def read_obj(path: str | os.PathLike, weld: float | None = None) -> ObjMesh:
    """Read an OBJ file.

    Parameters
    ----------
    path : str or Path
    weld : float, optional
        Merge vertices closer than this (in the file's units) first: see :func:`weld`.

    Returns
    -------
    ObjMesh

    Raises
    ------
    ShapemeshError
        Missing or unreadable file, a malformed line (its number is in the
        message), a non-finite coordinate, an index that is 0 or out of range,
        or no faces at all.
    """
    if str(path).lower().endswith(".3dm"):  # a Rhino file beside OBJ: its first mesh, in the file's order
        from shapemesh.mesh.rhino import read_3dm

        V, F = read_3dm(path)
        mesh = ObjMesh(V=V, faces=list(F), source=str(path), face_lines=[])
        return mesh if weld is None else weld_vertices(mesh, weld)
    path = existing_file(path, "OBJ file")
    try:
        check_line_lengths(path)  # in 1 MB pieces: a 256 MB line is refused before it is read whole
        data = path.read_bytes()
    except OSError as e:
        raise ShapemeshError(f"cannot read {path}: {e.strerror}") from None
    if len(data) > SCAN_FIRST_BYTES and not _FACE_LINE.search(data):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            raise ShapemeshError(f"{path} is not a text OBJ file (not UTF-8)") from None
        raise ShapemeshError(f"{path}: no faces (an OBJ mesh needs 'f' lines)")
    mesh = parse_obj(data, str(path))
    return mesh if weld is None else weld_vertices(mesh, weld)


# No OBJ statement of a quad mesh comes near this; a longer line would cost several times its size to parse.
MAX_LINE_BYTES = 1 << 20


def check_line_lengths(path, limit: int = MAX_LINE_BYTES, piece: int = 1 << 20) -> None:
    """Refuse a file with a line over ``limit`` bytes, reading it in ``piece``-byte pieces (bounded memory).

    Raises
    ------
    ShapemeshError
        Naming the line (counted by newlines) and the limit.
    OSError
        From reading.
    """
    run, lineno = 0, 1  # bytes of the line now open, and its number
    with open(path, "rb") as f:
        while chunk := f.read(piece):
            a = np.frombuffer(chunk, dtype=np.uint8)
            breaks = np.flatnonzero((a == 10) | (a == 13))
            if len(breaks) == 0:
                run += len(chunk)
                if run > limit:
                    break
                continue
            lengths = np.diff(breaks, prepend=-1) - 1
            lengths[0] += run
            over = np.flatnonzero(lengths > limit)
            if len(over):
                lineno += int(np.count_nonzero(a[:breaks[over[0]]] == 10))
                run = int(lengths[over[0]])
                break
            lineno += int(np.count_nonzero(a == 10))
            run = len(chunk) - int(breaks[-1]) - 1
    if run > limit:
        raise ShapemeshError(f"{path}:{lineno}: a line longer than {limit // (1 << 20)} MB: not an OBJ mesh's "
                             "(a vertex or face line is a few dozen bytes)")


def parse_obj(data: bytes | str, source: str = "<obj>") -> ObjMesh:
    """Parse the text of an OBJ file (what :func:`read_obj` does after reading it).

    Parameters
    ----------
    data : bytes or str
        The file's content; bytes must be UTF-8 (a byte-order mark is skipped).
    source : str
        The name messages start with (the file's path).

    Returns
    -------
    ObjMesh

    Raises
    ------
    ShapemeshError
        As :func:`read_obj`.
    """
    if isinstance(data, bytes):
        try:
            # utf-8-sig: a byte-order mark (some Windows tools write one) would
            # otherwise hide the first statement.
            data = data.decode("utf-8-sig", errors="strict")
        except UnicodeDecodeError:
            raise ShapemeshError(f"{source} is not a text OBJ file (not UTF-8)") from None
    # Split on newlines only: str.splitlines also breaks at form feeds and
    # Unicode separators, and the line numbers in messages would then differ
    # from an editor's.
    text = data.removeprefix("\ufeff").replace("\r\n", "\n").replace("\r", "\n")
    verts: list[list[float]] = []
    faces: list[np.ndarray] = []
    face_lines: list[int] = []
    for lineno, raw in _statements(text):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tag, *rest = line.split()
        if tag == "v":
            if len(rest) < 3:
                raise ShapemeshError(f"{source}:{lineno}: a vertex needs three coordinates: {_show(raw)}")
            try:
                xyz = [float(t) for t in rest[:3]]
            except ValueError:
                raise ShapemeshError(f"{source}:{lineno}: not a number in vertex line: {_show(raw)}") from None
            if not all(np.isfinite(xyz)):
                raise ShapemeshError(f"{source}:{lineno}: vertex coordinate is NaN or infinite")
            if max(map(abs, xyz)) > MAX_COORDINATE:
                raise ShapemeshError(f"{source}:{lineno}: vertex coordinate out of range (above {MAX_COORDINATE:g} "
                                     f"in size): {_show(raw)}")
            verts.append(xyz)
        elif tag == "f":
            if len(rest) < 3:
                raise ShapemeshError(f"{source}:{lineno}: a face needs at least three vertices")
            idx = []
            for tok in rest:
                head = tok.split("/", 1)[0]
                try:
                    k = int(head)
                except ValueError:
                    raise ShapemeshError(f"{source}:{lineno}: bad vertex index {_show(tok)} in face") from None
                if k == 0:
                    raise ShapemeshError(f"{source}:{lineno}: vertex index 0 (OBJ indices start at 1)")
                if abs(k) > _MAX_INDEX:  # would overflow int64 below; no file has that many vertices
                    raise ShapemeshError(f"{source}:{lineno}: vertex index {head} is out of range")
                if k < 0:  # relative to the vertices read so far
                    k = len(verts) + k + 1
                    if k < 1:
                        raise ShapemeshError(
                            f"{source}:{lineno}: relative index {head} reaches before the first vertex")
                idx.append(k - 1)
            faces.append(np.array(idx, dtype=np.int64))
            face_lines.append(lineno)
        # every other statement (vt, vn, g, o, s, usemtl, mtllib, l, p, ...) is skipped
    if not faces:
        raise ShapemeshError(f"{source}: no faces (an OBJ mesh needs 'f' lines)")
    nv = len(verts)
    for f, lineno in zip(faces, face_lines):
        if f.max() >= nv:
            raise ShapemeshError(f"{source}:{lineno}: vertex index {f.max() + 1} but the file has {nv} vertices")
        if np.unique(f).size != f.size:
            raise ShapemeshError(f"{source}:{lineno}: face uses a vertex twice")
    return ObjMesh(V=np.array(verts, dtype=np.float64).reshape(-1, 3), faces=faces, source=source,
                   face_lines=face_lines)


def _statements(text: str):
    """(line number, statement) pairs: a line ending in a backslash continues on the next (numbered by its first)."""
    start, parts = None, []
    for lineno, raw in enumerate(text.split("\n"), start=1):
        body = raw.rstrip()
        if body.endswith("\\"):
            start = start or lineno
            parts.append(body[:-1] + " ")
            continue
        if parts:
            yield start, "".join(parts) + raw
            start, parts = None, []
        else:
            yield lineno, raw
    if parts:
        yield start, "".join(parts)


def weld_vertices(mesh: ObjMesh, tol: float) -> ObjMesh:
    """Merge vertices closer than ``tol`` into one (the first of them), for exports that repeat shared corners.

    Parameters
    ----------
    mesh : ObjMesh
    tol : float
        In the mesh's units; > 0.

    Returns
    -------
    ObjMesh
        Vertices in order of first appearance; faces renumbered.

    Raises
    ------
    ShapemeshError
        ``tol`` not a positive number, or so large that a face loses a corner.
    """
    if not (np.isfinite(tol) and tol > 0):
        raise ParameterError("weld", f"must be a positive number (got {tol})")
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    nv = len(mesh.V)
    pairs = cKDTree(mesh.V).query_pairs(tol, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(nv, nv))
    _, label = connected_components(graph, directed=False)
    # components numbered by their first vertex, so the welded file keeps the original's order
    _, first = np.unique(label, return_index=True)
    order = np.argsort(first)
    new_index = np.empty(len(order), np.int64)
    new_index[order] = np.arange(len(order))
    remap = new_index[label]
    faces = [remap[f] for f in mesh.faces]
    for k, f in enumerate(faces):
        if np.unique(f).size != f.size:
            where = f"{mesh.source}:{mesh.face_lines[k]}: " if mesh.source and mesh.face_lines else ""
            raise ShapemeshError(f"{where}with {mention('weld')} {tol:g}, face {k + 1} loses a corner (two of its vertices "
                                 "merge): give a smaller tolerance")
    return ObjMesh(V=mesh.V[np.sort(first)], faces=faces, source=mesh.source, face_lines=mesh.face_lines)


def unwelded_hint(V: np.ndarray) -> str:
    """' (k vertices coincide with another: ...)' when some do, else ''; for a 'not a grid' message.

    It :func:`~shapemesh.errors.mention` s ``weld``: a part of a :class:`~shapemesh.errors.ShapemeshError`'s
    message, not text to print on its own.
    """
    V = np.asarray(V, dtype=np.float64)
    if len(V) < 2:
        return ""
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) or 1.0
    from scipy.spatial import cKDTree

    tol = 1e-6 * diag
    pairs = cKDTree(V).query_pairs(tol, output_type="ndarray")
    if not len(pairs):
        return ""
    k = len(np.unique(pairs.max(axis=1)))
    return (f" ({k} vertices coincide with another: the file looks unwelded, each face with its own corners, as some "
            f"CAD exports write it; {mention('weld')} {tol:.2g} merges vertices closer than that)")


def _show(text: str, limit: int = 60) -> str:
    """``text`` quoted for a message, cut short: one line of a damaged file can be megabytes."""
    text = text.strip()
    return repr(text if len(text) <= limit else text[:limit] + "...")


def write_obj(path: str | os.PathLike, V: np.ndarray, F, *, header: str | None = None) -> None:
    """Write an OBJ file atomically; coordinates round-trip exactly (17 digits).

    Parameters
    ----------
    path : str or Path
    V : (nv, 3) float array
    F : (m, k) int array or list of index sequences, 0-based
    header : str, optional
        A comment written first.
    """
    if str(path).lower().endswith(".3dm"):  # a Rhino file: the same mesh, through rhino3dm
        from shapemesh.mesh.rhino import write_3dm

        return write_3dm(path, V, F, name=(header or "").split("\n")[0] or None)
    text = obj_text(V, F, header=header)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def obj_text(V: np.ndarray, F, *, header: str | None = None) -> str:
    """The text :func:`write_obj` writes (for a download, a pipe): ``V`` (nv, 3), ``F`` 0-based faces."""
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"V must be (nv, 3), got {V.shape}")
    # A file name that is not UTF-8 (bad\xff.obj, its byte kept as a surrogate) is written as its escape.
    header = (header or "written by shapemesh").encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    lines = [f"# {h}" for h in header.splitlines()]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V.tolist()]
    lines += ["f " + " ".join(str(int(i) + 1) for i in f) for f in F]
    return "\n".join(lines) + "\n"
