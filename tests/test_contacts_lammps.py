"""The per-contact output of a deck (output.contacts) holds every contact force: the
dumped grain-grain and grain-bed forces plus the sidewall and floor forces and gravity sum
to each grain's total force, for both kernels (pair granular and gran/hooke/history)."""

from __future__ import annotations

import math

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


@pytest.mark.slow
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


@pytest.fixture(scope="module")
def contact_run_dir(tmp_path_factory):
    """A tiny run directory made by the engine with per-contact output."""
    import lammps_heap as lh

    out = tmp_path_factory.mktemp("cg") / "run"
    config = load_config(
        TINY,
        ["steady.mode=fixed", "protocol.average_steps=40000", "output.contacts=true",
         "output.dump_every=4000"],
    )  # fmt: skip
    summary = lh.run_point(config, out, verbose=False, figures=False)
    assert summary["status"] == "done"
    return out


@pytest.mark.slow
def test_analyze_coarse_grain_gives_the_same_fits_side_by_side_and_stores_them(
    contact_run_dir, capsys
):
    import json

    import lammps_heap as lh
    from lammps_heap import cli

    assert cli.main(["analyze", str(contact_run_dir), "--coarse-grain", "--width", "0.4",
                     "--json"]) == 0  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    cg_doc = doc["coarse_grained"]
    assert cg_doc["kernel"] == "gaussian" and cg_doc["width"] == 0.4
    assert cg_doc["n_frames"] == 10 and cg_doc["n_contacts"] > 100
    for key in ("phi0", "h", "lambda", "mu_s", "I0", "momentum_balance"):
        assert key in cg_doc and key in doc  # the same headline numbers on both sides
    for key in ("momentum_balance_per_bin", "binned_momentum_balance_per_bin"):
        assert cg_doc[key]["smooth"] == 0.0 and cg_doc[key]["residual_xy"] is not None
    # The same fits of the same pile: the coarse-grained phi is the projected disc sum's,
    # so its tanh fit is compared with the binned one of that reading (the binned
    # headline takes the mid-plane section by default). The bulk disc fraction is the
    # same quantity either way (measured 1.6e-5 apart; within half the binned error,
    # 0.011). The kernel (w = 0.4 d) widens the interface: y0, l_nu and h within three
    # combined standard errors (measured 0.2, 1.2 and 1.2 of them).
    binned = doc["fits"]["solid_fraction_projected"]
    assert cg_doc["phi0"]["value"] == pytest.approx(binned["phi0"]["value"], abs=0.005)
    assert cg_doc["phi0"]["value"] == pytest.approx(doc["phi0_projected"]["value"], abs=0.005)
    for key in ("y0", "l_nu", "h"):
        errors = (cg_doc[key]["stderr"], binned[key]["stderr"])
        tolerance = 3 * math.hypot(*errors)
        assert abs(cg_doc[key]["value"] - binned[key]["value"]) < tolerance, key
    # where the flow stops (V_x a tenth of its surface value): within a bin (0.5 d)
    assert abs(cg_doc["h_velocity"]["value"] - doc["h_velocity"]["value"]) < 0.5
    # the tiny pile has no creep zone: neither side fits lambda, for the same reason
    assert cg_doc["lambda"]["value"] is None and doc["lambda"]["value"] is None
    assert cg_doc["lambda"]["reason"] == doc["lambda"]["reason"]
    # (mu(I): its 3-4 flowing bins leave I0 unconstrained in the kernel profile; not
    # compared.) The stresses carry the weight on both sides, within 5 % in the bulk.
    for side in (cg_doc, doc):
        assert abs(side["momentum_balance"]["mean_ratio_yy"] - 1) < 0.05
    stored = lh.load_analysis(contact_run_dir)
    assert stored.coarse is not None and stored.coarse.kernel == lh.Kernel("gaussian", 0.4)
    assert stored.coarse.value("phi0") == pytest.approx(cg_doc["phi0"]["value"])
    assert stored.side("coarse_grained").value("h") == stored.coarse.value("h")
    assert "sigma_xy" in stored.coarse.profiles and "inertial_number" in stored.coarse.profiles
    assert cli.main(["analyze", str(contact_run_dir), "--coarse-grain"]) == 0
    report = capsys.readouterr().out
    assert "coarse-grained profiles: gaussian kernel, w = 0.5 d, 10 frames" in report
    assert "per height, xy" in report


@pytest.mark.slow
def test_coarse_grain_of_a_run_without_contacts_says_what_is_missing(contact_run_dir, tmp_path):
    import shutil

    from lammps_heap.analysis import Kernel, analyze_run_dir
    from lammps_heap.errors import AnalysisError

    copy = tmp_path / "run"
    shutil.copytree(contact_run_dir, copy)
    (copy / "contacts.dump").unlink()
    with pytest.raises(AnalysisError, match=r"output\.contacts = true"):
        analyze_run_dir(copy, kernel=Kernel())
    assert analyze_run_dir(copy).coarse is None  # the binned analysis needs no contacts


def test_a_sweep_takes_its_fits_from_the_profiles_its_analysis_table_names(contact_run_dir):
    from lammps_heap.errors import ConfigError
    from lammps_heap.sweep import SweepAnalysis, analyse_point, sweep_from_dict

    base = {"grains": {"count": 80}, "geometry": {"length": 10.0}}
    sweep = sweep_from_dict({"base": base, "axes": {"protocol.theta": [30.0, 34.0]},
                             "analysis": {"profiles": "coarse_grained", "width": 0.4}})  # fmt: skip
    assert sweep.analysis == SweepAnalysis("coarse_grained", "gaussian", 0.4)
    plain = sweep_from_dict({"base": base, "axes": {"protocol.theta": [30.0, 34.0]}})
    assert plain.analysis.profiles == "binned"
    assert plain.points[0].key == sweep.points[0].key  # not part of a point's identity
    with pytest.raises(ConfigError, match=r"analysis\.profiles"):
        sweep_from_dict({"base": base, "axes": {"protocol.theta": [30.0]},
                         "analysis": {"profiles": "smoothed"}})  # fmt: skip
    with pytest.raises(ConfigError, match=r"analysis\.kernal"):
        sweep_from_dict({"base": base, "axes": {"protocol.theta": [30.0]},
                         "analysis": {"kernal": "lucy"}})  # fmt: skip
    analysis, reason = analyse_point(contact_run_dir, sweep.analysis)
    assert reason == "" and analysis is not None and analysis.coarse is not None
    assert analysis.coarse.kernel.width == 0.4
    assert analysis.side("coarse_grained") is analysis.coarse and analysis.side() is analysis
