"""Model files: a dict of tensors and plain values, nothing pickled with code.

A model file (``INT.pt``, ``AE.pt``) holds

* ``format`` ('shapemesh-model'), ``version``, ``kind`` ('integrator' or
  'autoencoder');
* ``config``: the network's config dataclass as a dict;
* ``state_dict``: the weights and the normalisation buffers (CPU tensors);
* ``layout`` {'pairs', 'hinges'}, ``faces`` (F, 4), ``size`` (grid size: n, [M, N], or 0; :meth:`shapemesh.mesh.grid.GridSize.from_file`)
  and ``align`` (the canonical frame): what the model's inputs and outputs
  mean, so data of another layout can be refused;
* ``training``: plain values describing the run (recipe, epochs, losses, time);
* anything else a kind needs (e.g. an autoencoder's integration network), as
  tensors and plain values.

Every read goes through ``torch.load(weights_only=True)``, which refuses a file
that would run code when unpickled.
"""

from __future__ import annotations

import dataclasses
import io
import math
import pickle
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from shapemesh.errors import ShapemeshError, mention
from shapemesh.fileio import atomic_path, existing_file
from shapemesh.geometry.features import FeatureLayout
from shapemesh.mesh.grid import GridSize
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder, IntegrationNet, IntegratorConfig

MODEL_FORMAT = "shapemesh-model"
MODEL_VERSION = 1
CHECKPOINT_FORMAT = "shapemesh-checkpoint"
KINDS = {"integrator": (IntegratorConfig, IntegrationNet), "autoencoder": (AutoencoderConfig, FeatureAutoencoder)}
_REQUIRED = ("format", "version", "kind", "config", "state_dict", "layout", "faces", "size", "align")
# What each kind needs besides: the training data's mean edge length (to bring a user's mesh to the model's
# scale) and, for an autoencoder, its integration network (a whole model file's dict).
_REQUIRED_BY_KIND = {"integrator": ("mean_length",), "autoencoder": ("mean_length", "integrator")}
# No network of this project comes near these; a file declaring more is damaged or hostile, and is refused
# before anything of that size is allocated.
MAX_CONFIG_VALUE = 1_000_000
MAX_PARAMETERS = 500_000_000


@dataclass
class LoadedModel:
    """A model file, read back.

    Attributes
    ----------
    kind : str
        'integrator' or 'autoencoder'.
    module : torch.nn.Module
        In eval mode, on the device asked for.
    config : IntegratorConfig or AutoencoderConfig
    layout : FeatureLayout
        The layout of the features the model was trained on.
    faces : (F, 4) int64 array
        Mesh connectivity of the training data.
    size : GridSize or None
        Grid size of the training data (None: meshes that are no grid).
    align : str
        Canonical frame of the training data ('grid' or 'pca').
    training : dict
        How it was trained (plain values).
    extra : dict
        Further entries of the file.
    path : Path
    """

    kind: str
    module: nn.Module
    config: object
    layout: FeatureLayout
    faces: np.ndarray
    size: GridSize | None
    align: str
    training: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def device(self) -> torch.device:
        return next(self.module.parameters()).device

    @property
    def mean_length(self) -> float:
        """The training data's mean length feature: the scale a user's mesh is brought to (checked positive
        on loading)."""
        return float(self.extra["mean_length"])

    def describe(self) -> str:
        """e.g. '8x8 grids (974 features)'."""
        return f"{GridSize.label_of(self.size)} grids ({self.layout.dim} features)"


def plain(obj):
    """``obj`` with numpy arrays as tensors, dataclasses and layouts as dicts, paths as strings.

    What comes out is what ``torch.load(weights_only=True)`` accepts.
    """
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, FeatureLayout):
        return {"pairs": plain(obj.pairs), "hinges": plain(obj.hinges)}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return plain(dataclasses.asdict(obj))
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dict):
        # Keys stay as they are: an optimiser's state is keyed by parameter number.
        return {k if isinstance(k, (int, str)) else str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v) for v in obj)
    if obj is None:
        return obj
    for t in (bool, int, float, str):  # exact types: a subclass (e.g. torch.__version__) would be pickled as such
        if isinstance(obj, t):
            return t(obj)
    raise TypeError(f"cannot store a {type(obj).__name__} in a model file")


