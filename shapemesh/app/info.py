"""info: what a file holds, as rows of (name, value)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemesh.app.common import file_kind, weld_for
from shapemesh.app.tables import table_text
from shapemesh.app.types import Options, Result
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import read_obj
from shapemesh.mesh.topology import recognise_grid


@dataclass(frozen=True)
class InfoOptions(Options):
    """info's options: ``file`` (a .h5 dataset, .pt model, .ckpt training checkpoint or .obj mesh) and, for an
    OBJ, ``weld`` (merge its vertices closer than this first)."""

    file: Path
    weld: float | None = None


@dataclass
class FileInfo(Result):
    """What :func:`describe` found: ``rows`` of (name, value) about ``file``, in order (a name indented by two
    spaces is a dataset setting)."""

    file: Path
    rows: list[tuple[str, str]]

    def table(self):
        """The rows as a rich table, titled by the file."""
        from rich.table import Table

        t = Table(show_header=False, title=str(self.file), title_justify="left")
        for name, value in self.rows:
            t.add_row(name, value)
        return t

    def summary(self, console=None) -> str:
        """The table as ``console`` prints it (the CLI's stdout; without one, 80 plain columns)."""
        return table_text(self.table(), console)


def describe(options: InfoOptions) -> FileInfo:
    """What a file holds (info): :func:`info`'s rows, with the file."""
    options.check()
    return FileInfo(file=Path(options.file), rows=info(options.file, weld=options.weld))


def info(file, *, weld: float | None = None) -> list[tuple[str, str]]:
    """What ``file`` holds: a dataset's size, split, features and settings; an OBJ's grid size and which
    vertices form row 0 and column 0; a model's or checkpoint's description.

    Parameters
    ----------
    file : path
        A .h5 dataset, .pt model, .ckpt training checkpoint or .obj mesh.
    weld : float, optional
        Merge an OBJ's vertices closer than this first.

    Returns
    -------
    list of (str, str)
        The rows, in order (a name indented by two spaces is a dataset setting).
    """
    file = Path(file)
    kind = file_kind(file)
    weld_for(file, weld)
    if kind == "h5":
        return _dataset_rows(file)
    if kind == "obj":
        return _obj_rows(file, weld)
    from shapemesh.nn.checkpoint import describe_checkpoint, describe_model  # torch: only for a model file

    if kind == "ckpt":  # and how to go on, on the command line
        rows = {**describe_checkpoint(file),
                "continue": "run the same 'shapemesh train' command with --resume (or --restart to start over)"}
    else:
        rows = describe_model(file)
    return [(k, str(v)) for k, v in rows.items()]


def _dataset_rows(file: Path) -> list[tuple[str, str]]:
    from shapemesh.data.store import SCHEMA_VERSION, open_dataset  # h5py: only for a dataset

    rows = []
    with open_dataset(file) as ds:
        rows.append(("kind", "shapemesh dataset (schema version %d)" % SCHEMA_VERSION))
        rows.append(("meshes", str(ds.count)))
        rows.append(("grid", f"{ds.size.label} quads (rows x columns)" if ds.size else "not a grid"))
        rows.append(("vertices / faces", f"{ds.n_vertices} / {len(ds.faces)}"))
        rows.append(("split", ", ".join(f"{k} {len(ds.h5['split'][k])}" for k in ds.h5.get("split", {}))))
        if ds.has_features:
            L = ds.layout()
            rows.append(("features", f"{L.dim} ({L.n_lengths} lengths, {L.n_angles} angles)"))
        else:
            rows.append(("features", "none (run shapemesh featurize)"))
        for k, v in ds.settings.items():
            rows.append((f"  {k}", str(v)))
        extra = sorted(set(ds.h5.keys()) - {"vertices", "faces", "split", "features", "layout"})
        if extra:
            rows.append(("also", ", ".join(extra)))
    return rows


def _obj_rows(file: Path, weld: float | None) -> list[tuple[str, str]]:
    mesh = read_obj(file, weld)
    sizes = np.bincount([len(f) for f in mesh.faces])
    rows = [("vertices", str(len(mesh.V))),
            ("faces", ", ".join(f"{c} with {k} vertices" for k, c in enumerate(sizes) if c))]
    lo, hi = mesh.V.min(0), mesh.V.max(0)
    rows.append(("bounding box", f"{np.array2string(lo, precision=4)} .. {np.array2string(hi, precision=4)}"))
    try:
        g = recognise_grid(mesh.quads(), len(mesh.V), mesh.V)
        rows.append(("grid", f"{g.label} quads (rows x columns)"))
        rows.append(("row 0 (input indices)", " ".join(map(str, g.row(0)))))
        rows.append(("column 0 (input indices)", " ".join(map(str, g.column(0)))))
    except ShapemeshError as e:
        rows.append(("grid", f"no: {e.spelled()}"))
    return rows
