"""Constrained shapes: points, planes, planar faces, edge bounds, curves, symmetry, soft terms, keeping the shape.

The pipeline reads in the order of its modules:

- :mod:`~shapemesh.constrain.document`: the constraints document, typed entries of every kind;
- :mod:`~shapemesh.constrain.constraints`: points and planes as linear rows;
- :mod:`~shapemesh.constrain.kinds`: every other kind on a mesh, as equations at most quadratic;
- :mod:`~shapemesh.constrain.rigid`: the free rigid motion;
- :mod:`~shapemesh.constrain.latent`: the thesis's latent-space search;
- :mod:`~shapemesh.constrain.project`: the exact projection of points and planes;
- :mod:`~shapemesh.constrain.guided`: the exact projection of every kind (guided projection);
- :mod:`~shapemesh.constrain.distortion`: what the result did to the shape;
- :mod:`~shapemesh.constrain.pipeline`: the whole job, :func:`constrain_mesh` (the projection or the latent
  pipeline; :func:`better` of two results).
"""

from shapemesh.constrain.constraints import AXES, Constraints, linear_constraints
from shapemesh.constrain.distortion import (MAX_FOLD, MAX_STRETCH, bending_energy, distortion, fold_change,
                                           fold_hinges, mesh_edges)
from shapemesh.constrain.latent import WEIGHT, LatentSearch, latent_search
from shapemesh.constrain.pipeline import (PIPELINES, ConstrainResult, Distorted, Infeasible, better, constrain_mesh,
                                          roughness)
from shapemesh.constrain.project import ANCHOR, ANCHOR_HELD, HOLD, SMOOTH, BandedSPD, Projection, project
from shapemesh.constrain.rigid import MOTION, MOTIONS, UP, Motion, fit_motion, tilt_degrees

__all__ = ["AXES", "ANCHOR", "ANCHOR_HELD", "HOLD", "MAX_FOLD", "MOTION", "UP", "fold_change", "fold_hinges",
           "tilt_degrees", "BandedSPD", "ConstrainResult", "Constraints", "Distorted", "Infeasible", "LatentSearch",
           "MAX_STRETCH", "MOTIONS", "PIPELINES", "Motion", "Projection", "SMOOTH", "WEIGHT",
           "bending_energy", "better", "constrain_mesh", "distortion", "fit_motion",
           "latent_search", "linear_constraints", "mesh_edges", "project", "roughness"]
