"""Statistics shared by the analysis, the engine and the sweep: the statistical
inefficiency of a time series, means of correlated samples with their errors, and the one
rule that combines independent replicas.

- :func:`statistical_inefficiency` and :func:`mean_and_error`: block series of a run
  (pymbar.timeseries; Chodera 2016, J. Chem. Theory Comput. 12, 1799);
- :func:`jackknife_error`: the error of a whole measurement (a fit of profiles) from its
  values with one group of time blocks left out at a time;
- :func:`combine_replicas`: replicas of one point (same parameters, other seeds), a value
  with its standard error each: the mean, with standard error
  max(sqrt(sum se_i^2)/n, s/sqrt(n)), the propagated error or the scatter between
  replicas when that is larger. The sweep's tables and replica profiles
  (:func:`combine_replica_tables`) both use it.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from lammps_heap.errors import AnalysisError


def pymbar_timeseries() -> Any:
    """pymbar's ``timeseries`` module, imported quietly (pymbar logs a JAX notice on
    import; keep it off the user's terminal)."""
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        from pymbar import timeseries
    return timeseries


def statistical_inefficiency(series: np.ndarray) -> float:
    """g >= 1 of a time series (pymbar.timeseries.statistical_inefficiency); 1 when the
    series is constant or too short to say."""
    series = np.asarray(series, dtype=float)
    if len(series) < 4 or np.ptp(series) == 0 or not np.all(np.isfinite(series)):
        return 1.0
    try:
        return max(1.0, float(pymbar_timeseries().statistical_inefficiency(series)))
    except Exception:  # pymbar refuses degenerate series: treat them as uncorrelated
        return 1.0


MINTIME = 3  # pymbar's: C(t) <= 0 ends the sum only after t = 3


def statistical_inefficiencies(samples: np.ndarray) -> np.ndarray:
    """g of every column of ``samples`` (n_samples x n_series) at once, the same number
    as :func:`statistical_inefficiency` of each column, bit for bit: pymbar's estimator
    g = 1 + 2 sum_t C(t) (1 - t/N), summed while C(t) > 0 or t <= 3 (Chodera 2016), with
    its own arithmetic, each column laid out contiguously so that numpy sums it as it
    sums pymbar's one series (tests/test_fits.py holds it to pymbar). A profile has one
    series per bin and quantity, tens of thousands in an analysis of the paper's pile."""
    data = np.ascontiguousarray(np.asarray(samples, dtype=float).T)  # one series a row
    n_series, n = data.shape
    g = np.ones(n_series)
    if n < 4:
        return g
    good = np.all(np.isfinite(data), axis=1) & (np.ptp(data, axis=1) > 0)
    rows = data[good]
    delta = rows - rows.mean(axis=1)[:, None]
    sigma2 = (delta * delta).mean(axis=1)
    live = sigma2 != 0
    acc = np.ones(len(rows))
    for t in range(1, n - 1):
        if not live.any():
            break
        # pymbar sums A[:-t] B[t:] + B[:-t] A[t:]: twice the one product here, exactly
        c = 2.0 * np.sum(delta[:, : n - t] * delta[:, t:], axis=1) / (2.0 * float(n - t) * sigma2)
        live &= ~((c <= 0.0) & (t > MINTIME))
        acc = np.where(live, acc + 2.0 * c * (1.0 - float(t) / float(n)), acc)
    g[good] = np.maximum(1.0, acc)
    return g


def mean_and_error(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column means of ``samples`` (n_blocks x n_bins) and their standard errors
    sqrt(g s^2 / n), g the statistical inefficiency of each column's block series."""
    samples = np.asarray(samples, dtype=float)
    n = samples.shape[0]
    mean = samples.mean(axis=0)
    if n < 2:
        return mean, np.full_like(mean, np.nan)
    var = samples.var(axis=0, ddof=1)
    return mean, np.sqrt(statistical_inefficiencies(samples) * var / n)


def jackknife_error(estimates: Sequence[float]) -> float:
    """The delete-one-group jackknife standard error of an estimator from its values
    theta_k on the data with group k left out (k = 1..K):
    se = sqrt((K - 1)/K sum_k (theta_k - mean theta)^2) (Efron & Stein 1981; groups of
    consecutive time blocks, so that correlations shorter than a group are kept whole).
    NaN with fewer than 2 values or when any is NaN (an estimator that failed on part of
    the data has no jackknife error)."""
    theta = np.asarray(estimates, dtype=float)
    k = len(theta)
    if k < 2 or not np.all(np.isfinite(theta)):
        return math.nan
    return float(math.sqrt((k - 1) / k * np.sum((theta - theta.mean()) ** 2)))


@dataclass(frozen=True)
class ReplicaMean:
    """The mean of a quantity over replicas, its standard error and how many entered."""

    value: float
    stderr: float
    n: int


def _combine(x: np.ndarray, se: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rule, column-wise on (n_replicas, ...) arrays: replicas without a value are
    left out; an unknown se_i leaves the scatter alone; n = 1 keeps its own error."""
    keep = np.isfinite(x)
    n = keep.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(keep, x, 0.0).sum(axis=0) / n
        known = np.all(np.isfinite(se) | ~keep, axis=0)
        propagated = np.sqrt((np.where(keep, se, 0.0) ** 2).sum(axis=0)) / n
        propagated = np.where(known, propagated, np.nan)
        dev = np.where(keep, x - mean, 0.0)
        spread = np.where(n > 1, np.sqrt((dev**2).sum(axis=0) / np.maximum(n - 1, 1)), np.nan)
        spread = spread / np.sqrt(n)
        stderr = np.fmax(propagated, spread)
    mean = np.where(n > 0, mean, np.nan)
    stderr = np.where(n > 0, stderr, np.nan)
    return mean, stderr, n


def combine_replicas(values: Sequence[float], stderrs: Sequence[float]) -> ReplicaMean:
    """Mean over replicas x_bar = sum(x_i)/n, with standard error
    max(sqrt(sum(se_i^2))/n, s/sqrt(n)), s the sample standard deviation of the x_i: the
    propagated error, or the scatter between replicas when that is larger. Replicas
    without a value are left out; an unknown se_i leaves the scatter alone; n = 1 keeps
    its own error."""
    x = np.asarray(values, dtype=float)
    se = np.asarray(stderrs, dtype=float)
    mean, stderr, n = _combine(x, se)
    if int(n) == 0:
        return ReplicaMean(math.nan, math.nan, 0)
    return ReplicaMean(float(mean), float(stderr), int(n))


def combine_replica_tables(tables: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """Profile tables of independent replicas of one point on the same bins, combined
    column by column with the rule of :func:`combine_replicas` (each ``NAME`` with its
    ``NAME_err``). Columns without an ``_err`` partner (``y``) must agree and are kept."""
    if not tables:
        raise AnalysisError("no replicas to combine")
    first = tables[0]
    for other in tables[1:]:
        if len(other) != len(first) or not np.allclose(other["y"], first["y"]):
            raise AnalysisError("replicas must share their bins (same y column)")
    out = first.copy()
    for name in first.columns:
        err = f"{name}_err"
        if name.endswith("_err") or err not in first.columns:
            continue
        mean, stderr, _ = _combine(
            np.array([t[name].to_numpy(float) for t in tables]),
            np.array([t[err].to_numpy(float) for t in tables]),
        )
        out[name], out[err] = mean, stderr
    return out
