"""The bumpy bed: coverage measured on hand-made beds, and a floor nothing falls through."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from lammps_heap.engine.bed import bed_coverage
from lammps_heap.outputs import read_dump

from .conftest import TINY


def test_a_closed_row_of_touching_grains_has_no_gap_and_no_hole():
    # 10 grains of diameter 1 side by side on a 10 d periodic length: they touch.
    cov = bed_coverage(np.arange(10) + 0.5, np.full(10, 0.5), 10.0, d_min=0.8)
    assert cov.grains == 10
    assert cov.largest_gap == pytest.approx(0.0, abs=1e-12)
    assert cov.floor_holes == 0
    assert cov.mean_spacing == pytest.approx(1.0)


def test_the_widest_gap_is_found_across_the_periodic_boundary():
    # Grains of radius 0.5 at x = 1, 2, 3 on L = 6: the gap from 3 round to 1 + 6 is 3 d.
    cov = bed_coverage(np.array([3.0, 1.0, 2.0]), np.full(3, 0.5), 6.0, d_min=0.8)
    assert cov.largest_gap == pytest.approx(3.0)
    # A 0.8 d grain reaches the floor between two 1 d bed grains when their centres are
    # at least 2 sqrt(0.4*0.5) * 2 = 1.789 d apart: only the 4 d spacing qualifies.
    assert cov.floor_holes == 1


def test_the_floor_hole_rule_is_the_touching_spheres_distance():
    # Two bed grains of radius 0.5 with centres s apart; a grain of radius 0.4 touches the
    # floor between them iff s >= 4 sqrt(0.2) = 1.78885.
    limit = 4 * np.sqrt(0.2)
    assert bed_coverage(np.array([0.0, limit + 1e-9]), np.full(2, 0.5), 50.0, 0.8).floor_holes == 2
    assert bed_coverage(np.array([0.0, limit - 1e-6]), np.full(2, 0.5), 50.0, 0.8).floor_holes == 1


@pytest.mark.lammps
@pytest.mark.parametrize("seed", [12, 3])
@pytest.mark.slow
def test_no_grain_falls_through_a_bed_with_holes(tmp_path, seed):
    # 120 grains in a 10 d cell with short settling: before the floor stayed under the
    # bed, seed 12 lost atoms through a 1.36 d gap ("ERROR: Lost atoms"). The floor now
    # catches any grain that finds a hole, and the bed's coverage is reported. The pile is
    # still moving when the bed is glued (that makes the holes): the settle check is off.
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "lammps_heap", "run", str(TINY), "--out", str(out), "--quiet",
         "--set", "grains.count=120", "--set", f"protocol.seed={seed}",
         "--set", "protocol.settle_steps=40000", "--set", "steady.mode=fixed",
         "--set", "steady.settled_energy=0"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert result.returncode == 0, summary["message"]
    assert summary["status"] == "done"
    bed = summary["bed"]
    assert bed["grains"] + bed["mobile"] == 120
    # Both seeds glue a bed with holes down to the floor (measured: 2 bed grains, gaps of
    # 7.1 and 5.7 d, 2 holes each), so the floor is what catches the grains.
    assert bed["floor_holes"] >= 1
    # Every grain is still in the box at the end, none below the floor (by more than an
    # overlap: F/k_n is ~1e-5 d here).
    ((_, final),) = read_dump(out / "final.dump")
    assert len(final) == 120
    assert (final["y"] - final["radius"] > -1e-3).all()
