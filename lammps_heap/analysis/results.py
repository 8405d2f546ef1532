"""The results of a run's analysis and their JSON: :class:`Analysis` (profiles, every fit
with value and standard error), :class:`CoarseAnalysis` (the same fits on coarse-grained
profiles), the headline quantities and how each is read back from analysis.json.

Reading and writing a run directory's analysis.json and profiles.csv are the only side
effects here (:meth:`Analysis.load`, :func:`write_analysis`); the measurements that make an
Analysis are in :mod:`lammps_heap.analysis.measure`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lammps_heap import rundir
from lammps_heap.analysis import fits
from lammps_heap.analysis.coarse_grain import Kernel
from lammps_heap.analysis.profiles import MomentumBalance
from lammps_heap.errors import AnalysisError, RunDirError
from lammps_heap.rundir.files import ANALYSIS, PROFILES_CG_CSV, PROFILES_CSV

# The version of analysis.json's layout and meaning. 2 (2026-12-17): fit errors widened by
# the scatter rule (lammps_heap.analysis.fits), errors that include the time-block
# jackknife, lambda_below_h, a window systematic per reading, the tanh fit without the
# empty bins above the surface. A document without it is older: it loads, and says so.
SCHEMA = 2
# profiles.csv columns renamed since (schema 1 called the projected disc sum phi_disc)
RENAMED_COLUMNS = {"phi_disc": "phi_projected", "phi_disc_err": "phi_projected_err"}
OLDER_SCHEMA_NOTE = (
    "stored before analysis schema 2 (widened fit errors with a jackknife, lambda_below_h, "
    "the tanh fit without empty bins): errors and h mean what they meant then; analyze again"
)
# The headline quantities: name -> (the fit that gives it, its parameter there).
QUANTITIES = {
    "phi0": ("solid_fraction", "phi0"),
    "phi0_midplane": ("solid_fraction_midplane", "phi0"),
    "phi0_projected": ("solid_fraction_projected", "phi0"),
    "phi0_covered": ("solid_fraction_covered", "phi0"),
    "y0": ("solid_fraction", "y0"),
    "l_nu": ("solid_fraction", "l_nu"),
    "h": ("solid_fraction", "h"),
    "lambda": ("creep", "lambda"),
    "lambda_displacement": ("creep_displacement", "lambda"),
    "lambda_top": ("creep_top", "lambda"),
    "lambda_below_h": ("creep_below_h", "lambda"),
    "h_velocity": ("flowing", "h_v"),
    "mu_s": ("mu_of_i", "mu_s"),
    "mu_2": ("mu_of_i", "mu_2"),
    "I0": ("mu_of_i", "I0"),
}
READINGS = ("lambda", "lambda_top", "lambda_below_h", "lambda_displacement")


def stated_estimate(
    fit: fits.FitResult | None, param: str, jackknife: float
) -> fits.Estimate | None:
    """A fitted parameter with its stated error: the larger of the fit's (widened by the
    error rule of lammps_heap.analysis.fits) and the time-block jackknife's (nan: none);
    None when the fit could not be made (docs/analysis.md, "Errors")."""
    if fit is None or not fit.ok or param not in fit.params:
        return None
    est = fit.params[param]
    return fits.Estimate(est.value, float(np.fmax(est.stderr, jackknife)))


# The fewest decay lengths between the bed rows and the bottom of a creep window for the
# bed not to bend it (FitAccess.bed_limited).
BED_CLEARANCE = 6.0
# analysis.json's name of each fit (Analysis.to_dict()["fits"]) -> the Analysis field.
FIT_FIELDS = {
    "solid_fraction": "solid_fraction",
    "flowing_thickness": "flowing",
    "creep": "creep",
    "creep_displacement": "creep_displacement",
    "creep_top": "creep_top",
    "creep_below_h": "creep_below_h",
    "mu_of_i": "mu_of_i",
}
# Why an optional fit is absent (None) from an analysis.
ABSENT = {
    "creep_displacement": "no displacements (too few snapshots)",
    "creep_top": "not made (an analysis stored before lambda_top existed: analyze again)",
    "creep_below_h": "not made (an analysis stored before lambda_below_h existed: analyze again)",
}
BALANCE_COLUMNS = ("sigma_xy_predicted", "sigma_yy_predicted")


class FitAccess:
    """The headline quantities of an object holding the paper's fits as fields
    (solid_fraction, flowing, creep, mu_of_i, creep_displacement): :class:`Analysis` and
    :class:`CoarseAnalysis`."""

    # ------------------------------------------------------------------ values
    def fit(self, name: str) -> fits.FitResult | None:
        """One fit by its analysis.json name (``solid_fraction``, ``flowing_thickness``,
        ``creep``, ``creep_displacement``, ``creep_top``, ``creep_below_h``, ``mu_of_i``,
        ``solid_fraction_<definition>``) or field name (``flowing``)."""
        if name.startswith("solid_fraction_"):
            by_definition = getattr(self, "solid_fractions", {})
            return by_definition.get(name.removeprefix("solid_fraction_"))
        return getattr(self, FIT_FIELDS.get(name, name), None)

    jackknife: dict[str, float]  # quantity -> its time-block jackknife standard error
    window_systematics: dict[str, float]  # lambda reading -> its window systematic, d

    def estimate(self, name: str) -> fits.Estimate | None:
        """A headline quantity (:data:`QUANTITIES`: phi0, y0, l_nu, h, lambda,
        lambda_displacement, lambda_top, lambda_below_h, h_velocity, mu_s, mu_2, I0)
        with its standard error: the larger of the fit's (widened by the error rule of
        lammps_heap.analysis.fits) and the time-block jackknife's (:attr:`jackknife`,
        where it was made; docs/analysis.md, "Errors"); None when its fit could not be
        made (:meth:`reason` says why)."""
        if name not in QUANTITIES:
            raise AnalysisError(f"no quantity {name!r}; one of {', '.join(QUANTITIES)}")
        fit_name, param = QUANTITIES[name]
        return stated_estimate(self.fit(fit_name), param, self.jackknife.get(name, math.nan))

    def bed_clearance(self, reading: str) -> float:
        """How far above the bed a lambda reading's window starts, in units of that
        lambda: (y_lo - 1.5 d) / lambda (NaN without the reading). A window within
        :data:`BED_CLEARANCE` lambdas of the bed rows is bent by them (:meth:`bed_limited`)."""
        if reading not in READINGS:
            raise AnalysisError(f"no lambda reading {reading!r}; one of {', '.join(READINGS)}")
        est = self.estimate(reading)
        fit = self.fit(QUANTITIES[reading][0])
        if est is None or fit is None or fit.window is None or not est.value > 0:
            return math.nan
        return (fit.window[0] - fits.BED_LAYERS) / est.value

    def bed_limited(self, reading: str) -> bool:
        """Whether the bed bends this reading's creep window (:meth:`bed_clearance` below
        :data:`BED_CLEARANCE`). Calibrated on 72 deg, mu_w 1: on the 100 d pile the
        windows start 2.6-3.5 lambda above the bed and lambda_top is 10.1 d, on the 180 d
        pile 10.5-18.6 lambda and 5.0 d (docs/analysis.md, "The bed check")."""
        clearance = self.bed_clearance(reading)
        return bool(math.isfinite(clearance) and clearance < BED_CLEARANCE)

    def value(self, name: str) -> float:
        """A headline quantity's value (NaN when its fit could not be made)."""
        est = self.estimate(name)
        return math.nan if est is None else est.value

    def reason(self, name: str) -> str:
        """Why a quantity has no value ("" when it has one)."""
        if self.estimate(name) is not None:
            return ""
        fit_name = QUANTITIES[name][0]
        result = self.fit(fit_name)
        if result is None:
            return ABSENT.get(fit_name, "no value")
        return result.reason or "no value"

    @property
    def estimates(self) -> dict[str, fits.Estimate | None]:
        """Every headline quantity (None where its fit failed)."""
        return {name: self.estimate(name) for name in QUANTITIES}


