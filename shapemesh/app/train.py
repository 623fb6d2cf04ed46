"""train integrator and train autoencoder: the networks' training, with its output and checkpoint checks."""

from __future__ import annotations

from pathlib import Path

from shapemesh.app.common import check_output
from shapemesh.errors import ShapemeshError
from shapemesh.fileio import check_writable, refuse_replacing_unmade
from shapemesh.nn.autoencoder import train_autoencoder
from shapemesh.nn.checkpoint import read_checkpoint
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


def train_integrator_file(data, out, *, resume: bool = False, restart: bool = False, progress: bool = False,
                          **fit) -> dict:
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
    progress : bool
        Show training progress.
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


def train_autoencoder_file(data, integrator, out, *, resume: bool = False, restart: bool = False, **fit) -> dict:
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
    resume, restart : bool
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
        return train_autoencoder(data, integrator, out, resume=resume, plot=_plot_losses, **fit)
    except KeyboardInterrupt as e:
        raise Interrupted.of(out, e) from None


def _plot_losses(curves: dict, path, title: str = "") -> None:
    """OUT.losses.png, drawn by the app, not by training: nn/ imports no matplotlib."""
    from shapemesh.render import plot_losses  # matplotlib: only to draw (0.3 s of start-up otherwise)

    plot_losses(curves, path, title=title)

