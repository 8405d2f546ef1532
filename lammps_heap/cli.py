"""Command line: ``python -m lammps_heap`` (also installed as ``lammps-heap``).

Exit status: 0 success; 1 a run failed (LAMMPS's message is printed); 2 bad input; 3 a
run ended without a steady flow (``arrested`` or ``not_steady``); 130 a run was
interrupted (resumable).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from lammps_heap import __version__
from lammps_heap.errors import ConfigError, DeckError, LammpsHeapError, RunDirError, RunError


class _Parser(argparse.ArgumentParser):
    """argparse with the package's one-line errors: ``lammps-heap: error: ...``, exit 2."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("lammps-heap").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"lammps-heap: error: {where}{message} (see {self.prog} --help)\n")


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", help="TOML configuration (default: the paper's values)"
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
    from lammps_heap.deck import render_deck
    from lammps_heap.explain import explain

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


RUN_EXIT = {"done": 0, "failed": 1, "arrested": 3, "not_steady": 3, "interrupted": 130}


def cmd_run(args: argparse.Namespace) -> int:
    from lammps_heap import engine
    from lammps_heap.reporters import default_reporters

    if args.execute is not None:  # an MPI rank: the parent prepared the run directory
        return _execute_rank(args)
    if args.ranks < 1:
        raise ConfigError("--ranks", args.ranks, "must be >= 1")
    if args.resume is None and args.out is None:
        raise ConfigError("--out", None, "give the run directory: run CONFIG --out DIR")
    config = _load(args) if args.resume is None else None
    run_dir = args.resume if args.resume is not None else args.out
    # The lock is held here for the run's lifetime, also while MPI ranks execute.
    with engine.rundir.locked(run_dir, create=args.resume is None):
        config, path, resuming = engine.plan_run(
            config, run_dir, resume=args.resume is not None, force=args.force
        )
        if args.ranks > 1:
            argv = ["run", "--execute", str(path), "--mode", "resume" if resuming else "fresh"]
            argv += ["--quiet"] if args.quiet else []
            command, env = engine.mpi_command(args.ranks, argv)
            code = _run_ranks(command, env)
            summary = engine.rundir.read_json(path / engine.rundir.SUMMARY)
            if summary is None:
                raise RunError(
                    f"mpiexec exited with status {code} and no summary", run_dir=str(path)
                )
        else:
            reporters = default_reporters(path, args.quiet)
            summary = engine.HeapRun(config, path, reporters).execute(resume=resuming)
    _report(summary, str(path))
    return RUN_EXIT.get(summary["status"], 1)


def _run_ranks(command: list[str], env: dict[str, str]) -> int:
    """Run mpiexec until its ranks end, holding the run directory's lock meanwhile.

    SIGINT and SIGTERM here are passed on to mpiexec, which passes them to every rank
    (each checkpoints and stops at the next block); mpiexec gets SIGTERM if this
    process dies (:func:`children.die_with_parent`), so no rank outlives it.
    """
    from lammps_heap.children import die_with_parent

    proc = subprocess.Popen(command, env=env, preexec_fn=die_with_parent(signal.SIGTERM))

    def forward(signum: int, frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _execute_rank(args: argparse.Namespace) -> int:
    from lammps_heap import engine
    from lammps_heap.config import load_config
    from lammps_heap.reporters import default_reporters

    path = Path(args.execute)
    rank = int(os.environ.get("PMI_RANK", "0"))
    config = load_config(path / engine.rundir.CONFIG)
    reporters = default_reporters(path, args.quiet, rank)
    summary = engine.HeapRun(config, path, reporters).execute(resume=args.mode == "resume")
    return RUN_EXIT.get(summary["status"], 1)


def _report(summary: dict, run_dir: str) -> None:
    status = summary["status"]
    line = f"lammps-heap: {status}: {summary['message']} ({run_dir}/summary.json)"
    print(line, file=sys.stderr if status != "done" else sys.stdout)
    if status == "failed" and summary.get("lammps_message"):
        print(f"lammps-heap: LAMMPS said: {summary['lammps_message']}", file=sys.stderr)


def cmd_analyze(args: argparse.Namespace) -> int:
    import json

    from lammps_heap import analysis as an

    path = Path(args.path)
    window = None
    if args.creep_window:
        lo, hi = args.creep_window
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(
                "--creep-window", f"{lo:g} {hi:g}", "needs Y_MIN < Y_MAX, both finite (y in d)"
            )
        window = (lo, hi)
    if path.is_dir():
        result = an.analyze_run_dir(path, creep_window=window)
        an.write_analysis(result, path)
    elif path.is_file():
        table = read_profile_table(path)
        result = an.analyze_table(table, source=str(path), creep_window=window)
    else:
        raise ConfigError("PATH", str(path), "no such run directory or CSV file")
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(an.format_report(result), end="")
    return 0


# Columns of a profile table that must hold finite numbers, and those that are standard
# errors (> 0: the fits weight by 1/err^2).
TABLE_NUMBERS = ("y", "phi", "vx", "mu", "inertial_number")
TABLE_ERRORS = ("vx_err", "phi_err", "mu_err")


def read_profile_table(path: Path):
    """A profile table for ``analyze``, read strictly: UTF-8 CSV, a header and at least
    one row, every row as long as the header (a ragged row would shift columns), finite
    numbers in the columns the fits use, standard errors > 0. AnalysisError otherwise."""
    import csv

    import pandas as pd

    from lammps_heap.analysis import AnalysisError

    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise AnalysisError(f"{path}: not a text (UTF-8) CSV table") from None
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot be read: {exc.strerror}") from None
    try:
        rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), 1) if row]
    except csv.Error as exc:
        raise AnalysisError(f"{path}: not a CSV table ({exc})") from None
    if not rows:
        raise AnalysisError(f"{path}: the table is empty (no header, no rows)")
    (_, header), body = rows[0], rows[1:]
    header = [name.strip() for name in header]
    if not body:
        raise AnalysisError(f"{path}: the table has a header but no rows")
    if len(set(header)) != len(header):
        raise AnalysisError(f"{path}: the header names a column twice: {','.join(header)}")
    for line, row in body:
        if len(row) != len(header):
            raise AnalysisError(
                f"{path}: line {line} has {len(row)} fields where the header has "
                f"{len(header)} (a ragged table)"
            )
    table = pd.DataFrame([row for _, row in body], columns=header)
    for name in (*TABLE_NUMBERS, *TABLE_ERRORS):
        if name not in table:
            continue
        values = pd.to_numeric(table[name].str.strip(), errors="coerce")
        bad = ~pd.Series(values.map(math.isfinite), index=table.index, dtype=bool)
        if name in TABLE_ERRORS:
            bad |= values.fillna(0) <= 0
        if bad.any():
            i = int(bad.to_numpy().argmax())
            rule = (
                "must be > 0 (a standard error)"
                if name in TABLE_ERRORS
                else "must be a finite number"
            )
            raise AnalysisError(
                f"{path}: line {body[i][0]}: {name} = {table[name].iloc[i]!r} {rule}"
            )
        table[name] = values
    return table


