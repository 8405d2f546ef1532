"""Child processes that go when their parent goes (Linux ``PR_SET_PDEATHSIG``).

A sweep's point processes and the ``mpiexec`` of ``run --ranks N`` must not outlive the
process that started them: killed hard (``kill -9``, a node losing its job), that process
cannot stop them itself. The kernel can: a child that asked for a parent-death signal gets
it when the thread that started it ends, however it ends. SIGTERM makes the engine
checkpoint and stop at its next block (mpiexec forwards it to every rank).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _prctl() -> Callable[..., int] | None:
    """libc's prctl, resolved once in the parent (nothing to look up after fork)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # pragma: no cover - every Linux libc has prctl
        return None


_PRCTL = _prctl()


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen`: the child gets ``sig`` when the
    calling thread (its parent) dies; None where the platform cannot do it.

    The child also checks that its parent is still the one that forked it: a parent that
    died between fork and prctl would never send the signal.
    """
    prctl = _PRCTL
    if prctl is None:
        return None
    parent = os.getpid()
    number = int(sig)

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, number, 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), number)

    return preexec
