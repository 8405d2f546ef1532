"""A sweep's results: every finished point analysed, gathered into tables, and the
straight lines across angles (Camenen & Richard).

- results.csv: one row per point, each quantity with its standard error and a ``reason``
  where it has none; the same table as results.parquet where pyarrow is installed (an
  extra: ``pip install 'lammps-heap[parquet]'``; a copy, read by nothing here);
- results_combined.csv: the replicas of each point combined
  (lammps_heap.analysis.stats.combine_replicas);
- relations.csv: l_nu vs tan theta and lambda vs h per friction pair
  (lammps_heap.analysis.fits.fit_line).

:class:`SweepResults` holds the three tables of a sweep directory as DataFrames and gives
each point's :class:`~lammps_heap.analysis.Analysis`; the figures take it.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lammps_heap import rundir
from lammps_heap.analysis import Analysis, Kernel, analyze_run_dir, fits
from lammps_heap.analysis.results import QUANTITIES as QUANTITY_FITS
from lammps_heap.analysis.results import SCHEMA, FitAccess
from lammps_heap.analysis.stats import combine_replicas
from lammps_heap.errors import ConfigError, LammpsHeapError, StoreError, spell
from lammps_heap.sweep.grid import SEED, THETA, Sweep, SweepAnalysis, SweepPoint
from lammps_heap.sweep.store import (
    FINISHED_OK,
    POINTS_DIR,
    adopt_older_points,
    point_dir,
    read_index,
    stored,
)

logger = logging.getLogger(__name__)

RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
COMBINED_CSV = "results_combined.csv"
RELATIONS_CSV = "relations.csv"

QUANTITIES = (
    "phi0", "y0", "l_nu", "h", "h_velocity", "lambda_below_h", "lambda_top", "lambda",
    "lambda_displacement", "mu_s", "mu_2", "I0", "phi0_midplane", "phi0_projected",
    "phi0_covered",
)  # fmt: skip
# Every lambda reading gets its window systematic and its bed clearance (in lambdas, and
# whether the bed bends its window) beside it in results.csv.
READINGS = ("lambda_below_h", "lambda_top", "lambda")
# Settings that every results row carries, whether swept or not.
PARAMETERS = (
    "protocol.theta", "material.mu_g", "material.mu_w", "geometry.gap", "protocol.seed",
)  # fmt: skip
RELATIONS = (
    ("l_nu_vs_tan_theta", "tan_theta", "l_nu"),  # l_nu = slope tan(theta) + intercept
    ("lambda_vs_h", "h", "lambda"),  # lambda = slope h + intercept (Camenen & Richard)
)  # "lambda" stands for the sweep's reading ([analysis] reading)


def parameter_columns(axes: Sequence[str]) -> list[str]:
    """The parameter columns of results.csv: the standard ones, then any other axis."""
    return [*PARAMETERS, *(a for a in axes if a not in PARAMETERS)]


def _parameter_value(point: SweepPoint, name: str) -> Any:
    section, _, key = name.partition(".")
    obj = getattr(point.config, section, None)
    if obj is not None and hasattr(obj, key):
        return getattr(obj, key)
    return point.values_dict.get(name)


def analyse_point(
    run_dir: Path, settings: SweepAnalysis | None = None
) -> tuple[Analysis | None, str]:
    """The analysis of a finished point: the stored one (analysis.json and profiles.csv)
    when it is newer than summary.json and what ``settings`` ask for (this schema, this
    solid fraction, the coarse-grained fits); else computed and written (refitted from
    profiles.csv where the raw data are gone: analysis.measure.refit_stored_profiles); or
    None with the reason it could not be made."""
    from lammps_heap.analysis import ANALYSIS, PROFILES_CSV

    settings = settings or SweepAnalysis()
    kernel = (
        Kernel(settings.kernel, settings.width) if settings.profiles == "coarse_grained" else None
    )
    path = run_dir / ANALYSIS
    summary = run_dir / rundir.SUMMARY
    if (
        path.exists()
        and (run_dir / PROFILES_CSV).exists()
        and (not summary.exists() or path.stat().st_mtime >= summary.stat().st_mtime)
    ):
        try:
            stored = Analysis.load(run_dir)
            if _serves(stored, settings, kernel):
                return stored, ""
        except LammpsHeapError:
            pass  # damaged: analyse again
    try:
        result = analyze_run_dir(run_dir, kernel=kernel, solid_fraction=settings.solid_fraction)
    except (LammpsHeapError, ValueError, KeyError) as exc:
        return None, f"analysis failed: {exc}"
    result.save(run_dir)
    return result, ""


def _serves(stored: Analysis, settings: SweepAnalysis, kernel: Kernel | None) -> bool:
    """Whether a stored analysis is what these settings ask for: of this schema, with the
    solid fraction asked (where the profiles have it) and the coarse-grained fits asked."""
    if stored.schema < SCHEMA:
        return False
    wanted = f"phi_{settings.solid_fraction}"
    if wanted in stored.profiles and stored.phi_column != wanted:
        return False
    return kernel is None or (stored.coarse is not None and stored.coarse.kernel == kernel)


def _fit_reasons(analysis: FitAccess) -> str:
    by_reason: dict[str, list[str]] = {}
    for q in QUANTITIES:
        if analysis.estimate(q) is None:
            by_reason.setdefault(analysis.reason(q), []).append(q)
    return "; ".join(f"{', '.join(qs)}: {reason}" for reason, qs in by_reason.items())


def results_table(sweep: Sweep, out: Path) -> pd.DataFrame:
    """One row per point: hash, group, status, parameters, each quantity with its
    standard error (``q``, ``q_err``; NaN where the fit failed) and a ``reason``; the
    ``profiles`` column says whose fits they are (``sweep.analysis.profiles``: binned or
    coarse_grained)."""
    params = parameter_columns(sweep.axes)
    rows = []
    for point in sweep.points:
        path = point_dir(out, point)
        found = stored(path)
        status = found.status
        row: dict[str, Any] = {"hash": point.key, "group": point.group, "index": point.index,
                               "replica": point.replica}  # fmt: skip
        row.update({name: _parameter_value(point, name) for name in params})
        row["status"] = status
        analysis: FitAccess | None = None
        reason = ""
        row["profiles"] = sweep.analysis.profiles
        if status in FINISHED_OK:
            point_analysis, reason = analyse_point(path, sweep.analysis)
            if point_analysis is not None:
                analysis = point_analysis.side(sweep.analysis.profiles)
        elif status == "failed":
            summary = rundir.read_json(path / rundir.SUMMARY) or {}
            reason = f"run failed: {summary.get('lammps_message') or summary.get('message', '')}"
        elif status in ("damaged", "running"):
            reason = f"{status}: {spell(found.note, cli=True)}"
        else:
            reason = f"not finished (status {status})"
        for q in QUANTITIES:
            est = analysis.estimate(q) if analysis is not None else None
            row[q] = math.nan if est is None else float(est.value)
            row[f"{q}_err"] = math.nan if est is None else float(est.stderr)
        row.update(_reading_columns(analysis))
        row["bed_limited"] = bool(row[f"{sweep.analysis.reading}_bed_limited"])
        row["reading"] = sweep.analysis.reading
        row["reason"] = _fit_reasons(analysis) if analysis is not None else reason
        row["dir"] = f"{POINTS_DIR}/{point.key}"
        rows.append(row)
        if analysis is None and status in FINISHED_OK:
            logger.info("%s: %s", point.key, reason)
    return pd.DataFrame(rows)


def _reading_columns(analysis: FitAccess | None) -> dict[str, Any]:
    """Each lambda reading's window (lo, hi), window systematic and bed clearance."""
    row: dict[str, Any] = {}
    for q in READINGS:
        fit = analysis.fit(QUANTITY_FITS[q][0]) if analysis is not None else None
        window = fit.window if fit is not None and fit.ok and fit.window else (math.nan,) * 2
        row[f"{q}_lo"], row[f"{q}_hi"] = window
        sys_ = analysis.window_systematics.get(q) if analysis is not None else None
        row[f"{q}_systematic"] = math.nan if sys_ is None else sys_
        row[f"{q}_bed_clearance"] = analysis.bed_clearance(q) if analysis is not None else math.nan
        row[f"{q}_bed_limited"] = analysis.bed_limited(q) if analysis is not None else False
    return row


