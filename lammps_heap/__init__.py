"""lammps-heap: granular heap flows with LAMMPS's GRANULAR package.

Reproduces Camenen & Richard, "Characteristic lengths in granular piles exhibiting steady
surface flows": a vertical monolayer of polydisperse frictional spheres between two
frictional sidewalls, on a frozen bumpy bed, tilted by theta. Units: lengths in d, masses
in m, times in sqrt(d/g).
"""

from __future__ import annotations

from lammps_heap._mpi import preload_mpi

__version__ = "0.1.0"

# Importing the package makes ``import lammps; lammps.lammps()`` work in this process.
preload_mpi()

__all__ = ["__version__"]
