"""``constrain --watch``: solve again whenever an input file changes on disk (Rhino saving, a Grasshopper writer).

Files are polled (modification time and size: no file-system events, so it works on network drives and
in containers alike). A change counts once the files have stayed the same for ``settle`` seconds, so a
file written in several pieces is solved once, when it is whole. A solve that fails (a half-saved or
broken file) says why in one line and the watch goes on; the output is replaced atomically only by a
solve that succeeds.
"""

from __future__ import annotations

import os
import time
from typing import Callable

from shapemesh.errors import ShapemeshError

POLL = 0.2
SETTLE = 0.4


def signature(paths) -> tuple:
    """What a change is: each file's (modification time in ns, size), or None while it is missing."""
    out = []
    for p in paths:
        try:
            st = os.stat(p)
            out.append((st.st_mtime_ns, st.st_size))
        except OSError:
            out.append(None)
    return tuple(out)


def watch(paths, solve_once: Callable[[], str], say: Callable[[str], None], *, poll: float = POLL,
          settle: float = SETTLE, sleep: Callable[[float], None] = time.sleep, solves: int | None = None) -> int:
    """Call ``solve_once`` now and after every settled change of ``paths``; ``say`` its line (or the error's).

    Parameters
    ----------
    paths : list of path
        The files to watch (the mesh, the constraints file).
    solve_once : callable() -> str
        One solve; returns the line to print. A :class:`ShapemeshError` it raises is printed as
        ``error: ...`` and the watch goes on.
    poll, settle : float
        Seconds between looks; seconds a change must hold still before it is solved.
    solves : int, optional
        Stop after this many solves (tests); default: until interrupted.

    Returns
    -------
    int
        The number of solves.
    """
    if not (poll > 0 and settle >= 0):
        raise ShapemeshError(f"poll must be > 0 and settle >= 0 (got {poll}, {settle})")
    count = 0

    def once():
        nonlocal count
        count += 1
        try:
            say(solve_once())
        except ShapemeshError as e:
            say(f"error: {e.spelled()} (watching on)")

    seen = signature(paths)
    once()
    while solves is None or count < solves:
        sleep(poll)
        now = signature(paths)
        if now == seen:
            continue
        still = time.monotonic()
        while True:  # wait for the writer to finish: the same signature for `settle` seconds
            sleep(poll)
            again = signature(paths)
            if again != now:
                now, still = again, time.monotonic()
            elif time.monotonic() - still >= settle:
                break
        seen = now
        once()
    return count