def _status_of(statuses: Sequence[str]) -> str:
    unique = sorted(set(statuses))
    return unique[0] if len(unique) == 1 else "mixed(" + ",".join(unique) + ")"


def combined_table(results: pd.DataFrame, axes: Sequence[str]) -> pd.DataFrame:
    """The replicas of each point (same parameters but the seed) combined with
    :func:`~lammps_heap.analysis.stats.combine_replicas`: one row per group."""
    params = [c for c in parameter_columns(axes) if c != SEED]
    rows = []
    for group, part in results.groupby("group", sort=False):
        ok = part[part["status"].isin(FINISHED_OK)]
        row: dict[str, Any] = {"group": group}
        row.update({c: part.iloc[0][c] for c in params})
        row["n_replicas"] = len(part)
        row["n_finished"] = len(ok)
        row["status"] = _status_of(list(part["status"]))
        for q in QUANTITIES:
            mean = combine_replicas(ok[q].to_numpy(), ok[f"{q}_err"].to_numpy())
            row[q], row[f"{q}_err"], row[f"{q}_n"] = mean.value, mean.stderr, mean.n
        if "bed_limited" in part:
            row["bed_limited"] = bool(ok["bed_limited"].astype(bool).any())
        if "reading" in part:
            row["reading"] = part.iloc[0]["reading"]
        reasons = sorted({r for r in part["reason"] if r})
        row["reason"] = " | ".join(reasons)
        rows.append(row)
    return pd.DataFrame(rows)


