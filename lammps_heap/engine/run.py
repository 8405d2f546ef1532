"""Run one parameter point through the ``lammps`` Python module, stage by stage.

The engine runs the very deck that ``lammps-heap deck`` writes (deck.lmp in the run
directory): it feeds each stage's commands to LAMMPS and runs each ``run N`` in chunks of
``thermo_every`` steps, so that between chunks Python can report progress, sample the
monitored series, decide whether the flow is steady, checkpoint, and stop cleanly on
Ctrl-C or SIGTERM. The few commands it adds (chunked runs, checkpoints, the stop vote) are
in templates/engine.lmp.j2.

Resuming reads the newest checkpoint that matches its record (rundir.inspect: a damaged
one is set aside, never deleted), replays the definitions of the stages already run
(fixes, computes, variables, pair and neighbour settings; not the commands that change
the state: create_atoms, set, velocity, group, run), and goes on from there.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from lammps_heap import rundir
from lammps_heap._version import __version__
from lammps_heap.config import SimulationConfig, load_config, to_toml
from lammps_heap.deck import environment, render_deck, split_stages
from lammps_heap.engine.bed import BedCoverage, bed_coverage
from lammps_heap.engine.reporters import Reporter, RunLog, default_reporters
from lammps_heap.engine.steady import MONITORED, SteadyDetection, detect_steady
from lammps_heap.errors import ConfigError, RunDirError, RunError
from lammps_heap.rundir import Progress, RunSummary
from lammps_heap.session import Lammps, is_lammps_error, lammps_error

logger = logging.getLogger(__name__)

# Commands that define rather than change the state: replayed after read_restart.
REPLAY_COMMANDS = frozenset(
    {
        "pair_style", "pair_coeff", "neighbor", "neigh_modify", "comm_modify", "fix",
        "unfix", "compute", "uncompute", "variable", "thermo_style", "thermo_modify",
        "thermo", "timestep", "dump", "dump_modify", "undump", "restart", "fix_modify",
        "compute_modify",
    }
)  # fmt: skip
CHECKPOINTS_KEPT = 2
BED_TYPE = 2  # the atom type of the glued bed (templates/heap.lmp.j2, stage glue)


def deck_commands(text: str) -> list[str]:
    """The command lines of a stage (comments and blank lines dropped)."""
    return [line.strip() for line in text.splitlines() if line.strip() and line.strip()[0] != "#"]


def _first_word(command: str) -> str:
    return command.split(None, 1)[0]


def _run_length(command: str) -> int | None:
    words = command.split()
    return int(float(words[1])) if words[0] == "run" else None


class StopRequest:
    """Ctrl-C / SIGTERM set a flag; the engine stops at the next safe chunk boundary."""

    def __init__(self) -> None:
        self.requested = False
        self.signal_name: str | None = None

    def __call__(self, signum: int, frame: object) -> None:
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    @contextmanager
    def installed(self) -> Iterator[StopRequest]:
        if threading.current_thread() is not threading.main_thread():
            yield self  # signals reach the main thread only; nothing to install here
            return
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for s in previous:
                signal.signal(s, self)
            yield self
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


class HeapRun:
    """One parameter point in one run directory."""

    def __init__(
        self,
        config: SimulationConfig,
        run_dir: Path,
        reporters: list[Reporter] | None = None,
    ) -> None:
        self.config = config
        self.run_dir = Path(run_dir).resolve()
        self.reporters = reporters if reporters is not None else []
        # the template's macros (a jinja2 TemplateModule: its attributes are the macros)
        self.templates: Any = environment().get_template("engine.lmp.j2").module
        self.stop = StopRequest()
        self.lmp: Lammps | None = None
        self.rank = 0
        self.monitor: list[dict[str, float]] = []
        self.progress = Progress()
        self.timings: dict[str, dict[str, float]] = {}
        self._last_check: int | None = None  # step of the last steady-state check
        self._last_precision_check: int | None = None  # step of the last precision check

    # ----------------------------------------------------------------- LAMMPS plumbing
    def _open_lammps(self, append_log: bool) -> None:
        self.lmp = Lammps()
        self.rank = self.lmp.rank
        self._command(self.templates.open_log(append_log))

    @property
    def _lmp(self) -> Lammps:
        if self.lmp is None:  # pragma: no cover - every stage runs after _open_lammps
            raise RunError("LAMMPS is not open")
        return self.lmp

    def _command(self, text: str) -> None:
        self._lmp.commands(text)

    def _sample_monitor(self, step: int) -> None:
        """The monitored series at ``step``: every column of the deck's thermo_style,
        from LAMMPS's last thermo output (the end of the chunk just run)."""
        row: dict[str, float] = {"step": step, **self._lmp.thermo()}
        row["step"] = step
        self.monitor.append(row)

    def _bed_coverage(self) -> BedCoverage:
        """The glued bed's coverage (lammps_heap.engine.bed), from every rank's atoms."""
        x = self._lmp.gather("x", 3)
        radius = self._lmp.gather("radius")
        bed = self._lmp.gather("type", integer=True) == BED_TYPE
        g, geo = self.config.grains, self.config.geometry
        return bed_coverage(x[bed, 0], radius[bed], geo.length, g.d_min)

    def _any_rank(self, flag: bool) -> bool:
        """A vote: True on every rank when ``flag`` is True on any rank."""
        self._command(self.templates.vote(1 if flag else 0))
        return self._lmp.scalar("lammps_heap_vote") > 0.5

    def _all_ranks_stop(self) -> bool:
        """The stop vote: True on every rank when any rank was asked to stop."""
        return self._any_rank(self.stop.requested)

    # ----------------------------------------------------------------- files (rank 0)
    def _write(self, name: str, text: str) -> None:
        if self.rank == 0:
            rundir.atomic_write_text(self.run_dir / name, text)

    def _write_monitor(self) -> None:
        self._write(rundir.MONITOR, rundir.monitor_text(self.monitor))

    def _checkpoint(self) -> None:
        """Write a checkpoint (under a temporary name, renamed once complete), then its
        record (checkpoint.STEP.json and state.json); keep the newest two."""
        step = self.progress.step
        self._command(self.templates.checkpoint(step))
        self._write_monitor()
        if self.rank == 0:
            path = rundir.checkpoint_path(self.run_dir, step)
            os.replace(path.with_name(path.name + ".tmp"), path)
            rundir.write_checkpoint_record(self.run_dir, step, self.progress.to_dict())
            for old, _ in list(rundir.iter_checkpoints(self.run_dir))[CHECKPOINTS_KEPT:]:
                rundir.remove_checkpoint(self.run_dir, old)

    def _log(self, text: str) -> None:
        for reporter in self.reporters:
            reporter.message(text)

    # ----------------------------------------------------------------- the protocol
    def execute(self, resume: bool = False) -> RunSummary:
        """Run (or resume) the point; returns the summary written to summary.json."""
        started = time.monotonic()
        status, message, lammps_message = "running", "", ""
        try:
            deck = (self.run_dir / rundir.DECK).read_text()
        except OSError as exc:
            raise RunDirError(str(self.run_dir), f"cannot read deck.lmp: {exc.strerror}") from None
        stages = split_stages(deck)
        cwd = os.getcwd()
        # The handler stays until summary.json and the status line are written, so that a
        # signal arriving after the interruption checkpoint (seen when a sweep is killed
        # with -9) cannot kill the process between its checkpoint and its summary.
        with self.stop.installed():
            os.chdir(self.run_dir)
            try:
                status, message = self._execute(stages, resume)
            except RunError as exc:
                status, message, lammps_message = "failed", str(exc), exc.lammps_message
            except Exception as exc:  # LAMMPS raises a bare Exception carrying its ERROR line
                status = "failed"
                lammps_message = lammps_error(exc, self.run_dir / "log.lammps")
                if is_lammps_error(lammps_message):
                    message = f"LAMMPS failed in stage {self.progress.stage}: {lammps_message}"
                else:  # not LAMMPS: our own bug or environment; say so plainly
                    lammps_message = ""
                    message = f"stage {self.progress.stage}: {type(exc).__name__}: {exc}"
            finally:
                os.chdir(cwd)
            if status != "failed":
                self._close_lammps()
            if self.rank == 0 and status in rundir.FINISHED and status != "failed":
                rundir.merge_after_resume(self.run_dir)
            self._write_monitor()
            summary = self._summary(status, message, lammps_message, time.monotonic() - started)
            if self.rank == 0:
                rundir.atomic_write_json(self.run_dir / rundir.SUMMARY, summary)
            self._log(f"status {status}: {message}")
        for reporter in self.reporters:
            reporter.close()
        return RunSummary.from_dict(summary, self.run_dir)

    def _close_lammps(self) -> None:
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None

    def _execute(self, stages: dict[str, str], resume: bool) -> tuple[str, str]:
        names = list(stages)
        if resume:
            # plan_run chose this checkpoint (and set aside damaged ones): every MPI rank
            # finds the same one.
            checkpoint = rundir.inspect(self.run_dir, check_lock=False, verify=False).resume
            if checkpoint is None:
                raise RunError(f"nothing to resume from in {self.run_dir}")
            first = self._resume_from(checkpoint, stages)
            inside = True
        else:
            self._open_lammps(append_log=False)
            first, inside = 0, False
        for index in range(first, len(names)):
            name = names[index]
            if name == "measure" and self.progress.outcome is not None:
                continue  # arrested or not steady: there is no averaging window to run
            replayed = inside and index == first
            if not replayed:
                self.progress.stage, self.progress.stage_done = name, False
                self.progress.stage_start = self.progress.step
            if self._run_stage(name, stages[name], replayed) == "interrupted":
                return "interrupted", (
                    f"stopped by {self.stop.signal_name} at step {self.progress.step} "
                    f"(stage {name}); resume with: lammps-heap run --resume {self.run_dir}"
                )
            self.progress.stage_done = True
            if name == "build":
                self._command(self.templates.vote_setup())
            elif name == "settle":
                self._check_settled()
            elif name == "glue" and not replayed:
                self.progress.bed = {
                    "grains": int(self._lmp.variable("n_bed")),
                    "mobile": int(self._lmp.variable("n_mobile")),
                    **self._bed_coverage().to_dict(),
                }
                if self.progress.bed["mobile"] == 0:
                    raise RunError(
                        f"the bed took all {self.progress.bed['grains']} grains "
                        f"(protocol.bed_tolerance = {self.config.protocol.bed_tolerance:g}): "
                        "nothing is left to flow"
                    )
                self._log(
                    f"bed: {self.progress.bed['grains']} grains, largest gap "
                    f"{self.progress.bed['largest_gap']:.3f} d, "
                    f"{self.progress.bed['floor_holes']} holes down to the floor"
                )
        reason = (self.progress.steady or {}).get("reason", "")
        if self.progress.outcome == "arrested":
            return "arrested", reason
        if self.progress.outcome == "not_steady":
            limit = self.config.steady.max_transient_steps
            return "not_steady", f"not stationary {limit} steps after the tilt: {reason}"
        return "done", "finished"

    def _check_settled(self) -> None:
        """At the end of the settle stage: a pile still moving (translational kinetic
        energy per grain above steady.settled_energy, m g d) is not tilted: RunError."""
        limit = self.config.steady.settled_energy
        row = self.monitor[-1] if self.monitor else None
        if row is None or row["step"] != self.progress.step:  # resumed, monitor.csv damaged
            self._log("settled: not checked (monitor.csv has no line at the settle's end)")
            return
        energy = row["ke_mobile"] / self._lmp.natoms()
        self._log(f"settled: kinetic energy {energy:.3g} m g d per grain (limit {limit:g})")
        if limit and energy > limit:
            raise RunError(
                f"the pile is still moving at the end of the settle stage (step "
                f"{self.progress.step}): kinetic energy {energy:.3g} m g d per grain, above "
                f"steady.settled_energy = {limit:g}; it was not tilted. Settle it longer "
                f"(protocol.settle_steps = {self.config.protocol.settle_steps}) or raise "
                "steady.settled_energy (0: off)"
            )

    def _resume_from(self, checkpoint: rundir.Checkpoint, stages: dict[str, str]) -> int:
        """Read the checkpoint, replay the definitions of the stages run so far; returns
        the index of the stage to go on with (its definitions already replayed)."""
        names = list(stages)
        self.progress = checkpoint.progress
        self.monitor, dropped = rundir.read_monitor(
            self.run_dir / rundir.MONITOR, self.progress.step
        )
        if dropped:
            self._log(f"monitor.csv: {dropped} unreadable lines dropped")
        if self.rank == 0:
            rundir.set_aside_for_resume(self.run_dir, self.progress.step)
        self._open_lammps(append_log=True)
        self._command(self.templates.resume(self.progress.step))
        current = names.index(self.progress.stage)
        for name in names[: current + 1]:
            for command in deck_commands(stages[name]):
                if _first_word(command) in REPLAY_COMMANDS:
                    self._lmp.command(command)
        self._command(self.templates.vote_setup())
        self._log(f"resumed at step {self.progress.step} in stage {self.progress.stage}")
        return current

    def _run_stage(self, name: str, text: str, replayed: bool) -> str | None:
        """Execute one stage; a ``run N`` line becomes a chunked run. Returns
        ``"interrupted"`` when stopped, else None."""
        t0, step0 = time.monotonic(), self.progress.step
        for command in deck_commands(text):
            length = _run_length(command)
            if length is None:
                if not replayed:
                    self._lmp.command(command)
                continue
            if self._chunked_run(name, length) == "interrupted":
                return "interrupted"
        elapsed = time.monotonic() - t0
        steps = self.progress.step - step0
        self.timings[name] = {
            "wall_time_s": elapsed,
            "steps": steps,
            "steps_per_s": steps / elapsed if elapsed > 0 and steps else 0.0,
        }
        if steps:
            self._log(
                f"stage {name}: {steps} steps in {elapsed:.1f} s "
                f"({self.timings[name]['steps_per_s']:.0f} steps/s)"
            )
        if name == "tilt":
            self.progress.tilt_step = self.progress.step
        return None

    def _stage_target(self, name: str, length: int) -> int:
        pr, st = self.config.protocol, self.config.steady
        if name == "flow":
            tilt = self.progress.tilt_step or 0
            return tilt + (st.max_transient_steps if st.mode == "detect" else pr.transient_steps)
        if name == "measure":
            if self.progress.window_start is None:
                self.progress.window_start = (self.progress.tilt_step or 0) + pr.transient_steps
            return max(self.progress.window_start + pr.average_steps, self.progress.step)
        return self.progress.stage_start + length

    def _chunked_run(self, name: str, length: int) -> str | None:
        pr = self.config.protocol
        target = self._stage_target(name, length)
        after_tilt = self.progress.tilt_step is not None
        for reporter in self.reporters:
            reporter.stage_started(name, self.progress.step, target, pr.timestep)
        setup = True
        while self.progress.step < target:
            n = min(pr.thermo_every, target - self.progress.step)
            self._command(self.templates.run_chunk(n, setup))
            setup = False
            self.progress.step += n
            step = self.progress.step
            self._sample_monitor(step)
            for reporter in self.reporters:
                reporter.advanced(step, self.monitor[-1])
            at_block = not after_tilt or step % pr.block_steps == 0
            if not at_block:
                continue
            if self._all_ranks_stop():
                self._checkpoint()
                return "interrupted"
            detecting = name == "flow" and self.config.steady.mode == "detect"
            if detecting and self._flow_decided(step, target):
                break
            if pr.restart_every and step % pr.restart_every == 0:
                self._checkpoint()
            if name == "measure" and step < target and self._precise_enough(step):
                break
        for reporter in self.reporters:
            reporter.stage_finished(name, self.progress.step)
        return None

    def _precise_enough(self, step: int) -> bool:
        """In the measure stage, with steady.target_rel_error on: have phi0, h and lambda
        reached it? Decided on rank 0 (which writes the files), voted to every rank;
        looked at from min_average_steps on, each time the window has grown by a tenth."""
        st = self.config.steady
        start = self.progress.window_start or 0
        length = step - start
        if not st.target_rel_error or length < st.min_average_steps:
            return False
        last = self._last_precision_check
        if last is not None and step - last < 0.1 * length:
            return False
        self._last_precision_check = step
        reached = False
        if self.rank == 0:
            from lammps_heap import analysis

            errors = analysis.precision(self.run_dir, self.config, (start, step))
            reached = all(e <= st.target_rel_error for e in errors.values())
            shown = ", ".join(f"{k} {v:.3g}" for k, v in errors.items())
            verdict = "reached" if reached else "not yet"
            self._log(
                f"precision at step {step} (window {length} steps): relative errors {shown}; "
                f"target {st.target_rel_error:g} {verdict}"
            )
        if self._any_rank(reached):
            self.progress.window_end = step
            return True
        return False

    def _flow_decided(self, step: int, target: int) -> bool:
        """In the flow stage: is the flow steady (or arrested)? Sets the window start."""
        pr, st = self.config.protocol, self.config.steady
        tilt = self.progress.tilt_step or 0
        if step < tilt + pr.transient_steps:
            return False
        # Look again once the series has grown by 5% (and at the last chunk): detection
        # costs far more than a chunk on small systems.
        last = self._last_check
        if last is not None and step < target and step - last < 0.05 * (step - tilt):
            return False
        self._last_check = step
        rows = [r for r in self.monitor if r["step"] > tilt]
        verdict = detect_steady(
            np.array([r["step"] for r in rows]),
            {k: np.array([r[k] for r in rows]) for k in MONITORED},
            mobile_mass=self._lmp.variable("mobile_mass"),
            min_start_step=tilt + pr.transient_steps,
            min_effective_samples=st.min_effective_samples,
            arrested_speed=st.arrested_speed,
            arrested_drift=st.arrested_drift,
            length=self.config.geometry.length,
        )
        self.progress.steady = verdict.to_dict()
        if verdict.status == "not_yet":
            if step >= target:
                self.progress.outcome = "not_steady"
                self._log(f"not steady at step {step}: {verdict.reason}")
            return False
        self._record_verdict(verdict)
        if verdict.status == "arrested":
            self.progress.outcome = "arrested"
        return True

    def _record_verdict(self, verdict: SteadyDetection) -> None:
        pr = self.config.protocol
        start = verdict.start_step or self.progress.step
        self.progress.window_start = pr.block_steps * math.ceil(start / pr.block_steps)
        self._log(f"{verdict.status} at step {self.progress.step}: {verdict.reason}")
        if self.rank == 0:
            rundir.atomic_write_json(self.run_dir / rundir.STEADY, verdict.to_dict())

    # ----------------------------------------------------------------- summary
    def _summary(self, status: str, message: str, lammps_message: str, wall: float) -> dict:
        pr = self.config.protocol
        steps_run = sum(t["steps"] for t in self.timings.values())
        run_wall = sum(t["wall_time_s"] for t in self.timings.values())
        window = None
        if self.progress.window_start is not None and status == "done":
            end = self.progress.window_end or self.progress.window_start + pr.average_steps
            window = [self.progress.window_start, end]
        outputs = {
            key: name
            for key, name in {
                "deck": rundir.DECK,
                "config": rundir.CONFIG,
                "log": "log.lammps",
                "run_log": rundir.RUN_LOG,
                "profiles": "profiles.dat",
                "series": "series.dat",
                "monitor": rundir.MONITOR,
                "steady": rundir.STEADY,
                "dump": "grains.dump",
                "contacts": "contacts.dump",
                "final_dump": "final.dump",
                "final_restart": "final.restart",
                "state": rundir.STATE,
            }.items()
            if (self.run_dir / name).exists()
        }
        walls = {}
        tail = [
            r
            for r in self.monitor
            if self.progress.tilt_step and r["step"] > self.progress.tilt_step
        ]
        if tail:
            walls = {
                "mean_grains_on_wall_lo": float(np.mean([r["n_wall_lo"] for r in tail])),
                "mean_grains_on_wall_hi": float(np.mean([r["n_wall_hi"] for r in tail])),
            }
        return {
            "status": status,
            "message": message,
            "lammps_message": lammps_message,
            "lammps_heap_version": __version__,
            "lammps_version": _lammps_version(),
            "seed": pr.seed,
            "steps": {
                "final": self.progress.step,
                "tilt": self.progress.tilt_step,
                "averaging_window": window,
                "stopped_at_target_precision": self.progress.window_end is not None,
                "block_steps": pr.block_steps,
                "timestep": pr.timestep,
            },
            "bed": self.progress.bed,
            "walls": walls or None,
            "steady": self.progress.steady,
            "timings": {
                "wall_time_s": wall,
                "steps_per_s": steps_run / run_wall if run_wall > 0 else 0.0,
                "stages": self.timings,
            },
            "outputs": outputs,
        }


