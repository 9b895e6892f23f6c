"""Folder locks: an exclusive flock on the folder itself, never waited for.

A writer (a bundle's temporary folder, a bake's checkpoint) holds the lock while it works, so
another process can tell a live folder from one a dead process left (the kernel drops the lock
with its holder's descriptor, even on SIGKILL).  flock locks belong to an open file
description: a second `try_lock` is refused even within the same process.
"""

from __future__ import annotations

import fcntl
import os


def try_lock(folder: str | os.PathLike) -> int | None:
    """An open descriptor of `folder` holding its exclusive flock, or None when another holds
    it (no waiting).  Close the descriptor (`unlock`) to let go.  OSError when the folder
    cannot be opened, or is a symbolic link (never followed: a lock taken through a link
    would let its holder delete the folder it leads to)."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def unlock(fd: int) -> None:
    """Let go of a lock `try_lock` took (closing its descriptor)."""
    os.close(fd)
