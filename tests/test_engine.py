"""The run engine on tiny systems: files, statuses, failures, reproducibility, resume."""

from __future__ import annotations

import itertools
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import lammps_heap as lh
from lammps_heap import cli, engine, rundir
from lammps_heap.config import load_config
from lammps_heap.outputs import read_ave_time, read_dump, split_blocks

from .conftest import DATA, TINY, wait_for

pytestmark = pytest.mark.lammps
RESUME = DATA / "resume.toml"


def _run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        # the run's pictures are tested in test_api.py; here the engine is
        [sys.executable, "-m", "lammps_heap", "run", *args, "--quiet", "--no-figures"],
        capture_output=True, text=True, timeout=600, cwd=cwd,
    )  # fmt: skip


def _block_steps(path: Path, kind: str) -> list[int]:
    return [s for s, _ in split_blocks(path.read_text(), kind)[1]]


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("straight") / "run"
    result = _run_cli(str(RESUME), "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def test_complete_run_leaves_every_file(straight):
    summary = json.loads((straight / "summary.json").read_text())
    assert summary["status"] == "done"
    for key in (
        "deck",
        "config",
        "log",
        "run_log",
        "profiles",
        "series",
        "monitor",
        "dump",
        "final_dump",
        "final_restart",
    ):
        assert (straight / summary["outputs"][key]).stat().st_size > 0, key
    # restart_every = 20000: the engine's checkpoints, and the deck's own restart files as
    # a hand run writes them (its restart command sets the trajectory: engine/run.py)
    assert len(list(straight.glob("checkpoint.*.restart"))) == rundir.CHECKPOINTS_KEPT
    assert all((straight / n).exists() for n in rundir.HAND_RESTARTS)
    assert summary["steps"]["averaging_window"] == [200_000, 300_000]
    assert summary["steps"]["final"] == 300_000
    assert summary["timings"]["steps_per_s"] > 0
    # the CPU time of the run process: about its wall time on one core (LAMMPS's own)
    cpu, wall = summary["timings"]["cpu_time_s"], summary["timings"]["wall_time_s"]
    assert 0.3 * wall < cpu < 1.5 * wall
    stages_cpu = sum(t["cpu_time_s"] for t in summary["timings"]["stages"].values())
    assert 0 < stages_cpu <= cpu
    assert summary["bed"]["grains"] + summary["bed"]["mobile"] == 80
    assert summary["walls"]["mean_grains_on_wall_lo"] > 0
    assert summary["walls"]["mean_grains_on_wall_hi"] > 0
    assert summary["lammps_version"].startswith("2025.7.22")
    # The resolved configuration reloads to the one that ran, and records versions and seed.
    text = (straight / "config.toml").read_text()
    assert "# lammps_heap: " in text and "# seed: 20260" in text
    assert load_config(straight / "config.toml") == load_config(RESUME)
    log = (straight / "run.log").read_text()
    assert "stage settle:" in log and "status done" in log
    # The deck as run is the one `deck` renders.
    rendered = subprocess.run(
        [sys.executable, "-m", "lammps_heap", "deck", str(RESUME)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert (straight / "deck.lmp").read_text() == rendered


def test_a_finished_run_is_analysed_and_its_raw_archives_give_the_same_analysis(straight, tmp_path):
    # The fast tier's analysis of a real run: every reading, the jackknife, the three
    # solid fractions, and the same numbers again from the raw archives alone.
    import shutil

    from lammps_heap.analysis import analyze_run_dir
    from lammps_heap.rundir import raw

    copy = tmp_path / "run"
    shutil.copytree(straight, copy)
    first = analyze_run_dir(copy)
    doc = first.to_dict()
    assert doc["schema"] == 2 and doc["phi_column"] == "phi_midplane"
    assert 0.6 < doc["phi0_midplane"]["value"] < doc["phi0_projected"]["value"] < 0.96
    assert first.jackknife and all(v >= 0 for v in first.jackknife.values() if v == v)
    assert doc["h"]["stderr"] >= doc["h"]["stderr_fit"]  # the larger of fit and jackknife
    first.save(copy)

    def no_nan(word: str) -> None:
        raise AssertionError(f"analysis.json holds {word}: not strict JSON")

    json.loads((copy / "analysis.json").read_text(), parse_constant=no_nan)
    raw.pack(copy, first.window)
    for name in ("profiles.dat", "grains.dump"):
        (copy / name).unlink()
    again = analyze_run_dir(copy).to_dict()
    assert {**again, "source": doc["source"]} == doc


def test_a_window_of_a_run_is_stated_as_its_analysis_states_it(straight):
    # What the engine's precision stop and creep watch see of a window: over the
    # averaging window, the analysis's own values and stated errors.
    from lammps_heap.analysis import analyze_run_dir, window_estimates

    doc = analyze_run_dir(straight).to_dict()
    config = load_config(straight / "config.toml")
    names = ("phi0", "h", "lambda_below_h")
    found = window_estimates(straight, config, tuple(doc["window"]), names)
    for name in names:
        assert found[name] is not None, name
        assert found[name].value == pytest.approx(doc[name]["value"], rel=1e-12), name
        assert found[name].stderr == pytest.approx(doc[name]["stderr"], rel=1e-12), name
    # a window with no blocks in it: nothing to fit
    assert window_estimates(straight, config, (0, 1000), names) == dict.fromkeys(names)


def test_profiles_cover_the_tilt_on_one_block_each(straight):
    steps = _block_steps(straight / "profiles.dat", "ave_chunk")
    assert steps == list(range(162_000, 300_001, 2000))


@pytest.mark.slow
def test_same_seed_same_numbers_other_seed_other_numbers(straight, tmp_path):
    again = tmp_path / "again"
    assert _run_cli(str(RESUME), "--out", str(again)).returncode == 0
    assert (again / "profiles.dat").read_bytes() == (straight / "profiles.dat").read_bytes()
    assert (again / "final.dump").read_bytes() == (straight / "final.dump").read_bytes()
    other = tmp_path / "other"
    result = _run_cli(str(RESUME), "--out", str(other), "--set", "protocol.seed=7")
    assert result.returncode == 0
    a, b = (straight / "final.dump").read_text(), (other / "final.dump").read_text()
    assert a != b


@pytest.fixture(scope="module")
def one_rank(tmp_path_factory) -> Path:
    """The tiny pile with the fixed protocol, on one rank."""
    out = tmp_path_factory.mktemp("one_rank") / "run"
    assert _run_cli(str(TINY), "--out", str(out), "--set", "steady.mode=fixed").returncode == 0
    return out


@pytest.mark.slow
def test_engine_run_matches_plain_lmp(one_rank, tmp_path):
    # The engine runs the deck in chunks (run N pre no post no): without checkpoints the
    # trajectory is the one a stock `lmp -in deck.lmp` computes, bit for bit. (A
    # checkpoint's write_restart migrates atoms between processors' lists, which reorders
    # force sums: runs with checkpoints agree in statistics, not in bits.)
    from .conftest import run_lmp

    out = one_rank
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "deck.lmp").write_text((out / "deck.lmp").read_text())
    assert run_lmp(plain / "deck.lmp", plain).returncode == 0
    assert (plain / "final.dump").read_bytes() == (out / "final.dump").read_bytes()
    assert (plain / "profiles.dat").read_bytes() == (out / "profiles.dat").read_bytes()


@pytest.mark.slow
def test_relative_run_directory(tmp_path):
    # As in the README's quick start: --out relative to the current directory.
    result = _run_cli(str(TINY), "--out", "runs/rel", "--set", "steady.mode=fixed", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "runs" / "rel"
    assert json.loads((out / "summary.json").read_text())["status"] == "done"
    assert "status done" in (out / "run.log").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


@pytest.mark.slow
def test_refuses_a_finished_run_without_force(straight, tmp_path):
    result = _run_cli(str(RESUME), "--out", str(straight))
    assert result.returncode == 2
    assert "holds a run with status done" in result.stderr
    assert "Traceback" not in result.stderr


def _measuring(run_dir: Path) -> bool:
    state = rundir.read_json(run_dir / "state.json")
    return bool(state) and state["stage"] == "measure" and state["step"] > 200_000


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL])
@pytest.mark.slow
def test_interrupt_then_resume_gives_a_straight_runs_statistics(straight, tmp_path, how):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "run", str(RESUME), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    wait_for(lambda: _measuring(out))
    proc.send_signal(how)
    _, err = proc.communicate(timeout=120)
    if how == signal.SIGINT:
        assert proc.returncode == 130, err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert "--resume" in summary["message"]
    else:
        assert proc.returncode == -signal.SIGKILL
    stopped_at = rundir.read_json(out / "state.json")["step"]
    assert stopped_at < 300_000

    resumed = time.time()
    result = _run_cli("--resume", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    ref = json.loads((straight / "summary.json").read_text())
    assert summary["status"] == "done"
    assert summary["steps"] == ref["steps"]
    for name, kind in rundir.BLOCK_FILES.items():
        assert (out / name).exists() == (straight / name).exists(), name
        if not (straight / name).exists():  # contacts.dump: only with output.contacts
            continue
        assert _block_steps(out / name, kind) == _block_steps(straight / name, kind), name
        assert not (out / (name + rundir.OLD_SUFFIX)).exists()
    # Up to the checkpoint the two runs are the same run, bit for bit.
    _, blocks = split_blocks((out / "profiles.dat").read_text(), "ave_chunk")
    _, ref_blocks = split_blocks((straight / "profiles.dat").read_text(), "ave_chunk")
    before = [b for s, b in blocks if s <= stopped_at]
    assert before == [b for s, b in ref_blocks if s <= stopped_at]
    monitor = (out / "monitor.csv").read_text().splitlines()
    assert len(monitor) == len((straight / "monitor.csv").read_text().splitlines())
    # The deck's restart command is replayed: LAMMPS writes (and reneighbours at) its
    # restart steps after the resume as in the straight run (restart_every 2e4: at least
    # three of them between the checkpoint and step 3e5).
    for name in ("restart.a.lmp", "restart.b.lmp"):
        assert (out / name).stat().st_mtime > resumed, name
    # Every stage's timing counts its steps once, the measure stage's (stopped midway) too:
    # what the processes before the checkpoint ran comes with it.
    stages = summary["timings"]["stages"]
    assert {k: t["steps"] for k, t in stages.items()} == {
        k: t["steps"] for k, t in ref["timings"]["stages"].items()
    }


def test_lammps_failure_is_reported_with_lammps_message(tmp_path):
    # Grains thrown at 1000 sqrt(gd) leave the box through its fixed floor: LAMMPS stops
    # with "Lost atoms". Nothing outside the run directory is touched.
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    out = tmp_path / "run"
    result = _run_cli(
        str(TINY), "--out", str(out), "--set", "protocol.initial_speed=1000", cwd=elsewhere
    )
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert "ERROR: Lost atoms" in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["lammps_message"].startswith("ERROR: Lost atoms")
    assert list(elsewhere.iterdir()) == []


@pytest.mark.slow
def test_a_pile_still_moving_after_the_settle_fails_instead_of_being_tilted(straight, tmp_path):
    # 20000 steps (1.4 sqrt(d/g)) after the start the grains are still falling: 0.44 m g d
    # of kinetic energy per grain, above steady.settled_energy (0.1).
    out = tmp_path / "run"
    result = _run_cli(str(TINY), "--out", str(out), "--set", "protocol.settle_steps=20000")
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert "still moving at the end of the settle stage (step 20000)" in summary["message"]
    assert "steady.settled_energy = 0.1" in summary["message"]
    assert "protocol.settle_steps = 20000" in summary["message"]
    assert summary["message"] in result.stderr
    assert summary["steps"]["tilt"] is None and not (out / "series.dat").exists()
    # The settled test pile passes, and says by how much in run.log.
    (line,) = [x for x in (straight / "run.log").read_text().splitlines() if "settled:" in x]
    energy = float(re.search(r"kinetic energy (\S+) m g d per grain", line).group(1))
    assert 0 < energy < load_config(RESUME).steady.settled_energy


def test_broken_deck_fails_cleanly_in_process(tmp_path):
    config = load_config(TINY)
    rundir.prepare_run_dir(config, tmp_path, force=False)
    deck = (tmp_path / "deck.lmp").read_text()
    # whatever the kernel (pair_style granular, or hybrid gran/hooke/history)
    broken = re.sub(r"^pair_style\s+\S+", "pair_style no_such_style", deck, count=1, flags=re.M)
    assert broken != deck
    (tmp_path / "deck.lmp").write_text(broken)
    summary = engine.HeapRun(config, tmp_path).execute()
    assert summary["status"] == "failed"
    assert "no_such_style" in summary["lammps_message"]
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "failed"


@pytest.mark.slow
def test_detection_on_a_short_real_run_at_low_angle_is_arrested(tmp_path):
    out = tmp_path / "run"
    result = _run_cli(
        str(TINY), "--out", str(out), "--set", "protocol.theta=5",
        "--set", "protocol.transient_steps=40000", "--set", "steady.max_transient_steps=400000",
        "--set", "steady.min_effective_samples=5", "--set", "steady.arrested_speed=0.2",
    )  # fmt: skip
    assert result.returncode == 3, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "arrested"
    assert summary["steady"]["rms_speed"] < 0.2
    assert "measure" not in summary["timings"]["stages"]
    assert (out / "steady.json").exists() and (out / "final.dump").exists()


@pytest.mark.slow
def test_a_real_run_at_low_angle_is_arrested_by_its_drift_alone(tmp_path):
    # The rms rule switched off (arrested_speed = 0): only the mean drift along the flow
    # can call the pile stopped, and it does, well before max_transient_steps.
    out = tmp_path / "run"
    result = _run_cli(
        str(TINY), "--out", str(out), "--set", "protocol.theta=5",
        "--set", "protocol.transient_steps=100000", "--set", "steady.max_transient_steps=400000",
        "--set", "steady.min_effective_samples=5", "--set", "steady.arrested_speed=0",
        "--set", "steady.arrested_drift=1e-3",
    )  # fmt: skip
    assert result.returncode == 3, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "arrested"
    assert "mean drift" in summary["steady"]["reason"]
    assert summary["steps"]["final"] < 160_000 + 400_000


@pytest.mark.slow
def test_detection_on_a_short_real_run_finds_a_steady_window(tmp_path):
    out = tmp_path / "run"
    result = _run_cli(
        str(TINY), "--out", str(out), "--set", "steady.max_transient_steps=600000",
        "--set", "steady.min_effective_samples=5",
    )  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert result.returncode == 0, summary["message"]
    start, end = summary["steps"]["averaging_window"]
    tilt = summary["steps"]["tilt"]
    assert start >= tilt + 20000 and start % 2000 == 0
    assert end - start == 10000 and summary["steps"]["final"] >= end
    steady = json.loads((out / "steady.json").read_text())
    assert steady["status"] == "steady"
    assert {s["name"] for s in steady["series"]} == {"ke_mobile", "flow_rate", "vx_creep"}
    series = read_ave_time(out / "series.dat")
    assert series["step"].iloc[-1] == summary["steps"]["final"]


@pytest.mark.slow
def test_too_short_a_budget_is_not_steady(tmp_path):
    out = tmp_path / "run"
    result = _run_cli(
        str(TINY), "--out", str(out), "--set", "steady.max_transient_steps=30000",
        "--set", "steady.min_effective_samples=50",
    )  # fmt: skip
    assert result.returncode == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "not_steady"
    assert "not stationary 30000 steps after the tilt" in summary["message"]


def test_resume_refuses_a_finished_run(straight, capsys):
    assert cli.main(["run", "--resume", str(straight)]) == 2
    assert "holds a finished run" in capsys.readouterr().err


@pytest.mark.slow
def test_two_ranks_run_the_same_protocol(one_rank, tmp_path):
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "lammps_heap", "run", str(TINY), "--out", str(out),
         "--quiet", "--ranks", "2", "--set", "steady.mode=fixed"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "done"
    assert "processors" not in summary
    assert "2 by" in (out / "log.lammps").read_text()  # LAMMPS split the box over 2 ranks
    ref = json.loads((one_rank / "summary.json").read_text())
    # The pile is built on one rank, then 2 ranks go on from its checkpoint: the same pile
    # as the one-rank run's, bit for bit (the deck draws the diameters with an atom-style
    # random() whose stream is per rank: built on 2 ranks it was another pile, a bed of 8
    # grains for 10), and each stage says on how many ranks it ran.
    ranks = {k: t["ranks"] for k, t in summary["timings"]["stages"].items()}
    assert ranks == {"build": 1, "settle": 1, "glue": 1, "pretilt": 2, "tilt": 2, "flow": 2,
                     "measure": 2, "finish": 2}  # fmt: skip
    assert summary["bed"] == ref["bed"]
    monitor, _ = rundir.read_monitor(out / "monitor.csv")
    ref_monitor, _ = rundir.read_monitor(one_rank / "monitor.csv")
    tilt = summary["steps"]["tilt"]
    assert [r for r in monitor if r["step"] <= tilt] == [
        r for r in ref_monitor if r["step"] <= tilt
    ]
    # The protocol of the one-rank run: the same steps, stages, window and blocks, every
    # grain there.
    assert summary["steps"] == ref["steps"]
    stage_steps = {k: t["steps"] for k, t in summary["timings"]["stages"].items()}
    assert stage_steps == {k: t["steps"] for k, t in ref["timings"]["stages"].items()}
    for name, kind in rundir.BLOCK_FILES.items():
        assert (out / name).exists() == (one_rank / name).exists(), name
        if (one_rank / name).exists():
            assert _block_steps(out / name, kind) == _block_steps(one_rank / name, kind), name
    assert [r["step"] for r in monitor] == [r["step"] for r in ref_monitor]
    # After the tilt the ranks sum forces in another order, so the trajectories part; the
    # flow they make is the same (seen: the last monitored rows within 4-8 %).
    after = [r["ke_mobile"] for r in monitor if r["step"] > tilt]
    ref_after = [r["ke_mobile"] for r in ref_monitor if r["step"] > tilt]
    assert np.mean(after) == pytest.approx(np.mean(ref_after), rel=0.2)
    ((_, final),) = read_dump(out / "final.dump")
    assert sorted(final["id"]) == list(range(1, 81))
    assert summary["bed"]["grains"] + summary["bed"]["mobile"] == 80


@pytest.mark.slow
def test_a_pretilted_run_resumed_inside_its_pretilt_ends_as_a_straight_one(tmp_path):
    # Preparation from a flowing state: 60 degrees for 60000 steps after the glue, then
    # theta. Killed while it is in the pretilt stage, resumed, it ends with the steps and
    # blocks of the same run made in one go (the resume replays the pretilt's gravity).
    pretilt = ["--set", "protocol.pretilt_theta=60", "--set", "protocol.pretilt_steps=60000",
               "--set", "protocol.theta=30"]  # fmt: skip
    straight = tmp_path / "straight"
    assert _run_cli(str(RESUME), "--out", str(straight), *pretilt).returncode == 0
    ref = json.loads((straight / "summary.json").read_text())
    assert ref["steps"]["tilt"] == 160_000 + 60_000
    assert "stage pretilt: 60000 steps" in (straight / "run.log").read_text()
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "run", str(RESUME), "--out", str(out), "--quiet",
         *pretilt], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    def in_pretilt() -> bool:
        state = rundir.read_json(out / "state.json")
        return bool(state) and state["stage"] == "pretilt" and state["step"] >= 180_000

    wait_for(in_pretilt)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=120)
    assert rundir.read_json(out / "state.json")["step"] < 220_000
    result = _run_cli("--resume", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == ref["steps"]
    for name, kind in rundir.BLOCK_FILES.items():
        assert (out / name).exists() == (straight / name).exists(), name
        if (straight / name).exists():
            assert _block_steps(out / name, kind) == _block_steps(straight / name, kind), name

    # And the pretilt's gravity is back after the resume: the pile flows at 60 degrees
    # between the checkpoint and the tilt as it did in the straight run.
    def pretilt_flow(run_dir: Path) -> float:
        rows = [line.split(",") for line in (run_dir / "monitor.csv").read_text().splitlines()]
        col = rows[0].index("flow_rate")
        return float(np.mean([float(r[col]) for r in rows[1:] if 200_000 < int(r[0]) <= 220_000]))

    assert pretilt_flow(straight) > 0.1
    assert pretilt_flow(out) > 0.5 * pretilt_flow(straight)


@pytest.mark.slow
def test_averaging_stops_once_phi0_h_and_lambda_reach_the_target_precision(tmp_path, monkeypatch):
    # The tiny pile's h has a relative error of about 20 % (its lambda below h 10-20 %):
    # with the real precision the target is never reached and the window is the full
    # average_steps.
    # With a precision that meets the target, the run stops at the first look
    # (min_average_steps), and the analysis uses the window it ended with.
    from lammps_heap import analysis

    settings = ["steady.mode=fixed", "protocol.average_steps=60000",
                "steady.min_average_steps=20000"]  # fmt: skip
    strict = load_config(RESUME, [*settings, "steady.target_rel_error=0.05"])
    # on two ranks: rank 0 decides and hands every rank the step of its next look
    summary = lh.run_point(strict, tmp_path / "strict", verbose=False, figures=False, ranks=2)
    assert summary["steps"]["averaging_window"] == [200_000, 260_000]
    assert not summary["steps"]["stopped_at_target_precision"]
    log = (tmp_path / "strict" / "run.log").read_text()
    assert "precision at step 220000" in log and ", lambda_below_h " in log
    assert "target 0.05 not yet" in log and "target 0.05 reached" not in log
    # the next look is where the worst error would reach the target as 1/sqrt(window):
    # h at about 19 %, (0.19/0.05)^2 = 14 windows away, past the end: one look only
    assert log.count("precision at step") == 1

    seen = []

    def met(run_dir, config, window):
        seen.append(window)
        return dict.fromkeys(analysis.PRECISION_QUANTITIES, 0.01)

    monkeypatch.setattr(analysis, "precision", met)
    summary = lh.run_point(strict, tmp_path / "loose", verbose=False, figures=False)
    assert seen == [(200_000, 220_000)]
    assert summary["steps"]["averaging_window"] == [200_000, 220_000]
    assert summary["steps"]["stopped_at_target_precision"]
    assert summary["steps"]["final"] == 220_000
    monkeypatch.undo()
    assert analysis.analyze_run_dir(tmp_path / "loose").window == (200_000, 220_000)


@pytest.mark.slow
def test_with_the_creep_watched_the_window_starts_once_lambda_stops_moving(tmp_path, monkeypatch):
    # The creep windows' readings are given (9, 7, 5, 5.05 d, +- 0.1, in the order the
    # engine asks for windows): the first two pairs differ by 14 sigma, the third agrees
    # (z = 0.35), so the averaging window starts at the third creep check, after the
    # windows that decided, and every window asked for is creep_watch_steps long, aligned on
    # the tilt and follows the one before.
    from lammps_heap import analysis
    from lammps_heap.analysis.fits import Estimate

    readings = iter([9.0, 7.0, 5.0, 5.05])
    asked: list[tuple[int, int]] = []

    def given(run_dir, config, window, names):
        asked.append(window)
        return {name: Estimate(next(readings), 0.1) for name in names}

    monkeypatch.setattr(analysis, "window_estimates", given)
    watched = ["steady.min_effective_samples=5", "steady.creep_watch_steps=10000"]
    config = load_config(TINY, ["steady.max_transient_steps=600000", *watched])
    summary = lh.run_point(config, tmp_path / "run", verbose=False, figures=False)
    tilt = summary["steps"]["tilt"]
    assert len(asked) == 4
    for (lo, hi), (next_lo, _) in itertools.pairwise(asked):
        assert hi - lo == 10_000 and (lo - tilt) % 10_000 == 0 and next_lo == hi
    log = (tmp_path / "run" / "run.log").read_text()
    checks = [line for line in log.splitlines() if "creep at step" in line]
    assert len(checks) == 3
    assert all("still moving" in c for c in checks[:2]) and "z = +0.35, settled" in checks[2]
    decided = int(checks[2].split("creep at step ")[1].split(":")[0])
    assert decided >= asked[-1][1]
    assert summary["steps"]["averaging_window"][0] == decided
    steady = json.loads((tmp_path / "run" / "steady.json").read_text())
    assert steady["status"] == "steady" and steady["creep"]["settled"]
    assert steady["creep"]["windows"] == [list(asked[-2]), list(asked[-1])]


@pytest.mark.slow
def test_a_creep_that_never_settles_leaves_the_run_not_steady(tmp_path, monkeypatch):
    from lammps_heap import analysis
    from lammps_heap.analysis.fits import Estimate

    ageing = itertools.count(20.0, -1.0)  # lambda falls by 10 sigma a window, for ever
    monkeypatch.setattr(analysis, "window_estimates", lambda run_dir, config, window, names: {
        name: Estimate(next(ageing), 0.1) for name in names})  # fmt: skip
    watched = ["steady.min_effective_samples=5", "steady.creep_watch_steps=10000"]
    config = load_config(TINY, ["steady.max_transient_steps=120000", *watched])
    summary = lh.run_point(config, tmp_path / "run", verbose=False, figures=False)
    assert summary["status"] == "not_steady"
    # the series were steady at some look (the creep was checked), the creep never
    checks = [line for line in (tmp_path / "run" / "run.log").read_text().splitlines()
              if "creep at step" in line]  # fmt: skip
    assert checks and all("still moving" in c for c in checks)