def relation_groups(
    table: pd.DataFrame, axes: Sequence[str]
) -> Iterator[tuple[dict[str, Any], pd.DataFrame]]:
    """(parameters, rows) for each set of parameters other than theta and the seed: the
    friction pair (mu_g, mu_w), the gap and any other axis."""
    keys = [c for c in parameter_columns(axes) if c not in (THETA, SEED)]
    for values, part in table.groupby(keys, sort=True, dropna=False):
        yield dict(zip(keys, values, strict=True)), part


def relations_table(
    combined: pd.DataFrame, axes: Sequence[str], reading: str = "lambda_below_h"
) -> pd.DataFrame:
    """Straight-line fits across angles (fits.fit_line, weighted by the errors of y, under
    its error rule): l_nu vs tan(theta) and lambda (the ``reading``) vs h, per friction
    pair; only points whose replicas are all ``done``, and for lambda only those whose
    window the bed does not bend (``bed_limited``). A relation that cannot be fitted gets
    NaN and a reason."""
    rows = []
    for params, part in relation_groups(combined, axes):
        flowing = part[part["status"] == "done"].copy()
        flowing["tan_theta"] = np.tan(np.radians(flowing[THETA].astype(float)))
        for name, xcol, ycol in RELATIONS:
            ycol = reading if ycol == "lambda" else ycol
            sel = flowing[np.isfinite(flowing[xcol]) & np.isfinite(flowing[ycol])]
            if ycol == reading and "bed_limited" in sel:
                sel = sel[~sel["bed_limited"].astype(bool)]
            err = sel[f"{ycol}_err"].to_numpy(dtype=float)
            err = err if len(err) and np.all(np.isfinite(err) & (err > 0)) else None
            row: dict[str, Any] = {"relation": name, "y": ycol, **params, "n_points": len(sel)}
            result = fits.fit_line(sel[xcol].to_numpy(float), sel[ycol].to_numpy(float), err)
            for p in ("slope", "intercept"):
                est = result.params.get(p) if result.ok else None
                row[p] = est.value if est else math.nan
                row[f"{p}_err"] = est.stderr if est else math.nan
            row["chi2_reduced"] = result.chi2_reduced if result.ok else math.nan
            row["scatter"] = result.scatter if result.ok else math.nan
            row["x_min"] = float(sel[xcol].min()) if len(sel) else math.nan
            row["x_max"] = float(sel[xcol].max()) if len(sel) else math.nan
            reason = "" if result.ok else result.reason
            if not result.ok and len(sel) < len(part):
                reason += f" ({len(part) - len(sel)} of {len(part)} points without both values"
                reason += " or not all replicas done, or bed-limited)"
            row["reason"] = reason
            rows.append(row)
    return pd.DataFrame(rows)


def rows_with(table: pd.DataFrame, params: dict[str, Any]) -> pd.DataFrame:
    """The rows of ``table`` with these parameter values (NaN matches NaN)."""
    sel = np.ones(len(table), dtype=bool)
    for key, value in params.items():
        col = table[key]
        sel &= ((col == value) | (col.isna() & pd.isna(value))).to_numpy()
    return table[sel]


