"""Steady-state detection on synthetic series with a known start."""

from __future__ import annotations

import numpy as np
import pytest

from lammps_heap.engine.steady import creep_settled, detect_steady, drift_z, equilibration


def _ar1(rng, n, phi=0.5, sigma=1.0):
    x = np.empty(n)
    x[0] = rng.normal(0, sigma / np.sqrt(1 - phi**2))
    for i in range(1, n):
        x[i] = phi * x[i - 1] + rng.normal(0, sigma)
    return x


def _series(rng, n_transient, n_steady, level=10.0, drop=30.0):
    """A relaxation exp(-t/tau) from level+drop to level over n_transient samples, then
    stationary AR(1) noise around level."""
    n = n_transient + n_steady
    t = np.arange(n)
    relax = drop * np.exp(-t / (n_transient / 5))
    return level + relax + 0.5 * _ar1(rng, n)


@pytest.mark.parametrize("seed", range(8))
def test_known_start_is_found(seed):
    rng = np.random.default_rng(seed)
    n_tr, n_st = 100, 400
    steps = 1000 * (np.arange(n_tr + n_st) + 1)
    series = {
        "ke_mobile": _series(rng, n_tr, n_st),
        "flow_rate": _series(rng, n_tr, n_st, level=3.0, drop=5.0),
        "vx_creep": _series(rng, n_tr, n_st, level=0.01, drop=0.05) * 0.1,
    }
    verdict = detect_steady(
        steps,
        series,
        mobile_mass=100.0,
        min_start_step=0,
        min_effective_samples=20,
        arrested_speed=1e-3,
    )
    assert verdict.status == "steady"
    # The relaxation 30 exp(-t/20) falls below the noise (0.5) at about sample 80.
    # Conservative (the latest start over the series), never early.
    assert 60 * 1000 <= verdict.start_step <= 200 * 1000


def test_a_ramp_is_never_steady():
    rng = np.random.default_rng(1)
    n = 400
    steps = np.arange(n) * 1000
    ramp = np.linspace(1, 50, n) + rng.normal(0, 0.5, n)
    verdict = detect_steady(
        steps,
        {"ke_mobile": ramp, "flow_rate": ramp, "vx_creep": ramp},
        mobile_mass=10.0,
        min_start_step=0,
        min_effective_samples=20,
        arrested_speed=1e-3,
    )
    assert verdict.status == "not_yet"


def test_a_short_decay_is_caught_by_the_drift_test():
    # 15 samples of a decay: detect_equilibration alone calls this stationary.
    x = 1.0 + np.exp(-np.arange(15) / 8.0) + np.random.default_rng(3).normal(0, 0.02, 15)
    assert abs(drift_z(x, 1.0)) > 3


def test_min_start_step_is_respected():
    rng = np.random.default_rng(2)
    steps = 1000 * np.arange(300)
    stationary = {k: 5 + _ar1(rng, 300) for k in ("ke_mobile", "flow_rate", "vx_creep")}
    verdict = detect_steady(
        steps,
        stationary,
        mobile_mass=1.0,
        min_start_step=50_000,
        min_effective_samples=10,
        arrested_speed=1e-3,
    )
    assert verdict.status == "steady" and verdict.start_step >= 50_000


def test_a_stopped_pile_is_arrested():
    steps = 1000 * np.arange(100)
    ke = 1e-3 * np.exp(-np.arange(100) / 5.0)  # keeps decaying: never stationary
    verdict = detect_steady(
        steps,
        {"ke_mobile": ke, "flow_rate": ke, "vx_creep": ke},
        mobile_mass=100.0,
        min_start_step=0,
        min_effective_samples=10,
        arrested_speed=1e-3,
    )
    assert verdict.status == "arrested"
    assert verdict.rms_speed < 1e-3


def test_constant_series_is_stationary_from_the_start():
    r = equilibration("x", np.full(50, 2.0))
    assert (r.t0, r.n_effective) == (0, 50.0)


def test_grains_rocking_in_place_are_arrested_by_the_drift_rule():
    # 400 mobile grains of mass 1 on L = 25 d rock with an rms speed of 4e-3 sqrt(gd)
    # (KE = 400 * 0.5 * 1.6e-5 = 3.2e-3) but carry no flow: the flow rate swings around
    # zero (as measured at 28 degrees, a surface grain rocking in a shallow trap).
    rng = np.random.default_rng(1)
    n = 300
    steps = 10_000 * (np.arange(n) + 1)
    series = {
        "ke_mobile": 3.2e-3 * (1 + 0.2 * rng.standard_normal(n)) ** 2,
        "flow_rate": 1e-4 * rng.standard_normal(n),
        "vx_creep": 1e-6 * rng.standard_normal(n),
    }
    kwargs = dict(mobile_mass=400.0, min_start_step=100_000, min_effective_samples=10,
                  arrested_speed=1e-3)  # fmt: skip
    # The rms rule alone does not stop it: rms 4e-3 > 1e-3.
    assert detect_steady(steps, series, **kwargs).status != "arrested"
    verdict = detect_steady(steps, series, **kwargs, arrested_drift=1e-3, length=25.0)
    assert verdict.status == "arrested"
    assert "mean drift" in verdict.reason and "rock" in verdict.reason
    # A flow with the same rattling but a mean flow rate (U = 2.4 * 25/400 = 0.15) is not.
    flowing = dict(series, flow_rate=2.4 + 0.3 * rng.standard_normal(n),
                   ke_mobile=25.0 + rng.standard_normal(n))  # fmt: skip
    verdict = detect_steady(steps, flowing, **kwargs, arrested_drift=1e-3, length=25.0)
    assert verdict.status == "steady"


WINDOWS = ((0, 500_000), (500_000, 1_000_000))


def test_two_creep_windows_within_their_errors_are_settled():
    # z = (6.2 - 6.0) / sqrt(0.3^2 + 0.4^2) = 0.4
    check = creep_settled(WINDOWS, (6.0, 0.3), (6.2, 0.4), max_z=1.0)
    assert check.z == pytest.approx(0.4)
    assert check.settled
    assert check.to_dict()["windows"] == [[0, 500_000], [500_000, 1_000_000]]
    assert "z = +0.40, settled" in check.describe("lambda_below_h")


def test_a_creep_still_ageing_is_not_settled_whichever_way_it_moves():
    falling = creep_settled(WINDOWS, (8.1, 0.4), (6.0, 0.2), max_z=1.0)
    assert falling.z == pytest.approx(-2.1 / np.hypot(0.4, 0.2))
    assert not falling.settled
    rising = creep_settled(WINDOWS, (6.0, 0.2), (6.5, 0.2), max_z=1.0)
    assert not rising.settled and rising.z > 1
    # the same pair within a looser bound
    assert creep_settled(WINDOWS, (6.0, 0.2), (6.5, 0.2), max_z=2.0).settled


def test_a_creep_window_whose_fit_failed_is_not_settled():
    assert not creep_settled(WINDOWS, None, (6.0, 0.2), max_z=1.0).settled
    assert not creep_settled(WINDOWS, (6.0, 0.2), None, max_z=1e9).settled
    # exactly equal readings without errors: z = 0
    assert creep_settled(WINDOWS, (6.0, 0.0), (6.0, 0.0), max_z=1.0).settled
    assert not creep_settled(WINDOWS, (6.0, 0.0), (6.1, 0.0), max_z=1.0).settled
