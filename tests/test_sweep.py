"""Sweeps: grid expansion and validation, the hash store, Dask execution, results, figures."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lammps_heap import cli, rundir
from lammps_heap import sweep as sw
from lammps_heap.deck import config_pile_key
from lammps_heap.errors import ConfigError

from .conftest import lock_holder

# The tiny heap of tests/data/tiny.toml with a fixed protocol: ~3-4 s a point.
TINY_BASE = """
[base.grains]
count = 80
[base.geometry]
length = 10.0
[base.protocol]
settle_steps = 160000
transient_steps = 20000
average_steps = 10000
block_steps = 2000
sample_every = 100
thermo_every = 2000
restart_every = 0
[base.output]
dump_every = 5000
[base.steady]
mode = "fixed"
"""
# Two flowing points and one whose grains are thrown out of the box ("ERROR: Lost atoms").
STORE_POINTS = """
[[points]]
protocol.theta = 30.0
[[points]]
protocol.theta = 34.0
[[points]]
protocol.theta = 34.0
protocol.initial_speed = 1000.0
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _tiny(**axes: object) -> dict:
    import tomllib

    data = tomllib.loads(TINY_BASE)
    data["axes"] = axes
    return data


# ------------------------------------------------------------------------- the grid
def test_full_grid_with_replicas_and_hashes():
    sweep = sw.sweep_from_dict(
        _tiny(**{"protocol.theta": [30, 34], "material.mu_w": [0.3, 1.0], "replicas": 2})
    )
    assert sweep.axes == ("protocol.theta", "material.mu_w")
    assert len(sweep.points) == 8
    first = sweep.points[0]
    assert first.values_dict == {"protocol.theta": 30, "material.mu_w": 0.3}
    assert [p.replica for p in sweep.points[:2]] == [0, 1]
    # seed = base seed + replica index; replicas share a group, nothing else does
    assert [p.config.protocol.seed for p in sweep.points[:2]] == [20260, 20261]
    assert sweep.points[0].group == sweep.points[1].group
    assert len({p.group for p in sweep.points}) == 4
    assert len({p.key for p in sweep.points}) == 8
    # the hash: 12 hex of sha256 of the sorted JSON of the resolved configuration
    text = json.dumps(first.config.to_dict(), sort_keys=True, separators=(",", ":"))
    assert first.key == hashlib.sha256(text.encode()).hexdigest()[:12]
    assert first.config.material.mu_w == 0.3 and first.config.protocol.theta == 30.0
    assert sweep.points[-1].config.material.mu_w == 1.0
    assert sweep.points[-1].config.protocol.theta == 34.0


def test_a_local_sweep_gives_a_lone_point_the_cores_its_workers_leave(monkeypatch):
    from types import SimpleNamespace

    from lammps_heap import _mpi
    from lammps_heap.sweep import execution

    def jobs(*counts: int) -> list:
        return [SimpleNamespace(point=SimpleNamespace(config=SimpleNamespace(
            grains=SimpleNamespace(count=n)))) for n in counts]  # fmt: skip

    monkeypatch.setattr(execution, "free_cores", lambda: 2)
    monkeypatch.setattr(_mpi, "free_cores", lambda: 2)
    monkeypatch.setattr(_mpi, "_mpiexec", lambda: "/usr/bin/mpiexec")
    big = _mpi.AUTO_RANKS_MIN_GRAINS
    assert execution.point_ranks(jobs(big), workers=2, scheduler=None) == 2
    assert execution.point_ranks(jobs(big - 1), workers=2, scheduler=None) == 1  # too small
    assert execution.point_ranks(jobs(big, big), workers=2, scheduler=None) == 1  # a core each
    assert execution.point_ranks(jobs(big), workers=1, scheduler=None) == 1  # asked for one
    assert execution.point_ranks(jobs(big), workers=2, scheduler="tcp://h:8786") == 1
    monkeypatch.setattr(execution, "free_cores", lambda: 1)
    assert execution.point_ranks(jobs(big), workers=2, scheduler=None) == 1  # one core


