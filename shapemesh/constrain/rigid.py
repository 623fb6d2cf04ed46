"""Rigid motions (and, when asked, a uniform scale): the changes that lengths and angles don't see.

A :class:`Motion` maps ``x -> s R (x - c) + c + t`` about a pivot ``c`` (the
input's centroid), so its rotation does not drag the mesh across space.
:func:`fit_motion` finds the motion of a mesh that best meets linear
constraints; ``constrain`` takes it first, for free, and deforms only for
what it leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemesh.constrain.constraints import Constraints
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import proper_rotation

# The free motions, as a designer's frame has them: 'upright' (the default)
# keeps the vertical (translations and turns about the up axis: gravity stays
# down, the ground stays the ground); 'rigid' any rotation; 'translation';
# 'none' holds the mesh where it is.
MOTIONS = ("upright", "rigid", "translation", "none")
MOTION = "upright"
UP = "z"


def up_vector(up) -> np.ndarray:
    """The unit up direction (3,) of ``'x'``, ``'y'``, ``'z'`` or a vector."""
    if isinstance(up, str):
        if up not in ("x", "y", "z"):
            raise ShapemeshError(f"up must be one of x, y, z (got {up!r})")
        return np.eye(3)[{"x": 0, "y": 1, "z": 2}[up]]
    u = np.asarray(up, float).reshape(3)
    size = float(np.linalg.norm(u))
    if not (np.isfinite(size) and size > 0):
        raise ShapemeshError(f"up must be a non-zero direction (got {u.tolist()})")
    return u / size


def turn_axes(kind: str, up=UP) -> np.ndarray:
    """(3, k) the axes a motion of ``kind`` may turn about: all three, the up axis, or none."""
    if kind == "rigid":
        return np.eye(3)
    if kind == "upright":
        return up_vector(up)[:, None]
    return np.zeros((3, 0))


def tilt_degrees(R: np.ndarray, up=UP) -> float:
    """The angle between the up direction and where the rotation ``R`` takes it."""
    u = up_vector(up)
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, R @ u)), u @ R @ u)))


def rotation(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (3,) (Rodrigues)."""
    a = float(np.linalg.norm(w))
    if a < 1e-300:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


@dataclass
class Motion:
    """``x -> scale * (x - pivot) @ R.T + pivot + t``.

    Attributes
    ----------
    R : (3, 3) array, t : (3,) array, scale : float, pivot : (3,) array
    """

    R: np.ndarray
    t: np.ndarray
    scale: float
    pivot: np.ndarray

    @classmethod
    def identity(cls, pivot=np.zeros(3)) -> "Motion":
        return cls(np.eye(3), np.zeros(3), 1.0, np.asarray(pivot, float))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.scale * (np.asarray(X) - self.pivot) @ self.R.T + self.pivot + self.t

    def then(self, other: "Motion") -> "Motion":
        """``other`` after ``self``, about this motion's pivot."""
        c = self.pivot
        # other(self(x)) = s2 R2 (s1 R1 (x - c) + c + t1 - c2) + c2 + t2
        shift = other(c + self.t) - c
        return Motion(other.R @ self.R, shift, self.scale * other.scale, c)

    @property
    def angle_degrees(self) -> float:
        return float(np.degrees(np.arccos(np.clip((np.trace(self.R) - 1) / 2, -1.0, 1.0))))

    def report(self) -> dict:
        """Plain values for a JSON report: the matrix, the translation of the pivot, angle, scale."""
        return {"rotation": self.R.tolist(), "rotation_degrees": self.angle_degrees,
                "translation": self.t.tolist(), "pivot": self.pivot.tolist(), "scale": float(self.scale)}


