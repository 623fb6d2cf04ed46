"""train integrator and train autoencoder: the networks' training, with its output and checkpoint checks."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from shapemesh.app.common import Progress, check_output
from shapemesh.app.types import Options, Result
from shapemesh.errors import ShapemeshError
from shapemesh.fileio import check_writable, refuse_replacing_unmade
from shapemesh.nn.autoencoder import train_autoencoder
from shapemesh.nn.checkpoint import read_checkpoint
from shapemesh.nn.distributed import is_main
from shapemesh.nn.integrator import train_integrator
from shapemesh.nn.train import LOSSES_HEADER, side_files


class Interrupted(ShapemeshError):
    """Ctrl-C during training: the model file is untouched, the checkpoint resumes (exit code 130)."""

    exit_code = 130

    @classmethod
    def of(cls, out: Path, signal: BaseException | None = None) -> "Interrupted":
        """Ctrl-C (exit 130), or SIGTERM/SIGHUP (the CLI's KeyboardInterrupt subclass: exit 143, as documented)."""
        terminated = signal is not None and type(signal) is not KeyboardInterrupt
        e = cls(f"{'terminated' if terminated else 'interrupted'}; {out} was not written. {side_files(out)['ckpt']} "
                "holds the last finished epoch: run the same command with --resume to continue")
        e.exit_code = 143 if terminated else 130
        return e


def check_checkpoint(out: Path, resume: bool, restart: bool) -> None:
    """Before any work: the files beside ``out`` can be written, and a run beside an earlier run's checkpoint
    continues it (``resume``) or replaces it (``restart``).

    A bare rerun would silently start over and overwrite OUT.ckpt (after a
    kill -9, the only copy of hours of training); a damaged checkpoint is
    refused here, in one line, before the data is loaded.
    """
    if resume and restart:
        raise ShapemeshError("--resume continues OUT.ckpt and --restart replaces it: give one of them")
    for side in side_files(out).values():  # written after the first epoch: checked now
        check_writable(side)
    for key in ("csv", "png"):  # side files: never the user's own m.losses.csv or .png
        refuse_replacing_unmade(side_files(out)[key], "train", "choose another -o", csv_header=LOSSES_HEADER)
    ckpt = side_files(out)["ckpt"]
    if restart or not (ckpt.exists() or ckpt.is_symlink()):
        return
    if resume:
        read_checkpoint(ckpt)
        return
    try:
        d = read_checkpoint(ckpt)
        what = f"an earlier run's checkpoint (epoch {d['epoch']} of {d['fit'].get('epochs', '?')})"
    except ShapemeshError:
        what = "a file that is no valid checkpoint"
    raise ShapemeshError(f"{ckpt} holds {what}: run with --resume to continue it, or --restart to start over "
                         "(and replace it)")


def train_integrator_file(data, out, *, resume: bool = False, restart: bool = False,
                          progress: Progress | None = None, **fit) -> dict:
    """Train the integration network on a featurized dataset; write ``out`` (.pt) and, beside it, the losses
    (OUT.losses.csv, OUT.losses.png) and the checkpoint OUT.ckpt.

    Parameters
    ----------
    data : path
        A featurized dataset (.h5).
    out : path
        The model file (.pt).
    resume, restart : bool
        Continue OUT.ckpt, or replace it (one of them is needed when it exists).
    progress : Progress, optional
        Told of the epochs (:func:`shapemesh.nn.train.fit`'s ``progress``).
    **fit
        :func:`shapemesh.nn.train.train_integrator`'s settings (epochs, batch_size, lr, recipe, seed, device).

    Returns
    -------
    dict
        The training summary (``val_mse``, ``ratio``, ``mean_shape_mse``, ``epochs``, ``seconds``, ...).

    Raises
    ------
    Interrupted
        On Ctrl-C (the checkpoint resumes).
    """
    out = Path(out)
    check_output(out, data, force_suffix=(".pt",), makes="integrator")
    check_checkpoint(out, resume, restart)
    try:
        return train_integrator(data, out, resume=resume, progress=progress, plot=_plot_losses, **fit)
    except KeyboardInterrupt as e:
        raise Interrupted.of(out, e) from None


def train_autoencoder_file(data, integrator, out, *, resume: bool = False, restart: bool = False,
                           progress: Progress | None = None, **fit) -> dict:
    """Train the feature autoencoder over a frozen integration network (``integrator``, .pt); write ``out``
    and, beside it, the losses and the checkpoint.

    Parameters
    ----------
    data : path
        A featurized dataset (.h5).
    integrator : path
        A trained integration network for the same grids (embedded in the output, frozen).
    out : path
        The model file (.pt).
    resume, restart, progress
        As :func:`train_integrator_file`'s.
    **fit
        :func:`shapemesh.nn.autoencoder.train_autoencoder`'s settings (recipe, epochs, batch_size, lr,
        latent, schedule, seed, device).

    Returns
    -------
    dict
        The training summary (``val_feature_mse``, ``best_epoch``, ``val_shape_error``, ...).
    """
    out = Path(out)
    check_output(out, data, integrator, force_suffix=(".pt",), makes="autoencoder")
    check_checkpoint(out, resume, restart)
    try:
        return train_autoencoder(data, integrator, out, resume=resume, progress=progress, plot=_plot_losses,
                                 **fit)
    except KeyboardInterrupt as e:
        raise Interrupted.of(out, e) from None


@dataclass(frozen=True)
class TrainIntegratorOptions(Options):
    """train integrator's options.

    Attributes
    ----------
    data : Path
        A featurized dataset (.h5).
    out : Path
        The model file (.pt); OUT.losses.csv, OUT.losses.png and the checkpoint OUT.ckpt go beside it.
    epochs, batch_size : int
        The thesis's 500 and 800 by default.
    lr : float, optional
        Adam's learning rate [default: 1e-3 (thesis); the peak 3e-3 for the improved recipe].
    recipe : {'improved', 'thesis'}
    seed : int
        Seeds the weights and the shuffling (a CPU run repeats exactly).
    device : {'auto', 'cpu', 'cuda'}
    resume, restart : bool
        Continue OUT.ckpt, or replace it (one of them is needed when it exists).

    The ranges (epochs at least 1, ...) are checked by the training itself (FitConfig.check), once.
    """

    data: Path
    out: Path
    epochs: int = 500
    batch_size: int = 800
    lr: float | None = None
    recipe: str = "improved"
    seed: int = 0
    device: str = "auto"
    resume: bool = False
    restart: bool = False


@dataclass
class TrainedIntegrator(Result):
    """What :func:`fit_integrator` wrote: the model ``out``, its side ``files`` (csv, png, ckpt) and the training's
    ``stats`` (``val_mse``, ``ratio``, ``mean_shape_mse``, ``epochs``, ``seconds``, ...); ``main``: False on the
    other ranks of a torchrun, which print nothing (rank 0 speaks for all)."""

    out: Path
    stats: dict
    files: dict
    main: bool = True

    def summary(self) -> str:
        s, files = self.stats, self.files
        return (f"wrote {self.out}: validation MSE {s['val_mse']:.3g} in the canonical frame "
                f"({100 * s['ratio']:.2f}% of the mean shape's {s['mean_shape_mse']:.3g}), "
                f"{s['epochs']} epochs in {s['seconds']:.0f} s; losses in {files['csv']} and {files['png']}")


def fit_integrator(options: TrainIntegratorOptions, progress: Progress | None = None) -> TrainedIntegrator:
    """Train the integration network (train integrator): :func:`train_integrator_file` of ``options``."""
    o = options.check()
    stats = train_integrator_file(o.data, o.out, resume=o.resume, restart=o.restart, progress=progress,
                                  epochs=o.epochs, batch_size=o.batch_size, lr=o.lr, recipe=o.recipe, seed=o.seed,
                                  device=o.device)
    return TrainedIntegrator(out=Path(o.out), stats=stats, files=side_files(o.out), main=is_main())


@dataclass(frozen=True)
class TrainAutoencoderOptions(Options):
    """train autoencoder's options.

    Attributes
    ----------
    data : Path
        A featurized dataset (.h5).
    integrator : Path
        A trained integration network for the same grids (.pt); embedded in the output, frozen.
    out : Path
        The model file (.pt); losses CSV, PNG and checkpoint beside it.
    recipe : {'improved', 'thesis'}
    epochs, batch_size, lr, latent : optional
        The recipe's by default.
    schedule : {'constant', 'cosine'}, optional
        The recipe's by default.
    seed : int
    device : {'auto', 'cpu', 'cuda'}
    resume, restart : bool
        As :class:`TrainIntegratorOptions`'.
    """

    data: Path
    integrator: Path
    out: Path
    recipe: str = "improved"
    epochs: int | None = None
    batch_size: int | None = None
    lr: float | None = None
    latent: int | None = None
    schedule: str | None = None
    seed: int = 0
    device: str = "auto"
    resume: bool = False
    restart: bool = False


@dataclass
class TrainedAutoencoder(Result):
    """What :func:`fit_autoencoder` wrote, as :class:`TrainedIntegrator` (``stats``: ``val_feature_mse``,
    ``best_epoch``, ``val_shape_error``, ...), and the ``recipe`` (improved keeps its best epoch)."""

    out: Path
    stats: dict
    files: dict
    recipe: str = "improved"
    main: bool = True

    def summary(self) -> str:
        s, files = self.stats, self.files
        return (f"wrote {self.out}: validation feature MSE {s['val_feature_mse']:.3g} (standardised, epoch "
                f"{s['best_epoch']}{' kept' if self.recipe == 'improved' else ''}), shape error of a reconstruction "
                f"through the network {100 * s.get('val_shape_error', float('nan')):.2f}% of the diagonal, "
                f"{s['epochs']} epochs in {s['seconds']:.0f} s; losses in {files['csv']} and {files['png']}")


def fit_autoencoder(options: TrainAutoencoderOptions, progress: Progress | None = None) -> TrainedAutoencoder:
    """Train the feature autoencoder (train autoencoder): :func:`train_autoencoder_file` of ``options``."""
    o = options.check()
    stats = train_autoencoder_file(o.data, o.integrator, o.out, resume=o.resume, restart=o.restart,
                                   progress=progress, recipe=o.recipe, epochs=o.epochs, batch_size=o.batch_size,
                                   lr=o.lr, latent=o.latent, schedule=o.schedule, seed=o.seed, device=o.device)
    return TrainedAutoencoder(out=Path(o.out), stats=stats, files=side_files(o.out), recipe=o.recipe,
                              main=is_main())


def _plot_losses(curves: dict, path, title: str = "") -> None:
    """OUT.losses.png, drawn by the app, not by training: nn/ imports no matplotlib."""
    from shapemesh.render import plot_losses  # matplotlib: only to draw (0.3 s of start-up otherwise)

    plot_losses(curves, path, title=title)

