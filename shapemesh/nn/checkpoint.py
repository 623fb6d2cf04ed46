"""Model files: a dict of tensors and plain values, nothing pickled with code.

A model file (``INT.pt``, ``AE.pt``) holds

* ``format`` ('shapemesh-model'), ``version``, ``kind`` ('integrator' or
  'autoencoder');
* ``config``: the network's config dataclass as a dict;
* ``state_dict``: the weights and the normalisation buffers (CPU tensors);
* ``layout`` {'pairs', 'hinges'}, ``faces`` (F, 4), ``size`` (grid size n)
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
import pickle
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from shapemesh.errors import ShapemeshError
from shapemesh.fileio import atomic_path, existing_file
from shapemesh.geometry.features import FeatureLayout
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder, IntegrationNet, IntegratorConfig

MODEL_FORMAT = "shapemesh-model"
MODEL_VERSION = 1
KINDS = {"integrator": (IntegratorConfig, IntegrationNet), "autoencoder": (AutoencoderConfig, FeatureAutoencoder)}
_REQUIRED = ("format", "version", "kind", "config", "state_dict", "layout", "faces", "size", "align")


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
    size : int
        Grid size n of the training data.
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
    size: int
    align: str
    training: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def device(self) -> torch.device:
        return next(self.module.parameters()).device

    def describe(self) -> str:
        """e.g. '8x8 grids (974 features)'."""
        return f"{self.size}x{self.size} grids ({self.layout.dim} features)"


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
    with atomic_path(path) as tmp:
        torch.save(plain(obj), tmp)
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
        (int) and ``align`` (str); ``training`` (dict) and any further entries
        are stored as given (tensors, arrays and plain values).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}")
    missing = [k for k in ("layout", "faces", "size", "align") if k not in extra]
    if missing:
        raise ValueError(f"save_model needs extra[{', '.join(map(repr, missing))}]")
    body = dict(extra)
    body.setdefault("training", {})
    body.update(format=MODEL_FORMAT, version=MODEL_VERSION, kind=kind, config=dataclasses.asdict(config),
                state_dict={k: v.detach().cpu() for k, v in model.state_dict().items()})
    body["faces"] = np.asarray(body["faces"], dtype=np.int64)
    body["size"] = int(body["size"])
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
        shapemesh model (missing keys), another version, or the wrong kind.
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
        Not a shapemesh model (missing keys), another version, a damaged one.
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
    config_cls, module_cls = KINDS[d["kind"]]
    try:
        config = config_cls(**d["config"])
        module = module_cls(config)
        module.load_state_dict(d["state_dict"])
        layout = FeatureLayout(np.asarray(d["layout"]["pairs"], dtype=np.int32),
                               np.asarray(d["layout"]["hinges"], dtype=np.int32))
    except (TypeError, KeyError, RuntimeError, ValueError) as e:
        raise ShapemeshError(f"{path} is a damaged model file (its config and weights do not fit: "
                             f"{str(e).splitlines()[0]})") from None
    module.to(device).eval()
    known = set(_REQUIRED) | {"training"}
    return LoadedModel(kind=d["kind"], module=module, config=config, layout=layout,
                       faces=np.asarray(d["faces"], dtype=np.int64), size=int(d["size"]), align=str(d["align"]),
                       training=dict(d.get("training", {})), extra={k: v for k, v in d.items() if k not in known},
                       path=path)


def check_layout(model: LoadedModel, layout: FeatureLayout, size: int | None = None, source: str = "this data"):
    """Refuse features of a layout other than the model's.

    Parameters
    ----------
    model : LoadedModel
    layout : FeatureLayout
        The data's layout.
    size : int, optional
        The data's grid size, for the message.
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
    have = f"{size}x{size} grids ({layout.dim} features)" if size else f"{layout.dim} features"
    if layout.dim == model.layout.dim and (size is None or size == model.size):
        have += ", but a different feature layout (another vertex numbering or winding)"
    raise ShapemeshError(f"model was trained on {model.describe()}; {source} has {have}")


def describe_model(path) -> dict[str, str]:
    """What a model file holds, as label -> text rows (for ``shapemesh info``)."""
    m = load_model(path, "cpu")
    c, t = m.config, m.training
    rows = {"kind": m.kind, "grid": f"{m.size}x{m.size} quads, {len(m.faces)} faces",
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
