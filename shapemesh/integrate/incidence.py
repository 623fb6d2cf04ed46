"""Which features touch which vertex: the incidence of a feature layout, in CSR form.

The solver and the constructive layout are mesh-generic: all they know of a
mesh is its :class:`~shapemesh.geometry.features.FeatureLayout` (vertex pairs
and hinges). :class:`Incidence` indexes it both ways round, vertex to its
lengths (and so its neighbours) and vertex to its hinges, as compressed rows
(``ptr``, ``data``: vertex ``v``'s entries are ``data[ptr[v]:ptr[v + 1]]``);
:func:`expand_rows` gathers the entries of many rows at once, which is how a
breadth-first search or a wave of the layout takes one vectorised step.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout


def expand_rows(ptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The entries of several CSR rows at once.

    Parameters
    ----------
    ptr : (n + 1,) int array
        Row pointers.
    rows : (m,) int array
        Rows to expand (repeats allowed).

    Returns
    -------
    owner : (k,) int array
        For each entry, its position in ``rows`` (0..m-1).
    pos : (k,) int array
        The entry's index into the CSR data, rows in the order given.
    """
    counts = ptr[rows + 1] - ptr[rows]
    owner = np.repeat(np.arange(len(rows)), counts)
    start = np.repeat(ptr[rows] - (np.cumsum(counts) - counts), counts)
    return owner, start + np.arange(counts.sum())


class Incidence:
    """Vertex-to-length and vertex-to-hinge incidence of a layout.

    Parameters
    ----------
    layout : FeatureLayout
    nv : int
        Number of vertices.

    Attributes
    ----------
    pairs : (P, 2) int64 array, hinges : (H, 4) int64 array
        The layout's, as int64.
    nbr_ptr : (nv + 1,) int array
        CSR pointers of the vertex-to-length incidence.
    nbr : (2 P,) int array
        For each incidence, the vertex at the pair's other end (the neighbour).
    nbr_f : (2 P,) int array
        For each incidence, the length's index.
    hin_ptr : (nv + 1,) int array, hin_of : (4 H,) int array
        CSR of the vertex-to-hinge incidence: the hinges of each vertex.
    """

    def __init__(self, layout: FeatureLayout, nv: int):
        self.nv = nv
        self.pairs = layout.pairs.astype(np.int64)
        self.hinges = layout.hinges.astype(np.int64)
        P, H = len(self.pairs), len(self.hinges)
        ends = self.pairs.T.ravel()
        o = np.argsort(ends, kind="stable")
        self.nbr_ptr = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=nv))])
        self.nbr = self.pairs[:, ::-1].T.ravel()[o]
        self.nbr_f = np.tile(np.arange(P), 2)[o]
        hv = self.hinges.ravel()
        o = np.argsort(hv, kind="stable")
        self.hin_ptr = np.concatenate([[0], np.cumsum(np.bincount(hv, minlength=nv))])
        self.hin_of = np.repeat(np.arange(H), 4)[o]
        key = self.pairs[:, 0] * nv + self.pairs[:, 1]
        o = np.argsort(key)
        self._pkey, self._pidx = key[o], o

    @cached_property
    def compact(self) -> np.ndarray:
        """Compactness of each hinge ``(H,)``: how many hinges share its six vertex
        pairs, summed over the six. Faces score higher than two-face quads
        (smaller, better shaped)."""
        c, nv = self.hinges, self.nv
        six = np.stack([c[:, [a, b]] for a in range(4) for b in range(a + 1, 4)], 1)  # (H, 6, 2)
        pk = np.sort(six, -1)
        pk = pk[..., 0] * nv + pk[..., 1]
        _, inv, cnt = np.unique(pk.ravel(), return_inverse=True, return_counts=True)
        return cnt[inv].reshape(len(c), 6).sum(1)

    def rings(self, sources, inside: np.ndarray | None = None, level: np.ndarray | None = None) -> np.ndarray:
        """Breadth-first ring number of every vertex from the nearest of ``sources``, over the lengths.

        Parameters
        ----------
        sources : int or int array
        inside : (nv,) bool array, optional
            Walk only these vertices (the sources among them); default: all.
        level : (nv,) int64 array, optional
            Scratch to write into, -1 wherever ``inside`` (so a recursive
            bisection reuses one array instead of allocating per piece).

        Returns
        -------
        (nv,) int64 array
            ``level`` itself (or a new array): the ring of each vertex reached, -1 elsewhere.
        """
        level = np.full(self.nv, -1, dtype=np.int64) if level is None else level
        front = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        level[front] = 0
        d = 0
        while front.size:  # one vectorised step per ring
            d += 1
            _, pos = expand_rows(self.nbr_ptr, front)
            nb = self.nbr[pos]
            nb = np.unique(nb[(level[nb] < 0) if inside is None else (inside[nb] & (level[nb] < 0))])
            level[nb] = d
            front = nb
        return level

    def pair_index(self, a, b) -> np.ndarray:
        """Length indices of the pairs ``(a, b)`` (either order).

        Raises
        ------
        ShapemeshError
            If some ``(a, b)`` is not a pair of the layout.
        """
        a, b = np.asarray(a), np.asarray(b)
        key = np.minimum(a, b) * self.nv + np.maximum(a, b)
        pos = np.minimum(np.searchsorted(self._pkey, key), len(self._pkey) - 1)
        if not np.array_equal(self._pkey[pos], key):
            raise ShapemeshError("the feature layout is inconsistent: a hinge's vertices are not all paired")
        return self._pidx[pos]

    def placed_refs(self, known: np.ndarray) -> np.ndarray:
        """Number of ``known`` neighbours of every vertex ``(nv,)``."""
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        return (np.bincount(a, weights=known[b], minlength=self.nv)
                + np.bincount(b, weights=known[a], minlength=self.nv)).astype(np.int64)


__all__ = ["Incidence", "expand_rows"]
