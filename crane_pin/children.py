"""Child processes that die with the process that started them.

A server or worker started by a command must not outlive it: on Linux the child asks the kernel
for a signal when its parent dies (``prctl(PR_SET_PDEATHSIG)``), which also covers a parent
killed with SIGKILL, where no handler of the parent can run.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM, parent: int | None = None) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux only).

    Call it in the child, first thing; ``parent`` is the pid the child expects as its parent
    (if that one already died, ``sig`` is raised at once). Returns False where the platform has
    no such call (the caller then relies on its own clean-up).
    """
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        return False
    # the parent may have died before the call: then nobody will send the signal
    if parent is not None and os.getppid() != parent:
        os.kill(os.getpid(), sig)
    return True
