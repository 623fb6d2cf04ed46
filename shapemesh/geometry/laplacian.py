"""The Alexa-Wardetzky polygon Laplacian and the smooth modes it defines.

Alexa & Wardetzky, "Discrete Laplacians on general polygonal meshes",
SIGGRAPH 2011. For a face f with vertices x_1..x_k (rows of X_f, k x 3):

- E = d_f X_f, the edges x_{i+1} - x_i, with d_f the cyclic difference operator;
- B, the edge midpoints (x_{i+1} + x_i) / 2;
- A = E^T B, a skew 3 x 3 matrix whose axial vector a_f = (-A23, A13, -A12) is
  the vector area of the face, |f| = |a_f|;
- C, an orthonormal basis (k x (k-2)) of the kernel of the transposed edges
  flattened onto the plane normal to a_f;
- M_f = B B^T / |f| + lam C C^T, the inner product on the face's 1-forms.

Stiffness W = sum_f d_f^T M_f d_f (symmetric positive semi-definite, W 1 = 0;
minus libigl's cotmatrix on triangles, for any lam), mass M = diag(sum over the
faces f around p of |f| / k_f).

The lam term only penalises the part of a face's 1-form that no linear function
can produce, which is why W keeps linear precision on planar meshes and why lam
drops out on triangles (there that part is the constant, which d_f annihilates).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.csgraph
import scipy.sparse.linalg

from shapemesh.errors import ShapemeshError

# Above this many vertices a dense generalised eigensolve costs seconds and
# O(n^2) memory; shift-invert Lanczos wins.
DENSE_MAX_VERTICES = 1500


def _check_vertices(V) -> np.ndarray:
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ShapemeshError(f"vertices must be an (n, 3) array, got shape {V.shape}")
    if not np.all(np.isfinite(V)):
        raise ShapemeshError("vertices contain NaN or infinite values")
    return V


def face_groups(F, n_vertices: int) -> list[np.ndarray]:
    """Faces grouped by their number of vertices.

    Parameters
    ----------
    F : (m,k) int array, or sequence of index sequences
        Polygons as indices into a vertex array; a sequence may mix sizes.
    n_vertices : int
        Number of vertices the indices refer to.

    Returns
    -------
    groups : list of (m_k,k) int64 arrays
        One array per polygon size k >= 3, in increasing k. Within a group the
        faces keep their input order.
    """
    if isinstance(F, np.ndarray) and F.ndim == 2:
        groups = [F]
    else:
        faces = [np.asarray(f).ravel() for f in F]
        sizes = np.array([f.size for f in faces], dtype=np.int64)
        groups = [np.array([faces[i] for i in np.flatnonzero(sizes == k)])
                  for k in np.unique(sizes)]
    if not groups or sum(g.shape[0] for g in groups) == 0:
        raise ShapemeshError("the mesh has no faces")
    checked = []
    for g in sorted(groups, key=lambda g: g.shape[1]):
        if not np.issubdtype(g.dtype, np.integer):
            if not np.all(np.isfinite(g)) or np.any(g != np.round(g)):
                raise ShapemeshError("face indices must be integers")
        g = g.astype(np.int64)
        if g.shape[1] < 3:
            raise ShapemeshError(f"every face needs at least 3 vertices, got a face with {g.shape[1]}")
        if g.min() < 0 or g.max() >= n_vertices:
            raise ShapemeshError(
                f"face indices must lie in 0..{n_vertices - 1}, got {g.min()}..{g.max()}")
        checked.append(g)
    return checked


def _face_stiffness(X: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Local stiffness d_f^T M_f d_f and vector area |f| for a stack of k-gons.

    Parameters
    ----------
    X : (m,k,3) float64 array
        Vertex positions of m faces with k vertices each, in face order.
    lam : float

    Returns
    -------
    K : (m,k,k) float64 array
        Symmetric local stiffness matrices.
    area : (m,) float64 array
        |f|, the norm of each face's vector area.
    """
    E = np.roll(X, -1, axis=1) - X
    B = 0.5 * (np.roll(X, -1, axis=1) + X)
    A = np.einsum("mki,mkj->mij", E, B)
    a = np.stack([-A[:, 1, 2], A[:, 0, 2], -A[:, 0, 1]], axis=1)
    area = np.linalg.norm(a, axis=1)
    scale = np.einsum("mki,mki->m", E, E)  # squared perimeter-ish, for a relative test
    bad = area <= 1e-12 * scale
    if np.any(bad):
        raise ShapemeshError(
            f"{int(bad.sum())} face(s) have zero vector area (degenerate polygons)")
    normal = a / area[:, None]
    E_flat = E - np.einsum("mk,mi->mki", np.einsum("mki,mi->mk", E, normal), normal)
    # The flattened edges span a plane in R^k; the last k-2 left singular
    # vectors are an orthonormal basis of its complement, the kernel of E_flat^T.
    U = np.linalg.svd(E_flat, full_matrices=True)[0]
    C = U[:, :, 2:]
    # d_f^T Y for the cyclic difference d_f: row j is Y_{j-1} - Y_j.
    dB = np.roll(B, 1, axis=1) - B
    dC = np.roll(C, 1, axis=1) - C
    K = (np.einsum("mki,mli->mkl", dB, dB) / area[:, None, None]
         + lam * np.einsum("mki,mli->mkl", dC, dC))
    K = 0.5 * (K + np.swapaxes(K, 1, 2))
    return K, area