def save_plain(path, obj: dict) -> Path:
    """``torch.save`` a dict of tensors and plain values, atomically."""
    path = Path(path)
    buf = io.BytesIO()
    torch.save(plain(obj), buf)
    with atomic_path(path) as tmp:
        # Python's own write: a full disk is an OSError with its errno (torch's writer says only "failed")
        tmp.write_bytes(buf.getbuffer())
    return path


def load_plain(path, what: str = "model file") -> dict:
    """``torch.load(weights_only=True)`` onto the CPU, with clear errors.

    Raises
    ------
    ShapemeshError
        Missing file, not a torch file (or damaged), a pickle that carries
        code or objects, or anything but a dict.
    """
    path = existing_file(path, what)
    with open(path, "rb") as f:
        head = f.read(4)
    # torch.save writes a zip archive; older torch and plain pickle.dump write a pickle (first byte 0x80).
    pickled = head.startswith(b"PK\x03\x04") or head[:1] == b"\x80"
    try:
        with warnings.catch_warnings():
            # torch warns about some refused pickles before refusing them; the error below says it in one line
            warnings.simplefilter("ignore")
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if pickled and "weights" in str(e).lower():
            raise ShapemeshError(f"{path} is refused: it holds pickled code or objects, not only tensors and "
                                 "plain values, and loading it could run that code (shapemesh never writes such "
                                 "files)") from None
        raise ShapemeshError(f"{path} is not a {what} (not a torch file, or damaged)") from None
    except (RuntimeError, EOFError, OSError, ValueError, KeyError, IndexError, UnicodeDecodeError):
        # OSError too: torch reports a truncated archive as EINVAL; existing_file checked access already.
        raise ShapemeshError(f"{path} is not a {what} (not a torch file, or damaged)") from None
    if not isinstance(obj, dict):
        raise ShapemeshError(f"{path} is not a {what} (holds a {type(obj).__name__}, not a dict)")
    return obj


