"""Command line: ``python -m lammps_heap`` (also installed as ``lammps-heap``).

Exit status: 0 success; 1 a run failed (LAMMPS's message is printed); 2 bad input; 3 a
run ended without a steady flow (``arrested`` or ``not_steady``); 130 a run was
interrupted (resumable).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from lammps_heap import _interrupt
from lammps_heap._version import __version__
from lammps_heap.errors import ConfigError, DeckError, LammpsHeapError, RunDirError, RunError


class _Parser(argparse.ArgumentParser):
    """argparse with the package's one-line errors: ``lammps-heap: error: ...``, exit 2."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("lammps-heap").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"lammps-heap: error: {where}{message} (see {self.prog} --help)\n")


def path_arg(text: str) -> str:
    """A path argument the file system can name: every component at most NAME_MAX bytes
    and the whole at most PATH_MAX (asked of the nearest existing folder; 255 and 4096
    where it cannot say). argparse turns the refusal into its one-line error."""
    path = Path(text)
    folder = next((p for p in (path, *path.parents) if _is_dir(p)), Path("."))
    name_max = _pathconf(folder, "PC_NAME_MAX", 255)
    path_max = _pathconf(folder, "PC_PATH_MAX", 4096)
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise argparse.ArgumentTypeError(
                f"the name {part[:24]}... is {size} bytes long; a file or folder name may "
                f"have at most {name_max} bytes here"
            )
    size = len(os.fsencode(os.path.abspath(text)))
    if size > path_max:
        raise argparse.ArgumentTypeError(
            f"the path is {size} bytes long; at most {path_max} bytes here"
        )
    return text


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # ENAMETOOLONG and the like: not a folder we can ask
        return False


def _pathconf(folder: Path, name: str, default: int) -> int:
    try:
        return os.pathconf(folder, name)
    except (OSError, ValueError):
        return default


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", type=path_arg, help="TOML configuration (default: the paper's values)"
    )
    _add_set_arg(parser, "override one setting (repeatable), e.g. --set protocol.theta=40")


def _add_set_arg(parser: argparse.ArgumentParser, text: str) -> None:
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help=text,
    )  # fmt: skip


def _load(args: argparse.Namespace):
    from lammps_heap.config import load_config

    config = load_config(args.config, args.overrides)
    for text in config.warnings:
        print(f"lammps-heap: warning: {text}", file=sys.stderr)
    return config


def cmd_deck(args: argparse.Namespace) -> int:
    from lammps_heap.deck import explain, render_deck

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    config = _load(args)
    deck = render_deck(config)
    if args.explain:
        print(explain(config), end="")
    if args.output:
        _write_output(Path(args.output), deck)
        print(f"lammps-heap: wrote {args.output}", file=sys.stderr)
    elif not args.explain:
        print(deck, end="")
    return 0


def _write_output(path: Path, text: str) -> None:
    """Write ``-o PATH``, refusing a directory or a missing folder with a clear message."""
    if path.is_dir():
        raise ConfigError("-o", str(path), "is a directory: give a file name")
    if not path.parent.is_dir():
        raise ConfigError("-o", str(path), f"its folder {path.parent} does not exist")
    try:
        path.write_text(text)
    except OSError as exc:
        raise ConfigError("-o", str(path), f"cannot be written: {exc.strerror}") from None


def cmd_run(args: argparse.Namespace) -> int:
    from lammps_heap import api

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    if args.execute is not None:  # an MPI rank: the parent prepared the run directory
        return _execute_rank(args)
    if args.ranks is not None and args.ranks < 1:
        raise ConfigError("--ranks", args.ranks, "must be >= 1")
    if args.resume is None and args.out is None:
        raise ConfigError("--out", None, "give the run directory: run CONFIG --out DIR")
    config = _load(args) if args.resume is None else None
    run_dir = args.resume if args.resume is not None else args.out
    # The lock is held for the run's lifetime, also while MPI ranks execute; the run's
    # pictures are drawn when it ends (lammps_heap.plots.run).
    summary = api.run_point(
        config, run_dir, resume=args.resume is not None, force=args.force,
        ranks=args.ranks, verbose=False if args.quiet else None, figures=args.figures,
        pile=args.pile,
    )  # fmt: skip
    _report(summary, str(Path(run_dir)))
    return summary.exit_status


