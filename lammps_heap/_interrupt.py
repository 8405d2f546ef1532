"""Ctrl-C while the command line starts, and the errors it turns into.

A SIGINT raised as KeyboardInterrupt in the middle of an import does not always come out
as one. Measured on ``lammps-heap run`` with SIGINT 0.05 to 0.3 s after the start (a few
hundred starts): runpy printed a KeyboardInterrupt traceback between the package and its
``__main__``; pandas turned it into ``ImportError: Unable to import required dependency
numpy`` (exit 1, a traceback); an interrupt inside C-level import code left CPython's
"unhandled KeyboardInterrupt" flag set, so that the process died by SIGINT after main had
answered (2 in 150); importlib ignored one raised in a module lock's callback ("Exception
ignored in"), and the run went on to the end (exit 0).

So a SIGINT is only remembered while the command line starts and imports: from the
package's first lines (:func:`defer`) until the command's imports are done; then the
command calls :func:`working`, which answers a remembered SIGINT at once
(KeyboardInterrupt) and from then on raises KeyboardInterrupt as Python's own handler does,
remembering it too; :func:`lammps_heap.cli.main` answers any error that follows a
remembered SIGINT as the interruption it is: one line, exit 130.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Any

_seen = False


def _remember(signum: int, frame: object) -> None:
    global _seen
    _seen = True


def _raise(signum: int, frame: object) -> None:
    global _seen
    _seen = True
    raise KeyboardInterrupt


def _install(handler: Any) -> Any:
    """Install ``handler`` for SIGINT (main thread only); returns the previous one, or
    None where none could be installed. (No threading import: this runs in the package's
    first lines, where every millisecond of the start is one a Ctrl-C can land in.)"""
    try:
        return signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        return None


def defer() -> Any:
    """From here on a SIGINT is remembered, not raised; returns the previous handler (for
    :func:`restore`)."""
    return _install(_remember)


def working() -> None:
    """The command starts its work: a SIGINT remembered so far is answered now
    (KeyboardInterrupt); from here on one raises KeyboardInterrupt, as Python's own
    handler does, and is remembered."""
    _install(_raise)
    if _seen:
        raise KeyboardInterrupt


def restore(previous: Any) -> None:
    """Put back the handler :func:`raise_and_remember` replaced. signal.signal first runs
    the handler of a SIGINT still pending, which would raise after main has answered."""
    if previous is None:
        return
    try:
        _install(previous)
    except KeyboardInterrupt:
        _install(previous)


def seen() -> bool:
    """Whether a SIGINT has arrived in this process since it started (or :func:`forget`)."""
    return _seen


def forget() -> None:
    global _seen
    _seen = False


def starting_command_line() -> bool:
    """True while ``python -m lammps_heap`` or the ``lammps-heap`` script starts."""
    first = sys.argv[0] if sys.argv else ""
    return first == "-m" or os.path.basename(first) == "lammps-heap"


# Imported first by the package (lammps_heap/__init__.py): its first lines on the command line.
if starting_command_line():
    defer()
