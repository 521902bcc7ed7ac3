"""PyBullet, imported and connected without its banners.

pybullet's C code prints "pybullet build time: ..." on import and "argv[0]=" on connect straight
to the process's file descriptors, which would clutter every log and corrupt `--json` output;
both are silenced at the descriptor level.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def _silenced(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError):
            stream.flush()
    saved = []
    try:
        with open(os.devnull, "wb") as null:
            for fd in fds:
                saved.append((fd, os.dup(fd)))
                os.dup2(null.fileno(), fd)
    except OSError:  # no real descriptors (embedded interpreters): silence what we could
        pass
    try:
        yield
    finally:
        # C stdio buffers when a descriptor is a pipe: flush into /dev/null before restoring, or
        # the banner surfaces at exit.
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


with _silenced():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def connect_direct() -> BulletClient:
    """A new PyBullet physics server in DIRECT mode (no GUI), private to the caller."""
    with _silenced():
        return BulletClient(connection_mode=pybullet.DIRECT)


__all__ = ["connect_direct", "pybullet"]
