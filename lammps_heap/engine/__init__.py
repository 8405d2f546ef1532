"""The engine: LAMMPS driven through one parameter point, stage by stage.

- :mod:`~lammps_heap.engine.run`: :class:`HeapRun` (chunked stages, checkpoints, resume,
  the stop vote);
- :mod:`~lammps_heap.engine.steady`: is the flow steady yet (equilibration detection);
- :mod:`~lammps_heap.engine.reporters`: observers of a run (progress bars, run.log);
- :mod:`~lammps_heap.engine.bed`: the glued bed's coverage.

It runs in a run directory that lammps_heap.rundir prepares and closes, through LAMMPS
opened by lammps_heap.session, from the deck lammps_heap.deck renders. The way into a run
(the lock, a fresh run or a resume, MPI ranks) is :func:`lammps_heap.run_point`.
"""

from __future__ import annotations

from lammps_heap.engine.run import (
    BEFORE_RESTART_COMMANDS,
    REPLAY_COMMANDS,
    HeapRun,
    StopRequest,
    deck_commands,
)

__all__ = [
    "BEFORE_RESTART_COMMANDS",
    "REPLAY_COMMANDS",
    "HeapRun",
    "StopRequest",
    "deck_commands",
]
