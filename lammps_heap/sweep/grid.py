"""A sweep's grid: the points of a sweep file, each a validated configuration with a hash.

A sweep file (TOML) holds a ``[base]`` run configuration (the schema of ``run``), an
``[axes]`` table of dotted setting names -> lists of values (plus ``replicas = N``: N
seeds, seed = base seed + replica index) and optionally a ``[[points]]`` list of tables
of overrides. The points are the product of the ``[[points]]`` list (one empty point
when there is none), the ``[axes]`` grid and the replicas; each is the base with the
point's values applied as overrides (lammps_heap.config.overrides, as ``--set`` is).
Every point's configuration is built and validated before anything runs. An optional
``[analysis]`` table says which profiles the results take their fits from
(:class:`SweepAnalysis`); it is not part of any point's configuration or hash. Nor is
``share_settle = false`` (top level; default true), which settles every point's own pile
instead of once per pile (lammps_heap.sweep.store, "piles").

A point's hash is the first 12 hex digits of sha256 of the sorted JSON of its resolved
configuration (``SimulationConfig.to_dict()``; after signac): it names the point's run
directory in the store (lammps_heap.sweep.store).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lammps_heap.analysis.measure import SOLID_FRACTIONS
from lammps_heap.config import (
    Overrides,
    SimulationConfig,
    apply_overrides,
    config_from_dict,
    flatten,
    known_settings,
    override_pairs,
    read_toml,
)
from lammps_heap.config.overrides import alternatives
from lammps_heap.errors import ConfigError, did_you_mean

REPLICAS = "replicas"
SWEEP_TABLES = ("base", "axes", "points", "analysis")
SHARE_SETTLE = "share_settle"  # a top-level key: points of one pile settle it once
PROFILE_KINDS = ("binned", "coarse_grained")
LAMBDA_READINGS = ("lambda_below_h", "lambda_top", "lambda")  # of analysis.results.READINGS
ANALYSIS_SETTINGS = ("profiles", "kernel", "width", "reading", "solid_fraction")
THETA, SEED = "protocol.theta", "protocol.seed"


@dataclass(frozen=True)
class SweepPoint:
    """One parameter point: its axis values (dotted name -> value, in file order), its
    replica index, its validated configuration and its hashes.

    ``key`` = sha256(sorted JSON of config.to_dict())[:12] names its run directory;
    ``group`` is the same hash without the seed: the replicas of a point share it.
    """

    index: int
    values: tuple[tuple[str, Any], ...]
    replica: int
    config: SimulationConfig
    key: str
    group: str

    @property
    def values_dict(self) -> dict[str, Any]:
        return dict(self.values)

    @property
    def label(self) -> str:
        parts = [f"{k}={v}" for k, v in self.values]
        return " ".join([*parts, f"replica={self.replica}"])


@dataclass(frozen=True)
class SweepAnalysis:
    """Which fits a sweep's results take (the sweep file's ``[analysis]`` table).

    profiles: ``binned`` (the default) or ``coarse_grained`` (kernel coarse-grained
        profiles, lammps_heap.analysis.coarse_grain: the points must run with
        ``output.contacts = true``); results.csv says which in its ``profiles`` column.
    kernel, width: the coarse-graining kernel and its width w, d.
    reading: the lambda reading relations.csv's lambda_vs_h and the figures take:
        ``lambda_below_h`` (the default: the paper's, from y0 - h down a factor 100 in
        V_x), ``lambda_top`` (the top two decades below 2 % of the surface V_x) or
        ``lambda`` (the longest run below it); results.csv carries every reading.
    solid_fraction: the 2D solid fraction of the tanh fit (h, phi0): ``midplane`` (the
        default), ``projected`` or ``covered`` (lammps_heap.analysis.profiles).
    """

    profiles: str = "binned"
    kernel: str = "gaussian"
    width: float = 0.5
    reading: str = "lambda_below_h"
    solid_fraction: str = "midplane"

    def __post_init__(self) -> None:
        if self.profiles not in PROFILE_KINDS:
            raise ConfigError("analysis.profiles", self.profiles,
                              f"must be one of {', '.join(PROFILE_KINDS)}")  # fmt: skip
        if self.kernel not in ("gaussian", "lucy"):
            raise ConfigError("analysis.kernel", self.kernel, "must be gaussian or lucy")
        if (
            isinstance(self.width, bool)
            or not isinstance(self.width, int | float)
            or not (self.width > 0)
        ):
            raise ConfigError("analysis.width", self.width, "must be a number > 0 (d)")
        if self.reading not in LAMBDA_READINGS:
            raise ConfigError("analysis.reading", self.reading,
                              f"must be one of {', '.join(LAMBDA_READINGS)}")  # fmt: skip
        if self.solid_fraction not in SOLID_FRACTIONS:
            raise ConfigError("analysis.solid_fraction", self.solid_fraction,
                              f"must be one of {', '.join(SOLID_FRACTIONS)}")  # fmt: skip


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the names that vary (in order), every point, and which fits its
    results take (:class:`SweepAnalysis`)."""

    source: str
    axes: tuple[str, ...]
    replicas: int
    points: tuple[SweepPoint, ...]
    analysis: SweepAnalysis = SweepAnalysis()
    share_settle: bool = True


