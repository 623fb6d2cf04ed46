"""Cross and dot products of coordinate-first arrays.

The integration code keeps positions coordinate-first, ``(3, ...)``: gathering
vertices is then a fast take along the last axis, and ``x[0], x[1], x[2]`` are
contiguous. These two products are what its geometry is built from (the
dihedral angle and its gradient in :mod:`shapemesh.integrate.residuals`, the
wing placement in :mod:`shapemesh.integrate.construct`); written out by
component they are several times faster than ``np.cross`` on such arrays.
"""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product ``a x b``.

    Parameters
    ----------
    a, b : (3, ...) arrays
        Coordinate first; the other axes broadcast.

    Returns
    -------
    (3, ...) array
    """
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product ``a . b`` over the leading coordinate axis.

    Parameters
    ----------
    a, b : (3, ...) arrays

    Returns
    -------
    (...) array
    """
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


__all__ = ["cross", "dot"]
