"""Child processes that never outlive the call that started them.

`child(command, **popen)` is subprocess.Popen for a `with` block: whatever way the block is
left (done, a timeout, Ctrl-C, SIGTERM raised as an exception by the CLI), a child still running
is killed and reaped.  A parent killed outright (SIGKILL) runs no clean-up; a child that must
die then too asks the kernel itself (baker.uvs.xatlas_worker's PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import contextlib
import subprocess
from typing import Iterator


@contextlib.contextmanager
def child(command: list[str], **popen) -> Iterator[subprocess.Popen]:
    """subprocess.Popen(command, **popen), killed (SIGKILL) and waited for if it is still
    running when the block is left."""
    proc = subprocess.Popen(command, **popen)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
