"""The measurements of one run (or of a profile table from anywhere): profiles, the
paper's fits and the momentum balance, made into one
:class:`~lammps_heap.analysis.results.Analysis`.

Reading a run directory is the only side effect (:func:`analyze_run_dir`,
:func:`precision`); everything else is pure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import replace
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
from lammps_heap.analysis.results import (
    ANALYSIS,
    BALANCE_COLUMNS,
    PROFILES_CSV,
    QUANTITIES,
    RENAMED_COLUMNS,
    Analysis,
    CoarseAnalysis,
    _num,
    stated_estimate,
)
from lammps_heap.analysis.stats import jackknife_error
from lammps_heap.config import SimulationConfig, contact, load_config
from lammps_heap.errors import AnalysisError
from lammps_heap.outputs import read_ave_chunk, read_contacts, read_snapshots
from lammps_heap.rundir import raw
from lammps_heap.rundir.files import CONTACTS as CONTACTS_DUMP

# The 2D solid fraction the tanh fit (h, phi0) uses, of those measured from snapshots
# (lammps_heap.analysis.profiles, module doc). Default: the mid-plane section, the one
# nearest the paper's phi0 ~ 0.8 (64 deg, mu_w 0.6, 2670 grains: projected 0.873, covered
# 0.855, mid-plane 0.775; docs/analysis.md). Without snapshots: phi_disc_centre.
SOLID_FRACTIONS = ("midplane", "projected", "covered")
SOLID_FRACTION = "midplane"
JACKKNIFE_GROUPS = 5  # groups of consecutive blocks of the averaging window (docs/analysis.md)
DRIFT_PARTS = 3  # successive parts of the averaging window for the drift check
DECAY_SPAN = 4.0  # d: sliding window of the local decay length of V_x (about 8 bins)


def coarse_analysis(
    snapshots: list[pd.DataFrame],
    contacts: dict[int, pd.DataFrame],
    config: SimulationConfig,
    binned: Profiles,
    kernel: Kernel,
    y_surface: float | None,
    creep_window: tuple[float, float] | None = None,
) -> CoarseAnalysis:
    """Coarse-grain a window's snapshots and contacts at the binned profiles' heights, and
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
    phi_fit, flowing, creep, mu_fit = fit_profiles(table, "phi_projected", creep_window)
    top = y_surface if y_surface is not None else (phi_fit["y0"].value if phi_fit.ok else None)
    window = binned.window
    # the balance integrates the fields over y: at heights w/2 apart at most, then
    # compared at the profile's own heights
    fine = cg.fine if cg.fine is not None else table
    fine_cell = replace(cell, bin_width=float(fine["y"].iloc[1] - fine["y"].iloc[0]))
    fine_profiles = Profiles(fine, window, cg.n_frames, cg.n_frames)
    on_y = np.isin(np.round(fine["y"].to_numpy(), 9), np.round(y, 9))
    balance = _at_heights(
        momentum_balance(fine_profiles, fine_cell, y_min=fits.BED_LAYERS, y_max=top), on_y
    )
    per_bin = _at_heights(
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
        creep_top=fit_creep_top(table, phi_fit), creep_below_h=fit_creep_below_h(table, phi_fit),
    )  # fmt: skip


def _at_heights(balance: MomentumBalance, keep: np.ndarray) -> MomentumBalance:
    """A balance made at fine heights (its residuals are the largest misses over all of
    them), its table cut to the profile's own heights."""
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
        i_err = table["inertial_number_err"][mask] if "inertial_number_err" in table else None
        mu_fit = fits.fit_mu_of_i(table["inertial_number"][mask], table["mu"][mask], mu_err, i_err)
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