def polygon_laplacian(V, F, lam: float = 2.0) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Alexa-Wardetzky stiffness and lumped mass of a polygon mesh.

    Parameters
    ----------
    V : (n,3) numpy double array
        Vertex positions.
    F : (m,k) numpy int array, or sequence of index sequences
        Faces; a sequence may mix polygon sizes (triangles, quads, pentagons...).
        Faces need not be planar.
    lam : float, optional
        Weight of the term that acts on the non-linear part of each face's
        1-forms (default 2, the thesis's value). Any lam > 0 gives a W whose
        kernel is the locally constant functions; it has no effect on triangles.

    Returns
    -------
    W : (n,n) scipy.sparse.csr_matrix, float64
        Stiffness, symmetric positive semi-definite, W @ 1 = 0 (the "positive"
        convention: minus libigl's cotmatrix on triangle meshes). Scale
        invariant for planar meshes.
    M : (n,n) scipy.sparse.csr_matrix, float64
        Diagonal mass, M_pp = sum over faces f around p of |f| / k_f, with |f|
        the norm of the face's vector area; sum of M = sum of |f|. Vertices in
        no face get zero rows in W and M.

    Raises
    ------
    ShapemeshError
        Malformed V or F, a negative or non-finite lam, or a face of zero area.
    """
    V = _check_vertices(V)
    n = V.shape[0]
    if not np.isfinite(lam) or lam < 0:
        raise ShapemeshError(f"lam must be a finite number >= 0, got {lam}")
    rows, cols, vals, mass = [], [], [], np.zeros(n)
    for faces in face_groups(F, n):
        k = faces.shape[1]
        K, area = _face_stiffness(V[faces], float(lam))
        rows.append(np.repeat(faces, k, axis=1).ravel())
        cols.append(np.tile(faces, (1, k)).ravel())
        vals.append(K.ravel())
        np.add.at(mass, faces.ravel(), np.repeat(area / k, k))
    W = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n)).tocsr()
    W.sum_duplicates()
    W = (0.5 * (W + W.T)).tocsr()
    M = sp.diags(mass, format="csr")
    return W, M


def connected_components(F, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of the vertices through the faces' edges.

    Parameters
    ----------
    F : (m,k) numpy int array, or sequence of index sequences
    n_vertices : int

    Returns
    -------
    count : int
        Number of components (a vertex in no face is a component of its own).
    labels : (n_vertices,) int array
        Component of each vertex.
    """
    groups = face_groups(F, n_vertices)
    i = np.concatenate([g.ravel() for g in groups])
    j = np.concatenate([np.roll(g, -1, axis=1).ravel() for g in groups])
    graph = sp.coo_matrix((np.ones(i.size), (i, j)), shape=(n_vertices, n_vertices))
    return scipy.sparse.csgraph.connected_components(graph, directed=False)


def smooth_modes(V, F, count: int = 100, lam: float = 2.0,
                 method: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """The smoothest non-constant eigenmodes of the polygon Laplacian.

    Solves W phi = M phi Lambda (see :func:`polygon_laplacian`) for the smallest
    eigenvalues and drops the first one per connected component (the locally
    constant functions, eigenvalue 0 for lam > 0). No caching: gen calls this
    once per dataset.

    Parameters
    ----------
    V : (n,3) numpy double array
        Vertex positions.
    F : (m,k) numpy int array, or sequence of index sequences
        Faces; every vertex must belong to a face.
    count : int, optional
        How many modes to return (default 100). Capped at n - c, with c the
        number of connected components, so a 4x4 grid (25 vertices) gives 24.
    lam : float, optional
        Passed to :func:`polygon_laplacian` (default 2).
    method : {"auto", "dense", "sparse"}, optional
        "dense": ``scipy.linalg.eigh(W, M)``; "sparse": shift-invert
        ``eigsh`` with sigma slightly below 0 and a fixed start vector; "auto"
        (default): dense up to 1500 vertices (or when nearly all modes are
        wanted), sparse above.

    Returns
    -------
    eigenvalues : (count,) float64 array
        Ascending.
    modes : (n,count) float64 array
        Column i is the mode of eigenvalue i; M-orthonormal
        (modes.T @ M @ modes = I). Sign fixed so that each mode's entry of
        largest magnitude is positive. Within a repeated eigenvalue (symmetric
        meshes such as the flat grid) the basis of the eigenspace depends on
        the solver.

    Raises
    ------
    ShapemeshError
        Bad mesh, a vertex in no face, count < 1 or an unknown method.
    """
    V = _check_vertices(V)
    n = V.shape[0]
    if int(count) != count or count < 1:
        raise ShapemeshError(f"count must be a positive integer, got {count}")
    if method not in ("auto", "dense", "sparse"):
        raise ShapemeshError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
    W, M = polygon_laplacian(V, F, lam)
    mass = M.diagonal()
    if np.any(mass <= 0):
        raise ShapemeshError(
            f"{int(np.sum(mass <= 0))} vertex/vertices belong to no face; remove them first")
    components, _ = connected_components(F, n)
    count = min(int(count), n - components)
    if count < 1:
        raise ShapemeshError("the mesh has no non-constant modes")
    wanted = count + components

    if method == "auto":
        method = "dense" if n <= DENSE_MAX_VERTICES or wanted >= n - 1 else "sparse"
    if method == "dense":
        values, vectors = scipy.linalg.eigh(W.toarray(), M.toarray(),
                                            subset_by_index=[0, wanted - 1])
    else:
        if wanted >= n - 1:
            raise ShapemeshError(
                f"the sparse solver needs fewer than {n - 1} modes, got {wanted}; use method='dense'")
        # Eigenvalues scale like 1/area; mean(W_pp)/sum(M) is of the order of
        # the lowest non-zero one, so sigma sits just below the zero eigenvalue
        # and W - sigma M stays well conditioned enough to factor.
        sigma = -1e-3 * W.diagonal().mean() / mass.sum()
        v0 = np.random.default_rng(0).standard_normal(n)
        values, vectors = scipy.sparse.linalg.eigsh(
            W.tocsc(), k=wanted, M=M.tocsc(), sigma=sigma, which="LM", v0=v0)
        order = np.argsort(values)
        values, vectors = values[order], vectors[:, order]
        # ARPACK's vectors are M-orthonormal only to its tolerance; make it exact.
        gram = vectors.T @ (mass[:, None] * vectors)
        vectors = vectors @ np.linalg.inv(np.linalg.cholesky(gram)).T

    values, vectors = values[components:], vectors[:, components:]
    peak = np.argmax(np.abs(vectors), axis=0)
    vectors = vectors * np.sign(vectors[peak, np.arange(vectors.shape[1])])
    return values, vectors
