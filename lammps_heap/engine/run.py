"""Drive LAMMPS through one parameter point, stage by stage (:class:`HeapRun`).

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

What is about the run directory rather than about LAMMPS (preparing it, planning a
resume, checkpoint records, the summary) is lammps_heap.rundir's; the one way into a run,
lock and MPI ranks included, is :func:`lammps_heap.run_point`.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from lammps_heap import rundir
from lammps_heap.config import SimulationConfig
from lammps_heap.deck import STAGES, deck_commands, environment, split_stages
from lammps_heap.engine.bed import BedCoverage, bed_coverage
from lammps_heap.engine.reporters import Reporter
from lammps_heap.engine.steady import (
    MONITORED,
    CreepCheck,
    SteadyDetection,
    creep_settled,
    detect_steady,
)
from lammps_heap.errors import RunDirError, RunError
from lammps_heap.rundir import Progress, RunSummary
from lammps_heap.session import Lammps, is_lammps_error, lammps_error

# Commands that define rather than change the state: replayed after read_restart.
REPLAY_COMMANDS = frozenset(
    {
        "pair_style", "pair_coeff", "neighbor", "neigh_modify", "comm_modify", "fix",
        "unfix", "compute", "uncompute", "variable", "thermo_style", "thermo_modify",
        "thermo", "timestep", "dump", "dump_modify", "undump", "fix_modify", "compute_modify",
        "restart",
    }
)  # fmt: skip
# Commands of the deck's build stage that must come before the box exists: replayed
# before read_restart (the processor grid, heap.lmp.j2: a restart makes the box).
BEFORE_RESTART_COMMANDS = frozenset({"processors"})
# The engine runs every command of the deck, its ``restart`` too, and replays it after a
# resume. Skipping it (so that each restart was written once, the engine checkpointing at
# the same steps) changed every trajectory from the first restart step on: LAMMPS
# reneighbours (and re-sorts its atoms) on a step that writes a restart file, so a run
# without the command sums its forces in another order from then on (measured: the
# 34-degree reference point, identical to its recorded run up to step 550000 with the
# command, apart from step 510000 without it). restart.a/b.lmp are written beside the
# checkpoints (about 1 MB on the paper's pile).
BED_TYPE = 2  # the atom type of the glued bed (templates/heap.lmp.j2, stage glue)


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
    """One parameter point in one run directory. ``stop_after``: a stage name (a shared
    pile's run, lammps_heap.rundir.pile): checkpoint at its end and stop, ``settled``.
    ``hand_over=True`` with it: stop there as ``interrupted`` instead, for MPI ranks to go
    on from that checkpoint (a lone run's pile is built on one rank,
    :func:`lammps_heap.run_point`)."""

    def __init__(
        self,
        config: SimulationConfig,
        run_dir: Path,
        reporters: list[Reporter] | None = None,
        stop_after: str | None = None,
        hand_over: bool = False,
    ) -> None:
        if stop_after is not None and stop_after not in STAGES:
            raise RunError(f"stop_after = {stop_after!r} is not a stage ({', '.join(STAGES)})")
        self.stop_after = stop_after
        self.hand_over = hand_over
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
        self._next_precision_check: int | None = None  # step of the next precision check
        # (monotonic s, cpu s, step) where this process began the current stage, and the
        # stage's clock that the checkpoint it resumed from carried
        self._stage_origin: tuple[float, float, int] | None = None
        self._stage_carried: dict[str, float] = {}
        self._creep_checked: int | None = None  # end of the last creep windows checked
        self._creep_windows: dict[tuple[int, int], tuple[float, float] | None] = {}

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

    def _any_rank_reached(self, flag: bool) -> bool:
        """The precision vote: True on every rank when ``flag`` is True on any rank."""
        self._command(self.templates.vote_reached(1 if flag else 0))
        return self._lmp.scalar("lammps_heap_reached_vote") > 0.5

    def _max_factor(self, value: float) -> float:
        """The largest of every rank's ``value`` (>= 0), on every rank."""
        self._command(self.templates.vote_factor(float(f"{value:.9g}")))
        return self._lmp.scalar("lammps_heap_factor_vote")

    def _all_ranks_stop(self) -> bool:
        """The stop vote: True on every rank when any rank was asked to stop."""
        return self._any_rank(self.stop.requested)

    # ----------------------------------------------------------------- files (rank 0)
    def _write(self, name: str, text: str) -> None:
        if self.rank == 0:
            rundir.atomic_write_text(self.run_dir / name, text)

    def _checkpoint(self) -> None:
        """LAMMPS writes a checkpoint (under a temporary name); rank 0 writes monitor.csv
        and commits it (:func:`rundir.commit_checkpoint`: renamed, its record, the newest
        two kept)."""
        step = self.progress.step
        if self._stage_origin is not None and not self.progress.stage_done:
            self.progress.stage_clock = self._stage_clock()
        self.progress.stage_timings = dict(self.timings)
        self._command(self.templates.checkpoint(step))
        self._write(rundir.MONITOR, rundir.monitor_text(self.monitor))
        if self.rank == 0:
            rundir.commit_checkpoint(self.run_dir, step, self.progress.to_dict())

    def _log(self, text: str) -> None:
        for reporter in self.reporters:
            reporter.message(text)

    # ----------------------------------------------------------------- the protocol
    def execute(self, resume: bool = False) -> RunSummary:
        """Run (or resume) the point; returns the summary written to summary.json."""
        started, cpu_started = time.monotonic(), time.process_time()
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
                lammps_message = lammps_error(exc, self.run_dir / rundir.LAMMPS_LOG)
                if is_lammps_error(lammps_message):
                    message = f"LAMMPS failed in stage {self.progress.stage}: {lammps_message}"
                else:  # not LAMMPS: our own bug or environment; say so plainly
                    lammps_message = ""
                    message = f"stage {self.progress.stage}: {type(exc).__name__}: {exc}"
            finally:
                os.chdir(cwd)
            if status != "failed":
                self._close_lammps()
            document = rundir.summary_document(
                status=status, message=message, lammps_message=lammps_message,
                wall_time_s=time.monotonic() - started,
                cpu_time_s=time.process_time() - cpu_started, protocol=self.config.protocol,
                progress=self.progress, timings=self.timings, monitor=self.monitor,
                origin=rundir.pile_origin(self.run_dir),
            )  # fmt: skip
            summary = rundir.finish_run(self.run_dir, document, self.monitor, write=self.rank == 0)
            self._log(f"status {status}: {message}")
        for reporter in self.reporters:
            reporter.close()
        return summary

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
            if name == self.stop_after:
                if not replayed:  # (a resume into this stage starts from its checkpoint)
                    self._checkpoint()
                if self.hand_over:
                    return "interrupted", (
                        f"the pile is built on one rank: the run goes on from "
                        f"checkpoint.{self.progress.step}.restart on MPI ranks; if they "
                        f"do not start, resume with: lammps-heap run --resume {self.run_dir}"
                    )
                return "settled", (
                    f"the pile is ready: checkpoint.{self.progress.step}.restart at the end of "
                    f"stage {name} (step {self.progress.step})"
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
        current = names.index(self.progress.stage)
        # the stages earlier processes ran to their end keep their timings: the checkpoint
        # carries them (one written before 2026-12-17 does not: the last summary.json's)
        done = names[: current + (1 if self.progress.stage_done else 0)]
        earlier = self.progress.stage_timings
        if earlier is None:
            summary = rundir.read_json(self.run_dir / rundir.SUMMARY) or {}
            earlier = (summary.get("timings") or {}).get("stages") or {}
        self.timings = {k: v for k, v in earlier.items() if k in done}
        self.monitor, dropped = rundir.read_monitor(
            self.run_dir / rundir.MONITOR, self.progress.step
        )
        if dropped:
            self._log(f"monitor.csv: {dropped} unreadable lines dropped")
        if self.rank == 0:
            rundir.set_aside_for_resume(self.run_dir, self.progress.step)
        self._open_lammps(append_log=True)
        for command in deck_commands(stages[names[0]]):
            if _first_word(command) in BEFORE_RESTART_COMMANDS:
                self._lmp.command(command)
        self._command(self.templates.resume(self.progress.step))
        for name in names[: current + 1]:
            for command in deck_commands(stages[name]):
                if _first_word(command) in REPLAY_COMMANDS:
                    self._lmp.command(command)
        self._command(self.templates.vote_setup())
        self._log(f"resumed at step {self.progress.step} in stage {self.progress.stage}")
        return current

    def _stage_clock(self) -> dict[str, float]:
        """The current stage's wall and cpu seconds and steps so far: this process's since
        it began the stage, plus what the checkpoint it resumed from carried."""
        assert self._stage_origin is not None
        t0, cpu0, step0 = self._stage_origin
        carried = self._stage_carried
        return {
            "wall_time_s": carried.get("wall_time_s", 0.0) + time.monotonic() - t0,
            "cpu_time_s": carried.get("cpu_time_s", 0.0) + time.process_time() - cpu0,
            "steps": carried.get("steps", 0) + self.progress.step - step0,
        }

    def _run_stage(self, name: str, text: str, replayed: bool) -> str | None:
        """Execute one stage; a ``run N`` line becomes a chunked run. Returns
        ``"interrupted"`` when stopped, else None."""
        # a stage resumed midway goes on with the clock its checkpoint carried (only a
        # checkpoint inside a stage carries one)
        self._stage_origin = (time.monotonic(), time.process_time(), self.progress.step)
        self._stage_carried = dict(self.progress.stage_clock or {})
        for command in deck_commands(text):
            length = _run_length(command)
            if length is None:
                if not replayed:
                    self._lmp.command(command)
                continue
            if self._chunked_run(name, length) == "interrupted":
                return "interrupted"
        clock = self._stage_clock()  # cpu: every thread of this process
        elapsed, cpu, steps = clock["wall_time_s"], clock["cpu_time_s"], int(clock["steps"])
        before = self.timings.get(name) if replayed else None
        if before:  # a resume at this stage's end: its timing is an earlier process's
            elapsed, cpu = elapsed + before["wall_time_s"], cpu + before.get("cpu_time_s", 0.0)
            steps += int(before["steps"])
        self.progress.stage_clock, self._stage_carried = None, {}
        self.timings[name] = {
            "wall_time_s": elapsed,
            "cpu_time_s": cpu,
            "steps": steps,
            "steps_per_s": steps / elapsed if elapsed > 0 and steps else 0.0,
            "ranks": before.get("ranks", self._lmp.ranks) if before else self._lmp.ranks,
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
        reached it? Decided on rank 0 (which writes the files), voted to every rank.
        First looked at once the window is min_average_steps long; then where the worst
        relative error e would reach the target t if it fell as 1/sqrt(window): at
        (e/t)^2 times the window (at least 1.2 times; 1.5 times after a failed fit). A
        look is an analysis (15-30 s on the paper's pile), so a target out of reach costs
        one or two looks, not one per tenth of the window."""
        st = self.config.steady
        start = self.progress.window_start or 0
        length = step - start
        if not st.target_rel_error or length < st.min_average_steps:
            return False
        if self._next_precision_check is not None and step < self._next_precision_check:
            return False
        reached, worst = False, math.inf
        if self.rank == 0:
            from lammps_heap import analysis

            errors = analysis.precision(self.run_dir, self.config, (start, step))
            worst = max(errors.values())
            reached = worst <= st.target_rel_error
            shown = ", ".join(f"{k} {v:.3g}" for k, v in errors.items())
            verdict = "reached" if reached else "not yet"
            self._log(
                f"precision at step {step} (window {length} steps): relative errors {shown}; "
                f"target {st.target_rel_error:g} {verdict}"
            )
        if self._any_rank_reached(reached):
            self.progress.window_end = step
            return True
        # rank 0's factor, handed to every rank (the vote's max), so that all look again
        # at the same step
        factor = 0.0
        if self.rank == 0:
            factor = (worst / st.target_rel_error) ** 2 if math.isfinite(worst) else 1.5
        factor = self._max_factor(min(factor, 1e6))
        block = self.config.protocol.block_steps
        self._next_precision_check = start + block * math.ceil(max(factor, 1.2) * length / block)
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
        if verdict.status == "steady" and st.creep_watch_steps:
            verdict = self._creep_verdict(verdict, step, tilt)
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

    def _creep_verdict(self, verdict: SteadyDetection, step: int, tilt: int) -> SteadyDetection:
        """The series are steady; has the creep's lambda (steady.target_reading) also
        stopped moving over the two latest whole windows of steady.creep_watch_steps steps
        after the tilt? If so the averaging window starts here (after the windows that
        decided); if not, ``not_yet``. Each window is analysed once, on rank 0; the
        verdict is voted to every rank."""
        st = self.config.steady
        width = st.creep_watch_steps
        end = tilt + (step - tilt) // width * width

        def waiting(why: str, check: CreepCheck | None = None) -> SteadyDetection:
            return replace(verdict, status="not_yet", start_step=None, creep=check,
                           reason=f"{verdict.reason}; {why}")  # fmt: skip

        if end - tilt < 2 * width:
            return waiting(f"the creep is watched from step {tilt + 2 * width} on")
        if end == self._creep_checked:
            return waiting(f"the creep was moving at step {end}")
        self._creep_checked = end
        windows = ((end - 2 * width, end - width), (end - width, end))
        check = CreepCheck(windows, (math.nan,) * 2, (math.nan,) * 2, math.nan, False)
        if self.rank == 0:
            earlier, later = (self._creep_reading(w) for w in windows)
            check = creep_settled(windows, earlier, later, st.creep_max_z)
            self._log(f"creep at step {step}: {check.describe(st.target_reading)}")
        said = check.describe(st.target_reading)
        if not self._any_rank_reached(check.settled):
            return waiting(f"the creep still moving: {said}", check)
        # the series' start is never after this look (it is at least the minimum transient)
        reason = f"{verdict.reason}; the creep settled: {said}"
        return replace(verdict, start_step=step, reason=reason, creep=check)

    def _creep_reading(self, window: tuple[int, int]) -> tuple[float, float] | None:
        """steady.target_reading over one window: (value, stated error), or None."""
        if window not in self._creep_windows:
            from lammps_heap import analysis

            name = self.config.steady.target_reading
            found = analysis.window_estimates(self.run_dir, self.config, window, (name,))[name]
            self._creep_windows[window] = None if found is None else (found.value, found.stderr)
        return self._creep_windows[window]

    def _record_verdict(self, verdict: SteadyDetection) -> None:
        pr = self.config.protocol
        start = verdict.start_step or self.progress.step
        self.progress.window_start = pr.block_steps * math.ceil(start / pr.block_steps)
        self._log(f"{verdict.status} at step {self.progress.step}: {verdict.reason}")
        if self.rank == 0:
            rundir.atomic_write_json(self.run_dir / rundir.STEADY, verdict.to_dict())