def fit_creep_below_h(table: pd.DataFrame, phi_fit: fits.FitResult) -> fits.FitResult:
    """lambda in the paper's reading: the exponential fit from the base of the flowing
    layer, y0 - h (the tanh fit of phi), down to where V_x has fallen by a factor 100
    (:func:`fits.below_flow_window`)."""
    if not phi_fit.ok:
        return fits.FitResult("creep", False, reason="no flowing layer (the phi fit failed)")
    y, vx = table["y"].to_numpy(), table["vx"].to_numpy()
    err = table["vx_err"].to_numpy() if "vx_err" in table else None
    base = phi_fit["y0"].value - phi_fit["h"].value
    window = fits.below_flow_window(y, vx, err, base)
    if window is None:
        return fits.FitResult(
            "creep", False,
            reason=f"no creep below the flowing layer: fewer than 4 bins from y0 - h = "
            f"{base:.3g} d down a factor 100 in V_x, above the bed and the noise floor",
        )  # fmt: skip
    return fits.fit_creep(y, vx, err, window=window)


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
    found = table_fits(table, "phi", creep_window)
    table, systematics = creep_diagnostics(table, found["creep"])
    return Analysis(
        source, table, "phi", found["solid_fraction"], found["flowing"],
        found["creep"], found["mu_of_i"], systematics=systematics,
        creep_top=found["creep_top"], creep_below_h=found["creep_below_h"],
        window_systematics=window_systematics(table, found),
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


def phi_column_of(table: pd.DataFrame, solid_fraction: str = SOLID_FRACTION) -> str:
    """The column the tanh fit takes: ``phi_<solid_fraction>`` when the table has it
    (profiles with snapshots), else the projected sum (a profiles.csv written before the
    others existed), else ``phi_disc_centre`` (no snapshots)."""
    if solid_fraction not in SOLID_FRACTIONS:
        raise AnalysisError(
            f"solid_fraction = {solid_fraction!r}: must be one of {', '.join(SOLID_FRACTIONS)}"
        )
    for column in (f"phi_{solid_fraction}", "phi_projected", "phi_disc_centre"):
        if column in table:
            return column
    raise AnalysisError("the profiles have no solid-fraction column")


def fit_each_solid_fraction(table: pd.DataFrame) -> dict[str, fits.FitResult]:
    """The tanh fit of each measured 2D solid fraction (phi0 by each definition)."""
    out = {}
    for name in SOLID_FRACTIONS:
        column = f"phi_{name}"
        if column in table:
            err = table.get(f"{column}_err")
            out[name] = fits.fit_solid_fraction(
                table["y"].to_numpy(), table[column], None if err is None else err
            )
    return out


def analyze_run_dir(
    run_dir: str | Path,
    creep_window: tuple[float, float] | None = None,
    kernel: Kernel | None = None,
    solid_fraction: str = SOLID_FRACTION,
) -> Analysis:
    """Profiles, fits and momentum balance of a run directory's averaging window; with a
    ``kernel``, the same on kernel coarse-grained profiles too (``Analysis.coarse``; needs
    a run made with output.contacts = true). ``solid_fraction``: the 2D solid fraction the
    tanh fit takes (:data:`SOLID_FRACTIONS`)."""
    run_dir = Path(run_dir)
    if (
        (run_dir / rundir.CONFIG).exists()
        and not raw.has_profiles(run_dir)
        and (run_dir / PROFILES_CSV).exists()
        and kernel is None
    ):
        return refit_stored_profiles(run_dir, creep_window, solid_fraction)
    if not (run_dir / rundir.CONFIG).exists() or not raw.has_profiles(run_dir):
        raise AnalysisError(
            f"{run_dir}: not a run directory with profiles (config.toml, and profiles.dat "
            f"or its archive {raw.ARCHIVES[raw.PROFILES]})"
        )
    config = load_config(run_dir / rundir.CONFIG)
    summary = rundir.read_json(run_dir / rundir.SUMMARY) or {}
    with raw.raw_files(run_dir) as files:
        profiles_dat = files[raw.PROFILES]
        assert profiles_dat is not None  # has_profiles said so
        chunks = read_ave_chunk(profiles_dat)
        if chunks.empty:
            raise AnalysisError(f"{run_dir}/profiles.dat holds no profile block yet")
        window, note = averaging_window(config, summary, chunks["step"].to_numpy())
        dump = files[raw.SNAPSHOTS]
        snapshots = read_snapshots(dump, *window) if dump is not None else []
    notes = [note] if note else []
    cell = cell_of(config)
    profiles = build_profiles(chunks, cell, window, snapshots)
    phi_column = phi_column_of(profiles.table, solid_fraction)
    if not snapshots:
        notes.append(
            "no snapshots in the window: phi counts each disc at its centre "
            "(layering shows in bins narrower than d)"
        )
    found = table_fits(profiles.table, phi_column, creep_window)
    phi_fit, creep = found["solid_fraction"], found["creep"]
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    balance = momentum_balance(profiles, cell, y_min=fits.BED_LAYERS, y_max=y_surface)
    table, systematics = creep_diagnostics(profiles.table, creep)
    creep_disp = fit_creep_displacement(table, phi_fit, creep_window)
    if creep_disp is not None:
        table, _ = creep_diagnostics(table, creep_disp, "vx_disp")
    readings = {**found, "creep_displacement": creep_disp}
    drift = window_drift(
        chunks, cell, window, snapshots, creep.window if creep.ok else None, phi_column
    )
    jackknife = block_jackknife(chunks, cell, window, snapshots, profiles.table, phi_column,
                                creep_window)  # fmt: skip
    coarse = None
    if kernel is not None:
        contacts = read_contact_window(run_dir, window, snapshots)
        coarse = coarse_analysis(
            snapshots, contacts, config, profiles, kernel, y_surface, creep_window
        )
    return Analysis(
        source=str(run_dir), profiles=table, phi_column=phi_column,
        solid_fraction=phi_fit, flowing=found["flowing"], creep=creep,
        mu_of_i=found["mu_of_i"], balance=balance, systematics=systematics,
        creep_displacement=creep_disp, creep_top=found["creep_top"],
        creep_below_h=found["creep_below_h"], jackknife=jackknife,
        solid_fractions=fit_each_solid_fraction(table),
        window_systematics=window_systematics(table, readings),
        drift=drift, window=window, n_blocks=profiles.n_blocks,
        n_snapshots=profiles.n_snapshots, notes=tuple(notes), coarse=coarse,
    )  # fmt: skip


REFIT_NOTE = (
    "refitted from profiles.csv: the raw data (profile blocks, snapshots) are gone, so "
    "these errors have no time-block jackknife and phi0 is the projected disc sum's only "
    "(no mid-plane or covered fraction)"
)


def refit_stored_profiles(
    run_dir: str | Path,
    creep_window: tuple[float, float] | None = None,
    solid_fraction: str = SOLID_FRACTION,
) -> Analysis:
    """The analysis of a run directory whose raw data are gone, from its profiles.csv:
    every fit, reading, window systematic, the bed check, mu(I) and the momentum balance
    made again from the stored profile means and errors; what needs the blocks or the
    snapshots (the jackknife, the drift over the window's thirds, the other solid
    fractions, displacements) is taken from the stored analysis.json where it was made
    (drift, the displacement fit) or left out, and the notes say so."""
    run_dir = Path(run_dir)
    config = load_config(run_dir / rundir.CONFIG)
    stored = rundir.read_json(run_dir / ANALYSIS) or {}
    table = pd.read_csv(run_dir / PROFILES_CSV).rename(columns=RENAMED_COLUMNS)
    table = table.drop(columns=[c for c in BALANCE_COLUMNS if c in table])
    cell = cell_of(config)
    derive_rheology(table, cell)
    phi_column = phi_column_of(table, solid_fraction)
    found = table_fits(table, phi_column, creep_window)
    phi_fit = found["solid_fraction"]
    y_surface = phi_fit["y0"].value if phi_fit.ok else None
    window = stored.get("window")
    window = (int(window[0]), int(window[1])) if window else None
    n_blocks = int(stored.get("n_blocks") or 0)
    profiles = Profiles(table, window or (0, 0), n_blocks, int(stored.get("n_snapshots") or 0))
    balance = momentum_balance(profiles, cell, y_min=fits.BED_LAYERS, y_max=y_surface)
    table, systematics = creep_diagnostics(table, found["creep"])
    creep_disp = fit_creep_displacement(table, phi_fit, creep_window)
    if creep_disp is not None:
        table, _ = creep_diagnostics(table, creep_disp, "vx_disp")
    notes = [n for n in stored.get("notes") or () if "analyze again" not in n and n != REFIT_NOTE]
    return Analysis(
        source=str(run_dir), profiles=table, phi_column=phi_column,
        solid_fraction=phi_fit, flowing=found["flowing"], creep=found["creep"],
        mu_of_i=found["mu_of_i"], balance=balance, systematics=systematics,
        creep_displacement=creep_disp, creep_top=found["creep_top"],
        creep_below_h=found["creep_below_h"],
        solid_fractions=fit_each_solid_fraction(table),
        window_systematics=window_systematics(table, {**found, "creep_displacement": creep_disp}),
        drift=tuple(stored.get("drift") or ()), window=window, n_blocks=n_blocks,
        n_snapshots=profiles.n_snapshots, notes=(*notes, REFIT_NOTE),
    )  # fmt: skip


def window_systematics(
    table: pd.DataFrame, readings: Mapping[str, fits.FitResult | None]
) -> dict[str, float]:
    """Each lambda reading's window systematic (:func:`fits.creep_systematics`: half the
    range of lambda over its window and the window's halves and central two thirds)."""
    columns = {"creep_displacement": "vx_disp"}
    out = {}
    for name, fit_name in (
        ("lambda", "creep"), ("lambda_top", "creep_top"), ("lambda_below_h", "creep_below_h"),
        ("lambda_displacement", "creep_displacement"),
    ):  # fmt: skip
        fit, column = readings.get(fit_name), columns.get(fit_name, "vx")
        if fit is None or column not in table:
            continue
        err = table.get(f"{column}_err")
        sys_ = fits.creep_systematics(
            table["y"].to_numpy(), table[column].to_numpy(),
            None if err is None else err.to_numpy(), fit,
        )  # fmt: skip
        if sys_ is not None:
            out[name] = sys_.systematic
    return out


# The quantities whose errors include the time-block jackknife (lambda_displacement has
# its own error, from sub-windows of the displacements; phi0 by each definition is the
# fit's alone, beside the jackknifed phi0 of the definition the tanh fit takes).
JACKKNIFE_QUANTITIES = tuple(
    q for q in QUANTITIES if q != "lambda_displacement" and not q.startswith("phi0_")
)


def table_fits(
    table: pd.DataFrame, phi_column: str, creep_window: tuple[float, float] | None = None
) -> dict[str, fits.FitResult]:
    """Every fit of one profile table but the displacement fit, by its Analysis field name
    (the values of results.FIT_FIELDS)."""
    phi_fit, flowing, creep, mu_fit = fit_profiles(table, phi_column, creep_window)
    return {
        "solid_fraction": phi_fit, "flowing": flowing, "creep": creep,
        "creep_top": fit_creep_top(table, phi_fit),
        "creep_below_h": fit_creep_below_h(table, phi_fit), "mu_of_i": mu_fit,
    }  # fmt: skip


def block_jackknife(
    chunks: pd.DataFrame,
    cell: Cell,
    window: tuple[int, int],
    snapshots: list[pd.DataFrame],
    full: pd.DataFrame,
    phi_column: str,
    creep_window: tuple[float, float] | None = None,
    groups: int = JACKKNIFE_GROUPS,
) -> dict[str, float]:
    """The jackknife standard error of every headline quantity over groups of consecutive
    blocks of the averaging window (:func:`lammps_heap.analysis.stats.jackknife_error`):
    the whole measurement (profiles, window rules, fits) is redone with one group of
    blocks, and the snapshots taken during it, left out. It sees what the fits' errors
    cannot: the bins of a profile are not independent (a collective slip moves many
    heights at once) and a window rule may move with the data. The partial profiles are
    weighted with the full window's errors. {} with fewer blocks than groups."""
    in_window = (chunks["step"] > window[0]) & (chunks["step"] <= window[1])
    steps = np.unique(chunks["step"][in_window])
    if groups < 2 or len(steps) < groups:
        return {}
    edges = [window[0], *(int(part[-1]) for part in np.array_split(steps, groups))]
    errors = [c for c in full.columns if c.endswith("_err")]
    samples: dict[str, list[float]] = {q: [] for q in JACKKNIFE_QUANTITIES}
    for lo, hi in itertools.pairwise(edges):
        left_out = (chunks["step"] > lo) & (chunks["step"] <= hi)
        snaps = [f for f in snapshots if not lo < f.attrs["step"] <= hi]
        part = build_profiles(chunks[~left_out], cell, window, snaps or None, errors=False)
        table = part.table.assign(**{c: full[c].to_numpy() for c in errors if c in part.table})
        column = phi_column if phi_column in table else "phi_disc_centre"
        found = table_fits(table, column, creep_window)
        for q in JACKKNIFE_QUANTITIES:
            fit_name, param = QUANTITIES[q]
            fit = found[fit_name]
            ok = fit.ok and param in fit.params
            samples[q].append(fit.params[param].value if ok else math.nan)
    return {q: jackknife_error(v) for q, v in samples.items()}


def window_drift(
    chunks: pd.DataFrame,
    cell: Cell,
    window: tuple[int, int],
    snapshots: list[pd.DataFrame],
    creep_window: tuple[float, float] | None,
    phi_column: str = f"phi_{SOLID_FRACTION}",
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
        column = phi_column if part_snaps else "phi_disc_centre"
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


PRECISION_QUANTITIES = ("phi0", "h")  # and the lambda of steady.target_reading


def window_estimates(
    run_dir: str | Path,
    config: SimulationConfig,
    window: tuple[int, int],
    names: tuple[str, ...],
    solid_fraction: str = SOLID_FRACTION,
) -> dict[str, fits.Estimate | None]:
    """The stated estimates (value, standard error) of the quantities ``names`` (keys of
    QUANTITIES: phi0, h, lambda_below_h, ...) over the blocks in ``window`` of a run still
    running, as the analysis states them: the larger of the fit's and the time-block
    jackknife's error (None for a quantity whose fit fails)."""
    run_dir = Path(run_dir)
    chunks = read_ave_chunk(run_dir / raw.PROFILES)
    dump = run_dir / raw.SNAPSHOTS
    snapshots = read_snapshots(dump, *window) if dump.exists() else []
    cell = cell_of(config)
    try:
        profiles = build_profiles(chunks, cell, window, snapshots)
    except AnalysisError:
        return dict.fromkeys(names)
    column = phi_column_of(profiles.table, solid_fraction)
    found = table_fits(profiles.table, column)
    jack = block_jackknife(chunks, cell, window, snapshots, profiles.table, column)
    out: dict[str, fits.Estimate | None] = {}
    for name in names:
        fit_name, param = QUANTITIES[name]
        out[name] = stated_estimate(found[fit_name], param, jack.get(name, math.nan))
    return out


def precision(
    run_dir: str | Path,
    config: SimulationConfig,
    window: tuple[int, int],
    solid_fraction: str = SOLID_FRACTION,
) -> dict[str, float]:
    """Relative standard errors of phi0, h and the lambda reading config.steady.
    target_reading over the blocks in ``window`` of a run still running (inf for a
    quantity whose fit fails): what the engine's steady.target_rel_error compares
    against (:func:`window_estimates`)."""
    names = (*PRECISION_QUANTITIES, config.steady.target_reading)
    found = window_estimates(run_dir, config, window, names, solid_fraction)
    return {
        name: est.stderr / est.value if est is not None and est.value > 0 else math.inf
        for name, est in found.items()
    }
