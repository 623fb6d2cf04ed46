"""Safe file handling shared by every writer: temporary file, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from shapemesh.errors import ShapemeshError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception (Ctrl-C included) the temporary file is removed and an
    existing ``path`` is left as it was, so no command leaves a half-written
    output or destroys a previous one.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ShapemeshError(f"cannot write {path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def existing_file(path: str | os.PathLike, what: str = "file") -> Path:
    """``path`` as a Path, or a clear error if it is missing or unreadable."""
    p = Path(path)
    if not p.exists():
        raise ShapemeshError(f"{what} not found: {p}")
    if p.is_dir():
        raise ShapemeshError(f"{what} is a folder, not a file: {p}")
    if not os.access(p, os.R_OK):
        raise ShapemeshError(f"{what} is not readable: {p}")
    return p
