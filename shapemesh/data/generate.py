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
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import ALIGN_CHOICES, canonical_frame
from shapemesh.geometry.laplacian import smooth_modes
from shapemesh.mesh.grid import flat_grid, grid_faces


@dataclass(frozen=True)
class GenSettings:
    """Generator settings; stored in every dataset file as JSON.

    Attributes
    ----------
    size : int
        Grid size n (n x n quads, (n+1)^2 vertices), at least 2.
    count : int
        Number of meshes.
    val : int or None
        Validation meshes (the thesis: 200 of 6000). None: 200, or a fifth of
        the meshes when there are fewer than 1000.
    seed : int
        Seeds every random choice (coefficients and split).
    modes : int
        Eigenmodes used, at most (n+1)^2 - 1.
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
    """

    size: int
    count: int
    val: int | None = None
    seed: int = 0
    modes: int = 100
    amplitude: float = 0.8
    inplane: float = 0.25
    decay: float = 2.0
    lam: float = 2.0
    align: str = "grid"

    def __post_init__(self):
        if self.val is None:
            object.__setattr__(self, "val", min(200, self.count // 5))

    def check(self) -> "GenSettings":
        if self.size < 2:
            raise ShapemeshError(f"--size must be at least 2 (got {self.size})")
        if self.count < 1:
            raise ShapemeshError(f"-n must be at least 1 (got {self.count})")
        if not 0 <= self.val <= self.count:
            raise ShapemeshError(f"--val must lie in 0..{self.count} (got {self.val})")
        if self.modes < 1:
            raise ShapemeshError(f"--modes must be at least 1 (got {self.modes})")
        for name, x in (("amplitude", self.amplitude), ("inplane", self.inplane), ("decay", self.decay)):
            if not (math.isfinite(x) and x >= 0):
                raise ShapemeshError(f"--{name} must be >= 0 and finite (got {x})")
        if not (math.isfinite(self.lam) and self.lam > 0):
            raise ShapemeshError(f"--lam must be > 0 and finite (got {self.lam})")
        if self.seed < 0:
            raise ShapemeshError(f"--seed must be 0 or more (got {self.seed})")
        if self.align not in ALIGN_CHOICES:
            raise ShapemeshError(f"--align must be one of {', '.join(ALIGN_CHOICES)} (got {self.align!r})")
        return self


class Generator:
    """Draws deformed grids for one set of settings (modes computed once).

    Parameters
    ----------
    settings : GenSettings
    """

    def __init__(self, settings: GenSettings):
        self.settings = settings.check()
        n = settings.size
        self.start = flat_grid(n)
        self.faces = grid_faces(n)
        self.eigenvalues, self.modes = smooth_modes(self.start, self.faces, count=settings.modes, lam=settings.lam)
        self.sigma = settings.amplitude * (self.eigenvalues[0] / self.eigenvalues) ** settings.decay
        self._rng = np.random.default_rng(settings.seed)

    def draw(self, k: int) -> np.ndarray:
        """The next ``k`` meshes of the stream, in the canonical frame.

        Returns
        -------
        V : (k, (n+1)^2, 3) float64 array
        """
        s = self.settings
        coef = self._rng.standard_normal((k, 3, len(self.sigma))) * self.sigma
        coef[:, :2] *= s.inplane
        offsets = np.einsum("nck,vk->nvc", coef, self.modes)
        return canonical_frame(self.start + offsets, s.align, reference=self.start)

    def split(self) -> tuple[np.ndarray, np.ndarray]:
        """(train, val) index arrays, drawn from their own stream of the seed."""
        s = self.settings
        perm = np.random.default_rng([s.seed, 1]).permutation(s.count)
        return np.sort(perm[s.val:]), np.sort(perm[:s.val])


def generate(settings: GenSettings) -> tuple[np.ndarray, np.ndarray]:
    """All meshes at once, for use from Python (the CLI streams instead).

    Returns
    -------
    V : (count, (n+1)^2, 3) float64 array
    F : (n^2, 4) int32 array
    """
    g = Generator(settings)
    return g.draw(settings.count), g.faces


def write_dataset(path, settings: GenSettings, *, block: int = 1024, progress=None) -> None:
    """Generate a dataset straight to an HDF5 file, ``block`` meshes at a time.

    Memory stays bounded by one block whatever ``settings.count`` is; the file
    appears only when complete.
    """
    from shapemesh.data.store import DatasetWriter

    g = Generator(settings)
    meta = asdict(settings) | {"n_modes_used": int(len(g.sigma))}
    with DatasetWriter(path, settings.count, g.faces, size=settings.size, settings=meta) as w:
        for start in range(0, settings.count, block):
            k = min(block, settings.count - start)
            w.write(start, g.draw(k))
            if progress:
                progress(k)
        w.set_split(*g.split())
