"""Reporters: the progress bar shows stage, steps and rate; the run log one line per event."""

from __future__ import annotations

import io

from lammps_heap.engine.reporters import ProgressBar, RunLog, default_reporters


def test_progress_bar_shows_stage_steps_time_and_flow():
    stream = io.StringIO()
    bar = ProgressBar(stream)
    bar.stage_started("flow", 1000, 5000, 7e-5)
    monitor = {"ke_mobile": 12.5, "flow_rate": 3.1, "n_wall_lo": 4, "n_wall_hi": 5}
    for step in (2000, 3000, 5000):
        bar.advanced(step, monitor)
    bar.stage_finished("flow", 5000)
    text = stream.getvalue()
    assert "flow" in text and "4.00k/4.00k" in text and "step/s" in text
    assert "KE=12.5" in text and "walls=4/5" in text and "t=0.3" in text


def test_run_log_appends_timestamped_lines(tmp_path):
    log = RunLog(tmp_path)
    log.stage_started("settle", 0, 400000, 7e-5)
    log.message("status done: finished")
    lines = (tmp_path / "run.log").read_text().splitlines()
    assert lines[0].endswith("stage settle: from step 0, at most to 400000")
    assert lines[1].endswith("status done: finished")


def test_quiet_or_no_terminal_means_no_bar(tmp_path):
    assert [type(r) for r in default_reporters(tmp_path, verbose=False)] == [RunLog]
    # pytest's captured stderr is not a terminal
    assert [type(r) for r in default_reporters(tmp_path)] == [RunLog]
    assert default_reporters(tmp_path, rank=1) == []


def test_atomic_writes_have_ordinary_permissions(tmp_path):
    import os
    import stat

    from lammps_heap.rundir import atomic_write_text

    path = atomic_write_text(tmp_path / "x.json", "{}")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]  # no temporary left behind


def test_bars_are_tqdm_autos_text_bars_outside_a_notebook():
    from tqdm.std import tqdm as text_bar

    from lammps_heap.engine.reporters import notebook_bars, progress_bar

    assert notebook_bars() is False  # pytest is no Jupyter kernel: tqdm.auto says so
    stream = io.StringIO()
    bar = progress_bar(total=10, desc="sweep", file=stream, dynamic_ncols=True)
    bar.update(10)
    bar.close()
    assert isinstance(bar, text_bar) and "sweep" in stream.getvalue()
