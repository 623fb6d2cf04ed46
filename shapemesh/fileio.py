"""Safe file handling shared by every writer: temporary file, then rename."""

from __future__ import annotations

import contextlib
import errno as _errno
import os
import re
import shutil
import stat
import tempfile
from pathlib import Path

from shapemesh.errors import ShapemeshError

# A write that fails for want of room: the disk is full, a quota or a file-size limit is reached.
NO_ROOM = {_errno.ENOSPC, _errno.EDQUOT, _errno.EFBIG}


class WriteError(ShapemeshError):
    """An output could not be written (out of space, a failing disk): the operating system's fault, exit 1."""

    exit_code = 1


# Within one command (:func:`watched_outputs`): each output's identity when it was first checked, before the work.
_WATCHED: dict[str, object] | None = None
_UNSEEN = object()


@contextlib.contextmanager
def watched_outputs():
    """For the length of one command: an output's identity is taken when the command first checks it
    (:func:`check_writable`, before its work), not when the writing starts, so :func:`atomic_path` sees a
    replacement made at any time during the work (the CLI runs every command inside)."""
    global _WATCHED
    old, _WATCHED = _WATCHED, {}
    try:
        yield
    finally:
        _WATCHED = old


def check_writable(path: str | os.PathLike) -> Path:
    """Refuse, before any work, an output that cannot be written: no folder, a read-only one, a folder in its place.

    Raises
    ------
    ShapemeshError
        With the output's name and why.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ShapemeshError(f"cannot write {path}: folder {folder} does not exist")
    if path.is_dir():
        raise ShapemeshError(f"cannot write {path}: it is a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ShapemeshError(f"cannot write {path}: folder {folder} is not writable")
    if _WATCHED is not None:
        _WATCHED.setdefault(os.path.abspath(path), _identity(path))
    return path


class OutputChanged(WriteError):
    """The output was replaced or changed by another program while a command worked: not overwritten, exit 1."""


# The final name of each temporary file :func:`atomic_path` made, for messages that name the output.
_TARGETS: dict[str, Path] = {}
# Characters a writer may add to a temporary name (write_obj_features' '.h5').
_TMP_EXTRA = len(".h5")


def _identity(path: Path):
    """What tells whether ``path`` was replaced or written: device, inode, size and time; None if absent."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _tmp_prefix(path: Path, folder: Path) -> str:
    """``.NAME.``, NAME cut short so that the temporary name (``.NAME.XXXXXXXX.tmp`` and a writer's ``.h5``)
    fits the file system's limit wherever the output's own name does (a legal 244-byte name failed)."""
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 255
    room = max(1, limit - len(".") - len(".") - 8 - len(".tmp") - _TMP_EXTRA)
    name = os.fsencode(path.name)
    return "." + os.fsdecode(name[:room]) + "."


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception (Ctrl-C included) the temporary file is removed and an
    existing ``path`` is left as it was, so no command leaves a half-written
    output or destroys a previous one. A write that fails (out of space, say)
    becomes a :class:`WriteError` that names ``path``, not the hidden
    temporary file. If ``path`` was replaced or changed while the work ran
    (another command writing the same name, e.g. ``gen -o x.h5`` during
    ``featurize x.h5``), it is left as it is and :class:`OutputChanged` says so:
    the later rename would otherwise silently lose the other's output.
    """
    path = check_writable(path)
    folder = path.parent if str(path.parent) else Path(".")
    # As first checked in this command (watched_outputs), else now; the next write of it starts afresh.
    before = _WATCHED.pop(os.path.abspath(path), _UNSEEN) if _WATCHED is not None else _UNSEEN
    if before is _UNSEEN:
        before = _identity(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path, folder), suffix=".tmp", dir=folder)
    except OSError as e:
        raise WriteError(f"cannot write {path}: {e.strerror or e}") from None
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    _TARGETS[tmp] = path
    try:
        yield Path(tmp)
        if _identity(path) != before:
            raise OutputChanged(f"{path} was replaced or changed by another program while this command ran: "
                                "left it as it is and wrote nothing (run the command again when the other is done)")
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        why = write_failure(e, tmp)
        if why is not None:
            raise WriteError(f"cannot write {path}: {why}") from None
        raise
    finally:
        _TARGETS.pop(tmp, None)


def write_failure(e: BaseException, tmp) -> str | None:
    """Why a write failed, in words (e.g. 'no space left on device'); None if ``e`` is no write failure.

    An OSError with a room errno (h5py's and Python's writes), or one about
    the temporary file itself. h5py's messages carry the errno in their text.
    """
    if not isinstance(e, (OSError, RuntimeError)):
        return None
    code = getattr(e, "errno", None)
    if code is None:
        m = re.search(r"errno = (\d+)", str(e))
        code = int(m.group(1)) if m else None
    if code in NO_ROOM:
        return os.strerror(code).lower() + (" (the disk is full)" if code == _errno.ENOSPC else "")
    if isinstance(e, OSError) and str(tmp) in {str(getattr(e, "filename", "")), str(getattr(e, "filename2", ""))}:
        return (e.strerror or str(e)).lower()
    return None


def reserve_space(tmp, total: int, first: int | None = None) -> None:
    """Refuse a write that cannot fit, before it starts.

    ``total`` bytes must be free in ``tmp``'s folder, and the first block
    (``first`` bytes, default all of them) is allocated on ``tmp`` for real,
    so a quota or a file-size limit shows too. Where the file system cannot
    allocate ahead, only the free space is compared.

    Raises
    ------
    WriteError
    """
    tmp = Path(tmp)
    target = _TARGETS.get(str(tmp)) or _TARGETS.get(str(tmp).removesuffix(".h5"))
    if target is None:
        target = tmp.parent / re.sub(r"^\.(.*)\.[^.]+\.tmp(\.h5)?$", r"\1", tmp.name)
    free = shutil.disk_usage(tmp.parent).free
    if total > free:
        raise WriteError(f"cannot write {target}: it needs about {human_size(total)} but only {human_size(free)} "
                         f"are free in {tmp.parent}")
    first = total if first is None else min(first, total)
    if first <= 0 or not hasattr(os, "posix_fallocate"):
        return
    fd = os.open(tmp, os.O_WRONLY)
    try:
        os.posix_fallocate(fd, 0, first)
        os.ftruncate(fd, 0)
    except OSError as e:
        if e.errno in NO_ROOM:
            raise WriteError(f"cannot write {target}: {os.strerror(e.errno).lower()} (it needs about "
                             f"{human_size(total)})") from None
        # EOPNOTSUPP and the like: this file system cannot allocate ahead; the write itself will tell
    finally:
        os.close(fd)


def human_size(n: int) -> str:
    """A byte count in words: '316.0 KB', '2.4 GB'."""
    for unit in ("bytes", "KB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n} bytes"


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
    if not p.is_file():  # a FIFO would block the read forever, /dev/zero would fill the memory
        raise ShapemeshError(f"{what} is not a regular file ({_special_kind(p)}): {p}")
    if not os.access(p, os.R_OK):
        raise ShapemeshError(f"{what} is not readable: {p}")
    return p


def _special_kind(p: Path) -> str:
    """What a path that is no regular file is, in words."""
    try:
        mode = p.stat().st_mode
    except OSError:
        return "not a file"
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a file"


# How each kind of file says which command wrote it (the first bytes of it):
# OBJ: its first line, '# shapemesh COMMAND ...' (write_obj's header); JSON: a '"written_by": "shapemesh
# COMMAND"' entry first (interp.json, explore.json); PNG: a 'Software' text chunk 'shapemesh'
# (render's pictures); CSV: the header line its command writes (``csv_header``).
_HEAD_BYTES = 4096


def made_by(path: str | os.PathLike, command: str, csv_header: str | None = None) -> bool:
    """Whether the existing file ``path`` was written by ``shapemesh COMMAND`` (by the mark its kind carries).

    Parameters
    ----------
    path : path
    command : str
        E.g. 'interp', 'constrain', 'train'.
    csv_header : str, optional
        For a .csv: the header line the command writes.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(_HEAD_BYTES)
    except OSError:
        return False
    mark = f"shapemesh {command}".encode()
    suffix = p.suffix.lower()
    if suffix == ".obj":
        return head.startswith(b"# " + mark + b" ") or head.startswith(b"# " + mark + b"\n")
    if suffix == ".json":
        return head.lstrip(b"{ \n").startswith(b'"written_by": "' + mark + b'"')
    if suffix == ".png":
        return head.startswith(b"\x89PNG") and b"Software\x00shapemesh" in head
    if suffix == ".csv" and csv_header is not None:
        return head.split(b"\n", 1)[0].rstrip(b"\r") == csv_header.encode()
    return False


def refuse_replacing_unmade(path: str | os.PathLike, command: str, how: str, csv_header: str | None = None) -> Path:
    """One rule for every default-named and side file: it never replaces a file the command did not make.

    The user named neither the default name nor the side file, so a file there (a hand-edited
    ``d.constrained.obj``, the user's own ``m.losses.csv``) is the user's to keep.

    Parameters
    ----------
    path : path
    command : str
        The command writing it (its mark: :func:`made_by`).
    how : str
        What to do instead, for the message (e.g. 'give -o OUT.obj').

    Raises
    ------
    ShapemeshError
    """
    p = Path(path)
    if (p.exists() or p.is_symlink()) and not (p.is_file() and made_by(p, command, csv_header)):
        raise ShapemeshError(f"{p} exists and was not written by 'shapemesh {command}': refusing to replace a file "
                             f"you did not name ({how}, or remove it)")
    return p
