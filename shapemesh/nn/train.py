"""Training: one loop, :func:`fit`, for every network.

:func:`fit` is the whole training loop in plain sight: shuffle, batch, step,
validate, log, checkpoint. A network's trainer
(:func:`shapemesh.nn.integrator.train_integrator`,
:func:`shapemesh.nn.autoencoder.train_autoencoder`) builds its module, its
data tensors and its loss, and hands them to :func:`fit`. On the CPU a run
repeats exactly for a seed (with the same torch thread count: the order of
floating-point sums depends on it). Started by ``torchrun`` on several
processes, :func:`fit` trains with DistributedDataParallel, the same steps on
slices of each batch (:mod:`shapemesh.nn.distributed`).

Files beside the model ``OUT.pt``:

* ``OUT.losses.csv``: ``epoch,train_loss,val_loss,lr,seconds`` (seconds:
  training time so far), rewritten after every epoch;
* ``OUT.losses.png``: the loss curves (the thesis's Figure 6.1), at the end and
  every minute or so;
* ``OUT.ckpt``: model, optimiser, epoch, random-number states and the run's
  settings after every epoch, so ``resume=True`` loses at most the epoch in
  progress. It is kept after the run, so resuming a finished run just writes
  the model file again.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import torch
from torch import nn

from shapemesh.errors import ParameterError, ShapemeshError, mention
from shapemesh.fileio import atomic_path
from shapemesh.nn import distributed
from shapemesh.nn.checkpoint import CHECKPOINT_FORMAT, check_optimizer_state, read_checkpoint, save_plain
from shapemesh.nn.distributed import Group

SCHEDULES = ("constant", "cosine", "onecycle")
PLOT_EVERY_S = 60.0


# fit's progress callback (the application's Progress, shapemesh.app.common): ``progress(total, description,
# done=0)`` opens a context over ``total`` steps of which ``done`` are behind (a resumed run's epochs); it yields
# ``advance(k=1, description=None)``, k steps more and, when given, the stage's new description. Training draws
# nothing itself: whoever calls it decides how progress is shown (the CLI: a rich bar on stderr).
@contextlib.contextmanager
def _no_progress(total: int, description: str, done: int = 0):
    yield lambda k=1, description=None: None


@dataclass
class FitConfig:
    """How :func:`fit` trains.

    Attributes
    ----------
    epochs, batch_size : int
    lr : float
        Adam's (peak) learning rate.
    schedule : {'constant', 'cosine', 'onecycle'}
        'cosine': linear warm-up over ``warmup`` of the steps, then cosine
        decay to ``final_lr * lr``; 'onecycle': the same shape with a longer
        warm-up (the warm-up fraction is its only difference).
    warmup : float
        Fraction of all steps spent warming up (cosine/onecycle).
    final_lr : float
        Last learning rate as a fraction of ``lr`` (cosine/onecycle).
    weight_decay : float
        Decoupled weight decay (AdamW); 0 is plain Adam.
    clip : float
        Clip the gradient's norm to this before each step (0: never). One
        bad batch then cannot throw the weights far (the thesis's
        autoencoders spike without it).
    keep_best : bool
        End with the weights of the epoch of lowest validation loss, not the
        last epoch's.
    seed : int
        Seeds the shuffling (and, through the caller, the initial weights).
    """

    epochs: int = 500
    batch_size: int = 800
    lr: float = 1e-3
    schedule: str = "constant"
    warmup: float = 0.0
    final_lr: float = 0.0
    weight_decay: float = 0.0
    clip: float = 0.0
    keep_best: bool = False
    seed: int = 0

    def check(self) -> "FitConfig":
        if self.epochs < 1:
            raise ParameterError("epochs", f"must be at least 1 (got {self.epochs})")
        if self.batch_size < 1:
            raise ParameterError("batch_size", f"must be at least 1 (got {self.batch_size})")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ParameterError("lr", f"must be a positive number (got {self.lr})")
        if self.schedule not in SCHEDULES:
            raise ParameterError("schedule", f"must be one of {', '.join(SCHEDULES)} (got {self.schedule!r})")
        if not 0 <= self.warmup < 1 or not 0 <= self.final_lr <= 1 or self.weight_decay < 0 or self.clip < 0:
            raise ShapemeshError("warmup must lie in [0, 1), final_lr in [0, 1], weight_decay and clip >= 0")
        return self


def learning_rate(cfg: FitConfig, step: int, total_steps: int) -> float:
    """The learning rate at optimiser step ``step`` of ``total_steps``.

    A pure function of the step, so resuming needs no scheduler state.
    """
    if cfg.schedule == "constant":
        return cfg.lr
    warm = max(1, round(cfg.warmup * total_steps))
    if step < warm:
        return cfg.lr * (step + 1) / warm
    t = (step - warm) / max(1, total_steps - warm)
    return cfg.lr * (cfg.final_lr + (1 - cfg.final_lr) * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


@dataclass
class History:
    """Per-epoch record of a run (the CSV's columns)."""

    epoch: list = field(default_factory=list)
    train_loss: list = field(default_factory=list)
    val_loss: list = field(default_factory=list)
    lr: list = field(default_factory=list)
    seconds: list = field(default_factory=list)
    # the epoch of lowest validation loss so far and that loss (0 and None before any)
    best_epoch: int = 0
    best_val: float | None = None

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(LOSSES_HEADER.split(","))
        for row in zip(self.epoch, self.train_loss, self.val_loss, self.lr, self.seconds):
            w.writerow([row[0], f"{row[1]:.9g}", "" if row[2] is None else f"{row[2]:.9g}",
                        f"{row[3]:.6g}", f"{row[4]:.3f}"])
        return buf.getvalue()


# The first line of OUT.losses.csv (also how a later run knows the file for its own: fileio.made_by).
LOSSES_HEADER = "epoch,train_loss,val_loss,lr,seconds"


def side_files(out) -> dict[str, Path]:
    """The paths :func:`fit` writes beside the model file ``out``."""
    out = Path(out)
    return {"csv": out.with_suffix(".losses.csv"), "png": out.with_suffix(".losses.png"),
            "ckpt": out.with_suffix(".ckpt")}


def _mean_loss(model, loss_fn, tensors, batch_size: int) -> float | None:
    n = len(tensors[0])
    if n == 0:
        return None
    total = 0.0
    with torch.no_grad():
        for i in range(0, n, batch_size):
            batch = [t[i:i + batch_size] for t in tensors]
            total += float(loss_fn(model, *batch)) * len(batch[0])
    return total / n


def _group_mean_loss(group: Group, model, loss_fn, tensors, batch_size: int) -> float | None:
    """:func:`_mean_loss` over all ranks: each takes its slice of the rows, the sums are added."""
    part = group.shard(len(tensors[0]))
    mean = _mean_loss(model, loss_fn, [t[part] for t in tensors], batch_size)
    n = part.stop - part.start
    total, count = group.sum(0.0 if mean is None else mean * n, n)
    return total / count if count else None


def _write_text(path: Path, text: str):
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def _plot(history: History, path: Path, title: str, plot: Callable | None):
    """The loss curves' picture, by ``plot`` (training itself draws nothing: it imports no matplotlib)."""
    if plot is None:
        return
    val = [math.nan if v is None else v for v in history.val_loss]
    plot({"epoch": history.epoch, "train_loss": history.train_loss, "val_loss": val}, path, title=title)


def _restore(ckpt_path: Path, run: dict, cfg: FitConfig, model, optimiser,
             shuffle: torch.Generator) -> tuple[int, History, dict | None]:
    ckpt = read_checkpoint(ckpt_path)
    saved_cfg = asdict(FitConfig()) | dict(ckpt["fit"])  # fields added since it was written have their defaults
    now_cfg = asdict(cfg)
    if cfg.schedule == "constant":  # only then may a finished run be extended
        saved_cfg.pop("epochs"), now_cfg.pop("epochs")
    differ = [k for k in sorted(set(saved_cfg) | set(now_cfg)) if saved_cfg.get(k) != now_cfg.get(k)]
    # "data" (the dataset's fingerprint) where the checkpoint has it: one from before it was recorded resumes.
    differ += [k for k in sorted(set(ckpt["run"]) | set(run)) if ckpt["run"].get(k) != run.get(k)
               and (k != "data" or k in ckpt["run"])]
    if "data" in differ:
        raise ShapemeshError(f"{ckpt_path} belongs to a run on another dataset (its meshes or features differ from "
                             f"these): train without {mention('resume')} to start over on this one, or give the run's "
                             "dataset")
    if differ:
        raise ShapemeshError(f"{ckpt_path} belongs to a run with other settings ({', '.join(differ)} differ); "
                             f"train without {mention('resume')} to start over, or give the same settings")
    if ckpt["epoch"] > cfg.epochs:
        raise ShapemeshError(f"{ckpt_path} is at epoch {ckpt['epoch']}, past {mention('epochs')} {cfg.epochs}")
    try:
        model.load_state_dict(ckpt["model"])
        optimiser.load_state_dict(ckpt["optimizer"])
        check_optimizer_state(optimiser)
        torch.set_rng_state(ckpt["rng"]["torch"])
        shuffle.set_state(ckpt["rng"]["shuffle"])
        if "cuda" in ckpt["rng"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(list(ckpt["rng"]["cuda"]))
        best = ckpt.get("best")
        if best is not None:  # the best epoch's weights (keep_best), checked like the model's
            if not isinstance(best, dict) or not isinstance(best.get("model"), dict):
                raise ValueError("its best epoch's weights are not a state dict")
        return int(ckpt["epoch"]), History(**ckpt["history"]), best
    except (RuntimeError, ValueError, KeyError, TypeError, IndexError) as e:
        raise ShapemeshError(f"{ckpt_path} is a damaged training checkpoint ({str(e).splitlines()[0][:200]}): "
                             f"remove it, or train with {mention('restart')} to start over") from None


def fit(model: nn.Module, loss_fn: Callable, train: tuple, val: tuple, cfg: FitConfig, *, out,
        device: torch.device, run: dict | None = None, resume: bool = False, progress: Callable | None = None,
        title: str = "", batch: Callable | None = None, on_epoch: Callable | None = None,
        plot: Callable | None = None) -> History:
    """Train ``model`` with Adam on ``loss_fn``: the one training loop.

    Parameters
    ----------
    model : torch.nn.Module
        Already on ``device``, its weights initialised (seed before building it).
    loss_fn : callable(model, *batch) -> scalar tensor
        Mean loss over the batch; the validation loss is the same function.
    train, val : tuples of tensors
        Aligned along dimension 0 (e.g. features, vertices), on ``device``.
    cfg : FitConfig
    out : path
        The model file the caller will write; the CSV, PNG and checkpoint go
        beside it (see :func:`side_files`).
    run : dict, optional
        Plain values identifying the run (network config, data); a checkpoint
        from a run with other values is refused on resume.
    resume : bool
        Continue from ``OUT.ckpt`` if it exists (else start afresh). On the
        CPU the resumed run ends with exactly the weights of an uninterrupted
        one.
    progress : callable(total, description, done=0), optional
        Told of the epochs (see ``_no_progress``): opened over ``cfg.epochs`` with the epochs a resumed run has
        behind it, advanced once per epoch with a description that carries the losses (``integrator 8x8
        improved epoch 3/200 train 1.2e-04 val 1.5e-04``); e.g. the application's Progress. Without it (or
        False) nothing is shown.
    title : str
        For the progress's description and the plot.
    batch : callable(idx) -> tuple of tensors, optional
        Builds the training batch of rows ``idx`` (a tensor of indices into
        ``train``) instead of indexing each tensor of ``train``, e.g.
        :class:`shapemesh.nn.augment.SymmetryAugment`; its random draws must
        come from torch's global generator, which the checkpoint saves.
    on_epoch : callable(epoch, history), optional
        Called after each epoch's checkpoint is written (under torchrun on
        every rank; the history is the same on all).
    plot : callable(curves, path, title=...), optional
        Draws the loss curves (``{'epoch', 'train_loss', 'val_loss'}``) to
        ``OUT.losses.png`` now and then and at the end, e.g.
        :func:`shapemesh.render.plot_losses`; without it none is drawn.

    Returns
    -------
    History

    Notes
    -----
    Started by ``torchrun`` with several processes, it trains with
    DistributedDataParallel (:mod:`shapemesh.nn.distributed`): each rank
    takes its slice of every global batch and of the validation split, and
    rank 0 alone writes the files and shows progress. The global batch, the
    steps and the schedule are a one-process run's, and so is the checkpoint.
    """
    cfg.check()
    ranks = distributed.start(device)  # None for a plain run, which never touches torch.distributed
    main = ranks is None or ranks.main
    files = side_files(out)
    run = run or {}
    n_train = len(train[0])
    if n_train == 0:
        raise ShapemeshError("the training split is empty")
    steps_per_epoch = math.ceil(n_train / cfg.batch_size)
    total_steps = cfg.epochs * steps_per_epoch
    optimiser = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay) \
        if cfg.weight_decay else torch.optim.Adam(model.parameters(), lr=cfg.lr)
    shuffle = torch.Generator().manual_seed(cfg.seed)

    start, history, best = 0, History(), None
    if resume and files["ckpt"].exists():
        start, history, best = _restore(files["ckpt"], run, cfg, model, optimiser, shuffle)
    # The loss goes through `net` (DDP averages the gradients); the weights are read and saved through `model`,
    # so the checkpoint holds no 'module.' prefix and resumes on any number of processes.
    net = ranks.wrap(model) if ranks else model
    seconds0 = history.seconds[-1] if history.seconds else 0.0
    t0, last_plot = time.perf_counter(), time.perf_counter()
    # A resumed run that had finished trains nothing: nothing to show either.
    show = progress if (progress and main and start < cfg.epochs) else _no_progress

    with show(cfg.epochs, f"{title} epoch {start}/{cfg.epochs}".strip(), done=start) as advance:
        for epoch in range(start, cfg.epochs):
            model.train()
            perm = torch.randperm(n_train, generator=shuffle).to(device)
            total = 0.0
            for b in range(steps_per_epoch):
                lr = learning_rate(cfg, epoch * steps_per_epoch + b, total_steps)
                for pg in optimiser.param_groups:
                    pg["lr"] = lr
                idx = perm[b * cfg.batch_size:(b + 1) * cfg.batch_size]
                if ranks is None:
                    loss = loss_fn(model, *(batch(idx) if batch else (t[idx] for t in train)))
                    optimiser.zero_grad(set_to_none=True)
                    loss.backward()
                else:
                    loss, n = _shard_loss(ranks, net, loss_fn, idx, train, batch)
                    optimiser.zero_grad(set_to_none=True)
                    # DDP averages the ranks' gradients: weighting each by its share of the batch makes that
                    # the gradient of the whole batch's mean loss, as in one process.
                    (loss * (ranks.size * n / len(idx))).backward()
                if cfg.clip:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip)
                optimiser.step()
                total += float(loss.detach()) * (len(idx) if ranks is None else n)
            model.eval()
            if ranks is None:
                val_loss = _mean_loss(model, loss_fn, val, max(cfg.batch_size, 4096))
            else:  # summed over the ranks: the same number on all, so they agree on the best epoch
                val_loss = _group_mean_loss(ranks, model, loss_fn, val, max(cfg.batch_size, 4096))
                total, = ranks.sum(total)

            history.epoch.append(epoch + 1)
            history.train_loss.append(total / n_train)
            history.val_loss.append(val_loss)
            history.lr.append(lr)
            history.seconds.append(seconds0 + time.perf_counter() - t0)
            # The validation loss too: the last step of an epoch can blow the weights up after the
            # training loss was summed, and a model that answers NaN must not be written.
            if not all(math.isfinite(x) for x in (history.train_loss[-1], val_loss) if x is not None):
                val = "" if val_loss is None else f", validation loss {val_loss:.3g}"
                raise ShapemeshError(f"training diverged at epoch {epoch + 1} (train loss "
                                     f"{history.train_loss[-1]:.3g}{val}); try a smaller {mention('lr')}")
            if val_loss is not None and (history.best_val is None or val_loss < history.best_val):
                history.best_epoch, history.best_val = epoch + 1, val_loss
                if cfg.keep_best:
                    best = {"epoch": epoch + 1, "model": {k: v.detach().clone() for k, v in model.state_dict().items()}}
            if main:  # the ranks' weights, optimisers and generators are the same: rank 0's stand for all
                rng = {"torch": torch.get_rng_state(), "shuffle": shuffle.get_state()}
                if device.type == "cuda":
                    rng["cuda"] = torch.cuda.get_rng_state_all()
                save_plain(files["ckpt"], {
                    "format": CHECKPOINT_FORMAT, "epoch": epoch + 1, "model": model.state_dict(),
                    "optimizer": optimiser.state_dict(), "rng": rng, "fit": asdict(cfg), "run": run,
                    "history": asdict(history)} | ({"best": best} if best else {}))
                _write_text(files["csv"], history.csv())
                if time.perf_counter() - last_plot > PLOT_EVERY_S:
                    _plot(history, files["png"], title, plot)
                    last_plot = time.perf_counter()
            advance(1, description=_epoch_text(title, epoch + 1, cfg.epochs, history))
            if on_epoch:
                on_epoch(epoch + 1, history)
    if not history.epoch:  # nothing ran and nothing was restored: cannot happen with epochs >= 1
        raise ShapemeshError("no epoch was trained")
    if main:
        _write_text(files["csv"], history.csv())
        _plot(history, files["png"], title, plot)
    if cfg.keep_best and best:
        model.load_state_dict(best["model"])
    return history


def _shard_loss(group: Group, net, loss_fn, idx: torch.Tensor, train: tuple, batch: Callable | None):
    """This rank's mean loss on its slice of the global batch ``idx``, and the slice's size.

    With ``batch`` (augmentation) every rank builds the whole global batch and
    keeps its slice: its random draws are then the same on every rank, and the
    same as one process's, so torch's global generators stay in step.
    """
    part = group.shard(len(idx))
    n = part.stop - part.start
    if n == 0:  # a global batch smaller than the group: a weight-0 row keeps this rank in DDP's step
        part = slice(0, 1)
    rows = tuple(t[part] for t in batch(idx)) if batch else tuple(t[idx[part]] for t in train)
    return loss_fn(net, *rows), n


def _epoch_text(title: str, epoch: int, epochs: int, history: History) -> str:
    """The progress's description after ``epoch``: where the run is and its last losses."""
    val = history.val_loss[-1]
    return (f"{title} epoch {epoch}/{epochs} train {history.train_loss[-1]:.3e}"
            + (f" val {val:.3e}" if val is not None else "")).strip()


__all__ = ["FitConfig", "History", "LOSSES_HEADER", "fit", "learning_rate", "side_files"]
