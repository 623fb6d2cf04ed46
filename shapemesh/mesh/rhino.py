"""Rhino's .3dm files: a quad mesh in, a quad mesh out, through rhino3dm (McNeel's openNURBS library).

A .3dm holds many objects; shapemesh reads the file's first mesh, its
vertices and faces in the file's own order (so vertex indices mean what they
do in Rhino). rhino3dm keeps mesh vertices in single precision: coordinates
come back to about 1e-7 of their size (OBJ's 17 digits are exact).

rhino3dm is imported only here, inside the functions: a missing library is
one clear error, not an import failure of shapemesh.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path, existing_file

SUFFIX = ".3dm"
# openNURBS archive version written: Rhino 7 and later read it.
ARCHIVE_VERSION = 7


def _rhino3dm():
    try:
        import rhino3dm
    except ImportError:
        raise ShapemeshError("reading and writing .3dm files needs rhino3dm: pip install rhino3dm "
                             "(or pip install 'shapemesh[serve]')") from None
    return rhino3dm


def read_3dm(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """The first mesh of a Rhino file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    V : (nv, 3) float64 array
        The mesh's vertices, in the file's order.
    F : (m, 4) int64 array
        Its faces (quads only), 0-based.

    Raises
    ------
    ShapemeshError
        Missing or unreadable file, not a .3dm, no mesh in it, a triangle.
    """
    path = existing_file(path, "Rhino file")
    r = _rhino3dm()
    model = r.File3dm.Read(str(path))
    if model is None:
        raise ShapemeshError(f"{path} is not a Rhino .3dm file rhino3dm can read")
    for obj in model.Objects:
        geo = obj.Geometry
        if isinstance(geo, r.Mesh):
            break
    else:
        raise ShapemeshError(f"{path}: no mesh in the file (shapemesh reads the first mesh object; a NURBS "
                             "surface must be meshed in Rhino first: _Mesh or _QuadRemesh)")
    V = np.array([[p.X, p.Y, p.Z] for p in geo.Vertices.ToPoint3dArray()], dtype=np.float64).reshape(-1, 3)
    F = np.array([tuple(geo.Faces[k]) for k in range(geo.Faces.Count)], dtype=np.int64).reshape(-1, 4)
    tri = np.flatnonzero(F[:, 2] == F[:, 3])
    if len(tri):
        raise ShapemeshError(f"{path}: face {tri[0] + 1} is a triangle: shapemesh needs a mesh of quads only "
                             f"({len(tri)} of {len(F)} faces are triangles)")
    if len(F) == 0:
        raise ShapemeshError(f"{path}: the mesh has no faces")
    if not np.isfinite(V).all():
        raise ShapemeshError(f"{path}: a vertex has a non-finite coordinate")
    return V, F


def write_3dm(path: str | os.PathLike, V: np.ndarray, F: np.ndarray, *, name: str | None = None) -> None:
    """Write one quad mesh as a Rhino file, atomically.

    Parameters
    ----------
    path : str or Path
    V : (nv, 3) array, F : (m, 4) int array
        0-based faces; vertex ``i`` is vertex ``i`` in Rhino.
    name : str, optional
        The object's name in Rhino.
    """
    r = _rhino3dm()
    mesh = r.Mesh()
    for x, y, z in np.asarray(V, dtype=np.float64).tolist():
        mesh.Vertices.Add(x, y, z)
    for a, b, c, d in np.asarray(F, dtype=np.int64).tolist():
        mesh.Faces.AddFace(a, b, c, d)
    mesh.Normals.ComputeNormals()
    model = r.File3dm()
    attributes = r.ObjectAttributes()
    if name:
        attributes.Name = name
    model.Objects.AddMesh(mesh, attributes)
    with atomic_path(path) as tmp:
        if not model.Write(str(tmp), ARCHIVE_VERSION):
            raise ShapemeshError(f"cannot write {path}")


def mesh_bytes(V: np.ndarray, F: np.ndarray, *, name: str | None = None) -> bytes:
    """The bytes of :func:`write_3dm`'s file (for a download)."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "mesh.3dm"
        write_3dm(p, V, F, name=name)
        return p.read_bytes()
