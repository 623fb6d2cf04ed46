"""Datasets of quad grids deformed by smooth Laplacian eigenmodes (thesis ch. 4.1).

A sample's x, y and z offsets are three random combinations of the smoothest
eigenmodes of the Alexa-Wardetzky Laplacian of the flat start grid. Mode k's
coefficient is Gaussian with standard deviation

    sigma_k = amplitude * (lambda_1 / lambda_k) ** decay

so the smooth end dominates (decay 2: the bending energy of a sample is finite
in expectation, so meshes stay smooth at every grid size). The thesis writes "biased to higher magnitude
eigenvalues", which would give rough meshes; its Figure 4.2 shows smooth ones,
so we damp toward the smooth end. In-plane (x, y) offsets are scaled by
``inplane`` so the grid deforms mostly out of plane, as a shell does, and
never folds over itself at the defaults.

Families (``family``):

* ``eigen``: the thesis's data, as above.
* ``shells``: architectural base surfaces with the eigenmode detail on top
  (at ``detail`` times its amplitude): hyperbolic paraboloids, barrel vaults
  (the grid bent isometrically round a cylinder), domes and elliptic caps,
  saddles, translational surfaces and ruled surfaces (a straight line swept
  between two curves), each at random proportions (the square stretched to an
  aspect ratio up to 1.6, area kept), rise and curvature, turned in plane by
  a random quarter turn or less, and with a boundary raised or the whole
  tilted at random. The thesis (chapters 7-8) names the eigenmode data's
  narrow range as what limits the learned space; these are the shapes
  designers draw.
* ``mix``: each mesh eigen or shells with equal chance.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from shapemesh.errors import ParameterError
from shapemesh.geometry.align import ALIGN_CHOICES, canonical_frame
from shapemesh.geometry.laplacian import smooth_modes
from shapemesh.mesh.grid import GridSize, flat_grid, grid_faces

FAMILIES = ("eigen", "shells", "mix")
SHELLS = ("hypar", "barrel", "dome", "saddle", "translational", "ruled")


@dataclass(frozen=True)
class GenSettings:
    """Generator settings; stored in every dataset file as JSON.

    Attributes
    ----------
    size : GridSize
        Grid size: M rows and N columns of quads (``n`` or ``(M, N)`` are read
        by :meth:`GridSize.of`: n x n quads, (n+1)^2 vertices). Generated grids have their longer side along
        x: ``(12, 7)`` and ``(7, 12)`` both mean 7 rows of 12 quads (stored as
        ``GridSize(7, 12)``; the settings JSON holds its file form). Each side at least 1 quad, the longer at least 2.
    count : int
        Number of meshes.
    val : int or None
        Validation meshes (the thesis: 200 of 6000). None: 200, or a fifth of
        the meshes when there are fewer than 1000.
    seed : int
        Seeds every random choice (coefficients and split).
    modes : int
        Eigenmodes used, at most (M+1)(N+1) - 1.
    amplitude : float
        Standard deviation of the smoothest mode's coefficient (z offsets);
        the grid has side 2.
    inplane : float
        x and y offsets' amplitude relative to z's.
    decay : float
        Damping exponent toward the smooth end.
    lam : float
        The Laplacian's lambda (Alexa-Wardetzky).
    align : str
        Canonical frame: 'grid' (best rigid fit to the start grid) or 'pca'.
    family : str
        One of :data:`FAMILIES`: 'eigen' (the thesis's), 'shells' or 'mix'.
    detail : float
        For shells: the eigenmode detail's amplitude relative to eigen's.
    """

    size: GridSize
    count: int
    val: int | None = None
    seed: int = 0
    modes: int = 100
    amplitude: float = 0.8
    inplane: float = 0.25
    decay: float = 2.0
    lam: float = 2.0
    align: str = "grid"
    family: str = "eigen"
    detail: float = 0.3

    def __post_init__(self):
        try:
            size = GridSize.of(self.size)
        except ValueError:
            raise ParameterError("size", f"must be N or MxN (got {self.size!r})") from None
        object.__setattr__(self, "size", size.landscape())
        if self.val is None:
            object.__setattr__(self, "val", min(200, self.count // 5))

    def check(self) -> "GenSettings":
        m, n = self.size
        if m < 1 or n < 2:
            raise ParameterError("size", f"must be at least 2 (or MxN with sides at least 1 and 2; got {self.size.label})")
        if self.count < 1:
            raise ParameterError("count", f"must be at least 1 (got {self.count})")
        if not 0 <= self.val <= self.count:
            raise ParameterError("val", f"must lie in 0..{self.count} (got {self.val})")
        if self.modes < 1:
            raise ParameterError("modes", f"must be at least 1 (got {self.modes})")
        for name, x in (("amplitude", self.amplitude), ("inplane", self.inplane), ("decay", self.decay)):
            if not (math.isfinite(x) and x >= 0):
                raise ParameterError(name, f"must be >= 0 and finite (got {x})")
        if not (math.isfinite(self.lam) and self.lam > 0):
            raise ParameterError("lam", f"must be > 0 and finite (got {self.lam})")
        if self.seed < 0:
            raise ParameterError("seed", f"must be 0 or more (got {self.seed})")
        if self.family not in FAMILIES:
            raise ParameterError("family", f"must be one of {', '.join(FAMILIES)} (got {self.family!r})")
        if not (math.isfinite(self.detail) and self.detail >= 0):
            raise ParameterError("detail", f"must be >= 0 and finite (got {self.detail})")
        if self.align not in ALIGN_CHOICES:
            raise ParameterError("align", f"must be one of {', '.join(ALIGN_CHOICES)} (got {self.align!r})")
        return self


class Generator:
    """Draws deformed grids for one set of settings (modes computed once).

    Parameters
    ----------
    settings : GenSettings
    """

    def __init__(self, settings: GenSettings):
        self.settings = settings.check()
        self.start = flat_grid(settings.size)
        self.faces = grid_faces(settings.size)
        self.eigenvalues, self.modes = smooth_modes(self.start, self.faces, count=settings.modes, lam=settings.lam)
        self.sigma = settings.amplitude * (self.eigenvalues[0] / self.eigenvalues) ** settings.decay
        self._rng = np.random.default_rng(settings.seed)

    def draw(self, k: int) -> np.ndarray:
        """The next ``k`` meshes of the stream, in the canonical frame.

        Returns
        -------
        V : (k, (M+1)(N+1), 3) float64 array
        """
        s = self.settings
        coef = self._rng.standard_normal((k, 3, len(self.sigma))) * self.sigma
        coef[:, :2] *= s.inplane
        if s.family == "eigen":  # the thesis's stream, draw for draw
            self.kinds = np.full(k, -1, np.int8)
            offsets = np.einsum("nck,vk->nvc", coef, self.modes)
            return canonical_frame(self.start + offsets, s.align, reference=self.start)
        shell = np.ones(k, bool) if s.family == "shells" else self._rng.random(k) < 0.5
        coef[shell] *= s.detail
        V = np.broadcast_to(self.start, (k, *self.start.shape)).copy()
        self.kinds = np.full(k, -1, np.int8)  # what each mesh of this draw is: -1 eigen, else SHELLS' index
        if shell.any():
            drawn: list = []
            V[shell] = shell_surfaces(self.start, self._rng, int(shell.sum()), kinds=drawn)
            self.kinds[shell] = drawn[0]
        V += np.einsum("nck,vk->nvc", coef, self.modes)
        return canonical_frame(V, s.align, reference=self.start)

    def split(self) -> tuple[np.ndarray, np.ndarray]:
        """(train, val) index arrays, drawn from their own stream of the seed."""
        s = self.settings
        perm = np.random.default_rng([s.seed, 1]).permutation(s.count)
        return np.sort(perm[s.val:]), np.sort(perm[:s.val])


def shell_surfaces(start: np.ndarray, rng: np.random.Generator, k: int, kinds: list | None = None) -> np.ndarray:
    """``k`` architectural base surfaces over the flat grid ``start``, at random.

    Parameters
    ----------
    start : (nv, 3) array
        The flat start grid, longer side 2, centred (z = 0).
    rng : numpy Generator
    k : int
    kinds : list, optional
        Receives the (k,) array of the surfaces drawn, indices into :data:`SHELLS` (the draws are the same
        with or without it).

    Returns
    -------
    (k, nv, 3) float64 array
        Centred roughly as the start grid; which surface each is follows
        :data:`SHELLS`, drawn uniformly.
    """
    x0, y0 = start[:, 0], start[:, 1]
    kind = rng.integers(len(SHELLS), size=k)
    if kinds is not None:
        kinds.append(kind)
    # proportions: stretch to an aspect ratio up to 1.6, the area kept; then a turn in plane
    aspect = np.exp(rng.uniform(-0.5, 0.5, k) * np.log(1.6))
    x, y = x0 * np.sqrt(aspect)[:, None], y0 / np.sqrt(aspect)[:, None]
    rise = rng.uniform(0.2, 0.9, k)[:, None]              # grid side 2: a rise of 0.2 to 0.9
    a, b = rng.uniform(-1, 1, (2, k, 1))                  # shape parameters in [-1, 1]
    z = np.zeros_like(x)
    X, Y, Z = x.copy(), y.copy(), z

    def pick(name):
        return (kind == SHELLS.index(name))[:, None]

    # hyperbolic paraboloid: z = c x y (its rulings along the grid lines)
    Z = np.where(pick("hypar"), rise * np.sign(a + 1e-12) * x * y, Z)
    # dome / elliptic cap: a paraboloid of two positive curvatures in proportion 1 : 0.3..1
    q = 0.3 + 0.7 * (b + 1) / 2
    Z = np.where(pick("dome"), rise * (1 - (x ** 2 + q * y ** 2) / (1 + q)), Z)
    # saddle: curvatures of opposite signs
    Z = np.where(pick("saddle"), rise * 0.5 * (x ** 2 - q * y ** 2), Z)
    # translational: a profile along x plus a profile along y
    f = np.cos(0.5 * np.pi * x * (1 + 0.3 * a)) + 0.3 * a * x
    g = np.cos(0.5 * np.pi * y * (1 + 0.3 * b)) + 0.3 * b * y
    Z = np.where(pick("translational"), rise * 0.5 * (f + g), Z)
    # ruled: straight lines across y between two curves z = c0(x) and z = c1(x)
    u = (y - y.min(1, keepdims=True)) / np.ptp(y, axis=1, keepdims=True)
    c0, c1 = rise * (1 - x ** 2) * (0.5 + 0.5 * a), rise * (a * x + b * x ** 2) * 0.7
    Z = np.where(pick("ruled"), (1 - u) * c0 + u * c1, Z)
    # barrel vault: the grid bent isometrically round a cylinder along x (radius >= the half-width)
    half = np.abs(y).max(1, keepdims=True)
    theta = rng.uniform(0.4, 1.4, k)[:, None]             # half the opening angle
    R = half / theta
    barrel = pick("barrel")
    Y = np.where(barrel, R * np.sin(y / R), Y)
    Z = np.where(barrel, R * np.cos(y / R) - R * np.cos(theta), Z)
    # boundaries: one side raised (a bump growing toward one edge), or the whole tilted
    edge = rng.integers(3, size=k)[:, None]               # 0 nothing, 1 raised side, 2 tilt
    s = rng.uniform(0.1, 0.4, k)[:, None]
    Z = Z + np.where(edge == 1, s * ((X - X.min(1, keepdims=True)) / np.ptp(X, axis=1, keepdims=True)) ** 2, 0)
    Z = Z + np.where(edge == 2, s * (np.cos(np.pi * a) * X + np.sin(np.pi * a) * Y) * 0.5, 0)
    V = np.stack([X, Y, Z - Z.mean(1, keepdims=True)], axis=-1)
    turn = rng.uniform(-0.25, 0.25, k) * np.pi            # up to an eighth turn either way
    c, sn = np.cos(turn)[:, None], np.sin(turn)[:, None]
    V[..., 0], V[..., 1] = c * V[..., 0] - sn * V[..., 1], sn * V[..., 0] + c * V[..., 1]
    return V


def generate(settings: GenSettings) -> tuple[np.ndarray, np.ndarray]:
    """All meshes at once, for use from Python (the CLI streams instead).

    Returns
    -------
    V : (count, (M+1)(N+1), 3) float64 array
    F : (M N, 4) int32 array
    """
    g = Generator(settings)
    return g.draw(settings.count), g.faces


def write_dataset(path, settings: GenSettings, *, block: int | None = None, progress=None) -> None:
    """Generate a dataset straight to an HDF5 file, ``block`` meshes at a time.

    Memory stays bounded by one block whatever ``settings.count`` is (default:
    1024 meshes, fewer for big grids, :func:`~shapemesh.data.store.block_meshes`);
    the file appears only when complete.
    """
    from shapemesh.data.store import DatasetWriter, block_meshes

    g = Generator(settings)
    block = block or block_meshes(len(g.start) * 24)  # float64 vertices
    meta = asdict(settings) | {"size": settings.size.to_file(), "n_modes_used": int(len(g.sigma))}
    kinds = np.empty(settings.count, np.int8)
    with DatasetWriter(path, settings.count, g.faces, size=settings.size, settings=meta) as w:
        for start in range(0, settings.count, block):
            k = min(block, settings.count - start)
            w.write(start, g.draw(k))
            kinds[start:start + k] = g.kinds
            if progress:
                progress(k)
        w.set_split(*g.split())
        w.set_kinds(kinds, ("eigen",) + SHELLS)
