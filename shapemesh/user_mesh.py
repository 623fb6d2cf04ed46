"""A user's mesh at the boundary: as read, its grid numbering, and its map into a model's frame.

Models are trained on grids of side about 2 in the canonical numbering and
frame. A mesh from Rhino is in metres, anywhere in space, numbered as Rhino
wrote it. :class:`UserMesh` is such a mesh as a command reads it, recognised
as a grid once; :meth:`UserMesh.fit` (or :func:`fit_user_grid`) gives a
:class:`UserGrid`, the similarity that takes it into a model's frame, and its
inverse, so results go back to the user's coordinates and vertex order.

It sits above errors, mesh and geometry (it reads no dataset: no h5py) and below the library's
functions over a user's mesh (:mod:`shapemesh.interp`,
:mod:`shapemesh.shape_space`, :mod:`shapemesh.constrain`) and the
application layer (:mod:`shapemesh.app`), which all map meshes with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import canonical_frame, similarity
from shapemesh.geometry.features import FeatureLayout, edge_lengths
from shapemesh.mesh.grid import GridSize, flat_grid
from shapemesh.mesh.quad import load_quad_mesh
from shapemesh.mesh.topology import GridMap, recognise_grid


@dataclass
class UserMesh:
    """A user's quad mesh, in the user's numbering and coordinates, recognised as a grid once.

    Attributes
    ----------
    V : (nv, 3) float64 array
        The vertices, as the file has them.
    F : (m, 4) int array
        The faces, checked to form a manifold quad mesh.
    source : str
        Where the mesh came from (a path), for messages.
    grid : GridMap or None
        The canonical numbering (:func:`~shapemesh.mesh.topology.recognise_grid`'s),
        None when the mesh is no grid (:attr:`grid_error` says why).
    grid_error : ShapemeshError or None
        Why the mesh is no grid, raised by :meth:`require_grid` (without the unwelded-export hint).
    """

    V: np.ndarray
    F: np.ndarray
    source: str = "the mesh"
    grid: GridMap | None = None
    grid_error: ShapemeshError | None = None

    @classmethod
    def from_arrays(cls, V: np.ndarray, F: np.ndarray, source: str = "the mesh") -> "UserMesh":
        """``(V, F)`` (already checked to be a quad mesh), recognised as a grid if it is one."""
        V = np.asarray(V, dtype=np.float64)
        try:
            grid, error = recognise_grid(F, len(V)), None
        except ShapemeshError as e:
            grid, error = None, e
        return cls(V=V, F=np.asarray(F), source=str(source), grid=grid, grid_error=error)

    @classmethod
    def read(cls, path, weld: float | None = None) -> "UserMesh":
        """Read an OBJ quad mesh (:func:`~shapemesh.mesh.quad.load_quad_mesh`'s checks; ``weld`` merges
        vertices closer than this first)."""
        mesh, F = load_quad_mesh(path, weld)
        return cls.from_arrays(mesh.V, F, source=str(Path(path)))

    def require_grid(self, hint: bool = True) -> GridMap:
        """The grid numbering; raises why the mesh is no grid (recognition's own error) if it is not.

        ``hint``: the error says when the vertices show an unwelded export (which costs a search for
        coinciding vertices, so it is made only here, on the way to the error). reconstruct and explore
        pass False: their messages never had it.
        """
        if self.grid is None:
            if hint:
                recognise_grid(self.F, len(self.V), self.V)  # raises, naming an unwelded file
            raise self.grid_error or ShapemeshError(f"{self.source}: not a grid")
        return self.grid

    @property
    def size(self) -> GridSize | None:
        """The grid size as recognised, or None for a mesh that is no grid."""
        return self.grid.size if self.grid is not None else None

    def fit(self, *, size: GridSize, layout: FeatureLayout, mean_length: float, align: str = "grid",
            grid: GridMap | None = None) -> "UserGrid":
        """This mesh in a model's frame: :func:`fit_user_grid` with the recognised numbering (or ``grid``)."""
        return fit_user_grid(self.V, self.F, size=size, layout=layout, mean_length=mean_length, align=align,
                             grid=grid if grid is not None else self.require_grid())


@dataclass
class UserGrid:
    """A grid mesh and its map into a model's frame.

    Attributes
    ----------
    V : (nv, 3) float64 array
        The user's vertices, in the user's numbering and coordinates.
    F : (m, 4) int array
        The user's faces.
    grid : GridMap
        Canonical numbering.
    scale : float, R : (3, 3) array, t : (3,) array
        ``X_model = scale * X_user @ R.T + t`` (canonical numbering on both sides).
    """

    V: np.ndarray
    F: np.ndarray
    grid: GridMap
    scale: float
    R: np.ndarray
    t: np.ndarray

    @property
    def size(self) -> GridSize:
        """The grid size, in the model's orientation."""
        return self.grid.size

    @property
    def model_vertices(self) -> np.ndarray:
        """((M+1)(N+1), 3): the mesh in the model's frame, canonical numbering."""
        return self.to_model(self.grid.to_canonical(self.V))

    def to_model(self, X: np.ndarray) -> np.ndarray:
        """User coordinates -> model frame (any leading shape, (..., 3))."""
        return self.scale * X @ self.R.T + self.t

    def to_user(self, X: np.ndarray) -> np.ndarray:
        """Model frame -> user coordinates (any leading shape, (..., 3))."""
        return (X - self.t) @ self.R / self.scale

    def to_user_mesh(self, X: np.ndarray) -> np.ndarray:
        """(..., (M+1)(N+1), 3) model-frame canonical vertices -> user coordinates and numbering."""
        return self.grid.to_input(self.to_user(X))

    def points_to_model(self, P: np.ndarray) -> np.ndarray:
        """Points given in user coordinates (e.g. constraint targets) -> model frame."""
        return self.to_model(np.asarray(P, dtype=np.float64))

    def canonical_index(self, user_index) -> np.ndarray:
        """User vertex indices -> canonical indices."""
        return self.grid.inverse[np.asarray(user_index)]


def fit_user_grid(V: np.ndarray, F: np.ndarray, *, size: GridSize, layout: FeatureLayout,
                  mean_length: float, align: str = "grid", grid: GridMap | None = None) -> UserGrid:
    """Recognise ``(V, F)`` as a grid of ``size`` and fit it into a model's frame.

    The scale makes the mesh's mean feature length equal ``mean_length`` (the
    training data's); rotation and translation are the model's canonical frame.

    Parameters
    ----------
    V : (nv, 3) float array, F : (m, 4) int array
    size : GridSize
        The model's grid size (an int or a pair is read by :meth:`GridSize.of`). An M x N model takes an N x M mesh too, its
        rows read as the model's columns (:meth:`GridMap.oriented`).
    layout : FeatureLayout
        The model's (canonical) feature layout.
    mean_length : float
        Mean of the length features over the training data.
    align : str
        The model's canonical frame ('grid' or 'pca').
    grid : GridMap, optional
        The grid numbering to use, if already known (recognised, or renumbered
        by a symmetry); default: :func:`recognise_grid`'s.
    """
    found = grid if grid is not None else recognise_grid(F, len(V), V)
    g = found.oriented_for(size)
    Xc = g.to_canonical(np.asarray(V, dtype=np.float64))
    ml = float(edge_lengths(Xc, layout.pairs).mean())
    if not ml > 0:
        raise ShapemeshError("the mesh has zero extent: all vertices coincide")
    target = canonical_frame(Xc * (mean_length / ml), align, reference=flat_grid(size))
    s, R, t = similarity(Xc, target)
    return UserGrid(V=np.asarray(V, dtype=np.float64), F=np.asarray(F), grid=g, scale=s, R=R, t=t)
