"""Sparse symmetric positive definite solvers: the linear algebra of integration and projection.

:class:`FrontalCholesky`
    Many systems of one sparsity pattern at once: the Gauss-Newton normal
    equations ``(J^T J + mu I) dx = -J^T r`` of a batch of meshes that share
    a feature layout (:mod:`shapemesh.integrate.gn`). A multifrontal
    Cholesky: the symbolic part (:func:`nested_dissection` of the vertex
    graph, the fronts, and for each front a 0/1 matrix that sums the
    features' outer products and the children's updates into it) is planned
    once per layout; the numeric part is one batched dense factorisation per
    elimination-tree node over all meshes. ``J^T J`` is assembled from the
    rows' small outer products straight into the fronts, so no global sparse
    matrix is formed.
:class:`BandedSPD`
    One general sparse system at a time, its pattern fixed across calls (the
    projection of :mod:`shapemesh.constrain.project`, whose normal equations
    carry a constraint basis and a smoothness term besides ``J^T J``):
    reverse Cuthill-McKee order once, then LAPACK's banded Cholesky.

The helpers :func:`cholesky` (batched, marking rather than raising on a
matrix that is not positive definite), :func:`inverse_lower` and
:func:`summing_matrix` are the building blocks of the first.

numpy and scipy, not torch: importing torch takes 1.1-1.4 s, more than a
whole 64x64 integration, and ``integrate one.obj`` paid it on every call
(3.3 s wall then, 0.57 s now).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.lapack import dtrtri
from scipy.sparse.csgraph import reverse_cuthill_mckee

from shapemesh.geometry.features import FeatureLayout
from shapemesh.integrate.incidence import Incidence, expand_rows
from shapemesh.integrate.residuals import BatchJacobian

# The solve works on chunks of meshes whose largest front holds at most this
# many doubles in all, so that the fronts stay in cache.
CHUNK_DOUBLES = 1e6


def nested_dissection(topo: Incidence, leaf: int):
    """Elimination tree by nested dissection of the vertex graph (vertices that
    share a feature are adjacent; a hinge's vertices are all paired, so the pair
    graph is the whole graph). Separators are breadth-first levels from a
    pseudo-peripheral vertex: every edge joins equal or adjacent levels, so a
    level separates the ones before it from the ones after it.

    Parameters
    ----------
    topo : Incidence
        The layout's incidence (its neighbour lists are the graph).
    leaf : int
        Sets of at most this many vertices are not split further.

    Returns
    -------
    I : list of int arrays
        The vertices eliminated at each node (a separator, or a leaf's set).
    children : list of lists of int
        Each node's children (nodes eliminated before it).
    roots : list of int
        The nodes without a parent (one per connected component).
    """
    nv = topo.nv
    I_list: list[np.ndarray] = []
    kids: list[list[int]] = []
    mask = np.zeros(nv, bool)
    level = np.full(nv, -1, dtype=np.int64)

    def levels(S, start):
        level[S] = -1
        return topo.rings(start, mask, level)[S]

    def node(I, children):
        I_list.append(np.asarray(I, dtype=np.int64))
        kids.append(children)
        return len(I_list) - 1

    def build(S):
        if len(S) <= leaf:
            return [node(S, [])]
        mask[S] = True
        lv = levels(S, S[0])
        if (lv < 0).any():  # disconnected: each component on its own
            mask[S] = False
            return build(S[lv >= 0]) + build(S[lv < 0])
        lv = levels(S, S[np.argmax(lv)])
        mask[S] = False
        top = lv.max()
        if top < 2:
            return [node(S, [])]
        cum = np.cumsum(np.bincount(lv))
        m = int(np.clip(np.argmin(np.abs(cum - len(S) / 2)), 1, top - 1))
        children = build(S[lv < m]) + build(S[lv > m])
        return [node(S[lv == m], children)]

    roots = build(np.arange(nv))
    return I_list, kids, roots


class FrontalCholesky:
    """Multifrontal Cholesky of ``J^T J + mu I`` for a batch sharing one layout.

    The symbolic part (nested-dissection elimination tree, fronts, and for
    each front a sparse 0/1 matrix that sums the features' outer products and
    the children's updates into it) is built once per layout; the numeric
    part runs node by node, each node one batched dense Cholesky, triangular
    solve and update (numpy and scipy, float64) over all meshes of the batch.
    ``J^T J`` is assembled from the features' 6 x 6 and 12 x 12 outer products
    straight into the fronts, so no global sparse matrix is ever formed.

    Assembly works meshes-last (``(entries, M)``), so each sparse sum adds
    contiguous rows; the dense factorisations meshes-first.

    Parameters
    ----------
    layout : FeatureLayout
        The rows of ``J``: one per length (6 values: its two vertices' x, y,
        z) and one per hinge (12 values), in :class:`BatchJacobian` order.
    nv : int
        Number of vertices (``3 nv`` unknowns).
    leaf : int, optional
        Largest set left unsplit by :func:`nested_dissection` (default:
        ``max(24, nv // 64)``).

    Examples
    --------
    >>> jac = BatchJacobian(layout, nv)
    >>> r, vals = jac.residuals_and_values(V, features, w)
    >>> dx, g = FrontalCholesky(layout, nv).solve(vals, r, mu)
    """

    def __init__(self, layout: FeatureLayout, nv: int, leaf: int | None = None):
        topo = Incidence(layout, nv)
        # Leaves of ~24 vertices suit small meshes; big ones want fewer, larger
        # nodes (per-node overhead), about 64 leaves in all.
        leaf = leaf or max(24, nv // 64)
        I_list, kids, roots = nested_dissection(topo, leaf)
        order = []

        def post(t):
            for c in kids[t]:
                post(c)
            order.append(t)

        for t in roots:
            post(t)
        pos = np.empty(nv, dtype=np.int64)
        ends = {}
        k = 0
        for t in order:
            pos[I_list[t]] = np.arange(k, k + len(I_list[t]))
            k += len(I_list[t])
            ends[t] = k
        node_of = np.empty(nv, dtype=np.int64)
        for t in order:
            node_of[I_list[t]] = t
        P = len(layout.pairs)
        pairs = layout.pairs.astype(np.int64)
        hinges = layout.hinges.astype(np.int64)
        pair_node = node_of[np.where(pos[pairs[:, 0]] < pos[pairs[:, 1]], pairs[:, 0], pairs[:, 1])]
        hinge_node = node_of[hinges[np.arange(len(hinges)), np.argmin(pos[hinges], 1)]]
        B: dict[int, np.ndarray] = {}
        self.nodes = []
        loc = np.full(nv, -1, dtype=np.int64)
        xyz = np.arange(3)
        max_front = 0
        for t in order:
            I = I_list[t]
            _, p_ = expand_rows(topo.nbr_ptr, I)
            cand = np.concatenate([topo.nbr[p_]] + [B[c] for c in kids[t]])
            Bt = np.unique(cand[pos[cand] >= ends[t]])
            B[t] = Bt
            front = np.concatenate([I, Bt])
            loc[front] = np.arange(len(front))
            nf = 3 * len(front)
            max_front = max(max_front, nf)
            dofs = (3 * front[:, None] + xyz).ravel()
            lp = np.flatnonzero(pair_node == t)
            lh = np.flatnonzero(hinge_node == t)
            # outer-product targets in the front, flattened (row * nf + col)
            cl = (3 * loc[pairs[lp]][:, :, None] + xyz).reshape(-1, 6)           # (nl, 6)
            ch = (3 * loc[hinges[lh]][:, :, None] + xyz).reshape(-1, 12)         # (nh, 12)
            targets = [(cl[:, :, None] * nf + cl[:, None, :]).ravel(),
                       (ch[:, :, None] * nf + ch[:, None, :]).ravel()]
            children = []
            for c in kids[t]:
                q = (3 * loc[B[c]][:, None] + xyz).ravel()
                targets.append((q[:, None] * nf + q[None, :]).ravel())
                children.append(c)
            rows = np.concatenate(targets)
            # sums the stacked contributions (outer products, children's updates) into the front
            assemble = summing_matrix(rows, nf * nf)
            self.nodes.append(dict(
                t=t, nI=3 * len(I), nf=nf, dofs=dofs,
                vl=(6 * lp[:, None] + np.arange(6)).ravel(),
                vh=(6 * P + 12 * lh[:, None] + np.arange(12)).ravel(),
                assemble=assemble, children=children))
            loc[front] = -1
        self.n = 3 * nv
        self.max_front = max_front
        # g = J^T r, all meshes at once: one 0/1 matrix over the Jacobian's entries
        jac = BatchJacobian(layout, nv)
        self._row_of = np.repeat(np.arange(P + len(hinges)),
                                 np.concatenate([np.full(P, 6), np.full(len(hinges), 12)]))
        self._gather_g = summing_matrix(jac.cols, self.n)

    def solve(self, vals: np.ndarray, r: np.ndarray, mu: np.ndarray):
        """Solve ``(J^T J + mu I) dx = -J^T r`` for every mesh.

        Parameters
        ----------
        vals : (M, nnz) Jacobian values in :class:`BatchJacobian` order
        r : (M, D) residuals
        mu : (M,) damping

        Returns
        -------
        dx, g : (M, 3 nv) arrays (``g = J^T r``); ``dx`` is NaN for a mesh
        whose matrix was not positive definite.
        """
        M = vals.shape[0]
        # Chunks of meshes small enough for the fronts to stay in cache.
        chunk = max(1, min(M, int(CHUNK_DOUBLES // max(self.max_front ** 2, 1))))
        out = [self._solve(vals[i:i + chunk], r[i:i + chunk], mu[i:i + chunk]) for i in range(0, M, chunk)]
        return np.concatenate([o[0] for o in out]), np.concatenate([o[1] for o in out])

    def _solve(self, vals, r, mu):
        M = vals.shape[0]
        valsT = np.ascontiguousarray(vals.T)                        # (nnz, M)
        g = (self._gather_g @ (valsT * r.T[self._row_of])).T        # (M, n)
        b = -g                                                      # right-hand side, updated as nodes go
        pending, stored = {}, []
        bad = np.zeros(M, dtype=bool)
        for nd in self.nodes:
            nf, nI = nd["nf"], nd["nI"]
            gl = valsT[nd["vl"]].reshape(-1, 6, M)
            gh = valsT[nd["vh"]].reshape(-1, 12, M)
            parts = [(gl[:, :, None] * gl[:, None]).reshape(-1, M), (gh[:, :, None] * gh[:, None]).reshape(-1, M)]
            parts += [pending.pop(c).reshape(M, -1).T for c in nd["children"]]
            F = (nd["assemble"] @ np.concatenate(parts)).T.reshape(M, nf, nf)
            L, fail = cholesky(F[:, :nI, :nI] + mu[:, None, None] * np.eye(nI))
            bad |= fail
            # The inverse factor, so that every triangular solve below is one
            # batched matmul (numpy has no batched triangular solve, and
            # scipy's loops in Python at ~40 us a matrix).
            Li = inverse_lower(L)
            y = (Li @ b[:, nd["dofs"][:nI], None])[:, :, 0]
            if nf > nI:
                W = Li @ F[:, :nI, nI:]
                Wt = W.transpose(0, 2, 1)
                pending[nd["t"]] = F[:, nI:, nI:] - Wt @ W
                b[:, nd["dofs"][nI:]] -= (Wt @ y[:, :, None])[:, :, 0]
            else:
                W = None
            stored.append((Li, W, y))
        x = np.zeros((M, self.n))
        for nd, (Li, W, y) in zip(reversed(self.nodes), reversed(stored)):
            nI = nd["nI"]
            if W is not None:
                y = y - (W @ x[:, nd["dofs"][nI:], None])[:, :, 0]
            x[:, nd["dofs"][:nI]] = (Li.transpose(0, 2, 1) @ y[:, :, None])[:, :, 0]
        x[bad] = np.nan
        return x, g


def inverse_lower(L: np.ndarray) -> np.ndarray:
    """Inverses of lower-triangular matrices.

    LAPACK's dtrtri, one call a matrix (a few microseconds each; a C-ordered
    ``L`` is the Fortran-ordered upper ``L^T``, so nothing is copied on the
    way in).

    Parameters
    ----------
    L : (M, n, n) float64 array, lower triangular

    Returns
    -------
    (M, n, n) array
    """
    out = np.empty_like(L)
    for i in range(len(L)):
        out[i] = dtrtri(L[i].T, lower=0)[0].T
    return out


def summing_matrix(rows: np.ndarray, n: int) -> sp.csc_matrix:
    """The 0/1 matrix ``S (n, K)`` with ``(S @ c)[i] = sum of c[k] where rows[k] == i``.

    One entry a column, so in CSC form it needs no sorting (scipy's COO to
    CSR route took 0.3 s of the first call at 64x64).

    Parameters
    ----------
    rows : (K,) int array
        Target row of each summand.
    n : int
        Number of rows.
    """
    rows = np.asarray(rows, dtype=np.int32 if n < 2 ** 31 else np.int64)
    return sp.csc_matrix((np.ones(rows.size), rows, np.arange(rows.size + 1, dtype=rows.dtype)),
                         shape=(n, rows.size))


def cholesky(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched Cholesky that marks, not raises on, matrices that are not positive definite.

    (numpy raises for the whole batch.)

    Parameters
    ----------
    A : (M, n, n) symmetric array

    Returns
    -------
    L : (M, n, n) array
        Lower factors, ``A = L L^T``; the identity where ``A`` failed.
    fail : (M,) bool array
    """
    try:
        return np.linalg.cholesky(A), np.zeros(len(A), dtype=bool)
    except np.linalg.LinAlgError:  # rare (a poor start): find which, one by one
        L = np.empty_like(A)
        fail = np.zeros(len(A), dtype=bool)
        for i in range(len(A)):
            try:
                L[i] = np.linalg.cholesky(A[i])
            except np.linalg.LinAlgError:
                L[i], fail[i] = np.eye(A.shape[1]), True
        return L, fail


class BandedSPD:
    """Solves ``A x = b`` for symmetric positive definite ``A`` of one sparsity pattern.

    A grid's normal equations are banded once the unknowns are put in reverse
    Cuthill-McKee order (computed once per pattern); LAPACK's banded Cholesky
    then takes a few ms at 16x16, where SuperLU's general sparse LU took 20-35.

    Parameters
    ----------
    A : (n, n) scipy.sparse.coo_matrix
        A matrix of the pattern (both triangles); its values are not kept.
    """

    def __init__(self, A: sp.coo_matrix):
        self.p = reverse_cuthill_mckee(A.tocsr(), symmetric_mode=True)
        self.ip = np.empty_like(self.p)
        self.ip[self.p] = np.arange(len(self.p))
        # A grid numbered row by row (as Rhino meshes a surface) is banded as it stands, and narrower than
        # Cuthill-McKee's diagonal level sets make it (32x32 with hinges: 203 against 328, so the
        # factorisation, which goes with the square of the band, takes half the time): the narrower wins.
        if np.abs(A.row - A.col).max(initial=0) < np.abs(self.ip[A.row] - self.ip[A.col]).max(initial=0):
            self.p = self.ip = np.arange(A.shape[0])

    def solve(self, A: sp.coo_matrix, diagonal: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The solution of ``A x = b`` with ``A``'s diagonal replaced by ``diagonal``.

        Parameters
        ----------
        A : (n, n) scipy.sparse.coo_matrix
            Of the pattern given at construction (both triangles).
        diagonal : (n,) array
        b : (n,) array

        Returns
        -------
        (n,) array, or None if the matrix is not positive definite.
        """
        n = A.shape[0]
        # Where each entry goes in the band, found once for a pattern and kept while the next matrix
        # has the same (the projection's every iteration): the index arithmetic over all nonzeros
        # cost a third of the factorisation at 32x32.
        known = getattr(self, "_scatter", None)
        if known is None or not (np.array_equal(known[0], A.row) and np.array_equal(known[1], A.col)):
            r, c = self.ip[A.row], self.ip[A.col]
            low = np.flatnonzero(r > c)
            bw = int((r[low] - c[low]).max(initial=0))
            known = self._scatter = (A.row.copy(), A.col.copy(), low, (r - c)[low] * n + c[low], bw)
        _, _, low, at, bw = known
        # one bincount over the flat band (np.add.at took as long as the factorisation)
        ab = np.bincount(at, weights=A.data[low], minlength=(bw + 1) * n).reshape(bw + 1, n)
        ab[0, self.ip] = diagonal
        try:
            y = sla.solveh_banded(ab, b[self.p], lower=True, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        x = np.empty_like(y)
        x[self.p] = y
        return x


__all__ = ["BandedSPD", "FrontalCholesky", "cholesky", "inverse_lower", "nested_dissection", "summing_matrix"]
