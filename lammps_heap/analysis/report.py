"""A readable account of an analysis for the terminal (``lammps-heap analyze``)."""

from __future__ import annotations

from lammps_heap.analysis.results import FIT_FIELDS, Analysis, CoarseAnalysis, FitAccess


def misfits(analysis: FitAccess) -> list[tuple[str, str]]:
    """(fit name, sentence) for every fit whose chi^2/dof with the stated errors is far
    from 1 (:attr:`~lammps_heap.analysis.fits.FitResult.misfit`)."""
    out = []
    for name in FIT_FIELDS:
        fit = analysis.fit(name)
        if fit is not None and fit.misfit:
            out.append((name, fit.misfit))
    return out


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
    ]

    def reading(label: str, name: str, key: str, rule: str) -> None:
        if name not in d:
            return
        lines.append(row(label, name, "d"))
        if d.get(key):
            lo, hi = d[key]
            sys_ = d.get(f"{name}_systematic")
            extra = f"; window systematic +- {sys_:.3g} d" if sys_ is not None else ""
            lines.append(f"  {'  its window':34s} {lo:.3g} <= y <= {hi:.3g} d ({rule}){extra}")

    reading("lambda, below h (the paper's)", "lambda_below_h", "creep_below_h_window",
            "y0 - h down a factor 100 in V_x")  # fmt: skip
    reading("lambda, top two decades of creep", "lambda_top", "creep_top_window",
            "from 2% of the surface V_x down a factor 100")  # fmt: skip
    reading("lambda, longest creep run", "lambda", "creep_window",
            "the longest run below 2% of the surface V_x")  # fmt: skip
    reading("lambda from displacements", "lambda_displacement", "creep_displacement_window",
            "the longest run, displacement velocities")  # fmt: skip
    jack = [k for k, v in d.items() if isinstance(v, dict) and v.get("stderr_jackknife")]
    if jack:
        lines.append(
            "  errors: the larger of the fit's and the time-block jackknife's "
            "(docs/analysis.md, Errors)"
        )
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
    lines += [f"note: {name} fit: {text}" for name, text in misfits(analysis)]
    return "\n".join(lines) + "\n"


SIDE_BY_SIDE = (
    ("phi0", "phi0", ""), ("y0", "y0", "d"), ("l_nu", "l_nu", "d"), ("h = 2 l_nu", "h", "d"),
    ("h_v", "h_velocity", "d"), ("lambda", "lambda", "d"),
    ("lambda, top 2 decades", "lambda_top", "d"), ("lambda, below h", "lambda_below_h", "d"),
    ("mu_s", "mu_s", ""),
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
        ("  per height, xy", coarse.binned_balance_per_bin, coarse.balance_per_bin,
         "residual_xy", "none"),
        ("  per height, yy", coarse.binned_balance_per_bin, coarse.balance_per_bin,
         "residual_yy", "none"),
    )  # fmt: skip
    for label, binned, cg, attr, smooth in pairs:
        b = f"{getattr(binned, attr):.3g}" if binned is not None else "-"
        c = f"{getattr(cg, attr):.3g}" if cg is not None else "-"
        lines.append(f"  {label:22s} {b:>22s} {c:>22s}   (smoothing {smooth})")
    return lines


# Columns of a profile table that must hold finite numbers, and those that are standard