@dataclass(frozen=True)
class SweepResults:
    """The results of a sweep directory: ``table`` (results.csv, one row per point),
    ``combined`` (results_combined.csv, replicas combined), ``relations``
    (relations.csv), ``axes`` (the names the sweep varies) and ``out`` (the directory)."""

    out: Path
    axes: tuple[str, ...]
    table: pd.DataFrame
    combined: pd.DataFrame
    relations: pd.DataFrame

    @classmethod
    def load(cls, out: str | Path) -> SweepResults:
        """The stored results of ``out`` (checked by :func:`check_stored_results`)."""
        out = Path(out)
        check_stored_results(out)
        axes = tuple(read_index(out).get("axes", []))
        return cls(
            out, axes, pd.read_csv(out / RESULTS_CSV), _read_csv(out / COMBINED_CSV),
            _read_csv(out / RELATIONS_CSV),
        )  # fmt: skip

    def save(self) -> dict[str, Path]:
        """Write results.csv, results_combined.csv and relations.csv, and results.parquet
        when pyarrow is installed (else a results.parquet an earlier save left, which
        would no longer be the table of results.csv, is removed). Returns the paths
        written, by role."""
        out = self.out
        paths = {
            "results": out / RESULTS_CSV,
            "combined": out / COMBINED_CSV,
            "relations": out / RELATIONS_CSV,
        }
        rundir.atomic_write_text(paths["results"], self.table.to_csv(index=False))
        parquet = out / RESULTS_PARQUET
        if importlib.util.find_spec("pyarrow") is not None:
            tmp = parquet.with_name(f".{RESULTS_PARQUET}.tmp")
            self.table.to_parquet(tmp, index=False, engine="pyarrow")
            os.replace(tmp, parquet)
            paths["parquet"] = parquet
        elif parquet.exists():
            parquet.unlink()
            logger.info("%s: removed (a stale copy: pyarrow is not installed)", parquet)
        rundir.atomic_write_text(paths["combined"], self.combined.to_csv(index=False))
        rundir.atomic_write_text(paths["relations"], self.relations.to_csv(index=False))
        return paths

    # ------------------------------------------------------------------ reading
    def run_dir(self, key: str) -> Path:
        """The run directory of the point with this hash."""
        return self.out / POINTS_DIR / key

    def analysis(self, key: str) -> Analysis:
        """The stored :class:`~lammps_heap.analysis.Analysis` of the point with this hash."""
        return Analysis.load(self.run_dir(key))

    def groups(
        self, table: pd.DataFrame | None = None
    ) -> Iterator[tuple[dict[str, Any], pd.DataFrame]]:
        """(parameters, rows) per set of parameters other than theta and the seed
        (:func:`relation_groups`) of ``table`` (default: the combined table)."""
        return relation_groups(self.combined if table is None else table, self.axes)

    def relation(self, name: str, params: dict[str, Any]) -> fits.FitResult | None:
        """A stored straight line (``l_nu_vs_tan_theta`` or ``lambda_vs_h``) of one group,
        as a FitResult (``slope``, ``intercept``, window = the x range); None without a row."""
        rels = self.relations
        if rels.empty:
            return None
        rows = rows_with(rels[rels["relation"] == name], {k: v for k, v in params.items()
                                                          if k in rels})  # fmt: skip
        if rows.empty:
            return None
        row = rows.iloc[0]
        window = (float(row["x_min"]), float(row["x_max"]))
        if not np.isfinite(row.get("slope", math.nan)):
            reason = row.get("reason")
            why = str(reason) if isinstance(reason, str) and reason else "no line"
            return fits.FitResult("line", False, window=window, n_points=int(row["n_points"]),
                                  reason=why)  # fmt: skip
        params_ = {
            p: fits.Estimate(float(row[p]), float(row[f"{p}_err"])) for p in ("slope", "intercept")
        }
        return fits.FitResult("line", True, params_, window, int(row["n_points"]),
                              float(row["chi2_reduced"]))  # fmt: skip


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return pd.DataFrame()


def gather_results(sweep: Sweep, out: str | Path) -> SweepResults:
    """Analyse the finished points and write results.csv / .parquet,
    results_combined.csv and relations.csv into ``out``; returns them."""
    out = Path(out)
    adopt_older_points(sweep, out)
    table = results_table(sweep, out)
    combined = combined_table(table, sweep.axes)
    relations = relations_table(combined, sweep.axes, sweep.analysis.reading)
    results = SweepResults(out, tuple(sweep.axes), table, combined, relations)
    results.save()
    return results


def check_stored_results(out: Path) -> None:
    """Check that a sweep directory's results.csv can be drawn from (``plot``): it reads
    as CSV with a row per point and the hash, status, dir and parameter columns, the
    parameters numbers. ConfigError / StoreError saying what is wrong otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError("{out|SWEEP_DIR}", str(out), "is not a directory")
    axes = read_index(out).get("axes", [])
    path = out / RESULTS_CSV
    if not path.exists():
        raise ConfigError("{out|SWEEP_DIR}", str(out), "holds no results.csv (run the sweep first)")
    fix = "run the sweep again to rewrite it"
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise StoreError(str(out), f"results.csv cannot be read ({exc}); {fix}") from None
    needed = ["hash", "group", "replica", "status", "dir", *parameter_columns(axes)]
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise StoreError(str(out), f"results.csv lacks the columns {', '.join(missing)}; {fix}")
    if table.empty:
        raise StoreError(str(out), f"results.csv has no rows; {fix}")
    for name in [*parameter_columns(axes), "replica", *QUANTITIES]:
        if name in table and pd.to_numeric(table[name], errors="coerce").isna().gt(
                table[name].isna()).any():  # fmt: skip
            raise StoreError(str(out), f"results.csv: column {name} holds non-numbers; {fix}")
