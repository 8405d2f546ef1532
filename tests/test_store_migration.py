"""A sweep store written by an older version keeps its points when settings are added."""

from __future__ import annotations

import json

from lammps_heap import rundir
from lammps_heap import sweep as sw
from lammps_heap.config import to_toml

from .conftest import TINY_SWEEP as SWEEP


def _older_store(tmp_path, edit):
    """A store whose 30-degree point sits under an older hash, its config.toml written by
    a version without the newest settings (the lines ``edit`` drops or changes)."""
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    sweep = sw.load_sweep(path)
    out = tmp_path / "store"
    point = sweep.points[0]
    old = out / sw.POINTS_DIR / "0123456789ab"
    old.mkdir(parents=True)
    text = "\n".join(edit(line) for line in to_toml(point.config).splitlines())
    (old / rundir.CONFIG).write_text(text + "\n")
    (old / rundir.SUMMARY).write_text(json.dumps({"status": "done", "message": "finished"}))
    return sweep, out, point, old


def test_a_point_under_an_older_hash_is_adopted_and_not_rerun(tmp_path):
    # Drop the settings a later version added (they take their defaults when read).
    added = ("pretilt_theta", "pretilt_steps", "target_rel_error", "min_average_steps",
             "arrested_drift", "settled_energy")  # fmt: skip
    sweep, out, point, old = _older_store(
        tmp_path, lambda line: "" if line.split(" =")[0] in added else line
    )
    assert sw.adopt_older_points(sweep, out) == {old.name: point.key}
    assert not old.exists() and (out / sw.POINTS_DIR / point.key / rundir.SUMMARY).exists()
    jobs, status = sw.plan_jobs(sweep, out, retry_failed=False)
    assert status[point.key] == "done"
    assert [j.point.key for j in jobs] == [sweep.points[1].key]
    assert sw.adopt_older_points(sweep, out) == {}  # idempotent


def test_a_point_whose_configuration_differs_in_a_value_is_not_adopted(tmp_path):
    # The older directory ran with mu_w = 0.5 (say, an older default): not this point.
    sweep, out, point, old = _older_store(
        tmp_path, lambda line: "mu_w = 0.5" if line.startswith("mu_w =") else line
    )
    assert sw.adopt_older_points(sweep, out) == {}
    assert old.exists() and not (out / sw.POINTS_DIR / point.key).exists()
