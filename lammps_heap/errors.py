"""One error hierarchy for the package (after HOOMD-blue's ``error.py``).

Every error a user can cause carries enough to fix it: a configuration error names the
setting, its value and the rule it breaks; a run error carries LAMMPS's own message and
the run directory.

::

    LammpsHeapError
    +-- ConfigError        a setting, an argument or an input file breaks a rule (ValueError)
    +-- DeckError          a deck could not be rendered
    +-- RunError           LAMMPS failed (its first ERROR line in ``lammps_message``)
    +-- RunDirError        a run directory cannot be used as asked (missing, damaged)
    |   +-- RunInProgress  another live process holds the run directory's lock
    +-- StoreError         a sweep directory's stored tables cannot be read
    +-- AnalysisError      the input cannot be analysed at all (ValueError)

Messages speak to whoever called: a remedy is written ``{force=True|--force}`` (the Python
spelling, then the command line's) and :func:`spell` picks one. ``str(error)`` is the
Python spelling; the command line prints :meth:`LammpsHeapError.cli_message`.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable, Iterable

_SPELLING = re.compile(r"\{([^{}|\n]+)\|([^{}|\n]+)\}")


def spell(text: str, cli: bool = False) -> str:
    """``text`` with every ``{python|cli}`` remedy written for its reader: the Python
    argument (``force=True``) or the command-line flag (``--force``)."""
    return _SPELLING.sub(lambda m: m.group(2 if cli else 1), text)


def did_you_mean(word: str, choices: Iterable[str], show: Callable[[str], str] = str) -> str:
    """`` (did you mean X?)`` for the closest of ``choices`` to a misspelt ``word`` (written
    with ``show``), or "" when none is close: the one hint every "unknown ..." error gives."""
    hint = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {show(hint[0])}?)" if hint else ""


class LammpsHeapError(Exception):
    """Base class of every error raised on purpose by lammps_heap.

    ``template`` is the message with its remedies in both spellings (:func:`spell`).
    """

    def __init__(self, message: str = "") -> None:
        self.template = message
        super().__init__(spell(message))

    def cli_message(self) -> str:
        """The message as the command line prints it (remedies as flags)."""
        return spell(self.template, cli=True)


class ConfigError(LammpsHeapError, ValueError):
    """A configuration value breaks a rule.

    ``key`` is the dotted setting name (``material.mu_w``) or the argument, ``value`` what
    was given and ``rule`` the rule it breaks, in words.
    """

    def __init__(self, key: str, value: object, rule: str) -> None:
        self.key, self.value, self.rule = spell(key), value, spell(rule)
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
        self.run_dir, self.problem = run_dir, spell(problem)
        super().__init__(f"{run_dir}: {problem}")


class RunInProgress(RunDirError):
    """Another live process holds the run directory's lock; ``pid`` is its process id
    (None when it could not be read)."""

    def __init__(self, run_dir: str, pid: int | None) -> None:
        self.pid = pid
        who = f"pid {pid}" if pid is not None else "pid unknown"
        super().__init__(run_dir, f"run in progress ({who}); one writer per run directory")


class StoreError(RunDirError):
    """A sweep directory (its index.json, its results tables) cannot be read as stored;
    ``run_dir`` is the sweep directory."""


class AnalysisError(LammpsHeapError, ValueError):
    """The input cannot be analysed at all (a missing file, a table without y, replicas on
    different bins)."""
