"""The documentation says what the code does: docs/commands.md lists every flag."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from lammps_heap.cli import build_parser

COMMANDS = Path(__file__).parents[1] / "docs" / "commands.md"


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _flags(parser: argparse.ArgumentParser) -> list[list[str]]:
    """Each documented option's spellings (-o, --output); hidden ones and --help left out."""
    return [
        action.option_strings
        for action in parser._actions
        if action.option_strings
        and action.help is not argparse.SUPPRESS
        and not isinstance(action, argparse._HelpAction)
    ]


def _rows(command: str) -> str:
    """The text of the table rows of docs/commands.md for ``lammps-heap COMMAND``."""
    lines = COMMANDS.read_text().splitlines()
    return "\n".join(x for x in lines if x.startswith(f"| `lammps-heap {command}"))


def test_docs_commands_lists_every_flag_of_every_subcommand():
    subcommands = _subcommands()
    assert {"deck", "run", "analyze", "sweep", "plot", "crosscheck"} <= set(subcommands)
    missing = []
    for name, parser in subcommands.items():
        rows = _rows(name)
        assert rows, f"docs/commands.md has no row for lammps-heap {name}"
        for spellings in _flags(parser):
            if not any(re.search(rf"(?<![\w-]){re.escape(s)}(?![\w-])", rows) for s in spellings):
                missing.append(f"{name} {'/'.join(spellings)}")
    assert missing == [], f"flags missing from docs/commands.md: {missing}"
