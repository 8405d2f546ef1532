"""Is a flow steady yet? Equilibration detection on the monitored time series.

After the tilt the engine samples, every ``thermo_every`` steps, the kinetic energy of the
mobile grains, the flow rate and the mean velocity of the lowest third of the pile (the
creep zone, the slowest part to settle: shared/notes/physics.md). Each series is handed to
``pymbar.timeseries.detect_equilibration`` (Chodera 2016, J. Chem. Theory Comput. 12,
1799), which picks the start t0 that maximises the number of effectively uncorrelated
samples N_eff = (T - t0)/g after it. The flow is steady when every series has at least
``min_effective_samples`` of them and no drift after t0 (the means of the two halves agree
within ``MAX_DRIFT_Z`` standard errors; a short decaying series can look stationary to
detect_equilibration alone); the averaging window starts at the latest t0.

These series settle long before the creep's decay length does (the ageing run,
validation/REPORT.md "Time: does lambda still drift?"): with ``steady.creep_watch_steps`` on,
the flow is steady only once the lambda reading has also stopped moving, two successive
windows of the creep agreeing within their errors (:func:`creep_settled`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from lammps_heap.analysis.stats import pymbar_timeseries

MONITORED = ("ke_mobile", "flow_rate", "vx_creep")
MAX_DRIFT_Z = 3.0


@dataclass(frozen=True)
class SeriesEquilibration:
    """detect_equilibration of one series: start index t0, statistical inefficiency g,
    number of effectively uncorrelated samples after t0, and the drift z: the difference
    of the means of the two halves after t0 in units of its standard error (each half's
    error from its variance and g)."""

    name: str
    t0: int
    g: float
    n_effective: float
    drift_z: float = 0.0


def drift_z(values: np.ndarray, g: float) -> float:
    """(mean of 2nd half - mean of 1st half) / standard error of that difference."""
    half = len(values) // 2
    if half < 2:
        return 0.0
    a, b = values[:half], values[half:]
    se2 = g * (a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    diff = b.mean() - a.mean()
    if se2 <= 0:
        return 0.0 if diff == 0 else math.inf
    return float(diff / math.sqrt(se2))


def equilibration(name: str, values: np.ndarray) -> SeriesEquilibration:
    """t0, g and N_eff of one series (a constant series is stationary from the start)."""
    values = np.asarray(values, dtype=float)
    if len(values) < 3 or np.ptp(values) <= 1e-14 * max(1.0, float(np.abs(values).max())):
        return SeriesEquilibration(name, 0, 1.0, float(len(values)))
    # nskip: try every nskip-th start only; keeps a check well under a second for the
    # few thousand samples of a long run.
    nskip = max(1, len(values) // 200)
    t0, g, neff = pymbar_timeseries().detect_equilibration(values, nskip=nskip)
    return SeriesEquilibration(
        name, int(t0), float(g), float(neff), drift_z(values[int(t0) :], float(g))
    )


@dataclass(frozen=True)
class CreepCheck:
    """:func:`creep_settled` on the lambda reading over the two latest windows of
    ``steady.creep_watch_steps`` steps after the tilt: their values and stated errors (d), the
    z of their difference and the verdict."""

    windows: tuple[tuple[int, int], tuple[int, int]]
    values: tuple[float, float]
    stderrs: tuple[float, float]
    z: float
    settled: bool

    def to_dict(self) -> dict:
        return {
            "windows": [list(w) for w in self.windows],
            "values": list(self.values),
            "stderrs": list(self.stderrs),
            "z": self.z,
            "settled": self.settled,
        }

    def describe(self, reading: str) -> str:
        (a, b), (ea, eb) = self.values, self.stderrs
        verdict = "settled" if self.settled else "still moving"
        return (
            f"{reading} {a:.3g} +- {ea:.2g} then {b:.3g} +- {eb:.2g} d over steps "
            f"{self.windows[0][0]}-{self.windows[1][1]}: z = {self.z:+.2f}, {verdict}"
        )


@dataclass(frozen=True)
class SteadyDetection:
    """What :func:`detect_steady` found in a flow's time series: the verdict and each
    series' equilibration (written as steady.json and summary.json's ``steady``).

    status: ``steady``, ``arrested`` (the grains have stopped) or ``not_yet``.
    start_step: first step of the stationary part (the latest t0 over the series, and not
        before ``min_start_step``); None when not steady.
    rms_speed: sqrt(2 KE / M) over the stationary part, in sqrt(gd).
    """

    status: str
    start_step: int | None
    rms_speed: float
    reason: str
    series: tuple[SeriesEquilibration, ...] = field(default_factory=tuple)
    creep: CreepCheck | None = None  # with steady.creep_watch_steps on

    def to_dict(self) -> dict:
        out: dict[str, object] = {
            "status": self.status,
            "start_step": self.start_step,
            "rms_speed": self.rms_speed,
            "reason": self.reason,
            "series": [s.__dict__ for s in self.series],
        }
        if self.creep is not None:
            out["creep"] = self.creep.to_dict()
        return out


def detect_steady(
    steps: np.ndarray,
    series: Mapping[str, np.ndarray],
    *,
    mobile_mass: float,
    min_start_step: int,
    min_effective_samples: float,
    arrested_speed: float,
    arrested_drift: float | None = None,
    length: float | None = None,
) -> SteadyDetection:
    """Decide whether the monitored series (sampled at ``steps``) are stationary.

    Each series gets its own t0; the flow is steady when each has N_eff >=
    ``min_effective_samples`` after its t0; the stationary part starts at the latest t0
    (and not before ``min_start_step``). A pile whose rms speed sqrt(2 KE / M_mobile)
    stayed below ``arrested_speed`` (in sqrt(gd)) over the last ``min_effective_samples``
    samples is ``arrested``, stationary or not. So is a pile whose mean drift along the
    flow, U = <flow_rate> L / M_mobile over those samples (``length`` = L), stays below
    ``arrested_drift``: grains that rock in place (an undamped tangential spring, a
    surface grain in a shallow trap) keep an rms speed but carry no flow.
    """
    steps = np.asarray(steps)
    ke = np.asarray(series["ke_mobile"], dtype=float)
    if len(steps) < 3:
        return SteadyDetection("not_yet", None, math.nan, "too few samples")
    # Arrested: the last min_effective_samples samples are all below arrested_speed. A
    # stopped pile's kinetic energy keeps decaying, so it never looks stationary.
    last = max(3, math.ceil(min_effective_samples))
    recent = np.sqrt(2 * np.clip(ke[-last:], 0, None) / mobile_mass)
    if len(ke) >= last and recent.max() < arrested_speed:
        reason = (
            f"arrested: rms speed below {arrested_speed:g} sqrt(gd) in the last {last} "
            f"samples (at most {recent.max():.3g})"
        )
        return SteadyDetection("arrested", int(steps[-last]), float(recent[-1]), reason)
    if arrested_drift is not None and length is not None and len(ke) >= last:
        flow = np.asarray(series["flow_rate"], dtype=float)[-last:]
        drift = float(abs(flow.mean()) * length / mobile_mass)
        if drift < arrested_drift:
            reason = (
                f"arrested: mean drift along the flow {drift:.3g} sqrt(gd) < {arrested_drift:g} "
                f"in the last {last} samples (rms speed {recent[-1]:.3g}: grains rock, nothing "
                "flows)"
            )
            return SteadyDetection("arrested", int(steps[-last]), float(recent[-1]), reason)
    results = tuple(equilibration(name, series[name]) for name in MONITORED)
    weak = [r for r in results if r.n_effective < min_effective_samples]
    drifting = [r for r in results if abs(r.drift_z) > MAX_DRIFT_Z]
    start_index = max(r.t0 for r in results)
    start_step = max(int(steps[start_index]), min_start_step)
    tail = steps >= start_step
    rms = float(np.sqrt(2 * max(ke[tail].mean(), 0.0) / mobile_mass)) if tail.any() else math.nan
    if weak:
        names = ", ".join(f"{r.name} (N_eff = {r.n_effective:.1f})" for r in weak)
        reason = f"not stationary yet: {names} < {min_effective_samples:g}"
        return SteadyDetection("not_yet", None, rms, reason, results)
    if drifting:
        names = ", ".join(f"{r.name} (drift {r.drift_z:+.1f} sigma)" for r in drifting)
        return SteadyDetection("not_yet", None, rms, f"still drifting: {names}", results)
    if tail.sum() < min_effective_samples:
        reason = f"only {int(tail.sum())} samples after step {start_step}"
        return SteadyDetection("not_yet", None, rms, reason, results)
    reason = (
        f"stationary from step {start_step}: "
        + ", ".join(f"{r.name} N_eff = {r.n_effective:.0f}" for r in results)
        + f"; rms speed {rms:.3g} sqrt(gd)"
    )
    return SteadyDetection("steady", start_step, rms, reason, results)


def creep_settled(
    windows: tuple[tuple[int, int], tuple[int, int]],
    earlier: tuple[float, float] | None,
    later: tuple[float, float] | None,
    max_z: float,
) -> CreepCheck:
    """Has the creep stopped ageing? z = (lambda_2 - lambda_1) / sqrt(e_1^2 + e_2^2) of
    the lambda reading over two successive windows, each (value, stated error); settled
    when abs(z) <= ``max_z``. A window whose fit failed (None) is not settled."""
    if earlier is None or later is None:
        nan = (math.nan, math.nan)
        return CreepCheck(windows, nan, nan, math.nan, False)
    (a, ea), (b, eb) = earlier, later
    spread = math.hypot(ea, eb)
    z = (b - a) / spread if spread > 0 else (0.0 if a == b else math.inf)
    settled = math.isfinite(z) and abs(z) <= max_z
    return CreepCheck(windows, (a, b), (ea, eb), z, settled)