def cmd_sweep(args: argparse.Namespace) -> int:
    from lammps_heap import sweep as sw

    sweep = sw.load_sweep(args.sweep, args.overrides)
    out = Path(args.out) if args.out else Path("runs") / Path(args.sweep).stem
    report = sw.run_sweep(
        sweep, out, workers=args.workers, scheduler=args.scheduler,
        retry_failed=args.retry_failed, quiet=args.quiet, ranks=args.ranks,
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

    from lammps_heap import plots
    from lammps_heap import sweep as sw

    out = Path(args.sweep_dir)
    sw.check_stored_results(out)
    try:
        written, notes = plots.plot_sweep(out)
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


def cmd_crosscheck(args: argparse.Namespace) -> int:
    from lammps_heap.crosscheck import main_table

    return main_table(_load(args), as_json=args.json)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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

    run = sub.add_parser(
        "run",
        help="run one parameter point: progress, steady-state detection, resume",
        description="Run one point into a run directory (deck, config, log, profiles, "
        "series, restarts, summary.json). Exit 0 done, 1 failed, 3 arrested or not "
        "steady, 130 interrupted (resumable with --resume).",
    )
    _add_config_args(run)
    run.add_argument("--out", metavar="DIR", help="run directory")
    run.add_argument(
        "--resume", metavar="DIR", help="continue the run in DIR from its newest checkpoint"
    )
    run.add_argument("--force", action="store_true", help="overwrite a finished run in DIR")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--ranks", type=int, default=1, help="MPI ranks (mpiexec from the mpich wheel)"
    )
    run.add_argument("--execute", metavar="DIR", help=argparse.SUPPRESS)
    run.add_argument("--mode", choices=("fresh", "resume"), default="fresh", help=argparse.SUPPRESS)
    run.set_defaults(func=cmd_run)

    analyze = sub.add_parser(
        "analyze",
        help="profiles and fits (phi0, l_nu, h, lambda, mu(I)) of a run directory or CSV table",
        description="PATH is a run directory (writes analysis.json and profiles.csv there) "
        "or a CSV table with columns y, phi, vx and optionally vx_err, phi_err (y in d).",
    )
    analyze.add_argument("path", metavar="PATH")
    analyze.add_argument("--json", action="store_true", help="print one JSON object")
    analyze.add_argument(
        "--creep-window",
        nargs=2,
        type=float,
        metavar=("Y_MIN", "Y_MAX"),
        help="fit the creep zone over this y range instead of the rule's window",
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
        "sweep", metavar="SWEEP.toml", help="sweep file ([base], [axes], [[points]])"
    )
    sweep.add_argument(
        "--out", metavar="SWEEP_DIR", help="sweep directory (default: runs/<file stem>)"
    )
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
        "--ranks", type=int, default=1,
        help="MPI ranks per point (run --ranks N; a worker then needs N cores)",
    )  # fmt: skip
    sweep.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    _add_set_arg(sweep, "override one setting of the base configuration (repeatable)")
    sweep.set_defaults(func=cmd_sweep)

    plot = sub.add_parser("plot", help="redraw a sweep's figures from its stored results")
    plot.add_argument("sweep_dir", metavar="SWEEP_DIR")
    plot.set_defaults(func=cmd_plot)

    crosscheck = sub.add_parser(
        "crosscheck",
        help="the contact law in LAMMPS against an independent implementation and theory",
        description="Run small impact, incline and packing scenes in LAMMPS (decks from the "
        "same contact template as the heap) and in lammps_heap.reference, and compare both "
        "with each other and with analytic answers. Prints one table row per check; exit 0 "
        "if every row passes, 1 if any fails, 2 bad input.",
    )
    _add_config_args(crosscheck)
    crosscheck.add_argument(
        "--json", action="store_true", help="print the rows as a JSON list of objects"
    )
    crosscheck.set_defaults(func=cmd_crosscheck)

    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n"))


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; every error a user can cause is one line on stderr (exit 2 bad
    input, 1 a run failed), Ctrl-C at any moment is exit 130 (module doc)."""
    try:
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