def test_points_list_times_axes_and_nested_or_quoted_keys():
    data = _tiny(protocol={"theta": [30, 40]})  # what TOML makes of protocol.theta = [...]
    data["points"] = [
        {"material": {"mu_g": 0.3, "mu_w": 0.6}},
        {"material.mu_g": 1.0, "material.mu_w": 1.0, "geometry.gap": 1.5},
    ]
    sweep = sw.sweep_from_dict(data)
    assert sweep.axes == ("material.mu_g", "material.mu_w", "geometry.gap", "protocol.theta")
    assert [(p.config.material.mu_g, p.config.protocol.theta) for p in sweep.points] == [
        (0.3, 30.0), (0.3, 40.0), (1.0, 30.0), (1.0, 40.0),
    ]  # fmt: skip
    assert sweep.points[2].config.geometry.gap == 1.5
    assert sweep.points[0].config.geometry.gap == pytest.approx(1.32)
    # --set changes the base of every point; on a setting the sweep varies it is refused
    changed = sw.sweep_from_dict(data, ["material.k_n=2e6"])
    assert {p.config.material.k_n for p in changed.points} == {2e6}
    assert [p.config.protocol.theta for p in changed.points] == [30.0, 40.0, 30.0, 40.0]
    assert changed.points[0].key != sweep.points[0].key
    with pytest.raises(ConfigError, match=r"protocol\.theta varies in the sweep"):
        sw.sweep_from_dict(data, ["protocol.theta=20"])
    # a point keeps its hash whatever else the sweep holds
    alone = sw.sweep_from_dict(_tiny(**{"protocol.theta": [30]}))
    same = sw.sweep_from_dict(_tiny(**{"protocol.theta": [30, 34]}))
    assert alone.points[0].key == same.points[0].key


@pytest.mark.parametrize(
    ("data", "key", "words"),
    [
        ({"axes": {"protocol.thetta": [30]}}, "axes.protocol.thetta", "did you mean"),
        ({"axes": {"protocol.theta": 30}}, "axes.protocol.theta", "non-empty list"),
        ({"axes": {"replicas": 0}}, "axes.replicas", "integer >= 1"),
        ({"axis": {}}, "axis", "did you mean axes"),
        ({"points": [{"material.mu": 1}]}, "points[1].material.mu", "unknown setting"),
        ({"axes": {"protocol.theta": [30, 30.0]}}, "points", "same configuration as sweep point 1"),
    ],
)  # fmt: skip
def test_bad_sweep_files_name_the_setting(data, key, words):
    with pytest.raises(ConfigError) as info:
        sw.sweep_from_dict(data)
    assert info.value.key == key
    assert words in str(info.value)


