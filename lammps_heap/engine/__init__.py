"""The engine: one parameter point run through the ``lammps`` module, stage by stage.

- :mod:`~lammps_heap.engine.run`: :class:`HeapRun` (chunked stages, checkpoints, resume,
  the stop vote) and :func:`run_point`;
- :mod:`~lammps_heap.engine.steady`: is the flow steady yet (equilibration detection);
- :mod:`~lammps_heap.engine.reporters`: observers of a run (progress bars, run.log);
- :mod:`~lammps_heap.engine.bed`: the glued bed's coverage;
- :mod:`~lammps_heap.engine.children`: child processes that die with their parent (the
  ``mpiexec`` of ``--ranks N``, a sweep's point processes).

It writes a run directory (lammps_heap.rundir) through LAMMPS opened by
lammps_heap.session, from the deck lammps_heap.deck renders.
"""

from __future__ import annotations

from lammps_heap.engine.run import (
    CHECKPOINTS_KEPT,
    KNOWN_FILES,
    REPLAY_COMMANDS,
    HeapRun,
    StopRequest,
    deck_commands,
    mpi_command,
    plan_run,
    prepare_run_dir,
    run_point,
)

__all__ = [
    "CHECKPOINTS_KEPT",
    "KNOWN_FILES",
    "REPLAY_COMMANDS",
    "HeapRun",
    "StopRequest",
    "deck_commands",
    "mpi_command",
    "plan_run",
    "prepare_run_dir",
    "run_point",
]