def fit_motion(V: np.ndarray, constraints: Constraints, *, kind: str = "rigid", allow_scale: bool = False,
               pivot: np.ndarray | None = None, iterations: int = 100, up=UP) -> Motion:
    """The motion of ``V`` that best meets ``constraints`` (least squares over their rows).

    Damped Gauss-Newton over a rotation increment ``w``, the translation
    ``t`` and ``log s``: what the constraints do not determine (a single
    point leaves the rotation free) stays as it is.

    Parameters
    ----------
    V : (nv, 3) array
    constraints : Constraints
    kind : {'upright', 'rigid', 'translation', 'none'}
        'upright': translations and turns about ``up`` only.
    allow_scale : bool
        Fit a uniform scale about the pivot too.
    pivot : (3,) array, optional
        Default: the centroid of ``V``.
    up : {'x', 'y', 'z'} or (3,) array
        The vertical, for 'upright'.

    Returns
    -------
    Motion
    """
    V = np.asarray(V, float)
    c = V.mean(0) if pivot is None else np.asarray(pivot, float)
    m = Motion.identity(c)
    if kind == "none" and not allow_scale or len(constraints.vertex) == 0:
        return m
    if kind not in MOTIONS:
        raise ShapemeshError(f"motion must be one of {', '.join(MOTIONS)} (got {kind!r})")
    if kind in ("rigid", "upright"):
        # A translation first, then the rotation for what it leaves: a
        # minimum-norm step would otherwise spread a pure shift over both.
        m = fit_motion(V, constraints, kind="translation", allow_scale=allow_scale, pivot=c, iterations=iterations)
    n, d = constraints.normal, constraints.offset
    q0 = V[constraints.vertex] - c                          # (r, 3)
    size = float(np.linalg.norm(V - c, axis=1).max()) or 1.0  # rotation-invariant: the same path in any frame
    B = turn_axes(kind, up)                                  # (3, k): the rotation vector is B theta
    k = B.shape[1]
    moves = kind != "none"

    def residual(m):
        return np.einsum("rc,rc->r", n, m(V[constraints.vertex])) - d

    def descend(m):
        r = residual(m)
        cost = r @ r
        for _ in range(iterations if cost > 1e-28 * size ** 2 else 0):
            m, r, cost, done = _step(m, r, cost)
            if done:
                break
        return m, cost

    def _step(m, r, cost):
        q = m.scale * q0 @ m.R.T                              # (r, 3), rotated about the pivot
        J = np.concatenate([np.cross(q, n) @ B / size, n, np.einsum("rc,rc->r", n, q)[:, None]], 1)  # theta, t, log s
        use = np.zeros(k + 4, bool)
        use[:k] = True
        use[k:k + 3] = moves
        use[k + 3] = allow_scale
        # Damped (Levenberg): a direction the constraints barely see (a
        # rotation about the only point held) gets no step, where a plain
        # least-squares step would take a large one that round-off decides.
        Ju = J[:, use]
        H = Ju.T @ Ju
        H[np.diag_indices_from(H)] += 1e-8 * np.trace(H) + 1e-300
        step = np.zeros(k + 4)
        step[use] = -np.linalg.solve(H, Ju.T @ r)
        for _ in range(30):                                   # backtrack: the rotation is not linear
            R = rotation(B @ step[:k] / size) @ m.R
            trial = Motion(R, m.t + step[k:k + 3], m.scale * float(np.exp(step[k + 3])), c)
            rt = residual(trial)
            if rt @ rt <= cost:
                break
            step /= 2
        else:
            return m, r, cost, True
        # Converged to round-off, so that the same problem in another frame
        # ends at the same motion (constrain's invariance depends on it).
        done = np.abs(step).max() <= 1e-13 * size or rt @ rt <= 1e-28 * size ** 2
        return trial, rt, rt @ rt, done

    best, best_cost = descend(m)
    if kind in ("rigid", "upright") and best_cost > 1e-28 * size ** 2:
        # A turn can start at a stationary point (a flat grid's row onto a
        # plane across it: turning either way first helps neither), so it
        # is tried from quarter turns about the up axis too, and the best
        # kept; ties keep the smaller turn (these starts turn with the frame
        # about up, so the choice does not depend on it).
        u = up_vector(up)
        for k4 in (1, 2, 3):
            turn = Motion(rotation(u * (np.pi / 2 * k4)), np.zeros(3), 1.0, c)
            start = turn.then(m)
            mk, ck = descend(Motion(start.R, start.t, start.scale, c))
            if ck < best_cost * (1 - 1e-9) - 1e-28 * size ** 2:
                best, best_cost = mk, ck
    return best


def procrustes(X: np.ndarray, Y: np.ndarray, *, weight: float = 1.0, DX=None, DY=None, dweight: float = 0.0,
               kind: str = "rigid", pivot: np.ndarray | None = None, up=UP) -> Motion:
    """The motion ``m`` minimising ``weight |X - m(Y)|^2 + dweight |DX - R DY|^2``.

    ``DX``, ``DY`` are translation-free quantities of the two meshes (second
    differences along grid lines), which rotate with the mesh but don't move.

    Parameters
    ----------
    X, Y : (nv, 3) arrays
    DX, DY : (k, 3) arrays, optional
    kind : {'upright', 'rigid', 'translation', 'none'}
        'upright': the rotation turns about ``up`` only (a closed form too:
        the best 2-D rotation in the plane normal to ``up``).
    pivot : (3,) array, optional
        Default: the centroid of ``Y``.
    up : {'x', 'y', 'z'} or (3,) array
    """
    c = Y.mean(0) if pivot is None else pivot
    if kind == "none":
        return Motion.identity(c)
    mx, my = X.mean(0), Y.mean(0)
    R = np.eye(3)
    if kind in ("rigid", "upright"):
        H = weight * (Y - my).T @ (X - mx)
        if DX is not None and dweight:
            H = H + dweight * DY.T @ DX
        if kind == "rigid":
            R = proper_rotation(H)
        else:
            # R = u u^T + cos f (I - u u^T) + sin f [u]x, so trace(R H) =
            # u.H.u + cos f (tr H - u.H.u) + sin f tr([u]x H): largest at
            # f = atan2 of the last two coefficients.
            u = up_vector(up)
            K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            f = np.arctan2(np.trace(K @ H), np.trace(H) - u @ H @ u)
            R = np.outer(u, u) + np.cos(f) * (np.eye(3) - np.outer(u, u)) + np.sin(f) * K
    # weight |X - R (Y - c) - c - t|^2 is least at the means: t = mx - R (my - c) - c
    return Motion(R, mx - (my - c) @ R.T - c, 1.0, c)