@dataclass(frozen=True)
class Analysis(FitAccess):
    """Profiles and fits of one run or one table.

    ``phi_column`` says which solid fraction the tanh fit used: ``phi_projected`` (exact disc
    areas from snapshots), ``phi_disc_centre`` (discs counted at their centres) or ``phi``
    (a user table's own).
    """

    source: str
    profiles: pd.DataFrame
    phi_column: str
    solid_fraction: fits.FitResult
    flowing: fits.FitResult
    creep: fits.FitResult
    mu_of_i: fits.FitResult
    balance: MomentumBalance | None = None
    systematics: fits.CreepSystematics | None = None
    creep_displacement: fits.FitResult | None = None
    creep_top: fits.FitResult | None = None  # lambda over the top two decades of creep
    creep_below_h: fits.FitResult | None = None  # lambda from y0 - h down a factor 100
    jackknife: dict[str, float] = field(default_factory=dict)
    window_systematics: dict[str, float] = field(default_factory=dict)  # reading -> d
    solid_fractions: dict[str, fits.FitResult] = field(default_factory=dict)  # phi0 of each
    drift: tuple[dict[str, Any], ...] = ()
    window: tuple[int, int] | None = None
    n_blocks: int = 0
    n_snapshots: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)
    coarse: CoarseAnalysis | None = None  # the same fits on coarse-grained profiles
    schema: int = SCHEMA  # of the analysis.json it was loaded from (older: notes say so)

    def side(self, profiles: str = "binned") -> FitAccess:
        """The fits of the binned profiles (``binned``, this object) or of the coarse-
        grained ones (``coarse_grained``; AnalysisError when not made)."""
        if profiles == "binned":
            return self
        if profiles == "coarse_grained":
            if self.coarse is None:
                raise AnalysisError(
                    f"{self.source}: no coarse-grained analysis (analyze --coarse-grain)"
                )
            return self.coarse
        raise AnalysisError(f"profiles must be binned or coarse_grained, not {profiles!r}")

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, run_dir: str | Path) -> Analysis:
        """The analysis stored in a run directory (analysis.json and profiles.csv, as
        written by ``lammps-heap analyze`` or a sweep), without recomputing it."""
        run_dir = Path(run_dir)
        doc = rundir.read_json(run_dir / ANALYSIS)
        if doc is None:
            what = "is damaged" if (run_dir / ANALYSIS).exists() else "is missing"
            raise RunDirError(str(run_dir), f"{ANALYSIS} {what} (analyse the run first)")
        try:
            profiles = pd.read_csv(run_dir / PROFILES_CSV).rename(columns=RENAMED_COLUMNS)
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise RunDirError(str(run_dir), f"{PROFILES_CSV} cannot be read ({exc})") from None
        coarse_table = None
        if isinstance(doc.get("coarse_grained"), dict) and (run_dir / PROFILES_CG_CSV).exists():
            coarse_table = pd.read_csv(run_dir / PROFILES_CG_CSV)
        return cls.from_dict(doc, profiles, coarse_table)

    def save(self, run_dir: str | Path) -> None:
        """Write analysis.json and profiles.csv into ``run_dir`` (:func:`write_analysis`)."""
        write_analysis(self, run_dir)

    @classmethod
    def from_dict(
        cls,
        doc: dict[str, Any],
        profiles: pd.DataFrame | None = None,
        coarse_profiles: pd.DataFrame | None = None,
    ) -> Analysis:
        """An analysis from its JSON document (:meth:`to_dict`) and its profiles table
        (profiles.csv; its momentum-balance columns go back into ``balance``), and the
        coarse-grained table (profiles_cg.csv) when there is one."""
        table = profiles if profiles is not None else pd.DataFrame({"y": []})
        stored = doc.get("fits") or {}

        def fit(name: str, label: str) -> fits.FitResult:
            return _fit_from_dict(label, stored.get(name))

        balance = _balance_from_dict(doc.get("momentum_balance"), table)
        cg_doc = doc.get("coarse_grained")
        coarse = (
            CoarseAnalysis.from_dict(cg_doc, coarse_profiles) if isinstance(cg_doc, dict) else None
        )
        window = doc.get("window")
        notes = tuple(doc.get("notes") or ())
        if int(doc.get("schema") or 1) < SCHEMA and OLDER_SCHEMA_NOTE not in notes:
            notes = (*notes, OLDER_SCHEMA_NOTE)
        return cls(
            source=str(doc.get("source", "")),
            profiles=table.drop(columns=[c for c in BALANCE_COLUMNS if c in table]),
            phi_column=RENAMED_COLUMNS.get(str(doc.get("phi_column")), doc.get("phi_column"))
            or "phi_projected",
            solid_fraction=fit("solid_fraction", "solid_fraction"),
            flowing=fit("flowing_thickness", "flowing_thickness"),
            creep=fit("creep", "creep"),
            mu_of_i=fit("mu_of_i", "mu_of_i"),
            balance=balance,
            systematics=_systematics_from_dict(doc.get("creep_systematics")),
            creep_displacement=_fit_or_none(stored.get("creep_displacement")),
            creep_top=_fit_or_none(stored.get("creep_top")),
            creep_below_h=_fit_or_none(stored.get("creep_below_h")),
            jackknife=_jackknife_from_dict(doc),
            window_systematics=_systematics_by_reading(doc),
            solid_fractions={
                k.removeprefix("solid_fraction_"): _fit_from_dict("solid_fraction", v)
                for k, v in stored.items()
                if k.startswith("solid_fraction_")
            },
            drift=tuple(doc.get("drift") or ()),
            window=(int(window[0]), int(window[1])) if window else None,
            n_blocks=int(doc.get("n_blocks") or 0),
            n_snapshots=int(doc.get("n_snapshots") or 0),
            notes=notes,
            coarse=coarse,
            schema=int(doc.get("schema") or 1),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``analyze --json``: every headline number as
        {"value", "stderr"} (null with a "reason" when its fit could not be made)."""

        out: dict[str, Any] = {"schema": self.schema, "source": self.source, **_headline(self)}
        out["phi_column"] = self.phi_column
        if self.balance is not None:
            out["momentum_balance"] = _balance_to_dict(self.balance)
        if self.coarse is not None:
            out["coarse_grained"] = self.coarse.to_dict()
        out["drift"] = list(self.drift)
        out["window"] = list(self.window) if self.window else None
        out["n_blocks"], out["n_snapshots"] = self.n_blocks, self.n_snapshots
        out["notes"] = list(self.notes)
        return _strict(json.loads(json.dumps(out, default=_num)))


def _headline(a: Analysis | CoarseAnalysis) -> dict[str, Any]:
    """The headline numbers of a set of fits, each {"value", "stderr"} (null with a
    "reason" when its fit could not be made), the creep windows and the fits."""

    def est(name: str) -> dict[str, Any]:
        e = a.estimate(name)
        if e is None:
            return {"value": None, "stderr": None, "reason": a.reason(name)}
        fit_name, param = QUANTITIES[name]
        fit = a.fit(fit_name)
        assert fit is not None  # an estimate has its fit
        return {
            "value": _num(e.value), "stderr": _num(e.stderr),
            "stderr_fit": _num(fit.params[param].stderr),
            "stderr_jackknife": _num(a.jackknife.get(name, math.nan)),
        }  # fmt: skip

    def window(fit: fits.FitResult | None) -> list[float] | None:
        return list(fit.window) if fit is not None and fit.window else None

    out: dict[str, Any] = {}
    for name in ("phi0", "y0", "l_nu", "h"):
        out[name] = est(name)
    for definition in getattr(a, "solid_fractions", {}):
        out[f"phi0_{definition}"] = est(f"phi0_{definition}")
    top, below, disp = a.creep_top, a.creep_below_h, a.creep_displacement
    for name, fit, key in (
        ("lambda", a.creep, "creep_window"),
        ("lambda_top", top, "creep_top_window"),
        ("lambda_below_h", below, "creep_below_h_window"),
        ("lambda_displacement", disp, "creep_displacement_window"),
    ):
        if fit is None and name in ("lambda_top", "lambda_below_h"):
            continue  # an analysis stored before these readings: "analyze again"
        out[name], out[key] = est(name), window(fit)
        out[f"{name}_systematic"] = _num(a.window_systematics.get(name, math.nan))
    sys_ = a.systematics
    out["creep_systematics"] = sys_.to_dict() if sys_ is not None else None
    if disp is None:
        disp = fits.FitResult("creep", False, reason=ABSENT["creep_displacement"])
    out["h_velocity"] = est("h_velocity")
    for name in ("mu_s", "mu_2", "I0"):
        out[name] = est(name)
    out["fits"] = {
        "solid_fraction": a.solid_fraction.to_dict(),
        "flowing_thickness": a.flowing.to_dict(),
        "creep": a.creep.to_dict(),
        "creep_displacement": disp.to_dict(),
        "mu_of_i": a.mu_of_i.to_dict(),
    }
    if top is not None:
        out["fits"]["creep_top"] = top.to_dict()
    if below is not None:
        out["fits"]["creep_below_h"] = below.to_dict()
    for definition, fit in getattr(a, "solid_fractions", {}).items():
        out["fits"][f"solid_fraction_{definition}"] = fit.to_dict()
    return out


def _fit_or_none(doc: Any) -> fits.FitResult | None:
    """A stored creep fit (analysis.json "fits"), None when the analysis has none."""
    return None if doc is None else _fit_from_dict("creep", doc)


_BALANCE_NUMBERS = (
    "residual_xy", "residual_yy", "mean_ratio_xy", "mean_ratio_yy", "wall_share_x",
    "wall_share_y",
)  # fmt: skip


def _balance_to_dict(b: MomentumBalance) -> dict[str, Any]:
    return {**{k: _num(getattr(b, k)) for k in _BALANCE_NUMBERS}, "smooth": b.smooth}


def _balance_from_dict(mb: Any, table: pd.DataFrame) -> MomentumBalance | None:
    """A stored momentum balance: its numbers, and its columns from the profiles table."""
    if not isinstance(mb, dict):
        return None
    cols = ["y", "sigma_xy", "sigma_xy_predicted", "sigma_yy", "sigma_yy_predicted"]
    return MomentumBalance(
        table=table[[c for c in cols if c in table]].copy(),
        **{k: _float(mb.get(k)) for k in _BALANCE_NUMBERS},
        smooth=_float(mb.get("smooth")),
    )


@dataclass(frozen=True)
class CoarseAnalysis(FitAccess):
    """The paper's fits on kernel coarse-grained profiles (lammps_heap.analysis.coarse_grain)
    of a run's averaging window, made beside the binned ones (``Analysis.coarse``).

    ``profiles``: one row per height (the binned profiles' y), the binned profiles' column
    names (phi_projected, vx, sigma_xy, mu, inertial_number, ...) with their errors.
    ``balance``: the momentum balance of the coarse-grained stresses, smoothed over 2 d as
    the binned one; ``balance_per_bin`` and ``binned_balance_per_bin``: both without any
    smoothing (bin by bin), over the same range (bed layers to the binned y0).
    ``seconds``: the time the coarse graining took (frames and contacts per second).
    """

    kernel: Kernel
    profiles: pd.DataFrame
    solid_fraction: fits.FitResult
    flowing: fits.FitResult
    creep: fits.FitResult
    mu_of_i: fits.FitResult
    balance: MomentumBalance | None = None
    balance_per_bin: MomentumBalance | None = None
    binned_balance_per_bin: MomentumBalance | None = None
    systematics: fits.CreepSystematics | None = None
    n_frames: int = 0
    n_contacts: int = 0
    seconds: float = math.nan
    creep_displacement: fits.FitResult | None = None
    creep_top: fits.FitResult | None = None
    creep_below_h: fits.FitResult | None = None
    jackknife: dict[str, float] = field(default_factory=dict)
    window_systematics: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The ``coarse_grained`` part of analysis.json."""
        out: dict[str, Any] = {
            "kernel": self.kernel.name, "width": self.kernel.width,
            "n_frames": self.n_frames, "n_contacts": self.n_contacts,
            "seconds": _num(self.seconds),
            **_headline(self), "phi_column": "phi_projected",
        }  # fmt: skip
        for name in ("balance", "balance_per_bin", "binned_balance_per_bin"):
            b = getattr(self, name)
            key = name.replace("balance", "momentum_balance")
            out[key] = _balance_to_dict(b) if b is not None else None
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any], profiles: pd.DataFrame | None) -> CoarseAnalysis:
        """The coarse-grained analysis as stored (:meth:`to_dict`, profiles_cg.csv)."""
        table = profiles if profiles is not None else pd.DataFrame({"y": []})
        stored = doc.get("fits") or {}
        return cls(
            kernel=Kernel(str(doc.get("kernel", "gaussian")), float(doc.get("width", 0.5))),
            profiles=table.drop(columns=[c for c in BALANCE_COLUMNS if c in table]),
            solid_fraction=_fit_from_dict("solid_fraction", stored.get("solid_fraction")),
            flowing=_fit_from_dict("flowing_thickness", stored.get("flowing_thickness")),
            creep=_fit_from_dict("creep", stored.get("creep")),
            mu_of_i=_fit_from_dict("mu_of_i", stored.get("mu_of_i")),
            balance=_balance_from_dict(doc.get("momentum_balance"), table),
            balance_per_bin=_balance_from_dict(doc.get("momentum_balance_per_bin"), table),
            binned_balance_per_bin=_balance_from_dict(
                doc.get("binned_momentum_balance_per_bin"), pd.DataFrame({"y": []})
            ),
            systematics=_systematics_from_dict(doc.get("creep_systematics")),
            creep_top=_fit_or_none(stored.get("creep_top")),
            creep_below_h=_fit_or_none(stored.get("creep_below_h")),
            jackknife=_jackknife_from_dict(doc),
            window_systematics=_systematics_by_reading(doc),
            n_frames=int(doc.get("n_frames") or 0),
            n_contacts=int(doc.get("n_contacts") or 0),
            seconds=_float(doc.get("seconds")),
        )


