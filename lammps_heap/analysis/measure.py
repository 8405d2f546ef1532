"""The measurements of one run (or of a profile table from anywhere): profiles, the
paper's fits and the momentum balance, as one result object.

Side effects (reading a run directory, writing analysis.json and profiles.csv) live in
:func:`analyze_run_dir` and :func:`write_analysis` (and :meth:`Analysis.load`, which reads
them back); everything else is pure.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lammps_heap import rundir
from lammps_heap.analysis import fits
from lammps_heap.analysis.coarse_grain import ContactLaw, Kernel, coarse_grain, refinement
from lammps_heap.analysis.profiles import (
    Cell,
    MomentumBalance,
    Profiles,
    build_profiles,
    derive_rheology,
    momentum_balance,
)
from lammps_heap.config import SimulationConfig, contact, load_config
from lammps_heap.errors import AnalysisError, RunDirError
from lammps_heap.outputs import read_ave_chunk, read_contacts, read_snapshots

ANALYSIS = "analysis.json"
PROFILES_CSV = "profiles.csv"
PROFILES_CG_CSV = "profiles_cg.csv"  # the coarse-grained profiles (analyze --coarse-grain)
CONTACTS_DUMP = "contacts.dump"
DRIFT_PARTS = 3  # successive parts of the averaging window for the drift check
DECAY_SPAN = 4.0  # d: sliding window of the local decay length of V_x (about 8 bins)
# The headline quantities: name -> (the fit that gives it, its parameter there).
QUANTITIES = {
    "phi0": ("solid_fraction", "phi0"),
    "y0": ("solid_fraction", "y0"),
    "l_nu": ("solid_fraction", "l_nu"),
    "h": ("solid_fraction", "h"),
    "lambda": ("creep", "lambda"),
    "lambda_displacement": ("creep_displacement", "lambda"),
    "lambda_top": ("creep_top", "lambda"),
    "h_velocity": ("flowing", "h_v"),
    "mu_s": ("mu_of_i", "mu_s"),
    "mu_2": ("mu_of_i", "mu_2"),
    "I0": ("mu_of_i", "I0"),
}
# analysis.json's name of each fit (Analysis.to_dict()["fits"]) -> the Analysis field.
FIT_FIELDS = {
    "solid_fraction": "solid_fraction",
    "flowing_thickness": "flowing",
    "creep": "creep",
    "creep_displacement": "creep_displacement",
    "creep_top": "creep_top",
    "mu_of_i": "mu_of_i",
}
# Why an optional fit is absent (None) from an analysis.
ABSENT = {
    "creep_displacement": "no displacements (too few snapshots)",
    "creep_top": "not made (an analysis stored before lambda_top existed: analyze again)",
}
BALANCE_COLUMNS = ("sigma_xy_predicted", "sigma_yy_predicted")


class FitAccess:
    """The headline quantities of an object holding the paper's fits as fields
    (solid_fraction, flowing, creep, mu_of_i, creep_displacement): :class:`Analysis` and
    :class:`CoarseAnalysis`."""

    # ------------------------------------------------------------------ values
    def fit(self, name: str) -> fits.FitResult | None:
        """One fit by its analysis.json name (``solid_fraction``, ``flowing_thickness``,
        ``creep``, ``creep_displacement``, ``creep_top``, ``mu_of_i``) or field name
        (``flowing``)."""
        return getattr(self, FIT_FIELDS.get(name, name), None)

    def estimate(self, name: str) -> fits.Estimate | None:
        """A headline quantity (:data:`QUANTITIES`: phi0, y0, l_nu, h, lambda,
        lambda_displacement, lambda_top, h_velocity, mu_s, mu_2, I0) with its standard
        error; None when its fit could not be made (:meth:`reason` says why)."""
        if name not in QUANTITIES:
            raise AnalysisError(f"no quantity {name!r}; one of {', '.join(QUANTITIES)}")
        fit_name, param = QUANTITIES[name]
        result = self.fit(fit_name)
        if result is None or not result.ok or param not in result.params:
            return None
        return result.params[param]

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

    ``phi_column`` says which solid fraction the tanh fit used: ``phi_disc`` (exact disc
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
    systematics_displacement: fits.CreepSystematics | None = None
    creep_top: fits.FitResult | None = None  # lambda over the top two decades of creep
    drift: tuple[dict[str, Any], ...] = ()
    window: tuple[int, int] | None = None
    n_blocks: int = 0
    n_snapshots: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)
    coarse: CoarseAnalysis | None = None  # the same fits on coarse-grained profiles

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
            profiles = pd.read_csv(run_dir / PROFILES_CSV)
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
        return cls(
            source=str(doc.get("source", "")),
            profiles=table.drop(columns=[c for c in BALANCE_COLUMNS if c in table]),
            phi_column=str(doc.get("phi_column") or "phi_disc"),
            solid_fraction=fit("solid_fraction", "solid_fraction"),
            flowing=fit("flowing_thickness", "flowing_thickness"),
            creep=fit("creep", "creep"),
            mu_of_i=fit("mu_of_i", "mu_of_i"),
            balance=balance,
            systematics=_systematics_from_dict(doc.get("creep_systematics")),
            creep_displacement=_fit_or_none(stored.get("creep_displacement")),
            systematics_displacement=_displacement_systematics(doc),
            creep_top=_fit_or_none(stored.get("creep_top")),
            drift=tuple(doc.get("drift") or ()),
            window=(int(window[0]), int(window[1])) if window else None,
            n_blocks=int(doc.get("n_blocks") or 0),
            n_snapshots=int(doc.get("n_snapshots") or 0),
            notes=tuple(doc.get("notes") or ()),
            coarse=coarse,
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``analyze --json``: every headline number as
        {"value", "stderr"} (null with a "reason" when its fit could not be made)."""

        out: dict[str, Any] = {"source": self.source, **_headline(self)}
        out["phi_column"] = self.phi_column
        if self.balance is not None:
            out["momentum_balance"] = _balance_to_dict(self.balance)
        if self.coarse is not None:
            out["coarse_grained"] = self.coarse.to_dict()
        out["drift"] = list(self.drift)
        out["window"] = list(self.window) if self.window else None
        out["n_blocks"], out["n_snapshots"] = self.n_blocks, self.n_snapshots
        out["notes"] = list(self.notes)
        return json.loads(json.dumps(out, default=_num))


