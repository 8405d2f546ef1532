"""How long a transient the steady-state detector needs, replayed on the committed points.

    python validation/transient.py > validation/results/study/transient.csv

Every committed validation point was called steady at exactly the detector's minimum
(protocol.transient_steps = 1.5e6 steps after the tilt). For each finished point with its
monitor.csv (the monitored series every thermo_every steps), replay the engine's detection
(lammps_heap.engine.steady.detect_steady, looked at each time the series has grown by 5 %,
as HeapRun does) with a shorter minimum, and say when it would have called the flow
steady and where its window would have started, in steps after the tilt.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from lammps_heap import rundir
from lammps_heap.config import load_config
from lammps_heap.engine.steady import MONITORED, detect_steady

MINIMA = (250_000, 500_000, 1_000_000, 1_500_000)
STORE = Path(__file__).parent / "store"


def replay(point: Path, minimum: int) -> tuple[str, int | None, int | None]:
    """(status, decision step, window start), both in steps after the tilt."""
    config = load_config(point / rundir.CONFIG)
    summary = rundir.read_json(point / rundir.SUMMARY) or {}
    tilt = summary["steps"]["tilt"]
    rows, _ = rundir.read_monitor(point / rundir.MONITOR)
    rows = [r for r in rows if r["step"] > tilt]
    steps = np.array([r["step"] for r in rows])
    series = {k: np.array([r[k] for r in rows]) for k in MONITORED}
    mass = _mobile_mass(point, config)
    pr, st = config.protocol, config.steady
    last = None
    for i, step in enumerate(steps):
        if step < tilt + minimum or step % pr.block_steps:
            continue
        if last is not None and step - last < 0.05 * (step - tilt):
            continue
        last = step
        verdict = detect_steady(
            steps[: i + 1], {k: v[: i + 1] for k, v in series.items()}, mobile_mass=mass,
            min_start_step=tilt + minimum, min_effective_samples=st.min_effective_samples,
            arrested_speed=st.arrested_speed, arrested_drift=st.arrested_drift,
            length=config.geometry.length,
        )  # fmt: skip
        if verdict.status != "not_yet":
            start = pr.block_steps * math.ceil((verdict.start_step or step) / pr.block_steps)
            return verdict.status, int(step - tilt), int(start - tilt)
    return "not_yet", None, None


def _mobile_mass(point: Path, config) -> float:
    """The mobile grains' mass, m: one per grain under equal_mass, else the mean D^3 of
    diameters uniform in [d_min, d_max] per grain (it only sets the rms speed of the
    arrest rule, far from these flows)."""
    summary = rundir.read_json(point / rundir.SUMMARY) or {}
    mobile = (summary.get("bed") or {}).get("mobile") or config.grains.count
    if config.material.mass_model == "equal_mass":
        return float(mobile)
    lo, hi = config.grains.d_min, config.grains.d_max
    return float(mobile) * (hi**4 - lo**4) / (4 * (hi - lo))


def main() -> int:
    print("store,point,theta,mu_g,mu_w,count,seed,minimum,status,decided_after_tilt,"
          "window_start_after_tilt,committed_start_after_tilt")  # fmt: skip
    for point in sorted(STORE.glob("*/points/*")):
        summary = rundir.read_json(point / rundir.SUMMARY) or {}
        if summary.get("status") != "done" or not (point / rundir.MONITOR).exists():
            continue
        config = load_config(point / rundir.CONFIG)
        if config.steady.mode != "detect":
            continue
        steps = summary["steps"]
        committed = steps["averaging_window"][0] - steps["tilt"]
        m, p = config.material, config.protocol
        for minimum in MINIMA:
            status, decided, start = replay(point, minimum)
            print(f"{point.parent.parent.name},{point.name},{p.theta:g},{m.mu_g:g},{m.mu_w:g},"
                  f"{config.grains.count},{p.seed},{minimum},{status},{decided or ''},"
                  f"{start or ''},{committed}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
