"""Fits on synthetic data with known answers: recovery within the reported errors at the
expected rate (coverage over many seeds), and every 'cannot fit' case."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lammps_heap.analysis import fits
from lammps_heap.analysis.stats import mean_and_error

from .conftest import Y_CREEP_TOP, two_exponential_creep

N_SEEDS = 200


def _coverage(estimates: list[fits.Estimate], truth: float) -> float:
    return float(np.mean([abs(e.value - truth) <= e.stderr for e in estimates]))


def _tanh_case(rng, phi0=0.84, y0=30.0, l_nu=2.5, noise=0.01):
    y = np.arange(0.25, 45, 0.5)
    phi = fits.tanh_profile(y, phi0, y0, l_nu) + rng.normal(0, noise, len(y))
    return y, phi, np.full(len(y), noise)


@pytest.mark.slow
def test_tanh_recovers_its_parameters_with_honest_errors():
    results = [
        fits.fit_solid_fraction(*_tanh_case(np.random.default_rng(s))) for s in range(N_SEEDS)
    ]
    assert all(r.ok for r in results)
    for name, truth in (("phi0", 0.84), ("y0", 30.0), ("l_nu", 2.5), ("h", 5.0)):
        cov = _coverage([r[name] for r in results], truth)
        assert 0.58 <= cov <= 0.78, (name, cov)  # 1-sigma coverage is 68%
    chi2 = np.mean([r.chi2_reduced for r in results])
    assert 0.85 < chi2 < 1.15


def _creep_case(rng, lam=2.5, v_floor=1e-6, y_c=25.0, slope=0.3, y_surface=32.0, rel=0.1):
    """Exponential creep below y_c, a linear dense flow above it, noise of 10% in each bin
    (the creep spans four decades: 1e-6 to 2e-2)."""
    y = np.arange(0.25, 40, 0.5)
    v = np.where(
        y < y_c, v_floor * np.exp(y / lam), v_floor * np.exp(y_c / lam) + slope * (y - y_c)
    )
    err = rel * v
    return y, v + rng.normal(0, err), err, y_surface


def test_creep_recovers_lambda_over_four_decades():
    results = []
    for s in range(N_SEEDS):
        y, v, err, ys = _creep_case(np.random.default_rng(s))
        results.append(fits.fit_creep(y, v, err, y_surface=ys))
    assert all(r.ok for r in results)
    windows = {r.window for r in results}
    assert all(lo >= fits.BED_LAYERS and hi < 25.0 for lo, hi in windows)
    cov = _coverage([r["lambda"] for r in results], 2.5)
    assert 0.58 <= cov <= 0.78, cov
    # The fit does not depend on y_ref: v0 is the velocity at the window's lower end.
    r = results[0]
    assert r["v0"].value == pytest.approx(1e-6 * np.exp(r.window[0] / 2.5), rel=0.1)


def test_creep_window_can_be_overridden():
    y, v, err, _ = _creep_case(np.random.default_rng(0))
    r = fits.fit_creep(y, v, err, window=(5.0, 15.0))
    assert r.ok and r.window == (5.0, 15.0) and r.n_points == 20
    assert abs(r["lambda"].value - 2.5) < 4 * r["lambda"].stderr


def test_creep_without_errors_uses_the_scatter():
    rng = np.random.default_rng(5)
    y = np.arange(2, 20, 0.5)
    v = 1e-5 * np.exp(y / 3.0) * np.exp(rng.normal(0, 0.05, len(y)))
    r = fits.fit_creep(y, v, None, window=(2, 19.5))
    assert r.ok and abs(r["lambda"].value - 3.0) < 4 * r["lambda"].stderr


@pytest.mark.slow
def test_mu_of_i_recovers_jop_parameters():
    mu_s, mu_2, i0 = np.tan(np.radians(20.9)), np.tan(np.radians(32.76)), 0.279
    results = []
    for s in range(N_SEEDS):
        rng = np.random.default_rng(s)
        i = np.logspace(-3, 0, 30)
        err = np.full(len(i), 0.005)
        mu = fits.mu_of_i(i, mu_s, mu_2, i0) + rng.normal(0, err)
        results.append(fits.fit_mu_of_i(i, mu, err))
    assert all(r.ok for r in results)
    for name, truth in (("mu_s", mu_s), ("mu_2", mu_2), ("I0", i0)):
        cov = _coverage([r[name] for r in results], truth)
        assert 0.55 <= cov <= 0.80, (name, cov)


def test_line_recovers_slope_and_intercept():
    results = []
    for s in range(N_SEEDS):
        rng = np.random.default_rng(s)
        x = np.linspace(0.6, 1.5, 8)
        err = np.full(8, 0.2)
        results.append(fits.fit_line(x, 4.0 * x - 1.0 + rng.normal(0, err), err))
    assert 0.58 <= _coverage([r["slope"] for r in results], 4.0) <= 0.78
    assert 0.58 <= _coverage([r["intercept"] for r in results], -1.0) <= 0.78


def test_error_bars_of_a_correlated_series_match_the_known_answer():
    # AR(1) x_t = phi x_{t-1} + e_t: var(x) = s^2/(1 - phi^2), statistical inefficiency
    # g = (1 + phi)/(1 - phi), so the error of the mean of n samples is sqrt(g var / n).
    phi, n, reps = 0.8, 2000, 60
    rng = np.random.default_rng(11)
    samples = np.empty((n, reps))
    samples[0] = rng.normal(0, 1 / np.sqrt(1 - phi**2), reps)
    for t in range(1, n):
        samples[t] = phi * samples[t - 1] + rng.normal(0, 1, reps)
    means, errs = mean_and_error(samples)
    exact = np.sqrt((1 + phi) / (1 - phi) / (1 - phi**2) / n)
    assert np.median(errs) == pytest.approx(exact, rel=0.15)
    assert np.std(means) == pytest.approx(exact, rel=0.25)
    # Ignoring the correlation would be three times too small.
    assert np.median(samples.std(axis=0, ddof=1) / np.sqrt(n)) < exact / 2.5


def test_statistical_inefficiencies_are_pymbars_bit_for_bit():
    # The vectorised estimator of mean_and_error against pymbar's, one series at a time:
    # white, random-walk and oscillating series of every length from 2 to 60, at scales
    # from 1e-8 to 1e4, with constant columns and NaNs (g = 1 by the wrapper's rules).
    from lammps_heap.analysis.stats import statistical_inefficiencies, statistical_inefficiency

    rng = np.random.default_rng(7)
    checked = 0
    for trial in range(240):
        n, m = int(rng.integers(2, 61)), int(rng.integers(1, 30))
        x = rng.normal(size=(n, m))
        if trial % 4 == 1:
            x = x.cumsum(axis=0)
        elif trial % 4 == 2:
            x = np.sin(np.arange(n)[:, None] * rng.uniform(0.05, 1.0, m)) + 0.1 * x
        elif trial % 4 == 3:
            x[:, ::3] = 1.5
            x[0, 1::5] = np.nan
        x *= 10 ** rng.uniform(-8, 4)
        one_by_one = np.array([statistical_inefficiency(x[:, j]) for j in range(m)])
        np.testing.assert_array_equal(statistical_inefficiencies(x), one_by_one)
        checked += int(np.sum(one_by_one > 1))
    assert checked > 1000  # most series are correlated: the sum over lags is exercised


# ------------------------------------------------------------------ cannot fit
def test_flat_profile_cannot_be_fitted():
    y = np.arange(0.25, 30, 0.5)
    r = fits.fit_solid_fraction(y, np.full(len(y), 0.85), np.full(len(y), 0.01))
    assert not r.ok and "flat profile" in r.reason
    assert r.to_dict() == {
        "ok": False,
        "n_points": r.n_points,
        "window": r.window,
        "reason": r.reason,
    }


def test_too_few_points_cannot_be_fitted():
    r = fits.fit_solid_fraction(np.array([2.0, 3.0]), np.array([0.8, 0.1]))
    assert not r.ok and "too few points" in r.reason
    assert not fits.fit_line([1, 2], [1, 2]).ok


def test_no_creep_zone_is_reported():
    y = np.arange(0.25, 20, 0.5)
    v = 1.0 + 0.1 * y  # everything flows
    r = fits.fit_creep(y, v, 0.01 * v, y_surface=18.0)
    assert not r.ok and "no creep zone" in r.reason
    # Noise only: V_x never rises above three standard errors.
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 1e-4, len(y))
    r = fits.fit_creep(y, noise, np.full(len(y), 1e-4))
    assert not r.ok


def test_mu_of_i_needs_a_range_of_i():
    i = np.linspace(0.10, 0.12, 10)
    r = fits.fit_mu_of_i(i, 0.4 + 0 * i, np.full(10, 0.01))
    assert not r.ok and "factor 3" in r.reason


def test_flowing_thickness_rule():
    y = np.arange(0.25, 40, 0.5)
    v = np.where(y < 25, 1e-4, 0.3 * (y - 25) + 1e-4)
    r = fits.flowing_thickness(y, v, y_surface=32.0)
    # V_x(32) = 2.1; it falls below 0.21 at y < 25.7
    assert r.ok and r["y_c"].value == 25.25 and r["h_v"].value == pytest.approx(6.75)


def test_mu_of_i_that_decreases_is_not_constrained():
    i = np.logspace(-3, 0, 20)
    r = fits.fit_mu_of_i(i, 0.6 - 0.1 * np.log10(i), np.full(20, 0.01))
    assert not r.ok and "not constrained" in r.reason


def test_independent_replicas_combine_as_such():
    from lammps_heap.analysis.stats import combine_replica_tables as combine_replicas

    rng = np.random.default_rng(4)
    truth, se = 2.0, 0.3
    tables = [
        pd.DataFrame({"y": [0.25, 0.75], "vx": truth + rng.normal(0, se, 2), "vx_err": [se, se]})
        for _ in range(400)
    ]
    both = combine_replicas(tables)
    # the one replica rule (lammps_heap.analysis.stats): max(propagated, scatter / sqrt(n)),
    # here both about se / sqrt(400) = se / 20
    assert (both["vx_err"] >= se / 20 - 1e-12).all()
    assert both["vx_err"].tolist() == pytest.approx([se / 20, se / 20], rel=0.15)
    assert abs(both["vx"] - truth).max() < 4 * se / 20
    # column by column it is the sweep's rule for one quantity
    from lammps_heap.analysis.stats import combine_replicas as combine_values

    one = combine_values([t["vx"].iloc[0] for t in tables], [se] * len(tables))
    assert (both["vx"].iloc[0], both["vx_err"].iloc[0]) == pytest.approx((one.value, one.stderr))
    with pytest.raises(ValueError, match="share their bins"):
        combine_replicas([tables[0], tables[1].assign(y=[0.3, 0.8])])


def test_local_decay_length_of_one_exponential_is_lambda_at_every_depth():
    rng = np.random.default_rng(3)
    y, v, err, _ = _creep_case(rng, lam=2.5)
    decay = fits.local_decay_length(y, v, err, span=4.0)
    creep = (y > 3) & (y < 22)
    ell, ell_err = decay.length[creep], decay.length_err[creep]
    assert np.isfinite(ell).all()
    pulls = (ell - 2.5) / ell_err
    # Neighbouring windows share bins, so pulls are correlated; still centred on 0, O(1).
    assert abs(np.mean(pulls)) < 1.0 and np.std(pulls) < 2.0
    assert np.median(ell) == pytest.approx(2.5, rel=0.05)


def test_local_decay_length_follows_a_changing_lambda():
    # Two exponentials joined at y = 12: lambda 1.5 below, 4 above (no noise).
    y = np.arange(0.25, 24, 0.5)
    log_v = np.where(y < 12, y / 1.5, 12 / 1.5 + (y - 12) / 4.0)
    decay = fits.local_decay_length(y, np.exp(log_v - 20), None, span=3.0)
    assert decay.length[(y > 3) & (y < 10)] == pytest.approx(1.5, rel=1e-6)
    assert decay.length[(y > 14) & (y < 22)] == pytest.approx(4.0, rel=1e-6)


def test_creep_systematics_is_small_for_one_exponential_and_large_for_two():
    rng = np.random.default_rng(4)
    y, v, err, ys = _creep_case(rng, lam=2.5)
    single = fits.creep_systematics(y, v, err, fits.fit_creep(y, v, err, y_surface=ys))
    assert set(single.variants) == {"lower half", "upper half", "central two thirds"}
    assert single.systematic < 3 * single.rule.stderr + 0.1
    y = np.arange(0.25, 30, 0.5)
    v = np.exp(np.where(y < 12, y / 1.5, 12 / 1.5 + (y - 12) / 4.0) - 20)
    double = fits.creep_systematics(y, v, 0.05 * v, fits.fit_creep(y, v, 0.05 * v, (2.0, 22.0)))
    assert double.variants["lower half"].value == pytest.approx(1.5, rel=0.02)
    assert double.variants["upper half"].value == pytest.approx(4.0, rel=0.02)
    assert double.systematic > 1.0
    failed = fits.FitResult("creep", False, reason="x")
    assert fits.creep_systematics(y, v, None, failed) is None


def test_upper_creep_window_takes_the_first_decades_below_the_flow():
    # Below a flowing layer (V_x = 1 at the surface y_s = 40) the creep has lambda = 2 d
    # for its first three decades, then 8 d down to the bed: the upper rule over two
    # decades sees only the 2 d part and spans 2 ln(10) lambda of depth; the longest-run
    # rule mixes both.
    y = np.arange(0.25, 45, 0.5)
    y_c = Y_CREEP_TOP  # where V_x = 2% of the surface value
    v = two_exponential_creep(y)
    err = 0.02 * v
    window = fits.upper_creep_window(y, v, err, y_surface=40.0)
    assert window is not None
    lo, hi = window
    assert hi < y_c and hi >= y_c - 0.5
    assert lo == pytest.approx(y_c - 2 * np.log(10) * 2.0, abs=0.5)
    upper = fits.fit_creep(y, v, err, window=window)
    assert upper["lambda"].value == pytest.approx(2.0, rel=1e-6)
    longest = fits.fit_creep(y, v, err, y_surface=40.0)
    assert longest["lambda"].value > 2.5  # the deep 8 d part pulls the default rule up
    # Fewer decades, a shorter window; a profile with no creep zone gives None.
    lo1, _ = fits.upper_creep_window(y, v, err, y_surface=40.0, decades=1.0)
    assert lo1 == pytest.approx(y_c - np.log(10) * 2.0, abs=0.5)
    assert fits.upper_creep_window(y, np.ones_like(y), None, y_surface=40.0) is None


def test_creep_window_ignores_empty_bins_above_the_surface():
    # Displacement velocities have no value (NaN) in bins no grain stayed in, e.g. just
    # above the free surface: the reference velocity at y_surface comes from the bins
    # that have one, and the creep fit is made (it found no creep zone before).
    y = np.arange(0.25, 45, 0.5)
    v = np.where(y < 30, 0.02 * np.exp((y - 30) / 2.5), 0.02 + (y - 30) * 0.1)
    v = np.where(y > 37.6, np.nan, v)
    err = 0.05 * v
    fit = fits.fit_creep(y, v, err, y_surface=37.5)
    assert fit.ok, fit.reason
    assert fit["lambda"].value == pytest.approx(2.5, rel=1e-6)
    window = fits.upper_creep_window(y, v, err, y_surface=37.5)
    assert window is not None and window[1] < 30


# --------------------------------------------------- near-static bins and the error rule
N_HARD = 100  # seeds of the cases below (each fit solves for its extra scatter)


def _static_bed_tanh(rng, noise=0.02):
    """A tanh profile whose bins scatter by ``noise`` (the layering of a monolayer) while
    the stated errors are 1e-7 in a near-static bed (y < 20 d) and 0.005 above, with
    empty bins (phi = 0, error 0) above the free surface: the case of the committed
    66-degree point, whose weighted fit the bed bins pinned."""
    y = np.arange(0.25, 60, 0.5)
    phi = fits.tanh_profile(y, 0.875, 40.0, 5.0) + rng.normal(0, noise, len(y))
    err = np.where(y < 20, 1e-7, 0.005)
    empty = y > 52
    phi[empty], err[empty] = 0.0, 0.0
    return y, np.clip(phi, 0, None), err


@pytest.mark.slow
def test_tanh_is_not_pinned_by_near_static_bins_and_its_errors_are_honest():
    results = [fits.fit_solid_fraction(*_static_bed_tanh(np.random.default_rng(s)))
               for s in range(N_HARD)]  # fmt: skip
    assert all(r.ok for r in results)
    for name, truth in (("phi0", 0.875), ("y0", 40.0), ("l_nu", 5.0)):
        cov = _coverage([r[name] for r in results], truth)
        assert 0.55 <= cov <= 0.85, (name, cov)
    r = results[0]
    assert r.window[1] <= 52  # the empty bins above the surface are left out
    assert r.chi2_reduced > fits.CHI2_FAR and "scatter" in r.misfit
    assert 0.015 < np.median([r.scatter for r in results]) < 0.025  # the noise put in


def test_creep_is_not_pinned_by_tiny_errors_and_its_errors_are_honest():
    results = []
    for s in range(N_HARD):
        rng = np.random.default_rng(s)
        y = np.arange(2.0, 30.0, 0.5)
        v = 1e-6 * np.exp(y / 3.0) * np.exp(rng.normal(0, 0.2, len(y)))
        err = np.where(np.arange(len(y)) % 7 == 0, 1e-7 * v, 0.02 * v)  # 2 % stated, 20 % real
        results.append(fits.fit_creep(y, v, err, window=(2.0, 29.5)))
    cov = _coverage([r["lambda"] for r in results], 3.0)
    assert 0.55 <= cov <= 0.85, cov
    assert all(r.chi2_reduced > fits.CHI2_FAR for r in results)
    assert 0.15 < np.median([r.scatter for r in results]) < 0.25


def test_honest_errors_are_left_as_they_are():
    y, phi, err = _tanh_case(np.random.default_rng(1), noise=0.01)
    r = fits.fit_solid_fraction(y, phi, err * 3)  # errors 3x the scatter: chi2 ~ 1/9
    assert r.scatter == 0.0 and r.chi2_reduced < 1 / fits.CHI2_FAR
    assert "larger than the scatter" in r.misfit


@pytest.mark.slow
def test_mu_of_i_with_errors_in_both_variables():
    mu_s, mu_2, i0 = 0.3, 0.55, 0.1
    both, mu_only = [], []
    for s in range(N_HARD):
        rng = np.random.default_rng(s)
        i_true = np.logspace(-2.5, 0, 25)
        i_err = 0.15 * i_true
        mu_err = np.full(len(i_true), 0.004)
        i = i_true + rng.normal(0, i_err)
        mu = fits.mu_of_i(i_true, mu_s, mu_2, i0) + rng.normal(0, mu_err)
        both.append(fits.fit_mu_of_i(i, mu, mu_err, i_err))
        mu_only.append(fits.fit_mu_of_i(i, mu, mu_err))
    assert all(r.ok for r in both)
    for name, truth in (("mu_s", mu_s), ("mu_2", mu_2), ("I0", i0)):
        cov = _coverage([r[name] for r in both], truth)
        assert 0.55 <= cov <= 0.85, (name, cov)
    # the errors of I alone explain the scatter: chi2/dof near 1 with both, not without
    assert 0.7 < np.median([r.chi2_reduced for r in both]) < 1.3
    assert np.median([r.chi2_reduced for r in mu_only]) > 2


def test_the_committed_66_degree_profile_as_a_csv_gives_the_unpinned_h(tmp_path, capsys):
    import json

    from lammps_heap import cli

    from .conftest import ROOT

    point = ROOT / "validation/store/ladder-mu_w0.3/points/bc9bdc99a51b"
    from lammps_heap.analysis.results import RENAMED_COLUMNS

    table = pd.read_csv(point / "profiles.csv").rename(columns=RENAMED_COLUMNS)
    csv = tmp_path / "profile.csv"
    out = table[["y", "phi_projected", "phi_projected_err", "vx", "vx_err"]]
    out.rename(columns={"phi_projected": "phi", "phi_projected_err": "phi_err"}).to_csv(
        csv, index=False
    )
    assert (table["vx_err"] == 0).any()  # the frozen bed: zero velocity, zero error
    assert cli.main(["analyze", str(csv), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert abs(doc["h"]["value"] - 19.6) < 1.0  # an unweighted fit gives 19.6 d
    assert doc["fits"]["solid_fraction"]["chi2_reduced"] > 1e6  # and says so
    assert 0.01 < doc["fits"]["solid_fraction"]["scatter"] < 0.03