def save_model(path, kind: str, model: nn.Module, config, extra: dict) -> Path:
    """Write a model file atomically (temporary file, then rename).

    Parameters
    ----------
    path : path
    kind : {'integrator', 'autoencoder'}
    model : torch.nn.Module
        Its ``state_dict`` is stored (moved to the CPU).
    config : IntegratorConfig or AutoencoderConfig
    extra : dict
        Must hold ``layout`` (FeatureLayout), ``faces`` ((F, 4) array), ``size``
        (GridSize, or an int or a pair; None or 0: no grid), ``align`` (str) and ``mean_length`` (float, the training data's
        mean edge length), an autoencoder's also ``integrator`` (its
        integration network's model-file dict); ``training`` (dict) and any
        further entries are stored as given (tensors, arrays and plain values).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}")
    missing = [k for k in ("layout", "faces", "size", "align", *_REQUIRED_BY_KIND[kind]) if k not in extra]
    if missing:
        raise ValueError(f"save_model needs extra[{', '.join(map(repr, missing))}]")
    body = dict(extra)
    body.setdefault("training", {})
    body.update(format=MODEL_FORMAT, version=MODEL_VERSION, kind=kind, config=dataclasses.asdict(config),
                state_dict={k: v.detach().cpu() for k, v in model.state_dict().items()})
    body["faces"] = np.asarray(body["faces"], dtype=np.int64)
    body["size"] = GridSize.file_form(GridSize.optional(body["size"]))  # plain values: weights_only loads it
    return save_plain(path, body)


def load_model(path, device="cpu", kind: str | None = None) -> LoadedModel:
    """Read a model file written by :func:`save_model`.

    Parameters
    ----------
    path : path
    device : str or torch.device
        Where the module goes.
    kind : {'integrator', 'autoencoder'}, optional
        Refuse a model of another kind.

    Returns
    -------
    LoadedModel
        The module in eval mode.

    Raises
    ------
    ShapemeshError
        Missing file, not a torch file, a pickle carrying code, not a
        shapemesh model (missing keys), another version, the wrong kind, or
        parts that do not hang together (see :func:`model_from_dict`).
    """
    path = Path(path)
    d = load_plain(path, "model file")
    if kind is not None and d.get("kind", kind) != kind and d.get("format") == MODEL_FORMAT:
        raise ShapemeshError(f"{path} is an {d['kind']} model; this needs an {kind} model")
    return model_from_dict(d, path, device)


def model_from_dict(d: dict, path, device="cpu") -> LoadedModel:
    """A model from the dict of a model file (e.g. one embedded in another file).

    Raises
    ------
    ShapemeshError
        Not a shapemesh model (missing keys), another version, a damaged one:
        a config beyond the limits or not fitting the weights' shapes
        (checked before the network is built), weights that are not finite,
        faces, layout and grid size that do not fit, an embedded integrator
        of other grids.
    """
    path = Path(path)
    if d.get("format") != MODEL_FORMAT:
        raise ShapemeshError(f"{path} is not a shapemesh model file"
                             + (" (it looks like a training checkpoint: use the model file written at the end "
                                "of 'shapemesh train')" if d.get("format") == "shapemesh-checkpoint" else ""))
    missing = [k for k in _REQUIRED if k not in d]
    if missing:
        raise ShapemeshError(f"{path} is not a complete shapemesh model file (missing {', '.join(missing)})")
    if d["version"] != MODEL_VERSION:
        raise ShapemeshError(f"{path} is a version {d['version']} model file; this shapemesh reads version "
                             f"{MODEL_VERSION}: train it again")
    if d["kind"] not in KINDS:
        raise ShapemeshError(f"{path} holds an unknown kind of model ({d['kind']!r})")
    missing = [k for k in _REQUIRED_BY_KIND[d["kind"]] if k not in d]
    if missing:
        raise ShapemeshError(f"{path} is not a complete shapemesh {d['kind']} model file (missing "
                             f"{', '.join(missing)})")
    config_cls, module_cls = KINDS[d["kind"]]
    try:
        config = config_cls(**d["config"])
        layout = FeatureLayout(np.asarray(d["layout"]["pairs"], dtype=np.int32),
                               np.asarray(d["layout"]["hinges"], dtype=np.int32))
    except (TypeError, KeyError, RuntimeError, ValueError) as e:
        raise ShapemeshError(f"{path} is a damaged model file (its config and weights do not fit: "
                             f"{str(e).splitlines()[0]})") from None
    _check_whole(d, config, layout, path)
    try:
        module = module_cls(config)
        module.load_state_dict(d["state_dict"])
    except (TypeError, KeyError, RuntimeError, ValueError) as e:
        raise ShapemeshError(f"{path} is a damaged model file (its config and weights do not fit: "
                             f"{str(e).splitlines()[0]})") from None
    module.to(device).eval()
    known = set(_REQUIRED) | {"training"}
    return LoadedModel(kind=d["kind"], module=module, config=config, layout=layout,
                       faces=np.asarray(d["faces"], dtype=np.int64), size=GridSize.from_file(d["size"]), align=str(d["align"]),
                       training=dict(d.get("training", {})), extra={k: v for k, v in d.items() if k not in known},
                       path=path)


def _check_whole(d: dict, config, layout: FeatureLayout, path: Path) -> None:
    """Check that a model file's parts hang together, before its network is built.

    The config's sizes are checked against limits and against the weights'
    shapes on torch's meta device (which allocates nothing), so a file that
    declares a huge network is refused at once; the weights must be finite;
    the layout, faces, grid size and, for an autoencoder, the embedded
    integration network must fit one another.

    Raises
    ------
    ShapemeshError
        "X is a damaged model file (...)", saying what does not fit.
    """
    def damaged(why: str):
        return ShapemeshError(f"{path} is a damaged model file ({why})")

    for name, value in dataclasses.asdict(config).items():
        if isinstance(value, bool):
            continue
        if not isinstance(value, (int, float, str)):
            raise damaged(f"its config's {name} is a {type(value).__name__}")
        if isinstance(value, (int, float)) and not (0 <= value <= MAX_CONFIG_VALUE):
            raise damaged(f"its config's {name} = {value} is out of range (0..{MAX_CONFIG_VALUE:,})")
    _, module_cls = KINDS[d["kind"]]
    weights = d["state_dict"]
    if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
        raise damaged("its weights are not a dict of tensors")
    try:
        with torch.device("meta"):
            shapes = {k: tuple(v.shape) for k, v in module_cls(config).state_dict().items()}
    except (TypeError, RuntimeError, ValueError) as e:
        raise damaged(f"its config builds no network: {str(e).splitlines()[0]}") from None
    if sum(math.prod(s) for s in shapes.values()) > MAX_PARAMETERS:
        raise damaged(f"its config declares more than {MAX_PARAMETERS:,} weights")
    if set(shapes) != set(weights):
        odd = sorted(set(shapes) ^ set(weights))
        raise damaged(f"its config and weights do not fit: weights {', '.join(odd[:3])} missing or unexpected")
    for k, shape in shapes.items():
        if tuple(weights[k].shape) != shape:
            raise damaged(f"its config and weights do not fit: {k} is {tuple(weights[k].shape)}, the config "
                          f"makes it {shape}")
    for k, v in weights.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise damaged(f"its weights hold NaN or infinite values ({k})")
    if config.n_in != layout.dim:
        raise damaged(f"its network reads {config.n_in} features but its layout has {layout.dim}")
    faces = np.asarray(d["faces"])
    try:
        if isinstance(d["size"], bool) or not isinstance(d["size"], (int, list, tuple)):
            raise ValueError(d["size"])
        size = GridSize.from_file(d["size"])
    except ValueError:
        raise damaged(f"its grid size {d['size']!r} is not n, [M, N] or 0") from None
    nv = int(faces.max()) + 1 if faces.size else 0
    if faces.ndim != 2 or faces.shape[1] != 4 or faces.size == 0 or faces.min() < 0 or \
            (size and (len(faces) != size.n_faces or nv != size.n_vertices)):
        raise damaged(f"its faces {faces.shape} do not fit its grid size {size.label if size else 0}")
    for name, A in (("pairs", layout.pairs), ("hinges", layout.hinges)):
        if A.size and (A.min() < 0 or A.max() >= nv):
            raise damaged(f"its layout's {name} refer to vertices outside 0..{nv - 1}")
    if d["kind"] == "integrator" and config.n_vertices != nv:
        raise damaged(f"its network writes {config.n_vertices} vertices but its faces use {nv}")
    mean_length = d["mean_length"]
    if isinstance(mean_length, bool) or not isinstance(mean_length, (int, float)) or \
            not (math.isfinite(mean_length) and mean_length > 0):
        raise damaged(f"its mean_length {mean_length!r} is not a positive number")
    if d["kind"] == "autoencoder":
        inner = d["integrator"]
        if not isinstance(inner, dict):
            raise damaged("its integration network is not a model")
        try:
            net = model_from_dict(inner, path)
        except ShapemeshError as e:
            raise damaged(f"its integration network: {str(e).removeprefix(str(path) + ' ')}") from None
        if net.kind != "integrator":
            raise damaged(f"it embeds an {net.kind} where its integration network belongs")
        if not net.layout.equals(layout) or net.size != size:
            raise damaged(f"it embeds an integration network for {net.describe()}, but the autoencoder is for "
                          f"{GridSize.label_of(size)} grids ({layout.dim} features)")


def check_layout(model: LoadedModel, layout: FeatureLayout, size: GridSize | None = None, source: str = "this data"):
    """Refuse features of a layout other than the model's.

    Parameters
    ----------
    model : LoadedModel
    layout : FeatureLayout
        The data's layout.
    size : GridSize, optional
        The data's grid size, for the message (None: unknown, or no grid; an int or a pair too).
    source : str
        What the data is, for the message (e.g. a file name).

    Raises
    ------
    ShapemeshError
        "model was trained on 4x4 grids (230 features); this data has 8x8
        grids (974 features)".
    """
    if model.layout.equals(layout):
        return
    size = GridSize.optional(size)
    have = f"{size.label} grids ({layout.dim} features)" if size else f"{layout.dim} features"
    if layout.dim == model.layout.dim and (size is None or size == model.size):
        have += ", but a different feature layout (another vertex numbering or winding)"
    raise ShapemeshError(f"model was trained on {model.describe()}; {source} has {have}")


def describe_model(path) -> dict[str, str]:
    """What a model file holds, as label -> text rows (for ``shapemesh info``)."""
    m = load_model(path, "cpu")
    c, t = m.config, m.training
    rows = {"kind": m.kind, "grid": f"{GridSize.label_of(m.size)} quads (rows x columns), {len(m.faces)} faces",
            "features": f"{m.layout.dim} ({m.layout.n_lengths} lengths, {m.layout.n_angles} angles)",
            "canonical frame": m.align}
    if m.kind == "integrator":
        rows["network"] = (f"MLP {c.layers} x {c.hidden} {c.activation.upper()}"
                           + (", residual" if c.residual else "")
                           + (f", input through {c.in_rank} linear units" if c.in_rank else "")
                           + (f", output through {c.out_rank}" if c.out_rank else "")
                           + f", {c.n_in} -> {3 * c.n_vertices}")
    else:
        rows["network"] = (f"encoder and decoder {c.layers} x {c.hidden} {c.activation.upper()}, "
                           f"latent {c.latent}")
    rows["parameters"] = f"{sum(p.numel() for p in m.module.parameters()):,}"
    if t:
        fit = t.get("fit", {})
        if "recipe" in t:
            rows["recipe"] = str(t["recipe"])
        if fit:
            rows["training"] = (f"{fit.get('epochs')} epochs, batch {fit.get('batch_size')}, lr {fit.get('lr')}"
                                f" ({fit.get('schedule')}), seed {fit.get('seed')}")
        if "val_mse" in t:
            rows["validation MSE"] = (f"{t['val_mse']:.4g} (mean shape: {t.get('mean_shape_mse', float('nan')):.4g})")
        if "seconds" in t:
            rows["training time"] = f"{t['seconds']:.0f} s on {t.get('device', '?')}"
        if "data" in t:
            rows["data"] = f"{t['data']} ({t.get('n_train')} train, {t.get('n_val')} val)"
    return rows


def model_kind(path) -> tuple[str | None, str]:
    """What an existing .pt file is, for refusing to replace a file of another kind.

    Returns
    -------
    kind : 'integrator', 'autoencoder' or None
    description : str
        A noun phrase, for a message (e.g. 'an autoencoder model').
    """
    try:
        d = load_plain(path)
    except ShapemeshError:
        return None, "a file that is no shapemesh model"
    if d.get("format") == CHECKPOINT_FORMAT:
        return None, "a training checkpoint"
    if d.get("format") != MODEL_FORMAT or d.get("kind") not in KINDS:
        return None, "a torch file that is no shapemesh model"
    return d["kind"], f"an {d['kind']} model"


def read_checkpoint(path) -> dict:
    """Read a training checkpoint (``OUT.ckpt``) and check it whole.

    Returns
    -------
    dict
        ``epoch`` (int >= 0), ``model`` (finite tensors), ``optimizer``
        (``state``, ``param_groups``), ``rng`` (``torch`` and ``shuffle``
        byte tensors), ``fit``, ``run`` and ``history`` (lists, one entry
        per epoch).

    Raises
    ------
    ShapemeshError
        One line naming the file and what is wrong with it.
    """
    path = Path(path)
    d = load_plain(path, "training checkpoint")
    if d.get("format") != CHECKPOINT_FORMAT:
        raise ShapemeshError(f"{path} is not a shapemesh training checkpoint"
                             + (" (it is a model file)" if d.get("format") == MODEL_FORMAT else ""))

    def damaged(why: str):
        return ShapemeshError(f"{path} is a damaged training checkpoint ({why}): remove it, or train with "
                              f"{mention('restart')} to start over")

    missing = [k for k in ("epoch", "model", "optimizer", "rng", "fit", "run", "history") if k not in d]
    if missing:
        raise damaged(f"missing {', '.join(missing)}")
    epoch = d["epoch"]
    if isinstance(epoch, bool) or not isinstance(epoch, int) or epoch < 0:
        raise damaged(f"its epoch {epoch!r} is not a count of epochs")
    for name in ("fit", "run", "history", "rng", "optimizer", "model"):
        if not isinstance(d[name], dict):
            raise damaged(f"its {name} is a {type(d[name]).__name__}, not a dict")
    weights = d["model"]
    if not weights or not all(isinstance(v, torch.Tensor) for v in weights.values()):
        raise damaged("its model weights are not tensors")
    for k, v in weights.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise damaged(f"its weights hold NaN or infinite values ({k})")
    opt = d["optimizer"]
    if not isinstance(opt.get("state"), dict) or not isinstance(opt.get("param_groups"), list):
        raise damaged("its optimizer state is not an optimizer's")
    rng = d["rng"]
    for name in ("torch", "shuffle"):
        t = rng.get(name)
        if not isinstance(t, torch.Tensor) or t.dtype != torch.uint8 or t.ndim != 1:
            raise damaged(f"its random-number state {name!r} is not a generator's")
    hist = d["history"]
    per_epoch = {k: v for k, v in hist.items() if k not in ("best_epoch", "best_val")}  # two scalars beside
    if not all(isinstance(v, list) and len(v) == epoch for v in per_epoch.values()) or "epoch" not in hist:
        raise damaged(f"its history does not list {epoch} epochs")
    best = hist.get("best_epoch", 0)
    if isinstance(best, bool) or not isinstance(best, int) or not 0 <= best <= epoch:
        raise damaged(f"its best epoch {best!r} is not one of its {epoch} epochs")
    epochs = d["fit"].get("epochs")
    if isinstance(epochs, int) and epoch > epochs:
        raise damaged(f"it is at epoch {epoch} of a run of {epochs}")
    return d


def describe_checkpoint(path) -> dict[str, str]:
    """What a training checkpoint holds, as label -> text rows (for ``shapemesh info``)."""
    d = read_checkpoint(path)
    run, fit, hist = d["run"], d["fit"], d["history"]
    rows = {"kind": f"training checkpoint ({run.get('kind', '?')})",
            "epoch": f"{d['epoch']} of {fit.get('epochs', '?')}"}
    if hist.get("train_loss"):
        val = hist.get("val_loss", [None])[-1]
        rows["last losses"] = f"train {hist['train_loss'][-1]:.4g}" + ("" if val is None else f", validation {val:.4g}")
    if "size" in run:
        rows["grid"] = f"{GridSize.label_of(GridSize.from_file(run['size']))} quads"
    if "n_train" in run:
        rows["data"] = f"{run.get('count')} meshes ({run['n_train']} train, {run.get('n_val')} val)"
    rows["settings"] = (f"batch {fit.get('batch_size')}, lr {fit.get('lr')} ({fit.get('schedule')}), "
                        f"seed {fit.get('seed')}")
    return rows


def check_optimizer_state(optimiser: torch.optim.Optimizer) -> None:
    """Refuse restored optimiser moments whose shapes are not their parameters' (torch would fail mid-step)."""
    for group in optimiser.param_groups:
        for p in group["params"]:
            for name, v in optimiser.state.get(p, {}).items():
                if isinstance(v, torch.Tensor) and v.ndim and v.shape != p.shape:
                    raise ValueError(f"optimizer state {name} is {tuple(v.shape)} for a parameter of "
                                     f"{tuple(p.shape)}")
