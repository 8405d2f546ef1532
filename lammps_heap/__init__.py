"""lammps-heap: granular heap flows with LAMMPS's GRANULAR package.

Reproduces Camenen & Richard, "Characteristic lengths in granular piles exhibiting steady
surface flows": a vertical monolayer of polydisperse frictional spheres between two
frictional sidewalls, on a frozen bumpy bed, tilted by theta. Units: lengths in d, masses
in m, times in sqrt(d/g).
"""

from __future__ import annotations

import os
import sys

__version__ = "0.1.0"


def _starting_command_line() -> bool:
    """True while ``python -m lammps_heap`` or the ``lammps-heap`` script starts."""
    first = sys.argv[0] if sys.argv else ""
    return first == "-m" or os.path.basename(first) == "lammps-heap"


try:
    from lammps_heap._mpi import preload_mpi

    # Importing the package makes ``import lammps; lammps.lammps()`` work in this process.
    preload_mpi()
except KeyboardInterrupt:  # Ctrl-C while the command starts: exit as cli.main does
    if not _starting_command_line():
        raise
    print("lammps-heap: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

__all__ = ["__version__"]
