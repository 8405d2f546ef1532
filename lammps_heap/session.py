"""One way to open LAMMPS, read values out of it, and turn its failures into the
package's errors: used by the engine (heap runs) and the cross-check (contact scenes).

LAMMPS runs in-process through the ``lammps`` module of the PyPI wheel (importing
lammps_heap makes its MPI library loadable: lammps_heap._mpi). Values are read with the
module's own accessors: :meth:`Lammps.thermo` is ``last_thermo()`` (the thermo line as a
dict, so that a series added to a deck's ``thermo_style`` reaches the engine with no other
edit), :meth:`Lammps.scalar` is ``extract_compute`` with ``lammps.constants`` styles,
:meth:`Lammps.variable` ``extract_variable``. A LAMMPS error raises a bare ``Exception``
carrying its ``ERROR`` line; :func:`lammps_error` finds that line (or the log's, read with
``lammps.formats.LogFile``) and :func:`translated` turns the exception into a
:class:`~lammps_heap.errors.RunError`.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from lammps_heap.errors import LammpsHeapError, RunError
from lammps_heap.outputs import log_errors

# No log file, no screen output, no citation note: the package writes its own log (the
# deck's ``log`` command) and reports progress itself.
CMDARGS = ("-log", "none", "-screen", "none", "-nocite")
# ``gather_atoms`` takes 0 for integer and 1 for double values (the C library's own
# convention there, not the LAMMPS_INT / LAMMPS_DOUBLE codes of lammps.constants).
GATHER_INT, GATHER_DOUBLE = 0, 1
_INDEX = re.compile(r"\[(\d+)\]$")


def thermo_name(keyword: str) -> str:
    """The package's name of a thermo keyword: ``Step`` -> ``step``, ``c_ke_mobile`` ->
    ``ke_mobile``, ``v_flow_rate`` -> ``flow_rate``, ``c_wall_force[1]`` ->
    ``wall_force_1`` (monitor.csv's columns)."""
    name = keyword
    for prefix in ("c_", "v_", "f_"):
        if name.startswith(prefix):
            name = name[len(prefix) :]
            break
    else:
        name = name.lower()
    return _INDEX.sub(r"_\1", name)


class Lammps:
    """An open LAMMPS instance (``lammps.lammps``) with the package's accessors.

    ``lmp`` is the ``lammps`` object itself, for anything the accessors do not cover.
    """

    def __init__(self) -> None:
        from lammps import lammps  # loadable: importing lammps_heap preloaded libmpi

        self.lmp: Any = lammps(cmdargs=list(CMDARGS))

    # ------------------------------------------------------------------ commands
    def command(self, line: str) -> None:
        """One command line."""
        self.lmp.command(line)

    def commands(self, text: str) -> None:
        """Several command lines (a rendered template block)."""
        self.lmp.commands_string(str(text))

    # ------------------------------------------------------------------ values
    @property
    def rank(self) -> int:
        """This process's MPI rank (0 on one rank)."""
        return int(self.lmp.extract_setting("world_rank"))

    @property
    def ranks(self) -> int:
        """How many MPI ranks run this instance."""
        return int(self.lmp.extract_setting("world_size"))

    def scalar(self, compute_id: str) -> float:
        """A global scalar compute."""
        from lammps.constants import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR

        return float(self.lmp.extract_compute(compute_id, LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR))

    def variable(self, name: str) -> float:
        """An equal-style variable."""
        from lammps.constants import LMP_VAR_EQUAL

        return float(self.lmp.extract_variable(name, None, LMP_VAR_EQUAL))

    def thermo(self) -> dict[str, float]:
        """The last thermo output (``last_thermo()``) by :func:`thermo_name`: every keyword
        of the deck's ``thermo_style``; {} before the first."""
        values = self.lmp.last_thermo() or {}
        return {thermo_name(k): v for k, v in values.items()}

    def natoms(self) -> int:
        return int(self.lmp.get_natoms())

    def gather(self, name: str, count: int = 1, integer: bool = False) -> np.ndarray:
        """A per-atom property of every atom on every rank (``gather_atoms``), in id order:
        shape (natoms,) or (natoms, count)."""
        n = self.natoms()
        data = self.lmp.gather_atoms(name, GATHER_INT if integer else GATHER_DOUBLE, count)
        values = np.ctypeslib.as_array(data, shape=(count * n,))
        return values.reshape(n, count) if count > 1 else values

    def atoms(self, name: str, n: int) -> np.ndarray:
        """A per-atom property of this rank's first ``n`` atoms (``numpy.extract_atom``)."""
        return np.asarray(self.lmp.numpy.extract_atom(name))[:n]

    def close(self) -> None:
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None


def lammps_error(exc: BaseException, log: str | Path | None = None) -> str:
    """LAMMPS's own words for a failure: the exception's ``ERROR`` line, else the first
    ERROR line of the log, else the exception's first line."""
    text = str(exc).strip()
    if "ERROR" in text:
        return text.splitlines()[0]
    if log is not None and Path(log).exists():
        errors = log_errors(log)
        if errors:
            return errors[0]
    return (text.splitlines() or [type(exc).__name__])[0]


def is_lammps_error(message: str) -> bool:
    """True when a message is LAMMPS's own ERROR line (not a bug in Python)."""
    return message.startswith("ERROR")


@contextmanager
def translated(what: str, log: str | Path | None = None) -> Iterator[None]:
    """Turn an exception LAMMPS raises inside the block into RunError("WHAT: ERROR ...",
    lammps_message = LAMMPS's ERROR line); the package's own errors pass through."""
    try:
        yield
    except LammpsHeapError:
        raise
    except Exception as exc:  # LAMMPS raises a bare Exception carrying its ERROR line
        message = lammps_error(exc, log)
        raise RunError(f"{what}: {message}", message) from None
