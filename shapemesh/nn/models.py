"""The networks: the integration network (thesis 4.3) and the feature autoencoder (4.4).

Both carry their normalisation statistics as buffers, so a model's
``state_dict`` is everything needed to apply it to raw features: no side
files, and the statistics cannot drift apart from the weights they were
trained with. The statistics come from the training split (see
:mod:`shapemesh.nn.training_data` and :mod:`shapemesh.nn.integrator`); a
freshly built module normalises nothing (mean 0, scale 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "gelu": nn.GELU, "silu": nn.SiLU, "tanh": nn.Tanh}


@dataclass
class IntegratorConfig:
    """Shape of an integration network.

    Attributes
    ----------
    n_in : int
        Feature dimension D (lengths then angles).
    n_vertices : int
        Vertices per mesh; the network outputs ``3 * n_vertices`` numbers.
    hidden, layers : int
        Width and number of hidden layers (thesis: 8 of 128).
    activation : str
        One of :data:`ACTIVATIONS` (thesis: ELU).
    residual : bool
        Hidden layers as pre-LayerNorm residual blocks instead of a plain
        stack (same count and width of linear layers).
    in_rank, out_rank : int
        0: the first hidden layer reads the features, and the output layer
        writes the vertices, directly (the thesis). k > 0: through k linear
        units, i.e. a rank-k first (last) linear map. On a 16x16 grid the
        features are 3998 wide and the vertices 867, so these two maps are
        most of the work; the data need far fewer dimensions (the top 64
        principal components of the training vertices leave 1e-6 of MSE).
    recipe : str
        The training recipe that made it ('thesis' or 'improved'); recorded
        only.
    """

    n_in: int
    n_vertices: int
    hidden: int = 128
    layers: int = 8
    activation: str = "elu"
    residual: bool = False
    in_rank: int = 0
    out_rank: int = 0
    recipe: str = "thesis"


@dataclass
class AutoencoderConfig:
    """Shape of a feature autoencoder (thesis: encoder and decoder 5 x 512, latent 256).

    Attributes
    ----------
    n_in : int
        Feature dimension D.
    hidden, layers : int
        Width and number of hidden layers of the encoder and of the decoder.
    latent : int
        Latent dimension.
    activation : str
        One of :data:`ACTIVATIONS`.
    linear : bool
        A fixed linear path beside each MLP: ``z = B^T s + r enc(s)`` and
        ``s' = B z + r dec(z)``, ``s`` the standardised features, ``B`` the
        principal directions of the training features and ``r`` the RMS of
        what PCA leaves (the improved recipe). The MLPs' last layers start at
        zero, so the untrained model is PCA, and they learn only what PCA
        misses, in units of it: an optimiser step then changes the loss in
        proportion to the loss itself, however small PCA has already made it.
    recipe : str
        The training recipe that made it ('thesis' or 'improved'); recorded only.
    """

    n_in: int
    hidden: int = 512
    layers: int = 5
    latent: int = 256
    activation: str = "elu"
    linear: bool = False
    recipe: str = "thesis"


class MLP(nn.Module):
    """``layers`` hidden layers of width ``hidden``, then a linear output layer.

    Plain: Linear-act repeated (the thesis's network). Residual: the first
    hidden layer projects the input, each further one is ``h + act(W LN(h))``,
    so depth does not slow the gradient's way back to the first layers.
    """

    def __init__(self, n_in: int, hidden: int, layers: int, n_out: int, activation: str = "elu",
                 residual: bool = False, in_rank: int = 0, out_rank: int = 0):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {', '.join(ACTIVATIONS)} (got {activation!r})")
        if layers < 1 or hidden < 1:
            raise ValueError(f"need at least one hidden layer of width >= 1 (got {layers} x {hidden})")
        act = ACTIVATIONS[activation]
        self.residual = residual
        # The input's linear map: straight to the first hidden layer, or through a narrow linear layer.
        self.reduce = nn.Linear(n_in, in_rank) if in_rank else None
        self.first = nn.Linear(in_rank or n_in, hidden)
        self.act = act()
        out = nn.Sequential(nn.Linear(hidden, out_rank), nn.Linear(out_rank, n_out)) if out_rank \
            else nn.Linear(hidden, n_out)
        if residual:
            self.hidden = nn.ModuleList(nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, hidden), act())
                                        for _ in range(layers - 1))
            self.out = nn.Sequential(nn.LayerNorm(hidden), out)
        else:
            self.hidden = nn.ModuleList(nn.Sequential(nn.Linear(hidden, hidden), act()) for _ in range(layers - 1))
            self.out = out

    def forward(self, x: torch.Tensor, shift: torch.Tensor | None = None,
                scale: torch.Tensor | None = None) -> torch.Tensor:
        """``x`` (B, n_in); with ``shift`` and ``scale`` the input is ``(x - shift) / scale``.

        The standardisation is folded into the first layer's weights, so a
        wide input (3998 features on a 16x16 grid) is read once instead of
        being rewritten first.
        """
        reads = self.reduce or self.first
        if shift is None:
            h = reads(x)
        else:
            W = reads.weight / scale
            h = nn.functional.linear(x, W, reads.bias - W @ shift)
        h = self.act(self.first(h) if self.reduce else h)
        for layer in self.hidden:
            h = h + layer(h) if self.residual else layer(h)
        return self.out(h)


class IntegrationNet(nn.Module):
    """Features -> vertices in the canonical frame.

    ``V = y_mean + y_scale * mlp((x - x_mean) / x_scale)``: with the
    statistics of the training split the MLP maps standardised features to
    the offset from the mean shape in units of its spread; with the defaults
    (0 and 1) it maps raw features to raw coordinates, as in the thesis.
    """

    def __init__(self, config: IntegratorConfig):
        super().__init__()
        self.config = config
        D, n_out = config.n_in, 3 * config.n_vertices
        self.register_buffer("x_mean", torch.zeros(D))
        self.register_buffer("x_scale", torch.ones(D))
        self.register_buffer("y_mean", torch.zeros(n_out))
        self.register_buffer("y_scale", torch.ones(n_out))
        self.mlp = MLP(D, config.hidden, config.layers, n_out, config.activation, config.residual,
                       config.in_rank, config.out_rank)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, D) features -> (B, n_vertices, 3) vertices."""
        y = self.mlp(features, self.x_mean, self.x_scale)
        return (self.y_mean + self.y_scale * y).view(-1, self.config.n_vertices, 3)


class FeatureAutoencoder(nn.Module):
    """Features -> latent -> features, working in standardised feature space.

    The decoder's output is *standardised* features; :meth:`unnormalise`
    turns it back into lengths and angles for the integration network.
    """

    def __init__(self, config: AutoencoderConfig):
        super().__init__()
        self.config = config
        D = config.n_in
        self.register_buffer("x_mean", torch.zeros(D))
        self.register_buffer("x_scale", torch.ones(D))
        self.encoder = MLP(D, config.hidden, config.layers, config.latent, config.activation)
        self.decoder = MLP(config.latent, config.hidden, config.layers, D, config.activation)
        if config.linear:  # buffers: fixed at PCA, not trained
            self.register_buffer("basis", torch.zeros(D, config.latent))
            self.register_buffer("mlp_scale", torch.ones(()))

    def start_at_pca(self, basis: torch.Tensor, residual: float) -> None:
        """Make the untrained model PCA: the linear paths on ``basis``, the MLPs' outputs zero.

        Parameters
        ----------
        basis : (D, k) tensor
            Orthonormal principal directions of the standardised training
            features, k <= latent (latent dimensions past k have no linear part).
        residual : float
            RMS over the training features of what the k directions leave:
            the MLPs' output unit.
        """
        if not self.config.linear:
            raise ValueError("start_at_pca needs a model with linear paths")
        k = basis.shape[1]
        with torch.no_grad():
            self.basis.zero_()
            self.basis[:, :k] = basis
            # a floor: where PCA is exact (latent >= features) the MLPs still get a usable unit
            self.mlp_scale.fill_(max(float(residual), 1e-4))
            for mlp in (self.encoder, self.decoder):
                last = mlp.out[-1] if isinstance(mlp.out, nn.Sequential) else mlp.out
                last.weight.zero_()
                last.bias.zero_()

    def normalise(self, features: torch.Tensor) -> torch.Tensor:
        return (features - self.x_mean) / self.x_scale

    def unnormalise(self, z: torch.Tensor) -> torch.Tensor:
        return self.x_mean + self.x_scale * z

    def encode(self, features: torch.Tensor) -> torch.Tensor:
        """(B, D) raw features -> (B, latent)."""
        z = self.encoder(features, self.x_mean, self.x_scale)
        return self.normalise(features) @ self.basis + self.mlp_scale * z if self.config.linear else z

    def decode(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, latent) -> (B, D) standardised features."""
        s = self.decoder(latent)
        return latent @ self.basis.T + self.mlp_scale * s if self.config.linear else s

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, D) raw features -> (B, D) standardised reconstruction."""
        return self.decode(self.encode(features))
