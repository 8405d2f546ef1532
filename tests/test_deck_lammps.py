"""A rendered deck runs as it is in the wheel's ``lmp``, for both mass models.

Tiny system (tests/data/tiny.toml: 80 grains, 10d cell, 190k steps, seconds each).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from lammps_heap.config import load_config
from lammps_heap.deck import render_deck, split_stages, write_deck
from lammps_heap.outputs import read_ave_time, read_dump
from lammps_heap.session import Lammps

from .conftest import TINY, run_lmp

pytestmark = pytest.mark.lammps


@pytest.fixture(scope="module", params=["equal_mass", "constant_density"])
def tiny_run(request, tmp_path_factory):
    # restart_every on: a hand run's only restarts are the deck's own (restart.a/b.lmp)
    config = load_config(
        TINY, [f"material.mass_model={request.param}", "protocol.restart_every=10000"]
    )
    workdir = tmp_path_factory.mktemp(request.param)
    deck = write_deck(config, workdir / "deck.lmp")
    result = run_lmp(deck, workdir)
    return config, workdir, result


def test_deck_runs_to_the_end(tiny_run):
    _, workdir, result = tiny_run
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr
    assert "ERROR" not in result.stdout
    assert "lammps-heap: done" in result.stdout
    for name in (
        "profiles.dat",
        "series.dat",
        "grains.dump",
        "final.dump",
        "final.restart",
        "log.lammps",
        "restart.a.lmp",
        "restart.b.lmp",
    ):
        assert (workdir / name).stat().st_size > 0, name


def test_no_lost_atoms_and_every_grain_between_the_walls(tiny_run):
    config, workdir, _ = tiny_run
    ((_, final),) = read_dump(workdir / "final.dump")
    assert len(final) == config.grains.count
    assert sorted(final["id"]) == list(range(1, config.grains.count + 1))
    half_gap = config.geometry.gap / 2
    # A grain may press into a wall by its overlap only: F/k_n is ~1e-5 d here.
    assert (final["z"].abs() + final["radius"] <= half_gap + 1e-3).all()
    assert (final["y"] > 0).all()
    r = final["radius"]
    assert r.min() >= config.grains.d_min / 2 and r.max() <= config.grains.d_max / 2


def test_masses_follow_the_mass_model(tiny_run):
    config, workdir, _ = tiny_run
    ((_, final),) = read_dump(workdir / "final.dump")
    d = 2 * final["radius"]
    expected = 1.0 if config.material.mass_model == "equal_mass" else d**3
    np.testing.assert_allclose(final["mass"], expected, rtol=1e-8)


def test_frozen_bed_of_the_expected_size(tiny_run):
    config, workdir, result = tiny_run
    n_bed = int(re.search(r"lammps-heap: bed of (\d+) grains glued", result.stdout).group(1))
    ((_, final),) = read_dump(workdir / "final.dump")
    speed = final[["vx", "vy", "vz", "omegax", "omegay", "omegaz"]].abs().sum(axis=1)
    bed = final[speed == 0.0]
    # The bed is the row of grains that touched the floor. The gap (1.32 d_max) is too
    # narrow for two grains abreast (2 d_min = 1.6), so they lie in single file: between
    # L/d_max and L/d_min of them, their diameters adding up to L to within one grain (a
    # hole, or two grains overlapping across the gap). Measured: 10 grains, 10.15 d
    # (equal_mass); 9 grains, 9.24 d (constant_density).
    length, g = config.geometry.length, config.grains
    assert len(bed) == n_bed
    assert 2 * g.d_min > config.geometry.gap
    assert length / g.d_max <= n_bed <= length / g.d_min
    assert abs((2 * bed["radius"]).sum() - length) <= g.d_max
    # Still where it was glued, at the floor, as atom type 2; every mobile grain is type 1.
    assert (bed["y"] - bed["radius"] < config.protocol.bed_tolerance).all()
    assert (bed["type"] == 2).all() and (final[speed > 0]["type"] == 1).all()
    # And nothing mobile is frozen by accident.
    assert (final[speed > 0]["y"] - final[speed > 0]["radius"] > -1e-3).all()


def test_grains_touch_both_sidewalls_once_tilted(tiny_run):
    _, workdir, _ = tiny_run
    series = read_ave_time(workdir / "series.dat")
    assert len(series) > 5
    assert (series["c_n_wall_lo"] > 0).mean() > 0.5
    assert (series["c_n_wall_hi"] > 0).mean() > 0.5
    # The walls carry load: mean normal force on them is positive.
    assert series["c_wall_force[3]"].mean() > 0


def test_profile_file_has_one_block_per_block_steps(tiny_run):
    config, workdir, _ = tiny_run
    text = (workdir / "profiles.dat").read_text().splitlines()
    header = text[2].lstrip("#").split()
    assert header[:4] == ["Chunk", "Coord1", "Ncount", "density/number"]
    for name in ("density/mass", "vx", "v_mvx", "c_virial[4]", "v_wall_fx"):
        assert name in header
    blocks = [line for line in text[3:] if not line.startswith(" ")]
    pr = config.protocol
    # From the tilt on: the transient's blocks, then the averaging window's.
    assert len(blocks) == (pr.transient_steps + pr.average_steps) // pr.block_steps
    steps = [int(b.split()[0]) for b in blocks]
    end = pr.settle_steps + pr.transient_steps + pr.average_steps
    assert steps == list(range(pr.settle_steps + pr.block_steps, end + 1, pr.block_steps))


# (config, overrides, layers across the gap): the paper's gap holds one layer; a gap of
# several d as many as fit with every grain of diameter d_max clear of the sidewalls.
# Before, a 3 d gap laid 3 layers, the outer ones at z = +-1.316 d (grains of 0.6 d reached
# 0.42 d into the walls), and 8010 grains for a count of 2670 (2670 for 890).
WIDE_GAPS = [
    ("paper-gap", None, ["grains.count=2670"], 1),
    ("gap-3-reference-count", None, ["geometry.gap=3.0", "grains.count=2670"], 2),
    ("gap-3-tiny", TINY, ["geometry.gap=3.0"], 2),
    # 80 = 3 rows of 7 x 3 + 5 x positions of 3 + 2 grains: every part of the top row
    ("gap-4.2-tiny", TINY, ["geometry.gap=4.2"], 3),
    ("gap-6-tiny", TINY, ["geometry.gap=6.0", "grains.count=83"], 4),
]


@pytest.mark.parametrize(
    ("config_path", "overrides", "layers"),
    [w[1:] for w in WIDE_GAPS],
    ids=[w[0] for w in WIDE_GAPS],
)
def test_grains_count_is_honoured_and_clear_of_the_sidewalls_whatever_the_gap(
    config_path, overrides, layers
):
    config = load_config(config_path, overrides)
    assert config.initial_array.layers == layers
    build = split_stages(render_deck(config))["build"]
    lmp = Lammps()
    try:
        lmp.commands(build)
        x, radius, natoms = lmp.gather("x", 3), lmp.gather("radius"), lmp.natoms()
    finally:
        lmp.close()
    assert natoms == config.grains.count
    half_gap, d_max = config.geometry.gap / 2, config.grains.d_max
    # every grain clear of both sidewalls at the start, even one of the largest diameter
    assert (np.abs(x[:, 2]) + radius <= half_gap).all()
    assert (np.abs(x[:, 2]) + d_max / 2 <= half_gap + 1e-12).all()
    assert len(np.unique(np.round(x[:, 2], 9))) == layers
    assert radius.max() <= d_max / 2


def test_a_tiny_pile_in_a_wide_gap_runs_to_the_end_with_every_grain(tmp_path):
    config = load_config(TINY, ["geometry.gap=4.2"])
    result = run_lmp(write_deck(config, tmp_path / "deck.lmp"), tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr
    ((_, final),) = read_dump(tmp_path / "final.dump")
    assert len(final) == config.grains.count
    assert (final["z"].abs() + final["radius"] <= config.geometry.gap / 2 + 1e-3).all()
