"""An OBJ read as a quad mesh: the file, then its connectivity and its faces checked.

Reading a user's mesh needs nothing but numpy (no h5py, no torch): the
commands over one mesh (``info``, ``integrate``, ``constrain``) read it here,
and featurizing a dataset (:mod:`shapemesh.data.featurize`) reads OBJs here too.
"""

from __future__ import annotations

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import ObjMesh, read_obj
from shapemesh.mesh.topology import check_quad_mesh


def load_quad_mesh(path, weld: float | None = None) -> tuple[ObjMesh, np.ndarray]:
    """Read an OBJ and check it is a manifold quad mesh: ``(mesh, F (m, 4))``.

    ``weld``: merge vertices closer than this first (:func:`~shapemesh.mesh.obj.weld_vertices`).

    Raises
    ------
    ShapemeshError
        Besides :func:`~shapemesh.mesh.obj.read_obj`'s and
        :func:`~shapemesh.mesh.topology.check_quad_mesh`'s errors: two corners
        of a face that coincide (a dihedral angle there is undefined).
    """
    mesh = read_obj(path, weld)
    try:
        F = check_quad_mesh(mesh.quads(), len(mesh.V))
    except ShapemeshError as e:
        msg = str(e)
        # Name the file (interp reads two): quads() already did, check_quad_mesh cannot.
        raise ShapemeshError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    check_faces_not_collapsed(mesh.V, F, path)
    return mesh, F


def check_faces_not_collapsed(V: np.ndarray, F: np.ndarray, source) -> None:
    """Refuse a face with two coinciding corners (to 1e-12 of the mesh's size).

    Parameters
    ----------
    V : (nv, 3) array
    F : (m, 4) int array
        Checked by :func:`~shapemesh.mesh.topology.check_quad_mesh`.
    source : str or path
        Where the mesh came from, for the message.
    """
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    Q = V[F]  # (m, 4, 3)
    a, b = np.array([0, 1, 2, 3, 0, 1]), np.array([1, 2, 3, 0, 2, 3])  # sides, then diagonals
    d = np.linalg.norm(Q[:, a] - Q[:, b], axis=2)  # (m, 6)
    f, k = np.unravel_index(np.argmin(d), d.shape)
    if d[f, k] <= 1e-12 * diag:
        raise ShapemeshError(f"{source}: the mesh is degenerate: vertices {F[f, a[k]]} and {F[f, b[k]]} of face "
                             f"{f + 1} coincide (0-based vertex indices)")