def config_hash(config_dict: dict[str, Any]) -> str:
    """First 12 hex digits of sha256 of the sorted JSON of a configuration dict."""
    text = json.dumps(config_dict, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _group_hash(config: SimulationConfig) -> str:
    data = config.to_dict()
    data["protocol"].pop("seed")
    return config_hash(data)


def _check_setting(name: str, where: str, value: Any) -> None:
    known = known_settings()
    if name not in known:
        raise ConfigError(f"{where}.{name}", value, "unknown setting" + did_you_mean(name, known))


def load_sweep(path: str | Path, overrides: Overrides = ()) -> Sweep:
    """Read and validate a sweep file; ``overrides`` (``--set`` texts or a mapping of
    dotted names, as for :func:`~lammps_heap.config.load_config`) apply to the base.
    Raises ConfigError naming the table, the point or the setting at fault."""
    return sweep_from_dict(read_toml(path, "{path|SWEEP}"), overrides, source=str(path))


def sweep_from_dict(
    data: dict[str, Any], overrides: Overrides = (), source: str = "sweep"
) -> Sweep:
    """Expand and validate a sweep given as a TOML-shaped dict (see the module doc)."""
    for name in data:
        if name not in (*SWEEP_TABLES, SHARE_SETTLE):
            rule = ("unknown table; a sweep file has [base], [axes], [[points]] and [analysis] "
                    "(and share_settle = true|false)")  # fmt: skip
            raise ConfigError(name, "...", rule + did_you_mean(name, (*SWEEP_TABLES, SHARE_SETTLE)))
    share_settle = data.get(SHARE_SETTLE, True)
    if not isinstance(share_settle, bool):
        raise ConfigError(SHARE_SETTLE, share_settle, "must be true or false")
    analysis_table = data.get("analysis", {})
    if not isinstance(analysis_table, dict):
        raise ConfigError("analysis", analysis_table,
                          f"must be a table ({', '.join(ANALYSIS_SETTINGS)})")  # fmt: skip
    unknown = set(analysis_table) - set(ANALYSIS_SETTINGS)
    if unknown:
        name = sorted(unknown)[0]
        raise ConfigError(f"analysis.{name}", "...",
                          f"unknown setting; [analysis] has {', '.join(ANALYSIS_SETTINGS)}"
                          + did_you_mean(name, ANALYSIS_SETTINGS))  # fmt: skip
    analysis = SweepAnalysis(**analysis_table)
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("base", base, "must be a table holding a run configuration")
    base = copy.deepcopy(base)
    # the target precision watches the lambda the sweep's results read, unless told
    steady = base.setdefault("steady", {})
    if isinstance(steady, dict):
        steady.setdefault("target_reading", analysis.reading)

    axes_table = data.get("axes", {})
    if not isinstance(axes_table, dict):
        raise ConfigError("axes", axes_table, "must be a table of setting = [values]")
    axes_table = dict(axes_table)
    replicas = axes_table.pop(REPLICAS, 1)
    if isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 1:
        raise ConfigError("axes.replicas", replicas, "must be an integer >= 1 (seeds per point)")
    axes = flatten(axes_table)
    for name, values in axes.items():
        _check_setting(name, "axes", values)
        if not isinstance(values, list) or not values:
            raise ConfigError(f"axes.{name}", values, "must be a non-empty list of values")

    explicit = data.get("points", [{}])
    if not isinstance(explicit, list) or not all(isinstance(p, dict) for p in explicit):
        raise ConfigError("points", explicit, "must be a list of tables ([[points]])")
    explicit = [flatten(p) for p in explicit] or [{}]
    for n, point in enumerate(explicit, 1):
        for name, value in point.items():
            _check_setting(name, f"points[{n}]", value)
            if isinstance(value, list | dict):
                raise ConfigError(f"points[{n}].{name}", value, "must be a single value")
            if name in axes:
                raise ConfigError(
                    f"points[{n}].{name}", value, "is also an axis: set it in one place only"
                )
    if not axes and replicas == 1 and not any(explicit):
        raise ConfigError(
            "SWEEP", source, "has no [axes] and no [[points]]: nothing to sweep (one point "
            "is `lammps-heap run CONFIG`); add [axes] or [[points]]",
        )  # fmt: skip
    varied = {name for point in explicit for name in point} | set(axes)
    for name, value in override_pairs(overrides):
        if alternatives(name) & varied:
            raise ConfigError(
                "{overrides|--set}", f"{name}={value}", f"{name} varies in the sweep (an axis "
                "or a [[points]] key), so {an override|--set} would be overridden at every "
                "point: change it in the sweep file",
            )  # fmt: skip
        base = apply_overrides(base, [(name, value)], where="base.")

    names: list[str] = []
    for point in explicit:
        names += [k for k in point if k not in names]
    names += list(axes)
    combos = [
        [*point.items(), *zip(axes, grid, strict=True)]
        for point in explicit
        for grid in itertools.product(*axes.values())
    ]
    total = len(combos) * replicas
    points: list[SweepPoint] = []
    seen: dict[str, SweepPoint] = {}
    for values, replica in itertools.product(combos, range(replicas)):
        index = len(points)
        label = " ".join([*(f"{k}={v}" for k, v in values), f"replica={replica}"])
        try:
            merged = apply_overrides(base, values, where="base.")
            config = config_from_dict(merged)
            if replica:
                merged = apply_overrides(merged, [(SEED, config.protocol.seed + replica)])
                config = config_from_dict(merged)
        except ConfigError as exc:
            raise ConfigError(
                exc.key, exc.value, f"{exc.rule} [sweep point {index + 1} of {total}: {label}]"
            ) from None
        key = config_hash(config.to_dict())
        point = SweepPoint(index, tuple(values), replica, config, key, _group_hash(config))
        if key in seen:
            raise ConfigError(
                "points", label,
                f"is the same configuration as sweep point {seen[key].index + 1} "
                f"({seen[key].label}): every point must differ",
            )  # fmt: skip
        seen[key] = point
        points.append(point)
    return Sweep(
        source=source, axes=tuple(names), replicas=replicas, points=tuple(points),
        analysis=analysis, share_settle=share_settle,
    )  # fmt: skip
