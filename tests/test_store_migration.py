"""A sweep store written by an older version keeps its points when settings are added."""

from __future__ import annotations

import json

from lammps_heap import rundir
from lammps_heap import sweep as sw
from lammps_heap.config import to_toml

from .conftest import TINY_SWEEP as SWEEP


def _older_store(tmp_path, edit, base="", index=0):
    """A store whose point ``index`` (0: 30 degrees) sits under an older hash, its
    config.toml written by a version without the newest settings (the lines ``edit`` drops
    or changes); ``base``: TOML tables added to the sweep file."""
    path = tmp_path / "s.toml"
    path.write_text(SWEEP + base)
    sweep = sw.load_sweep(path)
    out = tmp_path / "store"
    point = sweep.points[index]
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


OLDER = ("target_rel_error", "settled_energy", "arrested_drift", "min_average_steps")


def _without(names):
    return lambda line: "" if line.split(" =")[0] in names else line


def test_an_older_point_is_adopted_by_a_sweep_that_keeps_the_older_protocol(tmp_path):
    # A store written before the precision stop, the settle check and the drift rule
    # existed: its config.toml lacks them, and its runs had none of them. A sweep file
    # that asks for that protocol (all three at 0) finds its points; read at the defaults
    # alone (0.05, 0.1, 1e-3) they would be other points, run anew.
    base = "\n[base.steady]\ntarget_rel_error = 0.0\nsettled_energy = 0.0\narrested_drift = 0.0\n"
    sweep, out, point, old = _older_store(tmp_path, _without(OLDER[:3]), base)
    assert sw.adopt_older_points(sweep, out) == {old.name: point.key}
    jobs, status = sw.plan_jobs(sweep, out, retry_failed=False)
    assert status[point.key] == "done" and point.key not in [j.point.key for j in jobs]


def test_an_older_point_is_not_adopted_where_the_sweep_asks_another_value(tmp_path):
    # The same older config.toml, but the sweep asks for a 20 % precision stop: neither
    # reading (default 5 %, legacy off) is that point.
    base = "\n[base.steady]\ntarget_rel_error = 0.2\n"
    sweep, out, _, old = _older_store(tmp_path, _without(OLDER[:1]), base)
    assert sw.adopt_older_points(sweep, out) == {}
    assert old.exists()


def test_each_missing_setting_is_read_at_its_default_or_its_legacy_value(tmp_path):
    # The validation store's case: points older than all three, a sweep file that turns
    # the precision stop off and leaves the settle check and the drift rule at their
    # defaults. The older point is that point (stop at its legacy value, the other two at
    # their defaults), as a point that lacks only newer settings is.
    base = "\n[base.steady]\ntarget_rel_error = 0.0\n"
    sweep, out, point, old = _older_store(tmp_path, _without(OLDER[:3]), base, index=1)
    assert sw.adopt_older_points(sweep, out) == {old.name: point.key}


def test_a_legacy_reading_its_rules_refuse_does_not_hide_the_default_one(tmp_path):
    # An older point with a 4e5-step window: the legacy shortest window (5e5) is longer
    # than it, a configuration the rules refuse; the reading at the defaults still finds
    # the point.
    base = "\n[base.protocol]\naverage_steps = 400_000\n"
    sweep, out, point, old = _older_store(tmp_path, _without(OLDER), base)
    assert sw.adopt_older_points(sweep, out) == {old.name: point.key}