def _num(x: Any) -> Any:
    x = float(x)
    return x if math.isfinite(x) else None


def _strict(doc: Any) -> Any:
    """The document with every NaN or infinity as null: analysis.json is strict JSON (a
    reader other than Python's, jq or a browser, refuses NaN)."""
    if isinstance(doc, dict):
        return {k: _strict(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_strict(v) for v in doc]
    if isinstance(doc, float) and not math.isfinite(doc):
        return None
    return doc


def _float(x: Any) -> float:
    return math.nan if x is None else float(x)


def _estimate(doc: Any) -> fits.Estimate:
    doc = doc if isinstance(doc, dict) else {}
    return fits.Estimate(_float(doc.get("value")), _float(doc.get("stderr")))


def _fit_from_dict(name: str, doc: Any) -> fits.FitResult:
    """A FitResult from its JSON form (FitResult.to_dict); a missing one failed."""
    if not isinstance(doc, dict):
        return fits.FitResult(name, False, reason="not in the stored analysis")
    window = doc.get("window")
    window = (float(window[0]), float(window[1])) if window else None
    n = int(doc.get("n_points") or 0)
    if not doc.get("ok"):
        return fits.FitResult(name, False, window=window, n_points=n,
                              reason=str(doc.get("reason", "")))  # fmt: skip
    params = {k: _estimate(v) for k, v in doc.items() if isinstance(v, dict) and "value" in v}
    return fits.FitResult(
        name, True, params, window, n, _float(doc.get("chi2_reduced")),
        scatter=_float(doc.get("scatter")),
    )  # fmt: skip


def _jackknife_from_dict(doc: dict[str, Any]) -> dict[str, float]:
    """The jackknife errors as stored beside each headline quantity."""
    out = {}
    for name in QUANTITIES:
        entry = doc.get(name)
        if isinstance(entry, dict) and entry.get("stderr_jackknife") is not None:
            out[name] = float(entry["stderr_jackknife"])
    return out


def _systematics_by_reading(doc: dict[str, Any]) -> dict[str, float]:
    """Each lambda reading's window systematic as stored (``<reading>_systematic``)."""
    return {
        name: float(doc[f"{name}_systematic"])
        for name in READINGS
        if doc.get(f"{name}_systematic") is not None
    }


def _systematics_from_dict(doc: Any) -> fits.CreepSystematics | None:
    if not isinstance(doc, dict) or "lambda" not in doc:
        return None
    lo, hi = doc["window"]
    return fits.CreepSystematics(
        rule=_estimate(doc["lambda"]), window=(float(lo), float(hi)),
        variants={k: _estimate(v) for k, v in (doc.get("variants") or {}).items()},
        systematic=_float(doc.get("systematic")),
    )  # fmt: skip


def write_analysis(analysis: Analysis, run_dir: str | Path) -> None:
    """analysis.json and profiles.csv (with the momentum-balance columns) in ``run_dir``."""
    run_dir = Path(run_dir)
    rundir.atomic_write_json(run_dir / ANALYSIS, analysis.to_dict())
    table = analysis.profiles.copy()
    if analysis.balance is not None:
        for col in ("sigma_xy_predicted", "sigma_yy_predicted"):
            table[col] = analysis.balance.table[col].to_numpy()
    rundir.atomic_write_text(run_dir / PROFILES_CSV, table.to_csv(index=False, float_format="%.8g"))
    if analysis.coarse is not None:
        text = analysis.coarse.profiles.to_csv(index=False, float_format="%.8g")
        rundir.atomic_write_text(run_dir / PROFILES_CG_CSV, text)
