"""``shapemesh train ...``: the networks' training commands (over :mod:`shapemesh.app.train`).

The app module is imported inside each command: it loads torch, which ``--help`` need not wait for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import typer

from shapemesh.cli.common import Group, command, exit_codes_help, progress_bar, result

train_app = typer.Typer(help="Train the networks: the integration network (features -> vertices) and the "
                        "autoencoder (features -> latent -> features).\n\n" + exit_codes_help(),
                        cls=Group, no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)


# Ranges (--epochs >= 1, ...) are checked by the library, not by typer's min=: its
# usage-error box would break the one-line rule every other bad option follows.
@command(train_app, "integrator")
def integrator(
    data: Path = typer.Argument(..., help="A featurized dataset (.h5)."),
    out: Path = typer.Option(..., "-o", "--out", help="Model file (.pt); OUT.losses.csv, OUT.losses.png and the "
                             "checkpoint OUT.ckpt go beside it."),
    epochs: int = typer.Option(500, "--epochs", help="Epochs (thesis: 500)."),
    batch_size: int = typer.Option(800, "--batch-size", help="Meshes per batch (thesis: 800)."),
    lr: float = typer.Option(None, "--lr",
                             help="Adam's learning rate \\[default: 1e-3 (thesis); the peak 3e-3 for --recipe improved]."),
    recipe: Literal["thesis", "improved"] = typer.Option(
        "improved", "--recipe", help="'improved': a wide, shallow MLP (4 x 192) on standardised features, "
        "predicting offsets from the mean shape, trained on the 16 symmetric images of every mesh, lr warmed up "
        "to 3e-3 then cosine-decayed; about 10x lower validation MSE. 'thesis': the thesis's network and "
        "training as described (MLP 8 x 128, raw features and coordinates, constant lr)."),
    seed: int = typer.Option(0, "--seed", help="Seeds the weights and the shuffling (a CPU run repeats exactly)."),
    device: Literal["auto", "cpu", "cuda"] = typer.Option("auto", "--device", help="Where to train."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT.ckpt (a run loses at most one epoch)."),
    restart: bool = typer.Option(False, "--restart", help="Start over when OUT.ckpt holds an earlier run (it is "
                                 "replaced); without --resume or --restart such a run is refused."),
):
    """Train the integration network (features -> vertices in the canonical frame) on a featurized dataset."""
    from shapemesh.app.train import TrainIntegratorOptions, fit_integrator

    r = fit_integrator(TrainIntegratorOptions(data=data, out=out, epochs=epochs, batch_size=batch_size, lr=lr,
                                              recipe=recipe, seed=seed, device=device, resume=resume,
                                              restart=restart), progress=progress_bar)
    if r.main:  # under torchrun, rank 0 speaks for all
        result(r.summary())


@command(train_app, "autoencoder")
def autoencoder(
    data: Path = typer.Argument(..., help="A featurized dataset (.h5)."),
    integrator_path: Path = typer.Option(..., "--integrator", help="A trained integration network for the same "
                                         "grids (.pt); embedded in the output, frozen."),
    out: Path = typer.Option(..., "-o", "--out", help="Model file (.pt); losses CSV, PNG and checkpoint beside it."),
    recipe: Literal["thesis", "improved"] = typer.Option(
        "improved", "--recipe", help="'improved': PCA (fixed linear paths on the principal components) plus 3 x 512 "
        "MLPs that learn what PCA misses, trained on the 16 symmetric images of every mesh, warm-up then cosine decay, clipped gradients, weight decay, the "
        "best validation epoch kept (150 epochs, batch 250). 'thesis': 5 x 512 MLPs, Adam at a constant 1e-3, "
        "batch 1000, 400 epochs, the last epoch kept (it spikes)."),
    epochs: int = typer.Option(None, "--epochs", help="Epochs \\[default: the recipe's: 150 improved, 400 thesis]."),
    batch_size: int = typer.Option(None, "--batch-size",
                                   help="Meshes per batch \\[default: the recipe's: 250 improved, 1000 thesis]."),
    lr: float = typer.Option(None, "--lr", help="(Peak) learning rate \\[default: 1e-3]."),
    latent: int = typer.Option(None, "--latent", help="Latent dimension \\[default: 256, the thesis's]."),
    schedule: Literal["constant", "cosine"] = typer.Option(
        None, "--schedule", help="Learning-rate schedule \\[default: the recipe's: cosine improved, constant thesis]."),
    seed: int = typer.Option(0, "--seed", help="Seeds the weights and the shuffling."),
    device: Literal["auto", "cpu", "cuda"] = typer.Option("auto", "--device", help="Where to train."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT.ckpt."),
    restart: bool = typer.Option(False, "--restart", help="Start over when OUT.ckpt holds an earlier run."),
):
    """Train the feature autoencoder (features -> latent -> features) over a frozen integration network."""
    from shapemesh.app.train import TrainAutoencoderOptions, fit_autoencoder

    r = fit_autoencoder(TrainAutoencoderOptions(data=data, integrator=integrator_path, out=out, recipe=recipe,
                                                epochs=epochs, batch_size=batch_size, lr=lr, latent=latent,
                                                schedule=schedule, seed=seed, device=device, resume=resume,
                                                restart=restart), progress=progress_bar)
    if r.main:
        result(r.summary())
