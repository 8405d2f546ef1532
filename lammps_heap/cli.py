"""Command line: ``python -m lammps_heap`` (also installed as ``lammps-heap``).

Exit status: 0 success; 1 a run failed (LAMMPS's message is printed); 2 bad input or a
subcommand that is not built yet.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from lammps_heap import __version__
from lammps_heap.errors import ConfigError, DeckError, LammpsHeapError, RunError

PLANNED = {
    "run": "run one parameter point from Python with progress, steady-state detection and resume",
    "analyze": "profiles and fits (h, lambda, mu(I)) of a run directory or a CSV profile table",
    "sweep": "parameter grids on every core or a Dask cluster, ending in the paper's figures",
    "crosscheck": "the contact law against an independent in-house implementation",
    "plot": "redraw a sweep's figures from its stored results",
}


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", help="TOML configuration (default: the paper's values)"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one setting (repeatable), e.g. --set protocol.theta=40",
    )


def _load(args: argparse.Namespace):
    from lammps_heap.config import load_config

    config = load_config(args.config, args.overrides)
    for text in config.warnings:
        print(f"lammps-heap: warning: {text}", file=sys.stderr)
    return config


def cmd_deck(args: argparse.Namespace) -> int:
    from lammps_heap.deck import render_deck
    from lammps_heap.explain import explain

    config = _load(args)
    deck = render_deck(config)
    if args.explain:
        print(explain(config), end="")
    if args.output:
        Path(args.output).write_text(deck)
        print(f"lammps-heap: wrote {args.output}", file=sys.stderr)
    elif not args.explain:
        print(deck, end="")
    return 0


def _planned(name: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        print(f"lammps-heap: '{name}' is not built yet ({PLANNED[name]})", file=sys.stderr)
        return 2

    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lammps-heap",
        description="Granular heaps with steady surface flows in LAMMPS (Camenen & Richard).",
    )
    parser.add_argument("--version", action="version", version=f"lammps-heap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    deck = sub.add_parser("deck", help="render a standalone LAMMPS deck (lmp -in DECK)")
    _add_config_args(deck)
    deck.add_argument("-o", "--output", help="write the deck here (default: stdout)")
    deck.add_argument(
        "--explain", action="store_true", help="print the resolved settings and the contact law"
    )
    deck.set_defaults(func=cmd_deck)

    for name, text in PLANNED.items():
        planned = sub.add_parser(name, help=f"{text} (not built yet)")
        planned.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        planned.set_defaults(func=_planned(name))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except (ConfigError, DeckError) as exc:
        print(f"lammps-heap: error: {exc}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"lammps-heap: run failed: {exc}", file=sys.stderr)
        return 1
    except LammpsHeapError as exc:
        print(f"lammps-heap: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lammps-heap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