def _lammps_version() -> str:
    try:
        from importlib.metadata import version

        return version("lammps")
    except Exception:  # pragma: no cover - metadata always present for the wheel
        return "unknown"


# --------------------------------------------------------------------- entry points
KNOWN_FILES = (
    rundir.SUMMARY, rundir.STATE, rundir.CONFIG, rundir.DECK, rundir.MONITOR, rundir.STEADY,
    rundir.RUN_LOG, "log.lammps", "profiles.dat", "series.dat", "grains.dump", "contacts.dump",
    "final.dump", "final.restart", "restart.a.lmp", "restart.b.lmp", "analysis.json",
    "profiles.csv", "profiles_cg.csv", *rundir.FIGURE_FILES,
)  # fmt: skip


def prepare_run_dir(
    config: SimulationConfig, run_dir: Path, force: bool, keep_log: bool = False
) -> None:
    """Make ``run_dir`` ready for a fresh run: refuse to overwrite anything that holds a
    run (finished, interrupted or damaged) unless ``force``; write the deck and the
    resolved configuration. ``keep_log``: keep run.log (a resume that starts over)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    found = rundir.inspect(run_dir, check_lock=False, verify=False)
    if found.status != "pending" and not force:
        if found.status == "interrupted":
            hint = "resume it ({resume=True|--resume}) or start over ({force=True|--force})"
        elif found.status == "damaged":
            hint = f"{found.note}"
        else:
            hint = "overwrite it with {force=True|--force}"
        raise ConfigError(
            "{run_dir|--out}", str(run_dir), f"holds a run with status {found.status}; {hint}"
        )
    for name in KNOWN_FILES:
        if not (keep_log and name == rundir.RUN_LOG):
            (run_dir / name).unlink(missing_ok=True)
    for name in rundir.BLOCK_FILES:
        (run_dir / (name + rundir.OLD_SUFFIX)).unlink(missing_ok=True)
    for path in run_dir.glob("checkpoint.*"):  # checkpoints, records, damaged ones set aside
        path.unlink()
    header = {
        "lammps_heap": __version__,
        "lammps": _lammps_version(),
        "seed": config.protocol.seed,
        "python": sys.version.split()[0],
    }
    rundir.atomic_write_text(run_dir / rundir.CONFIG, to_toml(config, header=header))
    rundir.atomic_write_text(run_dir / rundir.DECK, render_deck(config))


def plan_run(
    config: SimulationConfig | None, run_dir: str | Path, *, resume: bool, force: bool = False
) -> tuple[SimulationConfig, Path, bool]:
    """Get ``run_dir`` ready and say how to go on: (config, run_dir, resume?).

    A fresh run writes the deck and the resolved configuration (refusing a directory
    that holds a run unless ``force``). A resume reloads the configuration that ran and
    goes on from the newest checkpoint that matches its record, setting damaged newer
    ones aside (``NAME.damaged``); it starts over only when the run stopped before its
    first checkpoint with nothing to lose, and refuses (RunDirError, nothing changed) a
    run it cannot go on with: finished but without a readable summary, or with no
    readable checkpoint. What it finds and does goes to run.log and stderr.
    """
    run_dir = Path(run_dir)
    if not resume:
        if config is None:
            raise ConfigError("config", None, "a fresh run needs a configuration")
        prepare_run_dir(config, run_dir, force)
        return config, run_dir, False
    if not (run_dir / rundir.CONFIG).exists():
        raise ConfigError("{run_dir|--resume}", str(run_dir), "holds no run (no config.toml)")
    found = rundir.inspect(run_dir, check_lock=False)
    if found.status in rundir.FINISHED:
        raise ConfigError(
            "{run_dir|--resume}", str(run_dir), f"holds a finished run (status {found.status})"
        )
    if found.status == "damaged":
        raise RunDirError(str(run_dir), found.note)
    config = load_config(run_dir / rundir.CONFIG)
    if found.resume is None:  # stopped before its first checkpoint: nothing to lose
        prepare_run_dir(config, run_dir, force=True, keep_log=True)
        _tell(run_dir, "no checkpoint yet: starting over from step 0")
        return config, run_dir, False
    config_path, deck_path = run_dir / rundir.CONFIG, run_dir / rundir.DECK
    if not deck_path.exists():
        raise RunDirError(str(run_dir), (
            "deck.lmp, the deck this run started with and a resume replays, is missing; "
            f"restore it with: {{lammps_heap.write_deck(lammps_heap.load_config('{config_path}'), "
            f"'{deck_path}')|lammps-heap deck {config_path} -o {deck_path}}} (the same package "
            "version renders the same deck), or "
            "start over with {force=True|--force}"
        ))  # fmt: skip
    for note in found.findings:
        _tell(run_dir, f"found: {note}")
    for checkpoint in found.skipped:
        aside = checkpoint.path.with_name(checkpoint.path.name + rundir.DAMAGED_SUFFIX)
        os.replace(checkpoint.path, aside)
        _tell(run_dir, f"{checkpoint.path.name} set aside as {aside.name}")
    if found.findings:
        _tell(run_dir, f"resuming from {found.resume.path.name} and its record")
    return config, run_dir, True


def _tell(run_dir: Path, text: str) -> None:
    """Say what a resume found or did: in run.log and in the log (a warning: whoever
    resumes should know)."""
    RunLog(run_dir).message(text)
    logger.warning("%s: %s", run_dir, text)


def run_point(
    config: SimulationConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    ranks: int = 1,
    verbose: bool | None = None,
    quiet: bool | None = None,
    reporters: list[Reporter] | None = None,
) -> RunSummary:
    """Run one point into ``run_dir`` (or resume it); returns its :class:`RunSummary`.

    ``ranks``: MPI ranks (mpiexec from the mpich wheel); ``verbose``: progress bars (None:
    on a terminal or in a notebook; ``quiet=True`` is ``verbose=False``); ``reporters``
    replaces the default ones (the run log and the bars). The run directory is locked
    for the whole run (:func:`rundir.locked`): a second writer gets
    :class:`~lammps_heap.errors.RunInProgress`.
    """
    with rundir.locked(run_dir, create=not resume):
        return execute_point(
            config, run_dir, resume=resume, force=force, ranks=ranks,
            verbose=False if quiet else verbose, reporters=reporters,
        )  # fmt: skip


def execute_point(
    config: SimulationConfig | None,
    run_dir: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    ranks: int = 1,
    verbose: bool | None = None,
    reporters: list[Reporter] | None = None,
) -> RunSummary:
    """:func:`run_point` for a caller that holds ``run_dir``'s lock already."""
    if ranks < 1:
        raise ConfigError("{ranks|--ranks}", ranks, "must be >= 1")
    config, path, resuming = plan_run(config, run_dir, resume=resume, force=force)
    if ranks == 1:
        reps = reporters if reporters is not None else default_reporters(path, verbose)
        return HeapRun(config, path, reps).execute(resume=resuming)
    argv = ["run", "--execute", str(path), "--mode", "resume" if resuming else "fresh"]
    argv += ["--quiet"] if verbose is False else []
    command, env = mpi_command(ranks, argv)
    code = run_ranks(command, env)
    try:
        return RunSummary.load(path)
    except RunDirError:
        raise RunError(
            f"mpiexec exited with status {code} and no summary", run_dir=str(path)
        ) from None


