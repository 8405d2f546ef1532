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
