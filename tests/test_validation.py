"""Long physics runs (about 20 minutes): `python3 dev.py test -m validate`.

The reference point of shared/notes/physics.md at its scale (validation/reference-34deg.toml:
1000 grains, theta = 34 degrees, mu_g = 0.3, mu_w = 0.6), checked against what the notes
and the paper say such a pile does. Recorded results: validation/results/reference-34deg.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from lammps_heap import engine
from lammps_heap.analysis import analyze_run_dir
from lammps_heap.config import load_config

CONFIG = Path(__file__).parents[1] / "validation" / "reference-34deg.toml"


@pytest.mark.validate
def test_reference_point_has_a_steady_surface_flow_over_exponential_creep(tmp_path):
    summary = engine.run_point(load_config(CONFIG), tmp_path / "run", quiet=True, reporters=[])
    assert summary["status"] == "done"
    assert summary["walls"]["mean_grains_on_wall_lo"] > 50
    assert summary["walls"]["mean_grains_on_wall_hi"] > 50
    doc = analyze_run_dir(tmp_path / "run").to_dict()
    # Bulk disc fraction 0.84-0.87 at a 1.32 d gap (notes), a free surface near the top.
    assert 0.83 < doc["phi0"]["value"] < 0.89
    # Creep below the surface flow, lambda of a few d (notes: 2.4 to 3.8 d at 34 degrees).
    assert 1.5 < doc["lambda"]["value"] < 6.0
    lo, hi = doc["creep_window"]
    assert hi - lo >= 5.0
    # Stresses and sidewalls account for the weight (bulk means within 5%).
    mb = doc["momentum_balance"]
    assert abs(mb["mean_ratio_yy"] - 1) < 0.05 and abs(mb["mean_ratio_xy"] - 1) < 0.1
    assert 0.3 < mb["wall_share_x"] < 1.0
