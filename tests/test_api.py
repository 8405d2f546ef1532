"""The Python API (issue 11): result objects, messages for Python callers, the run's
pictures, the README's Python section and examples/python_api.py, run as a user would."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

import lammps_heap as lh
from lammps_heap import cli, rundir
from lammps_heap import sweep as sw
from lammps_heap.engine.reporters import ProgressBar, default_reporters
from lammps_heap.errors import ConfigError, RunDirError
from lammps_heap.rundir import raw
from lammps_heap.sweep.grid import SweepAnalysis
from lammps_heap.sweep.store import FINISHED_OK

from .conftest import TINY

ROOT = Path(__file__).resolve().parents[1]
# The finished, analysed points of the committed validation stores (written by earlier
# versions of the package): the files the tests below read back.
STORES = sorted(
    path
    for path in (ROOT / "validation" / "store").glob("*/points/*/summary.json")
    if (path.parent / "analysis.json").exists()
)


def test_the_package_exports_the_api_without_importing_it_all():
    code = (
        "import sys, lammps_heap as lh\n"
        "c = lh.load_config(None, {'protocol.theta': 40})\n"
        "assert c.protocol.theta == 40.0, c.protocol.theta\n"
        "assert not {'matplotlib', 'dask'} & set(sys.modules), sys.modules\n"
        "print(sorted(set(lh.__all__) - set(dir(lh))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.strip() == "[]"
    for name in lh.__all__:
        assert getattr(lh, name) is not None, name
    with pytest.raises(AttributeError):
        lh.no_such_name  # noqa: B018


def test_overrides_are_one_mechanism_for_texts_and_mappings():
    as_text = lh.load_config(TINY, ["protocol.theta=40", "material.mu_w=1"])
    as_mapping = lh.load_config(TINY, {"protocol.theta": 40, "material.mu_w": 1})
    assert as_text == as_mapping
    # a setting replaces its alternative from the file; both in one set are refused
    assert lh.load_config(None, {"grains.pile_height": 20}).grains.count != 1000
    with pytest.raises(ConfigError, match="not both"):
        lh.load_config(None, {"grains.count": 100, "grains.pile_height": 10})
    with pytest.raises(ConfigError, match=r"did you mean protocol\.theta"):
        lh.load_config(None, {"protocol.theat": 30})
    sweep = lh.load_sweep(ROOT / "examples" / "sweep-quick.toml", {"grains.count": 80})
    assert {p.config.grains.count for p in sweep.points} == {80}


def test_verbose_draws_bars_without_a_terminal(tmp_path):
    assert ProgressBar in [type(r) for r in default_reporters(tmp_path, verbose=True)]
    assert ProgressBar not in [type(r) for r in default_reporters(tmp_path, verbose=False)]


# ------------------------------------------------------------------------- one run
@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, lh.RunSummary]:
    out = tmp_path_factory.mktemp("api") / "run"
    summary = lh.run_point(TINY, out, verbose=False)
    return out, summary


def test_a_lone_run_takes_two_ranks_for_a_big_pile_on_two_cores(monkeypatch):
    from lammps_heap import _mpi

    big = _mpi.AUTO_RANKS_MIN_GRAINS
    monkeypatch.setattr(_mpi, "_mpiexec", lambda: "/usr/bin/mpiexec")
    assert (_mpi.auto_ranks(big, cores=2), _mpi.auto_ranks(big - 1, cores=2)) == (2, 1)
    assert _mpi.auto_ranks(big, cores=1) == 1  # one core: no second rank to give
    assert _mpi.auto_ranks(big, cores=4) == 2  # measured on 2; more are not guessed
    monkeypatch.setattr(_mpi.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert _mpi.free_cores() == 2 and _mpi.auto_ranks(big) == 2  # the cores it may use
    monkeypatch.setattr(_mpi, "_mpiexec", lambda: None)
    assert _mpi.auto_ranks(big, cores=2) == 1  # no mpiexec: one rank, no error


def test_a_sweep_gives_its_point_processes_their_ranks(tmp_path):
    # A point process's ranks are the sweep's (--ranks 1 by default), never the lone run's
    # default, which follows the machine: two workers must not start four ranks.
    from lammps_heap.sweep import store

    command = store._command(tmp_path, resume=False, force=False)
    assert command[command.index("--ranks") + 1] == "1"


@pytest.mark.slow
@pytest.mark.lammps
def test_run_point_returns_a_typed_summary(run):
    out, summary = run
    assert isinstance(summary, lh.RunSummary)
    assert summary.status == "done" and summary.ok and summary.exit_status == 0
    assert summary.run_dir == out.resolve()
    assert summary.averaging_window is not None
    lo, hi = summary.averaging_window
    assert hi - lo == 10_000 and summary.steps.final >= hi
    assert summary.timings.steps_per_s > 0 and "settle" in summary.timings.stages
    assert summary.outputs["profiles"] == summary.run_dir / "profiles.dat"
    assert summary.steady is not None and summary.steady.status == "steady"
    # the summary.json document, and mapping access for code written against it
    assert summary.to_dict() == json.loads((out / "summary.json").read_text())
    assert summary["status"] == "done" and summary["steps"]["final"] == summary.steps.final
    assert lh.RunSummary.load(out) == summary


@pytest.mark.lammps
@pytest.mark.slow
def test_run_draws_its_pictures_and_plot_run_dir_redraws_them(run, capsys):
    out, _ = run
    names = sorted(p.name for p in out.glob("*.p[nd][gf]"))
    assert names == sorted(lh.plots.FIGURE_FILES)
    for name in names:
        (out / name).unlink()
    assert cli.main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(Path(p).name for p in printed) == sorted(lh.plots.FIGURE_FILES)
    for name in lh.plots.FIGURE_FILES:
        assert (out / name).stat().st_size > 5000, name
    # Drawn again, the same pictures byte for byte (a PDF without its creation date; the
    # run's own drawing differs from a redraw in the last digits of positions: it plots
    # the profiles in memory, a redraw reads them back from profiles.csv)
    drawn = {name: (out / name).read_bytes() for name in lh.plots.FIGURE_FILES}
    assert cli.main(["plot", str(out)]) == 0
    for name in lh.plots.FIGURE_FILES:
        assert (out / name).read_bytes() == drawn[name], name


@pytest.mark.lammps
@pytest.mark.slow
def test_an_analysis_is_a_result_object_that_reads_back_as_written(run):
    out, _ = run
    result = lh.analyze(out)
    assert isinstance(result, lh.Analysis)
    phi0 = result.estimate("phi0")
    assert isinstance(phi0, lh.Estimate) and 0.7 < phi0.value < 0.95 and phi0.stderr > 0
    assert result.value("h") == pytest.approx(2 * result.value("l_nu"))
    assert result.estimate("lambda") is None and "creep" in result.reason("lambda")
    assert isinstance(result.profiles, pd.DataFrame) and "phi_projected_err" in result.profiles
    back = lh.Analysis.load(out)
    assert back.to_dict() == result.to_dict()
    assert repr(back.estimates) == repr(result.estimates)  # NaN errors: compared as written
    assert list(back.profiles.columns) == list(result.profiles.columns)
    table = lh.analyze(result.profiles.rename(columns={"phi_midplane": "phi"}))
    assert table.value("phi0") == pytest.approx(phi0.value, rel=0.05)


@pytest.mark.lammps
@pytest.mark.slow
def test_messages_to_python_callers_name_arguments_not_flags(run, capsys):
    out, _ = run
    with pytest.raises(ConfigError) as python:
        lh.run_point(TINY, out)
    assert "force=True" in str(python.value) and "--" not in str(python.value)
    assert python.value.key == "run_dir"
    assert cli.main(["run", str(TINY), "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("lammps-heap: error: --out = ") and "--force" in line
    damaged = out.parent / "damaged"
    shutil.copytree(out, damaged)
    (damaged / "summary.json").write_text('{"status": "do')
    with pytest.raises(RunDirError) as info:
        lh.run_point(None, damaged, resume=True)
    assert "force=True" in str(info.value) and "--force" not in str(info.value)


def _holds(doc: Any, stored: Any) -> bool:
    """Whether ``doc`` holds every value of ``stored`` (dicts recursively; notes may grow)."""
    if isinstance(stored, dict):
        return isinstance(doc, dict) and all(
            k in doc and (k == "notes" or _holds(doc[k], v)) for k, v in stored.items()
        )
    if isinstance(stored, float) and math.isnan(stored):  # written as NaN before, null now
        return doc is None or (isinstance(doc, float) and math.isnan(doc))
    return doc == stored


def test_an_analysis_stored_before_schema_2_loads_and_says_analyze_again():
    stored = json.loads((ROOT / "tests" / "data" / "analysis-before-schema-2.json").read_text())
    assert "schema" not in stored
    result = lh.Analysis.from_dict(stored)
    doc = result.to_dict()
    # schema 1 called the projected disc sum phi_disc: read under its new name
    assert stored["phi_column"] == "phi_disc" and doc["phi_column"] == "phi_projected"
    assert _holds(doc, {**stored, "phi_column": "phi_projected"}) and doc["schema"] == 1
    assert any("analyze again" in n for n in result.notes)
    assert result.estimate("lambda_below_h") is None
    assert "analyze again" in result.reason("lambda_below_h")
    assert result.estimate("h").stderr == stored["h"]["stderr"]


# ------------------------------------------------------------------------- stores by main
@pytest.mark.skipif(not STORES, reason="no validation store in this checkout")
# The first point in the fast tier, every other in the slow one (each redraws its pictures).
@pytest.mark.parametrize(
    "summary",
    [pytest.param(p, marks=() if k == 0 else pytest.mark.slow) for k, p in enumerate(STORES)],
    ids=[p.parent.name for p in STORES],
)
def test_run_directories_written_before_are_read(summary, tmp_path):
    point = summary.parent
    stored = json.loads((point / "analysis.json").read_text())
    result = lh.Analysis.load(point)
    assert _holds(result.to_dict(), stored)
    assert lh.RunSummary.load(point).status in rundir.FINISHED
    copy = tmp_path / point.name
    shutil.copytree(point, copy)
    figures = lh.plot_run(copy)
    # Stores commit no grains.dump: a checkout draws the snapshot where the run that made
    # it left its dump on the machine, or from the point's raw archive (rundir.raw).
    names = ["profiles", "time_series"]
    if (copy / "grains.dump").exists() or (copy / raw.ARCHIVES[rundir.SNAPSHOTS]).exists():
        names.append("snapshot")
    assert {p.name for p in figures.files} == {f"{n}.{e}" for n in names for e in ("png", "pdf")}
    if "snapshot" not in names:
        assert any("snapshot" in n for n in figures.notes)


@pytest.mark.skipif(not STORES, reason="no validation store in this checkout")
@pytest.mark.slow
def test_a_sweep_store_written_before_is_read(tmp_path):
    # validation/store/* were written by earlier versions (their points' hashes predate
    # settings added since, so a sweep file names other points now): their index, every
    # point's status and analysis are read as they are.
    for store in sorted(p.parent for p in (ROOT / "validation" / "store").glob("*/index.json")):
        copy = tmp_path / store.name
        shutil.copytree(store, copy)
        index = sw.read_index(copy)
        # The directories are the truth (an index committed mid-sweep says "running" of a
        # point that has finished since): every finished point (done, or arrested or not
        # steady: analysed all the same) is read, each store has one, and an unfinished
        # one (interrupted, pending, queued) has no analysis.
        finished = 0
        for entry in index["points"]:
            point = copy / entry["dir"]
            status = rundir.inspect(point, verify=False).status
            if status not in FINISHED_OK:
                assert not (point / "analysis.json").exists(), entry["dir"]
                continue
            finished += 1
            assert (point / "analysis.json").exists(), entry["dir"]
            (point / "analysis.json").touch()  # newer than summary.json, as the sweep left it
            assert sw.stored_status(point) == status, entry["dir"]
            stored = json.loads((point / "analysis.json").read_text())
            # the validation study fits the projected disc sum (its sweep files say so)
            analysis, reason = sw.analyse_point(point, SweepAnalysis(solid_fraction="projected"))
            assert analysis is not None, reason
            if stored.get("schema", 1) >= 2:
                assert analysis.to_dict()["h"] == stored["h"]  # served as stored
                continue
            # no raw data in the store: refitted from its profiles.csv, and said so
            assert analysis.schema == 2 and analysis.estimate("lambda_below_h") is not None
            assert any("refitted from profiles.csv" in n for n in analysis.notes)
            assert abs(analysis.value("y0") - stored["y0"]["value"]) < 1.0
        assert finished, f"{store.name}: no finished point to read"


# ------------------------------------------------------------------------- as a user would
def _python_section(readme: str) -> str:
    section = readme.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the README's Python section has no python block"
    return "\n".join(blocks)


@pytest.mark.lammps
@pytest.mark.slow
def test_the_readme_python_section_runs(tmp_path):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    script = tmp_path / "readme.py"
    script.write_text(_python_section((ROOT / "README.md").read_text()))
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=600)  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "done" in result.stdout
    assert (tmp_path / "runs" / "readme-sweep" / "results.csv").exists()


@pytest.mark.lammps
@pytest.mark.slow
def test_the_example_script_runs_a_point_and_a_sweep(tmp_path):
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python_api.py")], cwd=tmp_path,
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    out = tmp_path / "runs" / "python-api"
    assert rundir.RunSummary.load(out / "point").status == "done"
    results = lh.load_results(out / "sweep")
    assert len(results.table) == 4 and set(results.table["status"]) == {"done"}
    assert (out / "sweep-velocity.png").stat().st_size > 5000
