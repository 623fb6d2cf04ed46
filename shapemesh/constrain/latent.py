"""The thesis's latent-space search, with the mesh's rigid motion free.

From the encoding ``z0`` of the input, L-BFGS minimises ::

    |z - z0|^2 + w * sum_rows (n . v - d)^2,     v = m(D(z))

over the latent vector ``z`` and a rigid motion ``m`` (rotation vector and
translation, about the input's centroid) that costs nothing: the learned
space describes shapes, and where a shape sits in space is the user's
choice. ``D(z)`` is the decoded, integrated mesh; with ``keep_detail`` it is
``V_in + (dec(z) - dec(z0))``, the input moved by the learned change, so what
the autoencoder can't reproduce of the input stays. The geometry is float64
and the networks float32: at ``z = z0`` the change is exactly zero, so a
constraint that already holds leaves the input exactly as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemesh.constrain.constraints import Constraints
from shapemesh.constrain.rigid import Motion, fit_motion

# The thesis's w in C_point and C_plane; it gives no value. On the 8x8
# experiments w = 100 leaves 5-10% of the mesh's diagonal unmet, w = 1e4
# 0.3-1% (at about the same time).
WEIGHT = 1e4


@dataclass
class LatentSearch:
    """Result of :func:`latent_search`, in the model's frame and canonical numbering.

    Attributes
    ----------
    z : (latent,) array
    V : (nv, 3) array
        The searched mesh, with its rigid motion.
    iterations, evaluations : int
        L-BFGS iterations and cost evaluations.
    cost : float
    """

    z: np.ndarray
    V: np.ndarray
    iterations: int
    cost: float
    evaluations: int = 0


def latent_search(decode, z0: np.ndarray, V_in: np.ndarray, index: np.ndarray, normal: np.ndarray,
                  offset: np.ndarray, *, weight: float = WEIGHT, keep_detail: bool = True, rigid: bool = True,
                  rounds: int = 3, max_iter: int = 200, motion: str = "rigid", up=None) -> LatentSearch:
    """L-BFGS over the latent vector, alternating with the best rigid motion.

    The rigid motion is not a variable of the L-BFGS itself: the decoded
    mesh's own frame moves with ``z`` too, so the joint problem has a flat
    valley of (shape, motion) trades, and where L-BFGS stops in it depends on
    round-off (a renumbered input moved the result by 5% of the mesh). Each
    round instead fits the motion that best meets the constraints
    (:func:`~shapemesh.constrain.rigid.fit_motion`), then searches ``z``
    with that motion held: both steps are well posed, and the motion still
    costs nothing.

    Parameters
    ----------
    decode : callable((latent,) float32 tensor) -> (nv, 3) float32 tensor
        Decoder then integration network, model frame, canonical numbering.
    z0 : (latent,) array
        The input's encoding (start and anchor).
    V_in : (nv, 3) array
        The input, model frame, canonical numbering.
    index : (r,) int array, normal : (r, 3) array, offset : (r,) array
        Constraint rows ``normal . v[index] = offset``, model frame.
    weight : float
        The thesis's ``w``.
    keep_detail : bool
        Search ``V_in + dec(z) - dec(z0)`` (ours) rather than ``dec(z)`` (the thesis).
    rigid : bool
        Let the mesh's rotation and translation vary freely.
    rounds : int
        Motion fits and searches, alternated (``rigid`` only).
    motion : {'rigid', 'upright'}
        With ``rigid``: any rotation, or turns about ``up`` only.
    up : (3,) array, optional
        The vertical in the model's frame, for 'upright'.
    """
    import torch
    from scipy.optimize import minimize

    rows = Constraints(vertex=np.asarray(index, np.int64), normal=np.asarray(normal, float),
                       offset=np.asarray(offset, float), item=np.arange(len(index)),
                       items=[{} for _ in range(len(index))])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one latent vector at a time: threads cost more than they give
    z0t = torch.as_tensor(z0, dtype=torch.float32)
    Vin = torch.as_tensor(V_in, dtype=torch.float64)
    N = torch.as_tensor(normal, dtype=torch.float64)
    d = torch.as_tensor(offset, dtype=torch.float64)
    idx = torch.as_tensor(index, dtype=torch.long)
    with torch.no_grad():
        base = decode(z0t).double()

    def shape(z):
        out = decode(z.float()).double()
        return Vin + (out - base) if keep_detail else out

    def search(z_start, m: Motion):
        R = torch.as_tensor(m.scale * m.R, dtype=torch.float64)
        c = torch.as_tensor(m.pivot, dtype=torch.float64)
        t = torch.as_tensor(m.t, dtype=torch.float64)

        def cost(z):
            V = (shape(z) - c) @ R.T + c + t
            dz = z - z0t.double()
            return (dz * dz).sum() + weight * ((torch.einsum("rc,rc->r", N, V[idx]) - d) ** 2).sum(), V

        def fun(zn):
            z = torch.as_tensor(zn, dtype=torch.float64).requires_grad_(True)
            c_ = cost(z)[0]
            (g,) = torch.autograd.grad(c_, z)
            return float(c_.detach()), g.numpy()

        # scipy's L-BFGS rather than torch.optim.LBFGS: the same method, but
        # the latter's first use imports torch._dynamo, three seconds of
        # every `shapemesh constrain` call.
        res = minimize(fun, z_start, jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "maxcor": 20, "gtol": 1e-9, "ftol": 1e-12})
        with torch.no_grad():
            c_, V = cost(torch.as_tensor(res.x, dtype=torch.float64))
        return res, float(c_), V.numpy()

    z = np.asarray(z0, np.float64)
    m = Motion.identity(V_in.mean(0))
    iterations = evaluations = 0
    try:
        for _ in range(rounds if rigid else 1):
            if rigid:
                with torch.no_grad():
                    W = shape(torch.as_tensor(z)).numpy()
                m = fit_motion(W, rows, pivot=V_in.mean(0), kind=motion, up=up if up is not None else "z")
            res, final, V = search(z, m)
            z, iterations, evaluations = res.x, iterations + int(res.nit), evaluations + int(res.nfev)
            if res.nit == 0:
                break
    finally:
        torch.set_num_threads(threads)
    return LatentSearch(z=z.copy(), V=V, iterations=iterations, cost=final, evaluations=evaluations)
