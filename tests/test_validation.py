"""Long physics runs (about 20 minutes each): `python3 dev.py test -m validate`.

The reference point of shared/notes/physics.md at its scale (validation/reference-34deg.toml:
1000 grains, theta = 34 degrees, mu_g = 0.3, mu_w = 0.6), checked against what the notes
and the paper say such a pile does. Recorded results: validation/results/reference-34deg.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

import lammps_heap as lh
from lammps_heap.analysis import analyze_run_dir
from lammps_heap.config import load_config

# Every test here runs LAMMPS (tests/conftest.py fails an unmarked test that does, after
# its own assertions: the new-seed checks of 2026-12-17 at 40 and 64 degrees failed so).
pytestmark = pytest.mark.lammps

CONFIG = Path(__file__).parents[1] / "validation" / "reference-34deg.toml"
RECORDED = (
    Path(__file__).parents[1] / "validation" / "results" / "reference-34deg" / "analysis.json"
)


@pytest.mark.validate
def test_reference_point_has_a_steady_surface_flow_over_exponential_creep(tmp_path):
    config = load_config(CONFIG)
    summary = lh.run_point(config, tmp_path / "run", verbose=False, figures=False, ranks=1)
    assert summary["status"] == "done"
    assert summary["walls"]["mean_grains_on_wall_lo"] > 50
    assert summary["walls"]["mean_grains_on_wall_hi"] > 50
    doc = analyze_run_dir(tmp_path / "run").to_dict()
    # The mid-plane section (the tanh fit's default) is below the covered fraction, which
    # is below the projected sum.
    phi0 = [doc[f"phi0_{k}"]["value"] for k in ("midplane", "covered", "projected")]
    assert 0.7 < phi0[0] < phi0[1] < phi0[2]
    # The recorded run of this configuration (validation/results/reference-34deg, the same
    # seed): the projected disc sum (0.866 +- 0.003 recorded) and lambda (2.51 +- 0.16 d,
    # window systematic 0.33 d) within three combined standard errors, lambda's window
    # systematic included (the rule of the claims below); the notes give 0.84-0.87 and
    # 2.4-3.8 d at 34 degrees.
    recorded = json.loads(RECORDED.read_text())
    _agree("phi0_projected", doc, recorded)
    _agree("lambda", doc, recorded, recorded["lambda_systematic"])
    lo, hi = doc["creep_window"]
    assert hi - lo >= 5.0
    # Stresses and sidewalls account for the weight (bulk means within 5%).
    mb = doc["momentum_balance"]
    assert abs(mb["mean_ratio_yy"] - 1) < 0.05 and abs(mb["mean_ratio_xy"] - 1) < 0.1
    assert 0.3 < mb["wall_share_x"] < 1.0


# ---------------------------------------------------------------- the claims (REPORT.md)
# Regression reruns: one reduced point per claim of validation/REPORT.md, a committed
# ladder point rerun from its own config.toml (the same seed, so the same trajectory up
# to the averaging window: a test of the tool against its own earlier output, not an
# independent test of the claim; seed replicas are that, issue 19) with a
# third of its averaging (5e5 steps instead of 1.5e6), checked against the committed numbers
# within three combined standard errors (the committed one, the rerun's, and lambda's
# window systematic where lambda is compared; for lambda_top, which has no window
# systematic, the spread of lambda over the thirds of the committed window, since the
# rerun averages over the first third only). About 15-25 minutes of one core each:
#     python3 dev.py test -m validate -k regression
STORE = Path(__file__).parents[1] / "validation" / "store"
# A third of the averaging; snapshots every 25 000 steps instead of 50 000, so that the
# shorter window still holds the 11 snapshots of lambda from displacements (snapshots do
# not change the trajectory). Some committed mu_w = 1 points were tilted while still
# collapsing (0.12 to 0.29 m g d of kinetic energy per grain, above steady.settled_energy):
# a rerun follows their protocol, with the settle check off.
REDUCED = {
    "protocol.average_steps": 500_000, "output.dump_every": 25_000, "steady.settled_energy": 0.0,
}  # fmt: skip
BIN = 0.5  # d, output.bin_width of the committed points


def _committed(store: str, theta: float) -> Path:
    for point in sorted((STORE / store / "points").glob("*")):
        doc = json.loads((point / "point.json").read_text())
        values = doc.get("values", {})
        if values.get("protocol.theta") == theta and len(values) == 1:
            return point
    raise LookupError(f"no committed {theta:g}-degree point in validation/store/{store}")


def _agree(name: str, rerun: dict, committed: dict, systematic: float = 0.0) -> None:
    new, old = rerun[name], committed[name]
    assert new["value"] is not None, f"{name}: the rerun has none ({new.get('reason')})"
    # A rule-based quantity without a standard error (h_velocity: where V_x crosses a
    # tenth of its surface value) is resolved to one profile bin.
    errors = [e if e is not None else BIN for e in (new["stderr"], old["stderr"])]
    tol = 3 * math.sqrt(errors[0] ** 2 + errors[1] ** 2 + systematic**2)
    assert abs(new["value"] - old["value"]) <= tol, (
        f"{name}: rerun {new['value']:.4g} +- {new['stderr']:.2g}, committed "
        f"{old['value']:.4g} +- {old['stderr']:.2g} (tolerance {tol:.2g})"
    )


def _rerun(store: str, theta: float, tmp_path: Path) -> tuple[dict, dict]:
    point = _committed(store, theta)
    committed = json.loads((point / "analysis.json").read_text())
    config = load_config(point / "config.toml", REDUCED)
    # one rank, as the committed point ran: two ranks would leave its trajectory at the tilt
    summary = lh.run_point(config, tmp_path / "run", verbose=False, figures=False, ranks=1)
    assert summary["status"] == "done"
    # the study's definition: the tanh fit on the projected disc sum (REPORT.md)
    return analyze_run_dir(tmp_path / "run", solid_fraction="projected").to_dict(), committed


@pytest.mark.validate
def test_regression_claims_1_2_3_8_phi_l_nu_velocity_zones_and_mu_of_i_at_40_degrees(tmp_path):
    """Claims 1 (phi0 and three zones in phi), 2 (l_nu), 3 (three zones of V_x) and 8
    (mu(I)) on the 40-degree point of ladder-mu_w0.6."""
    rerun, committed = _rerun("ladder-mu_w0.6", 40.0, tmp_path)
    for name in ("phi0", "l_nu", "h", "h_velocity", "mu_s"):
        _agree(name, rerun, committed)
    assert 0.85 < rerun["phi0"]["value"] < 0.89  # REPORT: 0.872 projected, above 0.8
    lo, hi = rerun["creep_window"]
    assert hi - lo >= 5.0  # a creep zone below the flowing layer, several d deep
    _agree("lambda", rerun, committed, committed["lambda_systematic"])


@pytest.mark.validate
def test_regression_claims_4_5_lambda_and_h_of_a_thick_flow_at_68_degrees(tmp_path):
    """Claims 4 (lambda affine in h: the point's lambda and h) and 5 (lambda of several d
    for a thick flow) on the 68-degree point of steep-mu_w1."""
    rerun, committed = _rerun("steep-mu_w1", 68.0, tmp_path)
    for name in ("h", "h_velocity", "phi0"):
        _agree(name, rerun, committed)
    _agree("lambda", rerun, committed, committed["lambda_systematic"])
    _agree("lambda_displacement", rerun, committed, committed["lambda_displacement_systematic"])
    _agree("lambda_top", rerun, committed, _time_spread(committed))
    assert rerun["lambda"]["value"] > 3.0  # REPORT: 5.05 d, several grain sizes


@pytest.mark.validate
def test_regression_claim_6_mu_w_at_equal_h_on_the_64_degree_mu_w_0_6_point(tmp_path):
    """Claim 6 (mu_w and lambda at the same h): the 64-degree mu_w = 0.6 point, whose h
    matches the committed 64-degree mu_w = 1 point within 0.4 d (REPORT)."""
    rerun, committed = _rerun("ladder-mu_w0.6", 64.0, tmp_path)
    for name in ("h", "phi0"):
        _agree(name, rerun, committed)
    _agree("lambda", rerun, committed, committed["lambda_systematic"])
    _agree("lambda_top", rerun, committed, _time_spread(committed))


def _time_spread(doc: dict) -> float:
    """Half the range of lambda over the successive parts of a committed averaging window
    (analysis.json "drift"): a reduced rerun averages over the first part only."""
    values = [part["lambda"]["value"] for part in doc.get("drift") or () if part.get("lambda")]
    values = [v for v in values if v is not None]
    return (max(values) - min(values)) / 2 if values else 0.0


@pytest.mark.validate
def test_regression_claim_7_mu_g_0_5_gives_a_longer_creep_than_mu_g_0_3_at_62_degrees(tmp_path):
    """Claim 7 (a larger mu_g, a larger lambda at the same h): the 62-degree point of
    ladder-mu_g0.5 (mu_w = 1) rerun; its lambda_top (top two decades of creep) is above
    that of the committed mu_g = 0.3 point at 60 degrees (steep-mu_w1), whose flow is at
    least as thick (h 5.86 against 5.40 d; REPORT: 4.39 against 3.02 d)."""
    rerun, committed = _rerun("ladder-mu_g0.5", 62.0, tmp_path)
    for name in ("h", "phi0"):
        _agree(name, rerun, committed)
    _agree("lambda", rerun, committed, committed["lambda_systematic"])
    _agree("lambda_top", rerun, committed, _time_spread(committed))
    thinner = json.loads((_committed("steep-mu_w1", 60.0) / "analysis.json").read_text())
    assert thinner["h"]["value"] > rerun["h"]["value"] - 3 * rerun["h"]["stderr"]
    assert rerun["lambda_top"]["value"] > thinner["lambda_top"]["value"]


# ---------------------------------------------------------------- new-seed checks
# The same four claims from a seed no committed point has (NEW_SEED): an independent
# trajectory, so the committed number is checked within the errors the seed replicas
# measured (validation/results/study/replicas_pooled.csv: replica SD over stated error,
# pooled over the replicated configurations; its upper 68 % bound, so that a ratio measured
# on few seeds is not trusted below what it allows). Two independent runs of one
# configuration differ by sqrt(2) replica SDs: the tolerance is 3 ratio sqrt(e_new^2 +
# e_committed^2). The window systematic is left out: the replicas' spread holds the window
# placement of each seed. They average over the committed window's length (1.5e6 steps,
# not the regression reruns' 5e5): over its first 5e5 steps lambda_below_h moves by up to
# 0.4 d from its value over the whole (REPORT.md, "Time to result"), which the replicas,
# all averaged over 1.5e6, do not hold. Run 2026-12-17 with 5e5 steps, claim 7's check
# failed: lambda_below_h 4.78 +- 0.15 d at h = 5.60 d, 0.11 d above the mu_g 0.3 point at
# 60 degrees where it asked for 0.43. About 30-45 minutes of one core each:
#     python3 dev.py test -m validate -k new_seed
NEW_SEED = 20270  # replicas use 20261-20263, the study 20260
POOLED = Path(__file__).parents[1] / "validation" / "results" / "study" / "replicas_pooled.csv"
POOLED_NAME = {"phi0": "phi0_projected"}  # the study's tanh fit is on the projected sum


def replica_ratio(name: str) -> float:
    """Replica SD over stated error of ``name``, its upper 68 % bound (replicas_pooled.csv)."""
    wanted = POOLED_NAME.get(name, name)
    with POOLED.open() as f:
        for row in csv.DictReader(f):
            if row["quantity"] == wanted and row["error"] == "stated":
                return float(row["ratio_hi"])
    raise LookupError(f"{wanted}: not in {POOLED.name} (rerun validation/study.py)")


def _agree_replica(name: str, rerun: dict, committed: dict) -> None:
    ratio = replica_ratio(name)
    new, old = rerun[name], committed[name]
    assert new["value"] is not None, f"{name}: the new seed has none ({new.get('reason')})"
    errors = [e if e is not None else BIN for e in (new["stderr"], old["stderr"])]
    tol = 3 * ratio * math.sqrt(errors[0] ** 2 + errors[1] ** 2)
    assert abs(new["value"] - old["value"]) <= tol, (
        f"{name} (new seed {NEW_SEED}): {new['value']:.4g} +- {new['stderr']:.2g}, committed "
        f"{old['value']:.4g} +- {old['stderr']:.2g} (tolerance {tol:.2g}, "
        f"replica ratio {ratio:.2f})"
    )


def _new_seed(store: str, theta: float, tmp_path: Path) -> tuple[dict, dict]:
    point = _committed(store, theta)
    committed = json.loads((point / "analysis.json").read_text())
    # the committed protocol: the whole window (a config.toml written before the
    # precision stop existed would get its 5 % default, and stop at 5e5 steps)
    independent = {"steady.settled_energy": 0.0, "steady.target_rel_error": 0.0,
                   "protocol.seed": NEW_SEED}  # fmt: skip
    config = load_config(point / "config.toml", independent)
    assert config.protocol.seed != committed_seed(point)
    # one rank, as the committed points ran: the checks leave the other core to the runs
    summary = lh.run_point(config, tmp_path / "run", verbose=False, figures=False, ranks=1)
    assert summary["status"] == "done"
    return analyze_run_dir(tmp_path / "run", solid_fraction="projected").to_dict(), committed


def committed_seed(point: Path) -> int:
    return load_config(point / "config.toml").protocol.seed


@pytest.mark.validate
def test_new_seed_claims_1_2_3_8_at_40_degrees(tmp_path):
    """Claims 1, 2, 3 and 8 from a new seed of the 40-degree mu_w = 0.6 point."""
    rerun, committed = _new_seed("ladder-mu_w0.6", 40.0, tmp_path)
    for name in ("phi0", "h", "h_velocity", "lambda_below_h"):
        _agree_replica(name, rerun, committed)
    assert 0.85 < rerun["phi0"]["value"] < 0.89  # REPORT: 0.872 projected, above 0.8
    assert rerun["l_nu"]["value"] > 0  # claim 2: phi relaxes over a length
    lo, hi = rerun["creep_window"]
    assert hi - lo >= 5.0  # claim 3: a creep zone below the flowing layer, several d deep
    assert 0 < rerun["mu_s"]["value"] < rerun["mu_2"]["value"]  # claim 8: mu rises with I


@pytest.mark.validate
def test_new_seed_claims_4_5_at_68_degrees(tmp_path):
    """Claims 4 and 5 from a new seed of the 68-degree mu_w = 1 point: h and the paper's
    lambda (below h) as committed, lambda several d."""
    rerun, committed = _new_seed("steep-mu_w1", 68.0, tmp_path)
    for name in ("h", "h_velocity", "lambda_below_h"):
        _agree_replica(name, rerun, committed)
    assert rerun["lambda_below_h"]["value"] > 5.0  # REPORT: lambda >> d in the paper's reading


@pytest.mark.validate
def test_new_seed_claim_6_at_64_degrees_mu_w_0_6(tmp_path):
    """Claim 6 from a new seed of the 64-degree mu_w = 0.6 point: h and lambda below h as
    committed, so that the comparison with mu_w = 1 at the same h stands."""
    rerun, committed = _new_seed("ladder-mu_w0.6", 64.0, tmp_path)
    for name in ("h", "phi0", "lambda_below_h"):
        _agree_replica(name, rerun, committed)


@pytest.mark.validate
def test_new_seed_claim_7_at_62_degrees_mu_g_0_5(tmp_path):
    """Claim 7 from a new seed of the 62-degree mu_g = 0.5 point: its lambda below h is
    above that of the committed mu_g = 0.3 point at 60 degrees (at least as thick a flow),
    beyond the replica-based errors of both."""
    rerun, committed = _new_seed("ladder-mu_g0.5", 62.0, tmp_path)
    for name in ("h", "lambda_below_h"):
        _agree_replica(name, rerun, committed)
    thinner = json.loads((_committed("steep-mu_w1", 60.0) / "analysis.json").read_text())
    assert thinner["h"]["value"] > rerun["h"]["value"] - 3 * rerun["h"]["stderr"]
    new, old = rerun["lambda_below_h"], thinner["lambda_below_h"]
    error = replica_ratio("lambda_below_h") * math.hypot(new["stderr"], old["stderr"])
    assert new["value"] - old["value"] > 2 * error