def _execute_rank(args: argparse.Namespace) -> int:
    """One MPI rank of ``run --ranks N`` (lammps_heap.api.run_point started it, holds the
    lock and prepared the directory): the engine on this rank, nothing else."""
    from lammps_heap import engine, rundir
    from lammps_heap.config import load_config
    from lammps_heap.engine.reporters import default_reporters

    path = Path(args.execute)
    rank = int(os.environ.get("PMI_RANK", "0"))
    config = load_config(path / rundir.CONFIG)
    reporters = default_reporters(path, False if args.quiet else None, rank)
    stop_after = rundir.pile_stop_after(path)
    summary = engine.HeapRun(config, path, reporters, stop_after).execute(
        resume=args.mode == "resume"
    )
    return summary.exit_status


def _report(summary, run_dir: str) -> None:
    status = summary.status
    line = f"lammps-heap: {status}: {summary.message} ({run_dir}/summary.json)"
    print(line, file=sys.stderr if status != "done" else sys.stdout)
    if status == "failed" and summary.lammps_message:
        print(f"lammps-heap: LAMMPS said: {summary.lammps_message}", file=sys.stderr)


def cmd_analyze(args: argparse.Namespace) -> int:
    import json

    from lammps_heap import analysis as an
    from lammps_heap import api

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    if args.width is not None and not args.coarse_grain:
        raise ConfigError("--width", str(args.width), "is the kernel width of --coarse-grain")
    width = an.coarse_grain.DEFAULT_WIDTH if args.width is None else args.width
    kernel = an.Kernel(args.kernel, width) if args.coarse_grain else False
    result = api.analyze(
        args.path, creep_window=args.creep_window, coarse_grain=kernel,
        solid_fraction=args.solid_fraction,
    )  # fmt: skip
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(an.format_report(result), end="")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from lammps_heap import sweep as sw

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    sweep = sw.load_sweep(args.sweep, args.overrides)
    out = Path(args.out) if args.out else Path("runs") / Path(args.sweep).stem
    report = sw.run_sweep(
        sweep, out, workers=args.workers, scheduler=args.scheduler,
        retry_failed=args.retry_failed, verbose=False if args.quiet else None,
        ranks=args.ranks, share_settle=False if args.no_share_settle else None,
    )  # fmt: skip
    counts = ", ".join(f"{n} {s}" for s, n in sorted(report.counts.items()))
    print(f"lammps-heap: sweep {out}: {len(report.status)} points: {counts}", file=sys.stderr)
    busy = report.counts.get("running", 0)
    if busy:
        print(f"lammps-heap: {busy} points are being run by another process and were left "
              "alone; run the sweep again once they have stopped", file=sys.stderr)  # fmt: skip
    if report.interrupted:
        print("lammps-heap: interrupted; run the same sweep again to resume", file=sys.stderr)
    elif not args.quiet:
        left = f" ({len(report.notes)} series left out: see notes.txt)" if report.notes else ""
        print(f"lammps-heap: results in {out}/results.csv, figures in {out}/figures{left}",
              file=sys.stderr)  # fmt: skip
    return report.exit_code


def cmd_plot(args: argparse.Namespace) -> int:
    import pandas as pd

    from lammps_heap import rundir
    from lammps_heap import sweep as sw

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    out = Path(args.sweep_dir)
    if out.is_dir() and not (out / sw.INDEX).exists() and (out / rundir.CONFIG).exists():
        return _plot_run(out)
    if not out.exists():
        raise ConfigError("DIR", str(out), "no such sweep or run directory")
    if out.is_dir() and not (out / sw.INDEX).exists():
        raise ConfigError("DIR", str(out), "holds no index.json (not a sweep directory) and "
                          "no config.toml (not a run directory)")  # fmt: skip
    sw.check_stored_results(out)
    try:
        written, notes = sw.plot_sweep(out)
    except (ValueError, KeyError, TypeError, pd.errors.ParserError) as exc:
        raise RunDirError(str(out), (
            f"cannot draw the figures from its stored tables ({type(exc).__name__}: {exc}); "
            "run the sweep again to rewrite them"
        )) from None  # fmt: skip
    for path in written:
        print(path)
    for note in notes:
        print(f"lammps-heap: figure note: {note}", file=sys.stderr)
    return 0


def _plot_run(run_dir: Path) -> int:
    from lammps_heap.plots import plot_run

    figures = plot_run(run_dir)
    if not figures.files:
        raise RunDirError(str(run_dir), "nothing to draw yet: " + "; ".join(figures.notes))
    for path in figures.files:
        print(path)
    for note in figures.notes:
        print(f"lammps-heap: figure note: {note}", file=sys.stderr)
    return 0