def _headline(a: Analysis | CoarseAnalysis) -> dict[str, Any]:
    """The headline numbers of a set of fits, each {"value", "stderr"} (null with a
    "reason" when its fit could not be made), the creep windows and the fits."""

    def est(result: fits.FitResult, name: str) -> dict[str, Any]:
        if result.ok and name in result.params:
            e = result.params[name]
            return {"value": _num(e.value), "stderr": _num(e.stderr)}
        return {"value": None, "stderr": None, "reason": result.reason}

    out: dict[str, Any] = {}
    for name in ("phi0", "y0", "l_nu", "h"):
        out[name] = est(a.solid_fraction, name)
    out["lambda"] = est(a.creep, "lambda")
    out["creep_window"] = list(a.creep.window) if a.creep.window else None
    sys_ = a.systematics
    out["lambda_systematic"] = _num(sys_.systematic) if sys_ is not None else None
    out["creep_systematics"] = sys_.to_dict() if sys_ is not None else None
    disp = a.creep_displacement
    if disp is None:
        disp = fits.FitResult("creep", False, reason=ABSENT["creep_displacement"])
    out["lambda_displacement"] = est(disp, "lambda")
    out["creep_displacement_window"] = list(disp.window) if disp.window else None
    sys_d = a.systematics_displacement
    out["lambda_displacement_systematic"] = _num(sys_d.systematic) if sys_d else None
    top = a.creep_top
    if top is not None:
        out["lambda_top"] = est(top, "lambda")
        out["creep_top_window"] = list(top.window) if top.window else None
    out["h_velocity"] = est(a.flowing, "h_v")
    for name in ("mu_s", "mu_2", "I0"):
        out[name] = est(a.mu_of_i, name)
    out["fits"] = {
        "solid_fraction": a.solid_fraction.to_dict(),
        "flowing_thickness": a.flowing.to_dict(),
        "creep": a.creep.to_dict(),
        "creep_displacement": disp.to_dict(),
        "mu_of_i": a.mu_of_i.to_dict(),
    }
    if top is not None:
        out["fits"]["creep_top"] = top.to_dict()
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

    ``profiles``: one row per depth (the binned profiles' y), the binned profiles' column
    names (phi_disc, vx, sigma_xy, mu, inertial_number, ...) with their errors.
    ``balance``: the momentum balance of the coarse-grained stresses, smoothed over 2 d as
    the binned one; ``balance_per_bin`` and ``binned_balance_per_bin``: both without any
    smoothing (depth by depth), over the same range (bed layers to the binned y0).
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
    systematics_displacement: fits.CreepSystematics | None = None
    creep_top: fits.FitResult | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``coarse_grained`` part of analysis.json."""
        out: dict[str, Any] = {
            "kernel": self.kernel.name, "width": self.kernel.width,
            "n_frames": self.n_frames, "n_contacts": self.n_contacts,
            "seconds": _num(self.seconds),
            **_headline(self), "phi_column": "phi_disc",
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
            n_frames=int(doc.get("n_frames") or 0),
            n_contacts=int(doc.get("n_contacts") or 0),
            seconds=_float(doc.get("seconds")),
        )


def coarse_analysis(
    snapshots: list[pd.DataFrame],
    contacts: dict[int, pd.DataFrame],
    config: SimulationConfig,
    binned: Profiles,
    kernel: Kernel,
    y_surface: float | None,
    creep_window: tuple[float, float] | None = None,
) -> CoarseAnalysis:
    """Coarse-grain a window's snapshots and contacts on the binned profiles' depths, and
    make the same fits and momentum balance as for the binned profiles. ``y_surface``: the
    binned free surface y0, the top of the balance range of both (None: the CG fit's)."""
    import time

    cell = cell_of(config)
    m = config.material
    law = ContactLaw(m.k_n, m.restitution, m.mu_g, config.protocol.timestep, config.geometry.length)
    y = binned.table["y"].to_numpy()
    refine = refinement(cell.bin_width, kernel)
    start = time.perf_counter()
    cg = coarse_grain(snapshots, contacts, y, kernel, cell.length, cell.gap, law, refine)
    seconds = time.perf_counter() - start
    table = cg.table.copy()
    derive_rheology(table, cell)
    phi_fit, flowing, creep, mu_fit = fit_profiles(table, "phi_disc", creep_window)
    top = y_surface if y_surface is not None else (phi_fit["y0"].value if phi_fit.ok else None)
    window = binned.window
    # the balance integrates the fields over depth: on depths w/2 apart at most, then
    # compared at the profile's own depths
    fine = cg.fine if cg.fine is not None else table
    fine_cell = replace(cell, bin_width=float(fine["y"].iloc[1] - fine["y"].iloc[0]))
    fine_profiles = Profiles(fine, window, cg.n_frames, cg.n_frames)
    on_y = np.isin(np.round(fine["y"].to_numpy(), 9), np.round(y, 9))
    balance = _at_depths(
        momentum_balance(fine_profiles, fine_cell, y_min=fits.BED_LAYERS, y_max=top), on_y
    )
    per_bin = _at_depths(
        momentum_balance(fine_profiles, fine_cell, fits.BED_LAYERS, top, smooth=0.0), on_y
    )
    binned_per_bin = momentum_balance(binned, cell, y_min=fits.BED_LAYERS, y_max=top, smooth=0.0)
    table, systematics = creep_diagnostics(table, creep)
    for col in BALANCE_COLUMNS:
        table[col] = balance.table[col].to_numpy()
    return CoarseAnalysis(
        kernel=kernel, profiles=table, solid_fraction=phi_fit, flowing=flowing, creep=creep,
        mu_of_i=mu_fit, balance=balance, balance_per_bin=per_bin,
        binned_balance_per_bin=binned_per_bin, systematics=systematics,
        n_frames=cg.n_frames, n_contacts=cg.n_contacts, seconds=seconds,
        creep_top=fit_creep_top(table, phi_fit),
    )  # fmt: skip


def _at_depths(balance: MomentumBalance, keep: np.ndarray) -> MomentumBalance:
    """A balance made on fine depths (its residuals are the largest misses over all of
    them), its table cut to the profile's own depths."""
    return replace(balance, table=balance.table[keep].reset_index(drop=True))


def read_contact_window(
    run_dir: Path, window: tuple[int, int], snapshots: list[pd.DataFrame]
) -> dict[int, pd.DataFrame]:
    """The contact frames of the averaging window, checked against the snapshots: the run
    must have been made with output.contacts = true (contacts.dump and the snapshots' force
    and wall columns)."""
    path = run_dir / CONTACTS_DUMP
    if not path.exists() or not snapshots or "f_sidewalls[1]" not in snapshots[0]:
        raise AnalysisError(
            f"{run_dir}: no per-contact output to coarse-grain ({CONTACTS_DUMP} and the "
            "snapshots' force columns): run with output.contacts = true"
        )
    contacts = read_contacts(path, *window)
    if not contacts:
        raise AnalysisError(f"{run_dir}/{CONTACTS_DUMP} has no frame in the window {window}")
    return contacts


def _num(x: Any) -> Any:
    x = float(x)
    return x if math.isfinite(x) else None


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
    return fits.FitResult(name, True, params, window, n, _float(doc.get("chi2_reduced")))


def _displacement_systematics(doc: dict[str, Any]) -> fits.CreepSystematics | None:
    """lambda_displacement's window systematic as stored (analysis.json keeps the number,
    not the variants)."""
    systematic, window = (
        doc.get("lambda_displacement_systematic"),
        doc.get("creep_displacement_window"),
    )
    if systematic is None or not window:
        return None
    return fits.CreepSystematics(
        rule=_estimate(doc.get("lambda_displacement")),
        window=(float(window[0]), float(window[1])), variants={},
        systematic=float(systematic),
    )  # fmt: skip


def _systematics_from_dict(doc: Any) -> fits.CreepSystematics | None:
    if not isinstance(doc, dict) or "lambda" not in doc:
        return None
    lo, hi = doc["window"]
    return fits.CreepSystematics(
        rule=_estimate(doc["lambda"]), window=(float(lo), float(hi)),
        variants={k: _estimate(v) for k, v in (doc.get("variants") or {}).items()},
        systematic=_float(doc.get("systematic")),
    )  # fmt: skip


def fit_profiles(
    table: pd.DataFrame, phi_column: str, creep_window: tuple[float, float] | None = None
) -> tuple[fits.FitResult, fits.FitResult, fits.FitResult, fits.FitResult]:
    """The four fits of one profile table (y, phi, vx and optional errors, mu, I)."""
    y = table["y"].to_numpy()
    err = table.get(f"{phi_column}_err")
    phi_fit = fits.fit_solid_fraction(y, table[phi_column], None if err is None else err)
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    vx_err = table.get("vx_err", None)
    creep = fits.fit_creep(y, table["vx"], vx_err, window=creep_window, y_surface=y_surface)
    if y_surface is not None:
        flowing = fits.flowing_thickness(y, table["vx"], y_surface)
    else:
        flowing = fits.FitResult(
            "flowing_thickness", False, reason="no free surface (phi fit failed)"
        )
    if {"mu", "inertial_number"} <= set(table.columns) and phi_fit.ok:
        mask = fits.dense_flow_mask(
            y, table[phi_column], phi_fit["phi0"].value, creep.window if creep.ok else None
        ) & (y <= y_surface)
        mu_err = table["mu_err"][mask] if "mu_err" in table else None
        mu_fit = fits.fit_mu_of_i(table["inertial_number"][mask], table["mu"][mask], mu_err)
    else:
        mu_fit = fits.FitResult(
            "mu_of_i", False, reason="no stress profiles (mu, I) or no free surface"
        )
    return phi_fit, flowing, creep, mu_fit


def creep_diagnostics(
    table: pd.DataFrame, creep: fits.FitResult, column: str = "vx"
) -> tuple[pd.DataFrame, fits.CreepSystematics | None]:
    """The table with the local decay length of ``column`` (``decay_length``,
    ``decay_length_err``, with a ``_disp`` suffix for vx_disp: 1/(d ln V_x/dy) over a
    sliding 4 d window) and lambda's dependence on the fit window
    (:func:`fits.creep_systematics`)."""
    y, vx = table["y"].to_numpy(), table[column].to_numpy()
    err = table[f"{column}_err"].to_numpy() if f"{column}_err" in table else None
    decay = fits.local_decay_length(y, vx, err, span=DECAY_SPAN)
    suffix = "" if column == "vx" else "_disp"
    table = table.assign(
        **{f"decay_length{suffix}": decay.length, f"decay_length{suffix}_err": decay.length_err}
    )
    return table, fits.creep_systematics(y, vx, err, creep)


def fit_creep_displacement(
    table: pd.DataFrame, phi_fit: fits.FitResult, creep_window: tuple[float, float] | None
) -> fits.FitResult | None:
    """The creep fit on the displacement velocity vx_disp (None without that column)."""
    if "vx_disp" not in table:
        return None
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    return fits.fit_creep(
        table["y"].to_numpy(), table["vx_disp"], table["vx_disp_err"], window=creep_window,
        y_surface=y_surface,
    )  # fmt: skip


def fit_creep_top(table: pd.DataFrame, phi_fit: fits.FitResult) -> fits.FitResult:
    """lambda over the top of the creep zone: V_x from 2% of its surface value down two
    decades, right under the flowing layer (:func:`fits.upper_creep_window`). The paper
    gives no fit window; this reading takes the same span of V_x at every angle, so that
    neither the bed nor the noise floor of a slow deep creep enters lambda (the headline
    ``lambda`` takes the longest such run instead, as deep as the data allow)."""
    y, vx = table["y"].to_numpy(), table["vx"].to_numpy()
    err = table["vx_err"].to_numpy() if "vx_err" in table else None
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    window = fits.upper_creep_window(y, vx, err, y_surface=y_surface)
    if window is None:
        return fits.FitResult(
            "creep", False,
            reason="no top of the creep zone: fewer than 4 bins from 2% of the surface "
            "V_x down two decades, above the bed and the noise floor",
        )  # fmt: skip
    return fits.fit_creep(y, vx, err, window=window, y_surface=y_surface)


def analyze_table(
    table: pd.DataFrame, source: str = "table", creep_window: tuple[float, float] | None = None
) -> Analysis:
    """Fits of a user's table: columns y (d), phi, vx, optionally vx_err, phi_err."""
    missing = {"y", "phi", "vx"} - set(table.columns)
    if missing:
        raise AnalysisError(
            f"{source}: the table needs columns y, phi, vx (missing {sorted(missing)})"
        )
    table = table.sort_values("y").reset_index(drop=True)
    phi_fit, flowing, creep, mu_fit = fit_profiles(table, "phi", creep_window)
    table, systematics = creep_diagnostics(table, creep)
    return Analysis(
        source, table, "phi", phi_fit, flowing, creep, mu_fit, systematics=systematics,
        creep_top=fit_creep_top(table, phi_fit),
    )  # fmt: skip


def cell_of(config: SimulationConfig) -> Cell:
    theta = config.protocol.theta_rad
    return Cell(
        length=config.geometry.length,
        gap=config.geometry.gap,
        bin_width=config.output.bin_width,
        rho_s=contact.grain_density(config.material.mass_model),
        gravity=(math.sin(theta), -math.cos(theta)),
        timestep=config.protocol.timestep,
    )


def averaging_window(
    config: SimulationConfig,
    summary: dict[str, Any],
    steps: np.ndarray,
) -> tuple[tuple[int, int], str | None]:
    """The run's averaging window (from summary.json), or, for a run that has none (not
    finished, arrested, not steady), its last average_steps, with a note."""
    window = (summary.get("steps") or {}).get("averaging_window")
    if window:
        return (int(window[0]), int(window[1])), None
    last = int(steps.max())
    first = max(
        int(steps.min()) - config.protocol.block_steps, last - config.protocol.average_steps
    )
    return (first, last), (
        f"the run has no averaging window (status {summary.get('status')}); "
        f"using its last blocks ({first}, {last}]"
    )


def analyze_run_dir(
    run_dir: str | Path,
    creep_window: tuple[float, float] | None = None,
    kernel: Kernel | None = None,
) -> Analysis:
    """Profiles, fits and momentum balance of a run directory's averaging window; with a
    ``kernel``, the same on kernel coarse-grained profiles too (``Analysis.coarse``; needs
    a run made with output.contacts = true)."""
    run_dir = Path(run_dir)
    if not (run_dir / rundir.CONFIG).exists() or not (run_dir / "profiles.dat").exists():
        raise AnalysisError(
            f"{run_dir}: not a run directory with profiles (config.toml, profiles.dat)"
        )
    config = load_config(run_dir / rundir.CONFIG)
    summary = rundir.read_json(run_dir / rundir.SUMMARY) or {}
    chunks = read_ave_chunk(run_dir / "profiles.dat")
    if chunks.empty:
        raise AnalysisError(f"{run_dir}/profiles.dat holds no profile block yet")
    window, note = averaging_window(config, summary, chunks["step"].to_numpy())
    notes = [note] if note else []
    dump = run_dir / "grains.dump"
    snapshots = read_snapshots(dump, *window) if dump.exists() else []
    cell = cell_of(config)
    profiles = build_profiles(chunks, cell, window, snapshots)
    phi_column = "phi_disc" if snapshots else "phi_disc_centre"
    if not snapshots:
        notes.append(
            "no snapshots in the window: phi counts each disc at its centre "
            "(layering shows in bins narrower than d)"
        )
    phi_fit, flowing, creep, mu_fit = fit_profiles(profiles.table, phi_column, creep_window)
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    balance = momentum_balance(profiles, cell, y_min=fits.BED_LAYERS, y_max=y_surface)
    table, systematics = creep_diagnostics(profiles.table, creep)
    creep_disp = fit_creep_displacement(table, phi_fit, creep_window)
    sys_disp = None
    if creep_disp is not None:
        table, sys_disp = creep_diagnostics(table, creep_disp, "vx_disp")
    drift = window_drift(chunks, cell, window, snapshots, creep.window if creep.ok else None)
    coarse = None
    if kernel is not None:
        contacts = read_contact_window(run_dir, window, snapshots)
        coarse = coarse_analysis(
            snapshots, contacts, config, profiles, kernel, y_surface, creep_window
        )
    return Analysis(
        source=str(run_dir), profiles=table, phi_column=phi_column,
        solid_fraction=phi_fit, flowing=flowing, creep=creep, mu_of_i=mu_fit,
        balance=balance, systematics=systematics, creep_displacement=creep_disp,
        systematics_displacement=sys_disp, creep_top=fit_creep_top(table, phi_fit),
        drift=drift, window=window, n_blocks=profiles.n_blocks,
        n_snapshots=profiles.n_snapshots, notes=tuple(notes), coarse=coarse,
    )  # fmt: skip


def window_drift(
    chunks: pd.DataFrame,
    cell: Cell,
    window: tuple[int, int],
    snapshots: list[pd.DataFrame],
    creep_window: tuple[float, float] | None,
    parts: int = DRIFT_PARTS,
) -> tuple[dict[str, Any], ...]:
    """h, h_v and lambda over successive parts of the averaging window (each a whole
    number of blocks): a steady flow gives the same values within their errors, a creep
    zone still settling gives a lambda that drifts. lambda is fitted over the full
    window's creep window in every part, so that only time changes."""
    steps = np.unique(chunks["step"][(chunks["step"] > window[0]) & (chunks["step"] <= window[1])])
    if len(steps) < 2 * parts:
        return ()
    edges = [window[0], *(int(steps[len(steps) * k // parts - 1]) for k in range(1, parts + 1))]
    out = []
    for lo, hi in itertools.pairwise(edges):
        part_snaps = [f for f in snapshots if lo < f.attrs["step"] <= hi]
        profiles = build_profiles(chunks, cell, (lo, hi), part_snaps or None)
        column = "phi_disc" if part_snaps else "phi_disc_centre"
        phi_fit, flowing, creep, _ = fit_profiles(profiles.table, column, creep_window)

        def est(fit: fits.FitResult, name: str) -> dict[str, Any]:
            if fit.ok and name in fit.params:
                return {"value": _num(fit[name].value), "stderr": _num(fit[name].stderr)}
            return {"value": None, "stderr": None}

        out.append({
            "window": [lo, hi], "n_blocks": profiles.n_blocks, "h": est(phi_fit, "h"),
            "h_velocity": est(flowing, "h_v"), "lambda": est(creep, "lambda"),
        })  # fmt: skip
    return tuple(out)


PRECISION_QUANTITIES = ("phi0", "h", "lambda")


def precision(
    run_dir: str | Path, config: SimulationConfig, window: tuple[int, int]
) -> dict[str, float]:
    """Relative standard errors of phi0, h and lambda over the blocks in ``window`` of a
    run still running (inf for a quantity whose fit fails): what the engine's
    steady.target_rel_error compares against."""
    run_dir = Path(run_dir)
    chunks = read_ave_chunk(run_dir / "profiles.dat")
    dump = run_dir / "grains.dump"
    snapshots = read_snapshots(dump, *window) if dump.exists() else []
    try:
        profiles = build_profiles(chunks, cell_of(config), window, snapshots)
    except AnalysisError:
        return dict.fromkeys(PRECISION_QUANTITIES, math.inf)
    column = "phi_disc" if snapshots else "phi_disc_centre"
    phi_fit, _, creep, _ = fit_profiles(profiles.table, column)
    out = {}
    for name, fit in (("phi0", phi_fit), ("h", phi_fit), ("lambda", creep)):
        ok = fit.ok and name in fit.params and fit[name].value > 0
        out[name] = fit[name].stderr / fit[name].value if ok else math.inf
    return out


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


def format_report(analysis: Analysis) -> str:
    """A readable account of an analysis for the terminal."""
    d = analysis.to_dict()
    lines = [f"analysis of {analysis.source}"]
    if analysis.window:
        lines.append(
            f"averaging window: steps ({analysis.window[0]}, {analysis.window[1]}], "
            f"{analysis.n_blocks} blocks, {analysis.n_snapshots} snapshots"
        )
    lines.append(f"solid fraction fitted: {analysis.phi_column}")

    def row(label: str, key: str, unit: str = "") -> str:
        v = d[key]
        if v["value"] is None:
            return f"  {label:34s} cannot fit: {v['reason']}"
        err = "" if v["stderr"] is None else f" +- {v['stderr']:.3g}"
        return f"  {label:34s} {v['value']:.4g}{err} {unit}".rstrip()

    lines += [
        row("phi0 (bulk solid fraction)", "phi0"),
        row("y0 (free surface)", "y0", "d"),
        row("l_nu (tanh width)", "l_nu", "d"),
        row("h = 2 l_nu", "h", "d"),
        row("h_v (flowing layer from V_x)", "h_velocity", "d"),
        row("lambda (creep length)", "lambda", "d"),
    ]
    if d["creep_window"]:
        lo, hi = d["creep_window"]
        lines.append(f"  {'creep window':34s} {lo:.3g} <= y <= {hi:.3g} d")
    lines.append(row("lambda from displacements", "lambda_displacement", "d"))
    if d["creep_displacement_window"]:
        lo, hi = d["creep_displacement_window"]
        sys_d = d["lambda_displacement_systematic"]
        extra = f", window systematic +- {sys_d:.3g} d" if sys_d is not None else ""
        lines.append(f"  {'  its creep window':34s} {lo:.3g} <= y <= {hi:.3g} d{extra}")
    if d["creep_systematics"]:
        parts = ", ".join(
            f"{k} {v['value']:.3g}" for k, v in d["creep_systematics"]["variants"].items()
        )
        lines.append(
            f"  {'lambda systematic (window)':34s} +- {d['lambda_systematic']:.3g} d ({parts})"
        )
    if "lambda_top" in d:
        lines.append(row("lambda, top two decades of creep", "lambda_top", "d"))
        if d["creep_top_window"]:
            lo, hi = d["creep_top_window"]
            lines.append(f"  {'  its creep window':34s} {lo:.3g} <= y <= {hi:.3g} d")
    lines += [row("mu_s", "mu_s"), row("mu_2", "mu_2"), row("I0", "I0")]
    if "momentum_balance" in d:
        mb = d["momentum_balance"]
        lines += [
            f"  {'momentum balance: measured/predicted':34s} tau {mb['mean_ratio_xy']:.3f}, "
            f"P {mb['mean_ratio_yy']:.3f} (means from the bed layers to y0)",
            f"  {'momentum balance residual':34s} xy {mb['residual_xy']:.3g}, "
            f"yy {mb['residual_yy']:.3g} (max |measured - predicted|, both averaged over "
            f"{mb['smooth']:g} d, / max |predicted|)",
            f"  {'sidewalls carry':34s} {mb['wall_share_x']:.1%} of the weight along x, "
            f"{mb['wall_share_y']:.1%} along y",
        ]
    if analysis.coarse is not None:
        lines += _side_by_side(analysis, analysis.coarse)
    lines += [f"note: {n}" for n in analysis.notes]
    return "\n".join(lines) + "\n"


SIDE_BY_SIDE = (
    ("phi0", "phi0", ""), ("y0", "y0", "d"), ("l_nu", "l_nu", "d"), ("h = 2 l_nu", "h", "d"),
    ("h_v", "h_velocity", "d"), ("lambda", "lambda", "d"),
    ("lambda, top 2 decades", "lambda_top", "d"), ("mu_s", "mu_s", ""),
    ("mu_2", "mu_2", ""), ("I0", "I0", ""),
)  # fmt: skip


def _side_by_side(analysis: Analysis, coarse: CoarseAnalysis) -> list[str]:
    """The fits of the binned and the coarse-grained profiles, one quantity a row."""
    k = coarse.kernel
    rate = (
        f"; {coarse.n_frames / coarse.seconds:.3g} frames/s, "
        f"{coarse.n_contacts / coarse.seconds:.3g} contacts/s"
        if coarse.seconds > 0
        else ""
    )
    lines = [
        f"coarse-grained profiles: {k.name} kernel, w = {k.width:g} d, "
        f"{coarse.n_frames} frames, {coarse.n_contacts} contacts{rate}",
        f"  {'quantity':22s} {'binned':>22s} {'coarse-grained':>22s}",
    ]

    def cell(side: FitAccess, key: str, unit: str) -> str:
        e = side.estimate(key)
        if e is None:
            return "-"
        return f"{e.value:.4g} +- {e.stderr:.2g} {unit}".rstrip()

    for label, key, unit in SIDE_BY_SIDE:
        lines.append(
            f"  {label:22s} {cell(analysis, key, unit):>22s} {cell(coarse, key, unit):>22s}"
        )
    pairs = (
        ("balance residual xy", analysis.balance, coarse.balance, "residual_xy", "2 d"),
        ("balance residual yy", analysis.balance, coarse.balance, "residual_yy", "2 d"),
        ("  per depth, xy", coarse.binned_balance_per_bin, coarse.balance_per_bin,
         "residual_xy", "none"),
        ("  per depth, yy", coarse.binned_balance_per_bin, coarse.balance_per_bin,
         "residual_yy", "none"),
    )  # fmt: skip
    for label, binned, cg, attr, smooth in pairs:
        b = f"{getattr(binned, attr):.3g}" if binned is not None else "-"
        c = f"{getattr(cg, attr):.3g}" if cg is not None else "-"
        lines.append(f"  {label:22s} {b:>22s} {c:>22s}   (smoothing {smooth})")
    return lines


# Columns of a profile table that must hold finite numbers, and those that are standard
# errors (> 0: the fits weight by 1/err^2).
TABLE_NUMBERS = ("y", "phi", "vx", "mu", "inertial_number")
TABLE_ERRORS = ("vx_err", "phi_err", "mu_err")


def read_profile_table(path: str | Path) -> pd.DataFrame:
    """A profile table for ``analyze``, read strictly: UTF-8 CSV, a header and at least
    one row, every row as long as the header (a ragged row would shift columns), finite
    numbers in the columns the fits use, standard errors > 0. AnalysisError otherwise."""
    import csv

    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise AnalysisError(f"{path}: not a text (UTF-8) CSV table") from None
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot be read: {exc.strerror}") from None
    try:
        rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), 1) if row]
    except csv.Error as exc:
        raise AnalysisError(f"{path}: not a CSV table ({exc})") from None
    if not rows:
        raise AnalysisError(f"{path}: the table is empty (no header, no rows)")
    (_, header), body = rows[0], rows[1:]
    header = [name.strip() for name in header]
    if not body:
        raise AnalysisError(f"{path}: the table has a header but no rows")
    if len(set(header)) != len(header):
        raise AnalysisError(f"{path}: the header names a column twice: {','.join(header)}")
    for line, row in body:
        if len(row) != len(header):
            raise AnalysisError(
                f"{path}: line {line} has {len(row)} fields where the header has "
                f"{len(header)} (a ragged table)"
            )
    table = pd.DataFrame([row for _, row in body], columns=header)
    for name in (*TABLE_NUMBERS, *TABLE_ERRORS):
        if name not in table:
            continue
        values = pd.to_numeric(table[name].str.strip(), errors="coerce")
        bad = ~pd.Series(values.map(math.isfinite), index=table.index, dtype=bool)
        if name in TABLE_ERRORS:
            bad |= values.fillna(0) <= 0
        if bad.any():
            i = int(bad.to_numpy().argmax())
            rule = (
                "must be > 0 (a standard error)"
                if name in TABLE_ERRORS
                else "must be a finite number"
            )
            raise AnalysisError(
                f"{path}: line {body[i][0]}: {name} = {table[name].iloc[i]!r} {rule}"
            )
        table[name] = values
    return table
