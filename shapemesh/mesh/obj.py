"""Wavefront OBJ reading and writing, quads kept as quads.

Our own reader because trimesh triangulates quads on load and meshio lets bad
indices through. Supported: ``v`` and ``f`` lines, ``f a/b/c``, ``a//c`` and
``a/b`` forms, 1-based and negative (relative) indices, comments; ``vt``,
``vn``, ``g``, ``o``, ``s``, ``usemtl``, ``mtllib`` and other statements are
skipped. Errors name the line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path, existing_file


@dataclass
class ObjMesh:
    """A polygon mesh as read from an OBJ file.

    Attributes
    ----------
    V : (nv, 3) float64 array
    faces : list of (k,) int64 arrays
        0-based vertex indices, as many per face as the file gives.
    """

    V: np.ndarray
    faces: list = field(default_factory=list)

    def quads(self) -> np.ndarray:
        """The faces as an (m, 4) int64 array; a clear error if any is not a quad."""
        sizes = np.array([len(f) for f in self.faces])
        bad = np.flatnonzero(sizes != 4)
        if bad.size:
            k = sizes[bad[0]]
            kind = "a triangle" if k == 3 else f"a {k}-gon"
            raise ShapemeshError(
                f"face {bad[0] + 1} is {kind}: shapemesh needs a mesh of quads only "
                f"({bad.size} of {len(sizes)} faces are not quads)")
        return np.array(self.faces, dtype=np.int64).reshape(-1, 4)


def read_obj(path: str | os.PathLike) -> ObjMesh:
    """Read an OBJ file.

    Parameters
    ----------
    path : str or Path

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
    path = existing_file(path, "OBJ file")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise ShapemeshError(f"{path} is not a text OBJ file (not UTF-8)") from None
    except OSError as e:
        raise ShapemeshError(f"cannot read {path}: {e.strerror}") from None
    verts: list[list[float]] = []
    faces: list[np.ndarray] = []
    face_lines: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tag, *rest = line.split()
        if tag == "v":
            if len(rest) < 3:
                raise ShapemeshError(f"{path}:{lineno}: a vertex needs three coordinates: {raw.strip()!r}")
            try:
                xyz = [float(t) for t in rest[:3]]
            except ValueError:
                raise ShapemeshError(f"{path}:{lineno}: not a number in vertex line: {raw.strip()!r}") from None
            if not all(np.isfinite(xyz)):
                raise ShapemeshError(f"{path}:{lineno}: vertex coordinate is NaN or infinite")
            verts.append(xyz)
        elif tag == "f":
            if len(rest) < 3:
                raise ShapemeshError(f"{path}:{lineno}: a face needs at least three vertices")
            idx = []
            for tok in rest:
                head = tok.split("/", 1)[0]
                try:
                    k = int(head)
                except ValueError:
                    raise ShapemeshError(f"{path}:{lineno}: bad vertex index {tok!r} in face") from None
                if k == 0:
                    raise ShapemeshError(f"{path}:{lineno}: vertex index 0 (OBJ indices start at 1)")
                if k < 0:  # relative to the vertices read so far
                    k = len(verts) + k + 1
                    if k < 1:
                        raise ShapemeshError(
                            f"{path}:{lineno}: relative index {head} reaches before the first vertex")
                idx.append(k - 1)
            faces.append(np.array(idx, dtype=np.int64))
            face_lines.append(lineno)
        # every other statement (vt, vn, g, o, s, usemtl, mtllib, l, p, ...) is skipped
    if not faces:
        raise ShapemeshError(f"{path}: no faces (an OBJ mesh needs 'f' lines)")
    nv = len(verts)
    for f, lineno in zip(faces, face_lines):
        if f.max() >= nv:
            raise ShapemeshError(f"{path}:{lineno}: vertex index {f.max() + 1} but the file has {nv} vertices")
        if np.unique(f).size != f.size:
            raise ShapemeshError(f"{path}:{lineno}: face uses a vertex twice")
    return ObjMesh(V=np.array(verts, dtype=np.float64).reshape(-1, 3), faces=faces)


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
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"V must be (nv, 3), got {V.shape}")
    lines = [f"# {h}" for h in (header or "written by shapemesh").splitlines()]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V.tolist()]
    lines += ["f " + " ".join(str(int(i) + 1) for i in f) for f in F]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
