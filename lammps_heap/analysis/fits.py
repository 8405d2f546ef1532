"""The paper's fits, as pure functions on profiles from anywhere (lengths in d).

Each fit returns a small frozen result: values, standard errors, the window used and a
goodness of fit (reduced chi^2), or ``ok = False`` with the reason it could not be made.

- :func:`fit_solid_fraction`: phi(y) = phi0/2 (1 + tanh(-(y - y0)/l_nu)), h = 2 l_nu
  (Camenen & Richard eq. 2, after Richard et al. 2008).
- :func:`flowing_thickness`: the flowing layer read from V_x instead (a documented rule).
- :func:`fit_creep`: V_x = v0 exp((y - y_ref)/lambda) in the creep zone.
- :func:`fit_mu_of_i`: mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) (Jop, Forterre & Pouliquen
  2005) on the dense-flow points.
- :func:`fit_line`: straight lines across runs (l_nu vs tan theta, lambda vs h).

Every straight line (the creep fit on log V_x, the local decay length, the lines across
runs) is the one weighted least-squares fit :func:`weighted_line`.

Errors, one rule for every weighted fit (:func:`scatter_for`): each point's stated error
sigma_i gets an extra scatter s added in quadrature, sigma_i'^2 = sigma_i^2 + s^2, with s
the smallest value >= 0 that brings chi^2/dof to 1. A profile whose stated errors already
explain its scatter keeps them (s = 0); one that scatters beyond them (the layering of
phi, collective slips of the creep, a law that is only approximately obeyed) has them
widened by the same amount everywhere, so that near-static bins with errors of 1e-7
cannot take all the weight of a fit, and the parameter errors grow as by the Birge ratio
sqrt(chi^2/dof). ``chi2_reduced`` is chi^2/dof with the stated errors (so a misfit shows),
``scatter`` the s the errors needed. Standard errors then come from the covariance of the
fit with the widened errors taken as absolute; without stated errors, from the residual
scatter (s is then the rms residual).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

# Window rules (docs, "Fits").
BED_LAYERS = 1.5  # d: points below this height belong to the glued bed row and its contacts
CREEP_TOP_FRACTION = 0.02  # creep zone: V_x below this fraction of V_x at the free surface
NOISE_FLOOR_SIGMAS = 2.0  # ... and V_x at least this many standard errors above zero
FLOWING_FRACTION = 0.1  # flowing layer by velocity: V_x above this fraction of its top value
MIN_POINTS = 4
CHI2_FAR = 3.0  # chi^2/dof with the stated errors beyond this (or below 1/this) is reported


@dataclass(frozen=True)
class Estimate:
    """A fitted value and its standard error."""

    value: float
    stderr: float

    def to_dict(self) -> dict[str, float]:
        return {"value": self.value, "stderr": self.stderr}


@dataclass(frozen=True)
class FitResult:
    """Parameters of a fit (name -> Estimate), the y or x window used, the number of
    points, the reduced chi^2; or ``ok = False`` and the ``reason``."""

    name: str
    ok: bool
    params: dict[str, Estimate] = field(default_factory=dict)
    window: tuple[float, float] | None = None
    n_points: int = 0
    chi2_reduced: float = math.nan
    reason: str = ""
    covariance: tuple[tuple[float, ...], ...] | None = None  # of the fitted parameters, in order
    scatter: float = math.nan  # s added in quadrature to every stated error (module doc)

    def __getitem__(self, key: str) -> Estimate:
        return self.params[key]

    @property
    def misfit(self) -> str:
        """ "" when chi^2/dof with the stated errors is near 1 (within a factor
        :data:`CHI2_FAR`), else a sentence saying how far and what the errors took."""
        chi2 = self.chi2_reduced
        if not self.ok or not (chi2 > CHI2_FAR or chi2 < 1 / CHI2_FAR):
            return ""
        if chi2 < 1:
            return f"chi2/dof = {chi2:.3g}: the stated errors are larger than the scatter"
        return (
            f"chi2/dof = {chi2:.3g} with the stated errors: the points scatter beyond "
            f"them; the errors include an extra scatter s = {self.scatter:.3g}"
        )

    def to_dict(self) -> dict:
        out: dict = {"ok": self.ok, "n_points": self.n_points, "window": self.window}
        if self.ok:
            out.update({k: v.to_dict() for k, v in self.params.items()})
            out["chi2_reduced"] = self.chi2_reduced
            out["scatter"] = self.scatter
        else:
            out["reason"] = self.reason
        return out


def _failed(name: str, reason: str, n: int = 0, window=None) -> FitResult:
    return FitResult(name=name, ok=False, reason=reason, n_points=n, window=window)


def _clean(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    arrays = tuple(np.asarray(a, dtype=float) for a in arrays)
    good = np.all([np.isfinite(a) for a in arrays], axis=0)
    return tuple(a[good] for a in arrays)


def _errors(err: np.ndarray | None, n: int) -> tuple[np.ndarray | None, bool]:
    """Stated errors usable as weights (finite, >= 0; zeros are widened by the scatter
    rule), else (None, False): the fit then weighs every point alike."""
    if err is None:
        return None, False
    err = np.asarray(err, dtype=float)
    if not np.all(np.isfinite(err)) or np.any(err < 0) or not np.any(err > 0):
        return None, False
    return err, True


def _stated_chi2(resid: np.ndarray, sigma: np.ndarray, n_params: int) -> float:
    """chi^2/dof with the stated errors of the residuals of the fit weighted by them alone,
    over the points whose stated error is > 0 (a zero error says nothing of the scatter);
    NaN without degrees of freedom."""
    pos = sigma > 0
    dof = int(pos.sum()) - n_params
    return float(np.sum((resid[pos] / sigma[pos]) ** 2) / dof) if dof > 0 else math.nan


def scatter_for(chi2_at: Callable[[float], float], dof: int, scale: float) -> float:
    """The extra scatter s >= 0 of the error rule (module doc): the root of
    chi^2(s)/dof = 1, where ``chi2_at(s)`` refits with errors sqrt(sigma_i^2 + s^2) and
    returns chi^2; 0 when chi^2(0)/dof <= 1. ``scale`` bounds the search (s <= 10 scale;
    the spread of the fitted values). chi^2(s) falls as s grows."""
    if dof < 1 or not scale > 0:
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        if chi2_at(0.0) <= dof:
            return 0.0
    lo, hi = math.log10(scale) - 9.0, math.log10(scale) + 1.0
    if chi2_at(10.0**hi) > dof:
        return 10.0**hi
    if chi2_at(10.0**lo) <= dof:
        return 10.0**lo
    root = optimize.brentq(lambda ls: chi2_at(10.0**ls) - dof, lo, hi, xtol=1e-4)
    return float(10.0**root)


def widened(sigma: np.ndarray, s: float) -> np.ndarray:
    """The errors of the rule: sqrt(sigma_i^2 + s^2)."""
    return np.sqrt(np.square(sigma) + s * s)


@dataclass(frozen=True)
class Line:
    """y = intercept + slope x by weighted least squares (:func:`weighted_line`):
    ``covariance`` of (intercept, slope), ``chi2_reduced`` (NaN with fewer than 3 points),
    ``absolute``: the errors were given and taken as absolute (widened by ``scatter``
    with ``scatter=True``), else the covariance is scaled by the residual scatter."""

    intercept: float
    slope: float
    covariance: np.ndarray
    chi2_reduced: float
    n_points: int
    absolute: bool
    scatter: float = 0.0

    @property
    def intercept_err(self) -> float:
        return math.sqrt(self.covariance[0, 0])

    @property
    def slope_err(self) -> float:
        return math.sqrt(self.covariance[1, 1])


def weighted_line(
    x: np.ndarray, y: np.ndarray, y_err: np.ndarray | None = None, scatter: bool = False
) -> Line:
    """Weighted linear least squares y = a + b x with weights 1/y_err^2.

    With errors (finite, >= 0, some > 0) the covariance of (a, b) is (D^T W D)^-1, errors
    taken as absolute; with ``scatter`` they are first widened by the error rule (module
    doc: s added in quadrature until chi^2/dof = 1), ``chi2_reduced`` staying that of the
    stated errors. Without errors the weights are 1 and the covariance is scaled by the
    reduced residual sum of squares (dof = max(1, n - 2)). Needs 2 points with distinct x.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    sigma, absolute = _errors(y_err, len(x))
    design = np.column_stack([np.ones_like(x), x])
    dof = len(x) - 2

    def solve(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        cov = np.linalg.inv(design.T @ (design * w[:, None]))
        coef = cov @ (design.T @ (w * y))
        return cov, coef, float((w * (y - design @ coef) ** 2).sum())

    def weights(s: float) -> np.ndarray:
        assert sigma is not None
        with np.errstate(divide="ignore"):
            return 1.0 / widened(sigma, s) ** 2

    if sigma is None:
        cov, (a, b), chi2_sum = solve(np.ones_like(x))
        chi2 = chi2_sum / dof if dof > 0 else math.nan
        cov = cov * chi2_sum / max(1, dof)
        return Line(float(a), float(b), cov, chi2, len(x), False, math.sqrt(chi2_sum / max(1, dof)))
    s = 0.0
    if scatter and dof > 0:
        s = scatter_for(lambda s: solve(weights(s))[2] if s > 0 or np.all(sigma > 0)
                        else math.inf, dof, float(np.std(y)) or 1.0)  # fmt: skip
    if not np.all(sigma > 0) and s == 0.0:
        s = float(sigma[sigma > 0].min())  # no scatter asked for: floor at the smallest
    cov, (a, b), _ = solve(weights(s))
    pos = sigma > 0
    chi2_stated = math.nan
    if pos.sum() > 2 and np.ptp(x[pos]) > 0:
        coef = np.linalg.lstsq(design[pos] / sigma[pos, None], y[pos] / sigma[pos], rcond=None)
        chi2_stated = _stated_chi2(y - design @ coef[0], sigma, 2)
    return Line(float(a), float(b), cov, chi2_stated, len(x), absolute, s)


def _curve_fit(name, model, x, y, err, p0, bounds, names, window, scatter=True) -> FitResult:
    """scipy's curve_fit under the error rule (module doc): the stated errors widened by
    the scatter s that brings chi^2/dof to 1, taken as absolute (``scatter=False``: the
    stated errors as they are, for intermediate fits)."""
    sigma, absolute = _errors(err, len(x))
    dof = max(1, len(x) - len(p0))

    def run(s: float):
        sig = None if sigma is None else widened(sigma, s)
        return optimize.curve_fit(
            model, x, y, p0=p0, sigma=sig, absolute_sigma=absolute, bounds=bounds,
            maxfev=20000,
        )  # fmt: skip

    def chi2_at(s: float) -> float:
        assert sigma is not None
        if s == 0 and not np.all(sigma > 0):
            return math.inf
        try:
            popt, _ = run(s)
        except (RuntimeError, ValueError):
            return math.inf
        return float(np.sum(((y - model(x, *popt)) / widened(sigma, s)) ** 2))

    s = 0.0
    if sigma is not None and (scatter or not np.all(sigma > 0)):
        s = scatter_for(chi2_at, dof, float(np.std(y)) or 1.0)
    try:
        popt, pcov = run(s)
    except (RuntimeError, ValueError) as exc:
        return _failed(name, f"the fit did not converge ({exc})", len(x), window)
    perr = np.sqrt(np.diag(pcov))
    lo, hi = np.broadcast_to(bounds[0], popt.shape), np.broadcast_to(bounds[1], popt.shape)
    # a parameter on the edge of its range (within a hundredth of its own error of it) is
    # not measured by these points, whatever its error says
    pinned = [
        n
        for n, v, e, a, b in zip(names, popt, perr, lo, hi, strict=True)
        if min(abs(v - a), abs(b - v)) <= max(1e-9, 1e-6 * abs(v), 0.01 * e)
    ]
    if pinned:
        return _failed(name, f"not constrained by these points: {', '.join(pinned)} ran to "
                       "the edge of its allowed range", len(x), window)  # fmt: skip
    if not np.all(np.isfinite(perr)):
        return _failed(name, "the fit is degenerate (infinite parameter errors)", len(x), window)
    resid = y - model(x, *popt)
    if sigma is None:
        chi2, s = math.nan, float(np.sqrt(resid @ resid / dof))
    else:
        chi2 = _stated_chi2(resid, sigma, len(popt))
        pos = sigma > 0
        if s > 0 and pos.sum() > len(popt):
            try:  # the best the stated errors alone allow (the fit on the points that have one)
                best, _ = optimize.curve_fit(
                    model,
                    x[pos],
                    y[pos],
                    p0=popt,
                    sigma=sigma[pos],
                    absolute_sigma=True,
                    bounds=bounds,
                    maxfev=20000,
                )
                chi2 = _stated_chi2(y - model(x, *best), sigma, len(popt))
            except (RuntimeError, ValueError):
                pass
    params = {n: Estimate(float(v), float(e)) for n, v, e in zip(names, popt, perr, strict=True)}
    cov = tuple(tuple(float(c) for c in row) for row in pcov)
    return FitResult(name, True, params, window, len(x), chi2, covariance=cov, scatter=s)


# ------------------------------------------------------------------ solid fraction
def tanh_profile(y: np.ndarray, phi0: float, y0: float, l_nu: float) -> np.ndarray:
    """phi(y) = phi0/2 (1 + tanh(-(y - y0)/l_nu))."""
    return 0.5 * phi0 * (1.0 + np.tanh(-(y - y0) / l_nu))


def fit_solid_fraction(
    y: np.ndarray, phi: np.ndarray, phi_err: np.ndarray | None = None, y_min: float = BED_LAYERS
) -> FitResult:
    """Fit phi(y) = phi0/2 (1 + tanh(-(y - y0)/l_nu)) for y >= y_min; adds h = 2 l_nu.

    Window rule: every point above the bed layers (y >= y_min, default 1.5 d) up to the
    highest bin that holds any grain: the empty bins above the free surface (phi = 0 with
    no error) are left out, so that they neither pin the fit nor shrink its errors.
    Errors: the rule of the module doc (near-static bins cannot pin the fit). Cannot fit a
    profile that never falls to half its bulk value.
    """
    y, phi = np.asarray(y, float), np.asarray(phi, float)
    err = None if phi_err is None else np.asarray(phi_err, float)
    filled = np.flatnonzero(np.isfinite(phi) & (phi > 0))
    top = y[filled[-1]] if len(filled) else -math.inf
    keep = (y >= y_min) & (y <= top) & np.isfinite(phi)
    y, phi = y[keep], phi[keep]
    err = None if err is None else err[keep]
    window = (float(y.min()), float(y.max())) if len(y) else None
    if len(y) < MIN_POINTS:
        return _failed("solid_fraction", f"too few points ({len(y)}) above y = {y_min:g}", len(y))
    bulk = float(np.median(phi[: max(3, len(phi) // 4)]))
    if not bulk > 0 or phi.min() > 0.5 * bulk:
        return _failed(
            "solid_fraction",
            "flat profile: phi never falls to half its bulk value (no free surface in range)",
            len(y), window,
        )  # fmt: skip
    y0_guess = float(y[np.argmax(phi < 0.5 * bulk)])
    result = _curve_fit(
        "solid_fraction", tanh_profile, y, phi, err,
        p0=(bulk, y0_guess, 1.0), bounds=([0, y.min() - 10, 1e-3], [1.5, y.max() + 10, 1e3]),
        names=("phi0", "y0", "l_nu"), window=window,
    )  # fmt: skip
    if result.ok:
        l_nu = result["l_nu"]
        result.params["h"] = Estimate(2 * l_nu.value, 2 * l_nu.stderr)
    return result


def flowing_thickness(
    y: np.ndarray, vx: np.ndarray, y_surface: float, fraction: float = FLOWING_FRACTION
) -> FitResult:
    """Thickness of the flowing layer read from V_x: h_v = y_surface - y_c, where y_c is the
    highest bin below the surface at which V_x falls below ``fraction`` (0.1) of V_x at
    the surface y_surface (the y0 of the tanh fit). A rule, not a fit: no error bar."""
    y, vx = _clean(y, vx)
    if len(y) < MIN_POINTS:
        return _failed("flowing_thickness", "too few points")
    v_top = float(np.interp(y_surface, y, vx))
    if not v_top > 0:
        return _failed("flowing_thickness", f"V_x at the surface is {v_top:.3g}: no flow")
    below = (y < y_surface) & (vx < fraction * v_top)
    if not below.any():
        return _failed("flowing_thickness", "V_x never falls below the threshold: all flowing")
    y_c = float(y[below].max())
    return FitResult(
        "flowing_thickness", True,
        {"h_v": Estimate(y_surface - y_c, math.nan), "y_c": Estimate(y_c, math.nan)},
        (y_c, y_surface), int((y >= y_c).sum()),
    )  # fmt: skip


# ------------------------------------------------------------------ creep
def _creep_bins(
    y: np.ndarray,
    vx: np.ndarray,
    vx_err: np.ndarray | None,
    y_surface: float | None,
    y_min: float,
    decades: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(y, mask) of the bins that can belong to the creep zone: above the bed layers
    (y >= y_min), below the dense flowing layer (0 < V_x < 2% of V_x at the free surface,
    or of the largest V_x), above the noise floor (V_x > 2 standard errors) and, with
    ``decades``, above 2% x 10^-decades of the surface value."""
    y, vx = np.asarray(y, float), np.asarray(vx, float)
    err = np.zeros_like(vx) if vx_err is None else np.nan_to_num(np.asarray(vx_err, float))
    # bins without grains (NaN: vx_disp above the surface) are left out of the reference
    finite = np.isfinite(vx)
    if y_surface is not None and finite.any():
        v_ref = float(np.interp(y_surface, y[finite], vx[finite]))
    else:
        v_ref = float(np.nanmax(vx))
    top = CREEP_TOP_FRACTION * v_ref
    ok = (y >= y_min) & (vx > NOISE_FLOOR_SIGMAS * err) & (vx > 0) & (vx < top)
    if decades is not None:
        ok &= vx > top * 10**-decades
    if y_surface is not None:
        ok &= y < y_surface
    return y, ok


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The contiguous runs of True in ``mask``, as (first, last) indices, bottom up."""
    runs, start = [], None
    for i, good in enumerate([*mask, False]):
        if good and start is None:
            start = i
        elif not good and start is not None:
            runs.append((start, i - 1))
            start = None
    return runs


def creep_window(
    y: np.ndarray,
    vx: np.ndarray,
    vx_err: np.ndarray | None,
    y_surface: float | None = None,
    y_min: float = BED_LAYERS,
) -> tuple[float, float] | None:
    """The creep zone, by rule: above the bed layers (y >= y_min), below the dense flowing
    layer (V_x < 2% of V_x at the free surface, or of the largest V_x), and above the noise
    floor (V_x > 2 standard errors). The longest contiguous run of bins that satisfies all
    three (the lowest of equally long ones); None if there is none of at least 4 points."""
    y, ok = _creep_bins(y, vx, vx_err, y_surface, y_min)
    runs = _runs(ok)
    if not runs:
        return None
    lo, hi = max(runs, key=lambda run: (run[1] - run[0], -run[0]))
    if hi - lo + 1 < MIN_POINTS:
        return None
    return float(y[lo]), float(y[hi])


def upper_creep_window(
    y: np.ndarray,
    vx: np.ndarray,
    vx_err: np.ndarray | None,
    y_surface: float | None = None,
    decades: float = 2.0,
    y_min: float = BED_LAYERS,
) -> tuple[float, float] | None:
    """The top of the creep zone: the contiguous run of bins just below the dense flowing
    layer over which V_x falls by ``decades`` decades, from 2% of V_x at the free surface
    (or of the largest V_x) down to 2% x 10^-decades of it, above the bed layers and the
    noise floor (V_x > 2 standard errors). None if it has fewer than 4 points.

    A second reading of "the creeping zone" (the paper gives no fit window): the same span
    of V_x for every point, right under the flow, so that neither the bed nor the noise
    floor of a slow deep creep enters lambda (:func:`creep_window` takes the longest run
    instead, as deep as the data allow).
    """
    y, ok = _creep_bins(y, vx, vx_err, y_surface, y_min, decades)
    runs = _runs(ok)
    if not runs or runs[-1][1] - runs[-1][0] + 1 < MIN_POINTS:
        return None
    lo, hi = runs[-1]
    return float(y[lo]), float(y[hi])


def below_flow_window(
    y: np.ndarray,
    vx: np.ndarray,
    vx_err: np.ndarray | None,
    y_base: float,
    decades: float = 2.0,
    y_min: float = BED_LAYERS,
) -> tuple[float, float] | None:
    """The creep zone in the paper's reading: from the base of the flowing layer y_base =
    y0 - h (h by the tanh fit of phi) down to where V_x has fallen by 10^decades from its
    value at y_base (a factor 100 by default). The contiguous run of bins from the
    highest bin at or below y_base downwards, above the bed layers (y >= y_min) and the
    noise floor (V_x > 2 standard errors); None if it has fewer than 4 bins.

    Camenen & Richard fit lambda "in the creeping zone", the zone below the flowing layer
    of thickness h; unlike :func:`creep_window` and :func:`upper_creep_window` it starts
    where the flowing layer ends by phi, not where V_x has fallen to 2% of the surface.
    """
    y, vx = np.asarray(y, float), np.asarray(vx, float)
    err = np.zeros_like(vx) if vx_err is None else np.nan_to_num(np.asarray(vx_err, float))
    below = np.flatnonzero(y <= y_base)
    if not len(below):
        return None
    top = int(below[-1])
    finite = np.isfinite(vx)
    v_base = float(np.interp(y_base, y[finite], vx[finite])) if finite.any() else math.nan
    if not v_base > 0:
        return None
    ok = (y >= y_min) & (vx > 0) & (vx > NOISE_FLOOR_SIGMAS * err)
    ok &= vx >= v_base * 10.0**-decades
    lo = top
    while lo >= 0 and ok[lo]:
        lo -= 1
    lo += 1
    if top - lo + 1 < MIN_POINTS:
        return None
    return float(y[lo]), float(y[top])


def fit_creep(
    y: np.ndarray,
    vx: np.ndarray,
    vx_err: np.ndarray | None = None,
    window: tuple[float, float] | None = None,
    y_surface: float | None = None,
) -> FitResult:
    """Fit V_x = v0 exp((y - y_ref)/lambda) on log V_x, weighted by sigma_log = sigma_V/V
    widened by the error rule (module doc), over ``window`` (default:
    :func:`creep_window`). y_ref is the window's lower end.

    Returns lambda, v0 and the slope 1/lambda with standard errors.
    """
    y, vx = np.asarray(y, float), np.asarray(vx, float)
    err = None if vx_err is None else np.asarray(vx_err, float)
    if window is None:
        window = creep_window(y, vx, err, y_surface)
        if window is None:
            return _failed(
                "creep",
                "no creep zone: no run of >= 4 bins with 0 < V_x < 2% of the surface "
                "velocity, above the bed and above the noise floor",
            )
    lo, hi = window
    sel = (y >= lo) & (y <= hi) & (vx > 0)
    if sel.sum() < MIN_POINTS:
        return _failed("creep", f"too few positive V_x points ({int(sel.sum())}) in {window}",
                       int(sel.sum()), window)  # fmt: skip
    ys, logv = y[sel] - lo, np.log(vx[sel])
    sig = None if err is None else err[sel] / vx[sel]
    # log V = a + b (y - y_ref), weighted by sigma_log (errors from the scatter without)
    line = weighted_line(ys, logv, sig, scatter=True)
    a, b = line.intercept, line.slope
    if not b > 0:
        return _failed("creep", f"V_x does not grow with y in {window} (slope {b:.3g})",
                       len(ys), window)  # fmt: skip
    b_err = line.slope_err
    lam = 1.0 / b
    params = {
        "lambda": Estimate(lam, b_err / b**2),
        "v0": Estimate(math.exp(a), math.exp(a) * line.intercept_err),
        "inverse_lambda": Estimate(b, b_err),
        "y_ref": Estimate(lo, 0.0),
    }
    chi2 = line.chi2_reduced if line.absolute else math.nan
    return FitResult("creep", True, params, window, len(ys), chi2, scatter=line.scatter)


@dataclass(frozen=True)
class LocalDecay:
    """The local decay length of V_x against the height y: ell(y) = 1 / (d ln V_x / dy), in d.

    y: the centres of the bins where it could be measured; length, length_err: ell and
    its standard error; span: the width of the sliding window (d) over which
    d ln V_x / dy is the slope of a weighted straight line. NaN where V_x <= 0 or the
    window holds fewer than 3 usable bins or the slope is not positive.
    """

    y: np.ndarray
    length: np.ndarray
    length_err: np.ndarray
    span: float


def local_decay_length(
    y: np.ndarray, vx: np.ndarray, vx_err: np.ndarray | None = None, span: float = 3.0
) -> LocalDecay:
    """ell(y) = 1 / (d ln V_x/dy) from weighted straight-line fits of ln V_x (errors
    sigma_V/V) over a sliding window of ``span`` d centred on each bin. A single
    exponential V_x ~ exp(y/lambda) gives ell = lambda at every height; a creep profile
    that is not one exponential shows ell drifting with height (shared/notes/physics.md:
    on the 34-degree reference point ell grows towards the flowing layer)."""
    y, vx = np.asarray(y, float), np.asarray(vx, float)
    err = None if vx_err is None else np.asarray(vx_err, float)
    length = np.full_like(y, np.nan)
    length_err = np.full_like(y, np.nan)
    usable = (vx > 0) & np.isfinite(vx)
    if err is not None:
        usable &= np.isfinite(err) & (err > 0)
    for k, yc in enumerate(y):
        sel = usable & (np.abs(y - yc) <= span / 2 + 1e-9)
        if sel.sum() < 3:
            continue
        ys, logv = y[sel] - yc, np.log(vx[sel])
        try:
            line = weighted_line(ys, logv, None if err is None else err[sel] / vx[sel])
        except np.linalg.LinAlgError:  # weights spanning more than float range
            continue
        b = line.slope
        if b > 0:
            length[k] = 1.0 / b
            length_err[k] = line.slope_err / b**2
    return LocalDecay(y, length, length_err, span)


@dataclass(frozen=True)
class CreepSystematics:
    """lambda by the window rule and over parts of its window (lengths in d).

    rule: the fit over the rule's window [lo, hi]; variants: name -> the fit over
    ``lower half`` [lo, mid], ``upper half`` [mid, hi] and ``central two thirds``;
    systematic: half the range of lambda over the rule and its variants, the error the
    choice of window makes (beside the statistical stderr of ``rule``).
    """

    rule: Estimate
    window: tuple[float, float]
    variants: dict[str, Estimate]
    systematic: float

    def to_dict(self) -> dict:
        return {
            "lambda": self.rule.to_dict(),
            "window": list(self.window),
            "variants": {k: v.to_dict() for k, v in self.variants.items()},
            "systematic": self.systematic,
        }


def creep_systematics(
    y: np.ndarray, vx: np.ndarray, vx_err: np.ndarray | None, creep: FitResult
) -> CreepSystematics | None:
    """How much lambda depends on the fit window: the fit of ``creep`` (the rule's window)
    against fits over its lower half, its upper half and its central two thirds. None when
    ``creep`` failed or a part holds too few points for a fit."""
    if not creep.ok or creep.window is None:
        return None
    lo, hi = creep.window
    mid, third = 0.5 * (lo + hi), (hi - lo) / 6
    variants = {}
    for name, part in (
        ("lower half", (lo, mid)),
        ("upper half", (mid, hi)),
        ("central two thirds", (lo + third, hi - third)),
    ):
        fit = fit_creep(y, vx, vx_err, window=part)
        if fit.ok:
            variants[name] = fit["lambda"]
    values = [creep["lambda"].value, *(v.value for v in variants.values())]
    return CreepSystematics(
        rule=creep["lambda"],
        window=(lo, hi),
        variants=variants,
        systematic=0.5 * (max(values) - min(values)),
    )


# ------------------------------------------------------------------ rheology
def mu_of_i(i: np.ndarray, mu_s: float, mu_2: float, i0: float) -> np.ndarray:
    """mu(I) = mu_s + (mu_2 - mu_s) / (I0/I + 1)."""
    return mu_s + (mu_2 - mu_s) / (i0 / i + 1.0)


def fit_mu_of_i(
    inertial: np.ndarray,
    mu: np.ndarray,
    mu_err: np.ndarray | None = None,
    inertial_err: np.ndarray | None = None,
) -> FitResult:
    """Fit mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1) to the given (dense-flow) points.

    Errors in both variables by effective variance (Orear 1982, Am. J. Phys. 50, 912):
    each point's error is sigma_mu^2 + (dmu/dI)^2 sigma_I^2, dmu/dI = (mu_2 - mu_s) I0 /
    (I0 + I)^2 at the current parameters, refitted until they settle (3 passes), then
    widened by the error rule (module doc).
    """
    i, m = np.asarray(inertial, float), np.asarray(mu, float)
    err = None if mu_err is None else np.asarray(mu_err, float)
    i_err = None if inertial_err is None else np.asarray(inertial_err, float)
    good = np.isfinite(i) & np.isfinite(m) & (i > 0)
    if err is not None:
        good &= np.isfinite(err)
    if i_err is not None:
        good &= np.isfinite(i_err)
    i, m = i[good], m[good]
    err = None if err is None else err[good]
    i_err = None if i_err is None else i_err[good]
    window = (float(i.min()), float(i.max())) if len(i) else None
    if len(i) < MIN_POINTS:
        return _failed(
            "mu_of_i", f"too few dense-flow points with I > 0 ({len(i)})", len(i), window
        )
    if np.ptp(np.log(i)) < math.log(3):
        return _failed("mu_of_i", "I spans less than a factor 3: mu(I) is not constrained",
                       len(i), window)  # fmt: skip

    def fit(sigma: np.ndarray | None, scatter: bool = True) -> FitResult:
        # mu_s, dmu = mu_2 - mu_s >= 0 and I0: mu(I) may not decrease with I.
        return _curve_fit(
            "mu_of_i", lambda x, ms, dm, i0: mu_of_i(x, ms, ms + dm, i0), i, m, sigma,
            p0=(float(m.min()), max(0.05, float(np.ptp(m))), float(np.median(i))),
            bounds=([0, 0, 1e-6], [5, 10, 1e3]), names=("mu_s", "dmu", "I0"), window=window,
            scatter=scatter,
        )  # fmt: skip

    if err is None or i_err is None:
        return _mu_2_of(fit(err))
    # the effective variances settle on the stated errors; the rule is applied once, last
    result, sigma = fit(err, scatter=False), err
    for _ in range(3):
        if not result.ok:
            break
        dmu, i0 = result["dmu"].value, result["I0"].value
        sigma = np.sqrt(err**2 + (dmu * i0 / (i0 + i) ** 2 * i_err) ** 2)
        result = fit(sigma, scatter=False)
    return _mu_2_of(fit(sigma))


def _mu_2_of(result: FitResult) -> FitResult:
    """mu_2 = mu_s + dmu with its error from the covariance, in place of dmu."""
    if result.ok:
        c = result.covariance
        assert c is not None  # an ok fit has its covariance
        dmu_est = result.params.pop("dmu")
        mu_s = result["mu_s"]
        result.params["mu_2"] = Estimate(
            mu_s.value + dmu_est.value, math.sqrt(max(0.0, c[0][0] + c[1][1] + 2 * c[0][1]))
        )
    return result


def dense_flow_mask(
    y: np.ndarray,
    phi: np.ndarray,
    phi0: float,
    creep: tuple[float, float] | None,
    dense_fraction: float = 0.8,
) -> np.ndarray:
    """The dense-flow points for mu(I): phi >= 0.8 phi0 (not the dilute top) and above the
    creep window's upper end (not the creep zone) and above the bed layers."""
    y, phi = np.asarray(y, float), np.asarray(phi, float)
    mask = (phi >= dense_fraction * phi0) & (y >= BED_LAYERS)
    if creep is not None:
        mask &= y > creep[1]
    return mask


# ------------------------------------------------------------------ across runs
def fit_line(x: np.ndarray, y: np.ndarray, y_err: np.ndarray | None = None) -> FitResult:
    """y = slope x + intercept, weighted by 1/y_err^2 when errors are given, under the
    error rule (module doc): points that miss the line by more than their errors widen
    every error by the same scatter s (the spread of the relation itself)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    err = None if y_err is None else np.asarray(y_err, float)
    if len(x) < 3:
        return _failed("line", f"too few points ({len(x)}) for a line with errors", len(x))
    if np.ptp(x) == 0:
        return _failed("line", "all x values are equal", len(x))
    line = weighted_line(x, y, err, scatter=True)
    cov = line.covariance
    if not np.all(np.isfinite(cov)):
        return _failed("line", "the fit is degenerate (infinite parameter errors)", len(x))
    params = {
        "slope": Estimate(line.slope, line.slope_err),
        "intercept": Estimate(line.intercept, line.intercept_err),
    }
    chi2 = line.chi2_reduced if line.absolute else math.nan
    covariance = ((cov[1, 1], cov[1, 0]), (cov[0, 1], cov[0, 0]))  # (slope, intercept)
    window = (float(x.min()), float(x.max()))
    return FitResult(
        "line", True, params, window, len(x), chi2, covariance=covariance, scatter=line.scatter
    )
