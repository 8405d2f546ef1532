"""The per-contact output of a deck (output.contacts) holds every contact force: the
dumped grain-grain and grain-bed forces plus the sidewall and floor forces and gravity sum
to each grain's total force, for both kernels (pair granular and gran/hooke/history)."""

from __future__ import annotations

import numpy as np
import pytest

from lammps_heap.analysis import coarse_grain as cg
from lammps_heap.config import load_config
from lammps_heap.deck import write_deck
from lammps_heap.outputs import read_contacts, read_snapshots

from .conftest import TINY, run_lmp

pytestmark = pytest.mark.lammps


@pytest.fixture(scope="module", params=["hooke_history", "granular"])
def contact_run(request, tmp_path_factory):
    config = load_config(
        TINY,
        [f"material.kernel={request.param}", "output.contacts=true", "output.dump_every=5000"],
    )
    workdir = tmp_path_factory.mktemp(request.param)
    result = run_lmp(write_deck(config, workdir / "deck.lmp"), workdir)
    assert result.returncode == 0, result.stdout[-2000:]
    snapshots = read_snapshots(workdir / "grains.dump", 0, 10**9)
    contacts = read_contacts(workdir / "contacts.dump", 0, 10**9)
    return config, snapshots, contacts


def _residuals(config, snapshot, forces):
    theta = config.protocol.theta_rad
    gravity = np.array([np.sin(theta), -np.cos(theta), 0.0])
    walls = sum(
        snapshot[[f"{fix}[{k}]" for k in (2, 3, 4)]].to_numpy()
        for fix in ("f_sidewalls", "f_floor")
    )
    predicted = forces + walls + snapshot[["mass"]].to_numpy() * gravity
    mobile = snapshot["type"].to_numpy() != cg.BED_TYPE
    total = snapshot[["fx", "fy", "fz"]].to_numpy()
    return np.abs(total - predicted)[mobile].max(axis=1), np.abs(total[mobile]).max()


def test_dumped_contact_forces_sum_to_each_grains_total_force(contact_run):
    config, snapshots, contacts = contact_run
    m = config.material
    law = cg.ContactLaw(
        m.k_n, m.restitution, m.mu_g, config.protocol.timestep, config.geometry.length
    )
    assert len(snapshots) >= 5 and set(contacts) == {s.attrs["step"] for s in snapshots}
    checked = 0
    for snap in snapshots[1:]:  # the first frame is the tilt's first step
        frame = contacts[snap.attrs["step"]]
        if len(frame) == 0:
            continue
        applied = cg.applied_contact_forces(snap, frame, law)
        residual, scale = _residuals(config, snap, cg.grain_forces(snap, frame, applied))
        assert residual.max() < 1e-6 * max(scale, 1.0)
        checked += len(frame)
        # as dumped (damping from the end-of-step velocities) they miss by up to ~1 %
        dumped = frame[["fnx", "fny", "fnz"]].to_numpy() + frame[["ftx", "fty", "ftz"]].to_numpy()
        raw, _ = _residuals(config, snap, cg.grain_forces(snap, frame, dumped))
        assert raw.max() < 0.05 * scale
    assert checked > 100
    # bed contacts are in the dump: some contact names a frozen bed grain
    bed_ids = set(snapshots[-1]["id"][snapshots[-1]["type"] == cg.BED_TYPE])
    last = contacts[snapshots[-1].attrs["step"]]
    assert last["id_i"].isin(bed_ids).any() or last["id_j"].isin(bed_ids).any()