def test_bad_axis_name_and_bad_value_exit_2_before_any_run(tmp_path, capsys):
    out = tmp_path / "out"
    bad_name = _write(tmp_path / "a.toml", TINY_BASE + '[axes]\n"material.mu_ww" = [0.6]\n')
    assert cli.main(["sweep", str(bad_name), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "axes.material.mu_ww" in err and "did you mean material.mu_w" in err
    bad_value = _write(tmp_path / "b.toml", TINY_BASE + "[axes]\nmaterial.mu_w = [0.6, -1]\n")
    assert cli.main(["sweep", str(bad_value), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "material.mu_w = -1.0: friction must be >= 0" in err
    assert "[sweep point 2 of 2: material.mu_w=-1 replica=0]" in err
    assert "Traceback" not in err
    assert not out.exists()  # validated up front: nothing was written, nothing ran


def test_combine_replicas_takes_the_larger_error():
    # scatter dominates: s / sqrt(n) = 1 / sqrt(3) > sqrt(3 * 0.1^2) / 3
    m = sw.combine_replicas([1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
    assert (m.value, m.n) == (2.0, 3)
    assert m.stderr == pytest.approx(1 / math.sqrt(3))
    # propagated errors dominate: sqrt(0.3^2 + 0.4^2) / 2 = 0.25 > 0
    m = sw.combine_replicas([1.0, 1.0], [0.3, 0.4])
    assert m.stderr == pytest.approx(0.25)
    # a replica without a value is left out; one without an error leaves the scatter
    m = sw.combine_replicas([1.0, math.nan, 3.0], [math.nan, 0.1, 0.1])
    assert (m.value, m.n) == (2.0, 2)
    assert m.stderr == pytest.approx(1.0)
    assert sw.combine_replicas([5.0], [0.2]) == sw.ReplicaMean(5.0, 0.2, 1)
    assert sw.combine_replicas([math.nan], [0.2]).n == 0


def test_relations_fit_lines_per_friction_pair_or_say_why():
    theta = np.array([25.0, 30.0, 35.0, 40.0])
    rows = []
    for mu_w in (0.6, 1.0):
        for t in theta:
            tan = math.tan(math.radians(t))
            rows.append({
                "protocol.theta": t, "material.mu_g": 0.3, "material.mu_w": mu_w,
                "geometry.gap": 1.32, "status": "done" if mu_w == 0.6 or t < 30 else "failed",
                "l_nu": 2.0 * tan + 0.1, "l_nu_err": 0.01,
                "h": 4.0 * tan, "h_err": 0.1, "lambda": 0.5 * 4.0 * tan + 0.2, "lambda_err": 0.02,
                "lambda_below_h": 4.0 * tan + 0.5, "lambda_below_h_err": 0.02,
                "bed_limited": False,
            })  # fmt: skip
    # a point whose creep window the bed bends stays out of the lambda lines
    rows.append({**rows[0], "protocol.theta": 45.0, "l_nu": 2.1, "h": 5.0, "lambda": 40.0,
                 "lambda_below_h": 40.0, "bed_limited": True})  # fmt: skip
    axes = ["protocol.theta", "material.mu_w"]
    table = sw.relations_table(pd.DataFrame(rows), axes)  # the paper's reading by default
    good = table[table["material.mu_w"] == 0.6].set_index("relation")
    assert good.loc["l_nu_vs_tan_theta", "slope"] == pytest.approx(2.0)
    assert good.loc["l_nu_vs_tan_theta", "intercept"] == pytest.approx(0.1)
    assert good.loc["lambda_vs_h", "y"] == "lambda_below_h"
    assert good.loc["lambda_vs_h", "slope"] == pytest.approx(1.0)
    assert good.loc["lambda_vs_h", "n_points"] == 4
    table = sw.relations_table(pd.DataFrame(rows), axes, reading="lambda")
    good = table[table["material.mu_w"] == 0.6].set_index("relation")
    assert good.loc["lambda_vs_h", "slope"] == pytest.approx(0.5)
    assert good.loc["lambda_vs_h", "intercept"] == pytest.approx(0.2)
    assert good.loc["lambda_vs_h", "slope_err"] > 0
    bad = table[table["material.mu_w"] == 1.0]
    assert bad["slope"].isna().all()
    assert bad["reason"].str.contains("too few points").all()


def test_a_crashed_run_process_costs_its_point_only(tmp_path):
    crash = [sys.executable, "-c", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)"]
    result = sw.run_point_process(crash, str(tmp_path), "abc", "sweep-1")
    assert result["status"] == "failed"
    assert "SIGSEGV" in result["message"]
    assert rundir.read_json(tmp_path / "summary.json")["status"] == "failed"
    assert sw.stored_status(tmp_path) == "failed"
    stopped = [sys.executable, "-c", "import os, signal; os.kill(os.getpid(), signal.SIGTERM)"]
    (tmp_path / "summary.json").unlink()
    assert sw.run_point_process(stopped, str(tmp_path), "abc", "sweep-2")["status"] == (
        "interrupted"
    )
    # a sweep told to stop starts no more points
    sw.stop_children("sweep-3")
    assert sw.run_point_process(crash, str(tmp_path), "abc", "sweep-3")["status"] == ("not_started")


# ------------------------------------------------------------------------- real runs
@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """Three points on a real LocalCluster with two workers: two flow, one fails."""
    root = tmp_path_factory.mktemp("sweep")
    path = _write(root / "store.toml", TINY_BASE + STORE_POINTS)
    out = root / "out"
    code = cli.main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"])
    assert code == 1  # one point failed
    return out


def _index(out: Path) -> dict[str, dict]:
    doc = json.loads((out / "index.json").read_text())
    return {(p["values"]["protocol.theta"], p["values"].get("protocol.initial_speed")): p
            for p in doc["points"]}  # fmt: skip


def _mtimes(out: Path) -> dict[str, int]:
    return {p.name: (p / "summary.json").stat().st_mtime_ns for p in (out / "points").iterdir()}


def _attempts(run_dir: Path) -> int:
    return sum(line.startswith("# ") for line in (run_dir / sw.CHILD_LOG).read_text().splitlines())


@pytest.mark.lammps
@pytest.mark.slow
def test_sweep_on_a_local_cluster_runs_every_point_and_a_failure_costs_one(store):
    index = _index(store)
    assert index[(30.0, None)]["status"] == "done"
    assert index[(34.0, None)]["status"] == "done"
    failed = index[(34.0, 1000.0)]
    assert failed["status"] == "failed"
    assert failed["message"].startswith("ERROR: Lost atoms")
    for entry in index.values():
        run_dir = store / entry["dir"]
        assert run_dir.name == entry["hash"]
        point = json.loads((run_dir / "point.json").read_text())
        assert point["values"] == entry["values"]
        from lammps_heap.config import load_config

        assert sw.config_hash(load_config(run_dir / "config.toml").to_dict()) == entry["hash"]
    summary = rundir.read_json(store / failed["dir"] / "summary.json")
    assert summary["lammps_message"].startswith("ERROR: Lost atoms")


@pytest.mark.lammps
@pytest.mark.slow
def test_a_sweep_point_on_two_ranks_builds_its_pile_on_one(tmp_path):
    path = _write(tmp_path / "two.toml", TINY_BASE + "[axes]\nprotocol.theta = [34.0]\n")
    out = tmp_path / "out"
    code = cli.main(["sweep", str(path), "--out", str(out), "--workers", "1", "--ranks", "2",
                     "--quiet"])  # fmt: skip
    assert code == 0
    (point,) = (out / "points").iterdir()
    summary = rundir.read_json(point / "summary.json")
    assert summary["status"] == "done"
    ranks = {k: t["ranks"] for k, t in summary["timings"]["stages"].items()}
    assert ranks["settle"] == 1 and ranks["flow"] == ranks["measure"] == 2
    assert (point / "analysis.json").exists()


@pytest.mark.lammps
@pytest.mark.slow
def test_results_tables_have_every_column(store):
    results = pd.read_csv(store / "results.csv")
    assert len(results) == 3
    for q in sw.QUANTITIES:
        assert q in results and f"{q}_err" in results
    for col in ("hash", "status", "reason", "protocol.theta", "material.mu_g", "material.mu_w",
                "geometry.gap", "protocol.seed", "protocol.initial_speed"):  # fmt: skip
        assert col in results
    done = results[results["status"] == "done"]
    assert len(done) == 2
    assert done["phi0"].between(0.7, 0.95).all() and (done["phi0_err"] > 0).all()
    assert (done["l_nu"] > 0).all() and np.allclose(done["h"], 2 * done["l_nu"])
    failed = results[results["status"] == "failed"].iloc[0]
    assert math.isnan(failed["l_nu"]) and "Lost atoms" in failed["reason"]
    # where a fit failed its value is NaN and the reason names the quantity
    no_fit = results[(results["status"] == "done") & results["lambda"].isna()]
    assert len(no_fit) >= 1  # the tiny pile has no creep zone: its lambda fit fails
    assert all("lambda" in r and "creep" in r for r in no_fit["reason"])
    parquet = pd.read_parquet(store / "results.parquet")
    assert list(parquet.columns) == list(results.columns) and len(parquet) == 3
    combined = pd.read_csv(store / "results_combined.csv")
    assert len(combined) == 3 and (combined["n_replicas"] == 1).all()
    relations = pd.read_csv(store / "relations.csv")
    assert set(relations["relation"]) == {"l_nu_vs_tan_theta", "lambda_vs_h"}
    assert len(relations) == 4  # per value of initial_speed, the other varied setting
    for col in ("slope", "slope_err", "intercept", "intercept_err", "reason", "material.mu_g"):
        assert col in relations
    # two flowing angles are too few for a line with errors: said, not drawn
    assert relations["slope"].isna().all()
    assert relations["reason"].str.contains("too few points").all()


# The store varies protocol.initial_speed too (the failing point): the per-angle figures
# are drawn per value of every parameter but theta, and only the flowing group has any.
FIGURE_FILES = [
    f"{name}{tag}.{ext}"
    for name, tag in [("solid_fraction", "_initial_speed1"), ("velocity", "_initial_speed1"),
                      ("mu_of_i", "_initial_speed1"), ("lambda_vs_h", "")]
    for ext in ("png", "pdf")
]  # fmt: skip


@pytest.mark.lammps
@pytest.mark.slow
def test_figures_are_written_and_redrawn_by_plot(store, capsys):
    figures = store / "figures"
    assert sorted(p.name for p in figures.glob("*.p*")) == sorted(FIGURE_FILES)
    for name in FIGURE_FILES:
        assert (figures / name).stat().st_size > 1000, name
    shutil.rmtree(figures)
    assert cli.main(["plot", str(store)]) == 0
    printed = capsys.readouterr()
    for name in FIGURE_FILES:
        path = figures / name
        assert path.stat().st_size > 1000 and str(path) in printed.out
    # what could not be drawn is said: the failed group, fits the tiny heap cannot make
    notes = (figures / "notes.txt").read_text()
    assert "no finished point with profiles" in notes
    assert "lambda vs h" in notes
    assert cli.main(["plot", str(store / "nothing")]) == 2


@pytest.mark.lammps
@pytest.mark.slow
def test_store_skips_finished_retries_failed_and_runs_only_new_points(store, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(store, out)
    before = _mtimes(out)
    path = _write(tmp_path / "store.toml", TINY_BASE + STORE_POINTS)
    # the same sweep again: every point is finished (done, or failed without retry)
    report = sw.run_sweep(sw.load_sweep(path), out, workers=2, quiet=True, figures=False)
    assert report.ran == 0 and report.exit_code == 1
    assert _mtimes(out) == before
    # --retry-failed reruns the failed point only (it fails again)
    report = sw.run_sweep(
        sw.load_sweep(path), out, workers=2, quiet=True, retry_failed=True, figures=False
    )
    assert report.ran == 1 and report.exit_code == 1
    failed = _index(out)[(34.0, 1000.0)]
    after = _mtimes(out)
    assert after[failed["hash"]] > before[failed["hash"]]
    assert _attempts(out / failed["dir"]) == 2
    assert {k: v for k, v in after.items() if k != failed["hash"]} == {
        k: v for k, v in before.items() if k != failed["hash"]
    }
    # one more angle in the file: only the new point runs
    more = _write(tmp_path / "more.toml", TINY_BASE + STORE_POINTS + "[[points]]\n"
                  "protocol.theta = 38.0\n")  # fmt: skip
    report = sw.run_sweep(sw.load_sweep(more), out, workers=2, quiet=True, figures=False)
    assert report.ran == 1
    index = _index(out)
    assert index[(38.0, None)]["status"] == "done"
    assert set(_mtimes(out)) - set(after) == {index[(38.0, None)]["hash"]}
    assert {k: v for k, v in _mtimes(out).items() if k in after} == after
    results = pd.read_csv(out / "results.csv")
    assert len(results) == 4 and (results["status"] == "done").sum() == 3
    # three flowing angles: l_nu vs tan(theta) is now fitted
    relations = pd.read_csv(out / "relations.csv")
    flowing = relations[relations["protocol.initial_speed"] == 1.0].set_index("relation")
    assert np.isfinite(flowing.loc["l_nu_vs_tan_theta", "slope"])
    assert flowing.loc["l_nu_vs_tan_theta", "n_points"] == 3
    assert flowing.loc["l_nu_vs_tan_theta", "slope_err"] > 0


# A slower tiny point with checkpoints, to stop mid-run (tests/data/resume.toml).
RESUMABLE = (
    TINY_BASE.replace("transient_steps = 20000", "transient_steps = 40000")
    .replace("average_steps = 10000", "average_steps = 100000")
    .replace("restart_every = 0", "restart_every = 20000")
    + '[axes]\n"protocol.theta" = [34.0]\n'
)


def _running_lammps(run_dir: Path) -> list[int]:
    import psutil

    pids = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        cmd = " ".join(proc.info["cmdline"] or [])
        if "lammps_heap" in cmd and " run " in f" {cmd} " and str(run_dir) in cmd:
            pids.append(proc.info["pid"])
    return pids


@pytest.mark.lammps
@pytest.mark.parametrize("whom", ["sweep", "group"])
@pytest.mark.slow
def test_interrupted_sweep_stops_its_points_and_resumes_them(tmp_path, whom):
    path = _write(tmp_path / "resumable.toml", RESUMABLE)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "sweep", str(path), "--out", str(out),
         "--workers", "1", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    point = sw.load_sweep(path).points[0]
    run_dir = out / "points" / point.key
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        state = rundir.read_json(run_dir / "state.json")
        if state and state["stage"] == "measure" and state["step"] > 200_000:
            break
        time.sleep(0.05)
    else:
        proc.kill()
        raise AssertionError("the point never reached its averaging window")
    if whom == "sweep":  # SIGINT to the sweep only: it must stop the point itself
        os.kill(proc.pid, signal.SIGINT)
    else:  # Ctrl-C on a terminal: the sweep, its workers and the run process all get it
        os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert _running_lammps(run_dir) == []
    assert rundir.read_json(run_dir / "summary.json")["status"] == "interrupted"
    assert json.loads((out / "index.json").read_text())["points"][0]["status"] == "interrupted"
    stopped_at = rundir.read_json(run_dir / "state.json")["step"]
    assert stopped_at < 300_000
    # the same sweep again resumes the point from its checkpoint
    report = sw.run_sweep(sw.load_sweep(path), out, workers=1, quiet=True, figures=False)
    assert report.exit_code == 0 and report.ran == 1
    assert "resumed at step" in (run_dir / "run.log").read_text()
    summary = rundir.read_json(run_dir / "summary.json")
    assert summary["status"] == "done" and summary["steps"]["final"] == 300_000
    assert json.loads((out / "index.json").read_text())["points"][0]["status"] == "done"


def test_results_parquet_is_written_only_where_pyarrow_is_installed(tmp_path, monkeypatch):
    import importlib.util

    table = pd.DataFrame({"hash": ["a1", "b2"], "phi0": [0.81, 0.83]})
    results = sw.SweepResults(tmp_path, (), table, pd.DataFrame(), pd.DataFrame())
    assert "parquet" in results.save()  # the test extra installs pyarrow
    assert pd.read_parquet(tmp_path / "results.parquet").equals(table)
    found = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else found(name, *a)
    )
    paths = results.save()
    # without pyarrow: results.csv alone, and the parquet copy of an earlier save is gone
    assert "parquet" not in paths and not (tmp_path / "results.parquet").exists()
    assert pd.read_csv(paths["results"]).equals(table)


# ------------------------------------------------------------------------- shared piles
def _plan(sweep: sw.Sweep, out: Path) -> tuple[list[sw.Job], list[sw.PileJob], dict[str, str]]:
    sw.prepare_store(sweep, out)
    notes: dict[str, str] = {}
    jobs, _ = sw.plan_jobs(sweep, out, retry_failed=False, notes=notes)
    jobs, piles = sw.plan_piles(out, jobs, retry_failed=False, notes=notes)
    return jobs, piles, notes


def test_points_share_a_pile_exactly_when_their_decks_agree_before_the_tilt(tmp_path):

    data = _tiny(**{"protocol.theta": [30.0, 34.0], "replicas": 2})
    data["points"] = [{}, {"grains.count": 90}, {"output.dump_every": 10000}]
    sweep = sw.sweep_from_dict(data)
    assert sweep.share_settle and len(sweep.points) == 12
    keys = {p.key: config_pile_key(p.config) for p in sweep.points}
    # the angle and the settings read after the tilt leave the pile alone; the seed and
    # the grain count make another one
    by_pile: dict[str, set] = {}
    for p in sweep.points:
        by_pile.setdefault(keys[p.key], set()).add((p.config.grains.count, p.config.protocol.seed))
    assert sorted(len(v) for v in by_pile.values()) == [1, 1, 1, 1]
    assert len(by_pile) == 4  # (80 or 90 grains) x (2 seeds)
    base = sweep.points[0].config
    for setting, value in [("steady.settled_energy", 0.05), ("output.contacts", True),
                           ("material.mu_w", 0.3)]:  # fmt: skip
        other = sw.sweep_from_dict(_tiny(**{setting: [value]})).points[0].config
        assert config_pile_key(other) != config_pile_key(base), setting
    out = tmp_path / "store"
    sw.prepare_store(sweep, out)  # one point stopped before its first checkpoint (while it
    (sw.point_dir(out, sweep.points[0]) / "log.lammps").write_text("")  # was seeded, say)
    jobs, piles, _ = _plan(sweep, out)
    assert sorted(len(p.points) for p in piles) == [2, 2, 4, 4]
    assert jobs[0].resume and sw.stored_status(jobs[0].run_dir) == "interrupted"
    for job in jobs:
        assert job.pile == out / "piles" / keys[job.point.key]
    assert sorted(p.name for p in (out / "piles").iterdir()) == sorted(by_pile)
    marker = rundir.read_json(piles[0].run_dir / "pile.json")
    assert marker["stop_after"] == "glue" and marker["name"] == f"piles/{piles[0].key}"
    # a pile of one point is no pile; the setting off shares nothing
    lone = sw.sweep_from_dict(_tiny(**{"protocol.theta": [30.0], "protocol.seed": [1, 2]}))
    jobs, piles, _ = _plan(lone, tmp_path / "lone")
    assert piles == [] and all(j.pile is None for j in jobs)
    off = sw.sweep_from_dict({**_tiny(**{"protocol.theta": [30.0, 34.0]}), "share_settle": False})
    assert not off.share_settle
    with pytest.raises(ConfigError, match="true or false"):
        sw.sweep_from_dict({**_tiny(**{"protocol.theta": [30.0]}), "share_settle": "yes"})


def test_a_pile_that_another_live_process_holds_is_not_run_twice(tmp_path, monkeypatch):
    # its points are left alone (pending, index.json says who holds their pile)
    two = sw.sweep_from_dict(_tiny(**{"protocol.theta": [30.0, 34.0]}))
    out = tmp_path / "held"
    pile = out / "piles" / config_pile_key(two.points[0].config)
    holder = lock_holder(pile)
    try:
        jobs, piles, notes = _plan(two, out)
        assert jobs == [] and piles == []
        assert all(f"pid {holder.pid}" in notes[p.key] for p in two.points)
        report = sw.run_sweep(two, out, workers=1, quiet=True, figures=False)
        assert report.ran == 0 and report.exit_code == 130
        for entry in json.loads((out / "index.json").read_text())["points"]:
            assert entry["status"] == "pending" and f"piles/{pile.name}" in entry["message"]
        monkeypatch.setattr(sw.execution, "LOCK_WAIT_S", 0.5)
        result = sw.run_pile_task(str(pile), pile.name, "sweep-x", False)
        assert result["status"] == "running"
        assert sorted(p.name for p in pile.iterdir()) == ["run.lock"]
    finally:
        holder.kill()
        holder.wait()


# Three angles of one tiny pile (the example), and two of a pile whose grains
# leave the box.
SHARED = TINY_BASE + "".join(
    f"[[points]]\nprotocol.theta = {theta}\nprotocol.initial_speed = {speed}\n"
    for theta, speed in [(30.0, 1.0), (32.0, 1.0), (34.0, 1.0), (30.0, 1000.0), (34.0, 1000.0)]
)


@pytest.fixture(scope="module")
def shared(tmp_path_factory) -> tuple[Path, Path, sw.Sweep]:
    """The same six points swept with the shared settle and without (one worker each)."""
    root = tmp_path_factory.mktemp("shared")
    sweep = sw.load_sweep(_write(root / "shared.toml", SHARED))
    with_piles = sw.run_sweep(sweep, root / "piles", workers=1, quiet=True, figures=False)
    straight = sw.run_sweep(
        sweep, root / "straight", workers=1, quiet=True, figures=False, share_settle=False
    )
    assert with_piles.exit_code == straight.exit_code == 1  # the two of the bad pile fail
    return root / "piles", root / "straight", sweep


def _flowing(sweep: sw.Sweep) -> list[sw.SweepPoint]:
    return [p for p in sweep.points if p.config.protocol.initial_speed == 1.0]


@pytest.mark.lammps
@pytest.mark.slow
def test_a_pile_settled_once_gives_its_angles_the_straight_runs_results(shared):
    out, straight, sweep = shared
    assert not (straight / "piles").exists()  # the setting off: straight runs
    (good,) = [p for p in (out / "piles").iterdir()
               if rundir.read_json(p / "summary.json")["status"] == "settled"]  # fmt: skip
    assert len(list((out / "piles").iterdir())) == 2
    pile = rundir.read_json(good / "summary.json")
    assert pile["steps"]["final"] == 160000 and pile["steps"]["tilt"] is None
    pile_log = (good / "log.lammps").read_text()
    results = pd.read_csv(out / "results.csv").set_index("hash")
    reference = pd.read_csv(straight / "results.csv").set_index("hash")
    for point in _flowing(sweep):
        run_dir, ref_dir = out / "points" / point.key, straight / "points" / point.key
        summary, ref = (rundir.read_json(d / "summary.json") for d in (run_dir, ref_dir))
        assert summary["status"] == "done" and summary["settled_in"] == f"piles/{good.name}"
        assert "settled_in" not in ref
        assert summary["steps"] == ref["steps"]
        # LAMMPS settled the pile once: the point's settle is the pile's (its timings, its
        # log), then it read the pile's checkpoint and went on
        assert summary["timings"]["stages"]["settle"] == pile["timings"]["stages"]["settle"]
        log = (run_dir / "log.lammps").read_text()
        assert log.startswith(pile_log)
        own = log[len(pile_log) :]  # what LAMMPS ran for this point: from the tilt on
        # (the deck's processor grid first: it must precede the box the restart makes)
        assert own.startswith("processors      * 1 1\nread_restart    checkpoint.160000.restart")
        chunks = (summary["steps"]["final"] - 160000) // 2000  # thermo_every
        assert own.count("Loop time of") == chunks
        assert pile_log.count("Loop time of") == 160000 // 2000
        assert "resumed at step 160000 in stage glue" in (run_dir / "run.log").read_text()
        # the same pile at the tilt: monitor.csv up to it and the first snapshot (step
        # 160000, sorted by id) are the straight run's, number for number
        monitor, _ = rundir.read_monitor(run_dir / "monitor.csv")
        ref_monitor, _ = rundir.read_monitor(ref_dir / "monitor.csv")
        assert [r["step"] for r in monitor] == [r["step"] for r in ref_monitor]
        assert monitor[:80] == ref_monitor[:80]  # steps 2000..160000
        assert monitor[79]["step"] == 160000 and monitor[80:] != ref_monitor[80:]
        from lammps_heap.outputs import split_blocks

        first = split_blocks((run_dir / "grains.dump").read_text(), "dump")[1][0]
        ref_first = split_blocks((ref_dir / "grains.dump").read_text(), "dump")[1][0]
        assert first[0] == 160000 and first == ref_first
        # after the tilt the atoms are in another order (a restart): the same results
        # within their errors, not bit for bit
        row, ref_row = results.loc[point.key], reference.loc[point.key]
        for q in ("phi0", "h", "lambda_below_h"):
            error = math.hypot(row[f"{q}_err"], ref_row[f"{q}_err"])
            assert abs(row[q] - ref_row[q]) <= 3 * error, (q, row[q], ref_row[q], error)


@pytest.mark.lammps
@pytest.mark.slow
def test_the_points_of_a_pile_that_failed_fail_with_its_message(shared):
    out, straight, sweep = shared
    index = {p["hash"]: p for p in json.loads((out / "index.json").read_text())["points"]}
    bad = [p for p in sweep.points if p.config.protocol.initial_speed == 1000.0]
    (pile,) = {rundir.read_json(out / "points" / p.key / "summary.json")["settled_in"]
               for p in bad}  # fmt: skip
    assert rundir.read_json(out / pile / "summary.json")["status"] == "failed"
    for point in bad:
        summary = rundir.read_json(out / "points" / point.key / "summary.json")
        ref = rundir.read_json(straight / "points" / point.key / "summary.json")
        assert summary["status"] == "failed" and summary["message"].startswith(f"its pile {pile}")
        assert summary["lammps_message"] == ref["lammps_message"]
        assert summary["lammps_message"].startswith("ERROR: Lost atoms")
        assert index[point.key]["status"] == "failed"
        assert index[point.key]["message"].startswith("ERROR: Lost atoms")
    # the other points carried on
    assert all(index[p.key]["status"] == "done" for p in _flowing(sweep))
