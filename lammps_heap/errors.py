"""One error hierarchy for the package (after HOOMD-blue's ``error.py``).

Every error a user can cause carries enough to fix it: a configuration error names the
setting, its value and the rule it breaks; a run error carries LAMMPS's own message and
the run directory.
"""

from __future__ import annotations


class LammpsHeapError(Exception):
    """Base class of every error raised on purpose by lammps_heap."""


class ConfigError(LammpsHeapError, ValueError):
    """A configuration value breaks a rule.

    ``key`` is the dotted setting name (``material.mu_w``), ``value`` what was given and
    ``rule`` the rule it breaks, in words.
    """

    def __init__(self, key: str, value: object, rule: str) -> None:
        self.key, self.value, self.rule = key, value, rule
        super().__init__(f"{key} = {value!r}: {rule}")


class DeckError(LammpsHeapError):
    """A deck could not be rendered (a value that must never reach LAMMPS, a template bug)."""


class RunError(LammpsHeapError):
    """LAMMPS failed; ``lammps_message`` is its first ``ERROR`` line."""

    def __init__(self, message: str, lammps_message: str = "", run_dir: str | None = None):
        self.lammps_message, self.run_dir = lammps_message, run_dir
        super().__init__(message)


class RunDirError(LammpsHeapError):
    """A run directory cannot be used as asked (missing, not a directory, damaged)."""

    def __init__(self, run_dir: str, problem: str) -> None:
        self.run_dir, self.problem = run_dir, problem
        super().__init__(f"{run_dir}: {problem}")


class RunInProgress(RunDirError):
    """Another live process holds the run directory's lock; ``pid`` is its process id
    (None when it could not be read)."""

    def __init__(self, run_dir: str, pid: int | None) -> None:
        self.pid = pid
        who = f"pid {pid}" if pid is not None else "pid unknown"
        super().__init__(run_dir, f"run in progress ({who}); one writer per run directory")