def cmd_crosscheck(args: argparse.Namespace) -> int:
    from lammps_heap.crosscheck import crosscheck_report

    _interrupt.working()  # imports done: Ctrl-C stops the command from here on
    report = crosscheck_report(_load(args))
    sys.stdout.write(report.text(as_json=args.json))
    print(f"lammps-heap: crosscheck: {report.summary()}", file=sys.stderr)
    return report.exit_status


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="lammps-heap",
        description="Granular heaps with steady surface flows in LAMMPS (Camenen & Richard).",
    )
    parser.add_argument("--version", action="version", version=f"lammps-heap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    deck = sub.add_parser("deck", help="render a standalone LAMMPS deck (lmp -in DECK)")
    _add_config_args(deck)
    deck.add_argument("-o", "--output", type=path_arg, help="write the deck here (default: stdout)")
    deck.add_argument(
        "--explain", action="store_true", help="print the resolved settings and the contact law"
    )
    deck.set_defaults(func=cmd_deck)

    run = sub.add_parser(
        "run",
        help="run one parameter point: progress, steady-state detection, resume",
        description="Run one point into a run directory (deck, config, log, profiles, "
        "series, restarts, summary.json). Exit 0 done, 1 failed, 3 arrested or not "
        "steady, 130 interrupted (resumable with --resume).",
    )
    _add_config_args(run)
    run.add_argument("--out", metavar="DIR", type=path_arg, help="run directory")
    run.add_argument(
        "--resume", metavar="DIR", type=path_arg,
        help="continue the run in DIR from its newest checkpoint",
    )  # fmt: skip
    run.add_argument("--force", action="store_true", help="overwrite a finished run in DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--ranks", type=int, default=None,
        help="MPI ranks (mpiexec from the mpich wheel; default: 2 on a machine with 2 cores "
        "for a pile of 500 grains or more, else 1; the pile is built on one rank)",
    )  # fmt: skip
    run.add_argument("--execute", metavar="DIR", help=argparse.SUPPRESS)
    # A sweep's point processes draw no pictures (the sweep draws its own figures).
    run.add_argument("--no-figures", dest="figures", action="store_false", help=argparse.SUPPRESS)
    run.add_argument("--mode", choices=("fresh", "resume"), default="fresh", help=argparse.SUPPRESS)
    # A sweep's point that starts from a shared pile (SWEEP_DIR/piles/<key>).
    run.add_argument("--pile", metavar="DIR", type=path_arg, help=argparse.SUPPRESS)
    run.set_defaults(func=cmd_run)

    analyze = sub.add_parser(
        "analyze",
        help="profiles and fits (phi0, l_nu, h, lambda, mu(I)) of a run directory or CSV table",
        description="PATH is a run directory (writes analysis.json and profiles.csv there) "
        "or a CSV table with columns y, phi, vx and optionally vx_err, phi_err (y in d).",
    )
    analyze.add_argument("path", metavar="PATH", type=path_arg)
    analyze.add_argument("--json", action="store_true", help="print one JSON object")
    analyze.add_argument(
        "--creep-window",
        nargs=2,
        type=float,
        metavar=("Y_MIN", "Y_MAX"),
        help="fit the creep zone over this y range instead of the rule's window",
    )
    analyze.add_argument(
        "--coarse-grain",
        action="store_true",
        help="also fit kernel coarse-grained profiles (a run made with output.contacts = "
        "true), side by side with the binned ones",
    )
    analyze.add_argument(
        "--width",
        type=float,
        default=None,
        metavar="W",
        help="kernel width w (its standard deviation), d (default 0.5: "
        "lammps_heap.analysis.coarse_grain.DEFAULT_WIDTH)",
    )
    analyze.add_argument(
        "--kernel",
        choices=("gaussian", "lucy"),
        default="gaussian",
        help="coarse-graining kernel (default gaussian, cut at 3w)",
    )
    analyze.add_argument(
        "--solid-fraction",
        choices=("midplane", "projected", "covered"),
        default="midplane",
        help="the 2D solid fraction the tanh fit takes in a run directory (default midplane, "
        "the section at the centre of the gap; projected: the full discs summed; covered: "
        "their union)",
    )
    analyze.set_defaults(func=cmd_analyze)

    sweep = sub.add_parser(
        "sweep",
        help="run a parameter grid on every core or a Dask cluster, then analyse and plot",
        description="Run every point of SWEEP.toml not finished yet into SWEEP_DIR/points/"
        "<hash>, then write results.csv, results_combined.csv, relations.csv and figures/. "
        "Exit 0 every point finished (done/arrested/not_steady), 1 a point failed, 2 bad "
        "input, 130 interrupted (run it again to resume).",
    )
    sweep.add_argument(
        "sweep", metavar="SWEEP.toml", type=path_arg,
        help="sweep file ([base], [axes], [[points]])",
    )  # fmt: skip
    sweep.add_argument(
        "--out", metavar="SWEEP_DIR", type=path_arg,
        help="sweep directory (default: runs/<file stem>)",
    )  # fmt: skip
    sweep.add_argument(
        "--workers", type=int, default=None,
        help="local worker processes, one single-rank LAMMPS each (default: every core)",
    )  # fmt: skip
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on an existing Dask scheduler (e.g. tcp://host:8786) instead",
    )  # fmt: skip
    sweep.add_argument(
        "--retry-failed", action="store_true",
        help="rerun the failed and damaged points (a killed one from its checkpoint)",
    )  # fmt: skip
    sweep.add_argument(
        "--ranks", type=int, default=None,
        help="MPI ranks per point (run --ranks N; a worker then needs N cores; default: 1, "
        "or 2 when a local sweep has one point to run on 2 cores)",
    )  # fmt: skip
    sweep.add_argument(
        "--no-share-settle", action="store_true",
        help="settle every point's own pile (default: the points that make the same pile "
        "settle it once, in SWEEP_DIR/piles; the sweep file's share_settle)",
    )  # fmt: skip
    sweep.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    _add_set_arg(sweep, "override one setting of the base configuration (repeatable)")
    sweep.set_defaults(func=cmd_sweep)

    plot = sub.add_parser(
        "plot",
        help="redraw a sweep's figures, or draw a run's pictures",
        description="DIR is a sweep directory (its figures are redrawn from its stored "
        "results into DIR/figures) or a run directory (its profiles with their fits, its "
        "monitored time series and a snapshot of the pile are drawn into DIR: "
        "profiles, time_series and snapshot, PNG and PDF).",
    )
    plot.add_argument("sweep_dir", metavar="DIR", type=path_arg)
    plot.set_defaults(func=cmd_plot)

    crosscheck = sub.add_parser(
        "crosscheck",
        help="the contact law in LAMMPS against an independent implementation and theory",
        description="Run small impact, incline and packing scenes in LAMMPS (decks from the "
        "same contact template as the heap) and in lammps_heap.crosscheck.reference, and "
        "compare both with each other and with analytic answers. Prints one table row per "
        "check; exit 0 "
        "if every row passes, 1 if any fails, 2 bad input.",
    )
    _add_config_args(crosscheck)
    crosscheck.add_argument(
        "--json", action="store_true", help="print the rows as a JSON list of objects"
    )
    crosscheck.set_defaults(func=cmd_crosscheck)

    return parser


def _one_line(exc: BaseException) -> str:
    text = exc.cli_message() if isinstance(exc, LammpsHeapError) else str(exc)
    return " ".join(text.split("\n"))


class _Stderr(logging.StreamHandler):
    """The package's log on whatever sys.stderr is when a record comes (tests swap it)."""

    def __init__(self) -> None:
        super().__init__()
        self.setFormatter(logging.Formatter("lammps-heap: %(message)s"))

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def _start_logging(argv: Sequence[str] | None) -> logging.Handler:
    """Library modules log (lammps_heap.*); the command line shows INFO and above on
    stderr, WARNING and above with --quiet."""
    words = sys.argv[1:] if argv is None else list(argv)
    handler = _Stderr()
    logger = logging.getLogger("lammps_heap")
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if "--quiet" in words else logging.INFO)
    return handler


def _stop_logging(handler: logging.Handler | None) -> None:
    if handler is not None:
        logging.getLogger("lammps_heap").removeHandler(handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; every error a user can cause is one line on stderr (exit 2 bad
    input, 1 a run failed), Ctrl-C at any moment is exit 130 (module doc; the start:
    lammps_heap._interrupt)."""
    handler = None
    previous = _interrupt.defer()  # until the command's imports are done (working())
    try:
        handler = _start_logging(argv)
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse's one-line error (--help and --version go on)
            if exc.code in (0, None):
                raise
            return exc.code if isinstance(exc.code, int) else 2
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return args.func(args)
    except (ConfigError, DeckError) as exc:
        print(f"lammps-heap: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"lammps-heap: run failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except LammpsHeapError as exc:
        print(f"lammps-heap: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lammps-heap: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if not _interrupt.seen():
            raise
        # a KeyboardInterrupt that a library turned into its own error
        print("lammps-heap: interrupted", file=sys.stderr)
        return 130
    finally:
        _stop_logging(handler)
        _interrupt.forget()
        _interrupt.restore(previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