def run_ranks(command: list[str], env: dict[str, str]) -> int:
    """Run mpiexec until its ranks end (the caller holds the run directory's lock).

    SIGINT and SIGTERM here are passed on to mpiexec, which passes them to every rank
    (each checkpoints and stops at the next block); mpiexec gets SIGTERM if this
    process dies (:func:`children.die_with_parent`), so no rank outlives it.
    """
    import subprocess

    from lammps_heap.engine.children import die_with_parent

    proc = subprocess.Popen(command, env=env, preexec_fn=die_with_parent(signal.SIGTERM))

    def forward(signum: int, frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signum)

    main = threading.current_thread() is threading.main_thread()
    signals = (signal.SIGINT, signal.SIGTERM) if main else ()
    previous = {s: signal.signal(s, forward) for s in signals}
    try:
        return proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def mpi_command(ranks: int, argv: list[str]) -> tuple[list[str], dict[str, str]]:
    """The mpiexec command line (from the mpich wheel) and environment that run
    ``python -m lammps_heap ARGV`` on ``ranks`` MPI ranks."""
    from lammps_heap._mpi import lib_dir

    mpiexec = shutil.which("mpiexec", path=str(Path(sys.executable).parent)) or shutil.which(
        "mpiexec"
    )
    if mpiexec is None:
        raise ConfigError("{ranks|--ranks}", ranks, "needs mpiexec (pip install 'lammps[mpi]')")
    env = dict(os.environ)
    libs = lib_dir()
    if libs:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(filter(None, [libs, env.get("LD_LIBRARY_PATH")]))
    return [mpiexec, "-n", str(ranks), sys.executable, "-m", "lammps_heap", *argv], env
