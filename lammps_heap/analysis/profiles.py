"""Depth profiles from a run's raw output, each value with a standard error.

Profile building is kept apart from fitting (lammps_heap.analysis.fits): this module turns
``fix ave/chunk`` blocks and per-grain snapshots (read by lammps_heap.outputs) into a table
per height y (in d, from the floor), and the fits take any such table, from this package or
from elsewhere.

Conventions (docs, "Profile columns"):
- Volumes are slab volumes V_bin = L * gap * dy; the 3D volume fraction ``phi_3d`` is the
  grains' volume per slab volume. The paper's phi0 ~ 0.8 is a 2D area fraction, which it
  does not define further; three are measured from the snapshots (:func:`solid_fractions`):
  ``phi_projected``, the sum of every grain's full equatorial disc whatever its offset z
  across the gap (discs offset in z overlap in projection and are counted twice: it can
  pass the 0.907 of a perfect disc packing); ``phi_midplane``, the section of the grains
  by the plane z = 0 at the centre of the gap (discs of radius sqrt(r^2 - z^2)); and
  ``phi_covered``, the part of the plane the projected discs cover (their union, no double
  counting). ``phi_disc_centre`` counts each full disc at its centre (from the chunks,
  without snapshots), which bins narrower than d turn into a layering pattern.
- Velocities are mass weighted (Favre): V = sum(m v) / sum(m).
- Stress: sigma = -(kinetic + virial) / V_bin, tension positive, the kinetic part taken
  about the local mean flow (including its fluctuations in time): P = -sigma_yy,
  tau = sigma_xy (> 0 when the layer above drags the layer below along +x).
- Errors: each column is averaged over the blocks of the averaging window; its standard
  error is sqrt(g var / n_blocks), with g the statistical inefficiency of the block series
  (pymbar.timeseries.statistical_inefficiency; Chodera 2016).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from lammps_heap.analysis.stats import mean_and_error
from lammps_heap.errors import AnalysisError


@dataclass(frozen=True)
class Cell:
    """What turns per-bin sums into densities: the periodic length, the gap, the bin."""

    length: float
    gap: float
    bin_width: float
    rho_s: float
    gravity: tuple[float, float]  # (g_x, g_y) = (sin theta, -cos theta)
    timestep: float = 7e-5  # sqrt(d/g): turns snapshot steps into times

    @property
    def bin_volume(self) -> float:
        return self.length * self.gap * self.bin_width


def block_profiles(chunks: pd.DataFrame, cell: Cell) -> dict[str, np.ndarray]:
    """Per-block derived profiles (each array n_blocks x n_bins) from ave/chunk rows.

    Every quantity is computed block by block from that block's per-grain means, so the
    spread over blocks carries the statistical error.
    """
    steps = np.sort(chunks["step"].unique())
    nb = int(chunks["Chunk"].max())

    def col(name: str) -> np.ndarray:
        table = chunks.pivot(index="step", columns="Chunk", values=name)
        return table.reindex(index=steps, columns=range(1, nb + 1)).to_numpy(dtype=float)

    count = col("Ncount")
    vol = cell.bin_volume
    mass = count * col("v_mass")  # total mass in the bin (block mean)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_m = np.where(mass > 0, 1.0 / mass, np.nan)
        vx, vy, vz = (count * col(f"v_mv{a}") * inv_m for a in "xyz")
        kin = {  # sum m (v_a - V_a)(v_b - V_b) = sum m v_a v_b - M V_a V_b
            ab: count * col(f"v_mv{ab[0]}v{ab[1]}") - mass * va * vb
            for ab, va, vb in (("xx", vx, vx), ("yy", vy, vy), ("zz", vz, vz), ("xy", vx, vy))
        }
        kin = {k: np.nan_to_num(v) for k, v in kin.items()}
        temperature = (kin["xx"] + kin["yy"] + kin["zz"]) * inv_m / 3.0
    virial = {
        ab: count * col(f"c_virial[{i}]") for i, ab in ((1, "xx"), (2, "yy"), (3, "zz"), (4, "xy"))
    }
    # LAMMPS's per-atom stress is minus the pressure tensor times volume: c_virial is
    # already -W; sigma = (-kinetic + c_virial)/V, tension positive.
    sigma = {ab: (virial[ab] - kin[ab]) / vol for ab in virial}
    return {
        "n_grains": count,
        "number_density": col("density/number"),
        "mass_density": mass / vol,
        "phi_3d": count * col("v_volume") / vol,
        "phi_disc_centre": count * col("v_disc_area") / (cell.length * cell.bin_width),
        "vx": np.nan_to_num(vx),
        "vy": np.nan_to_num(vy),
        "vz": np.nan_to_num(vz),
        "vx_number": col("vx"),
        "temperature": np.nan_to_num(temperature),
        "sigma_xx": sigma["xx"],
        "sigma_yy": sigma["yy"],
        "sigma_zz": sigma["zz"],
        "sigma_xy": sigma["xy"],
        "wall_contacts": count * col("v_wall_contact"),
        "wall_fx": count * col("v_wall_fx") / vol,
        "wall_fy": count * col("v_wall_fy") / vol,
        "wall_fn": count * col("v_wall_fn") / vol,
        "coord": np.tile(col("Coord1")[0], (len(steps), 1)),
    }


def disc_fraction_snapshots(
    snapshots: list[pd.DataFrame], length: float, edges: np.ndarray
) -> np.ndarray:
    """Exact equatorial-disc area fraction per bin, one row per snapshot.

    A disc of radius r centred at y_c has, below the line y = t, the area
    A(t) = r^2 (u sqrt(1 - u^2) + arcsin u + pi/2), u = clip((t - y_c)/r, -1, 1);
    the part in [a, b) is A(b) - A(a). phi = sum over grains / (L (b - a)).
    """
    out = np.empty((len(snapshots), len(edges) - 1))
    widths = np.diff(edges)
    for k, frame in enumerate(snapshots):
        r = frame["radius"].to_numpy()[:, None]
        u = np.clip((edges[None, :] - frame["y"].to_numpy()[:, None]) / r, -1.0, 1.0)
        below = r**2 * (u * np.sqrt(1.0 - u**2) + np.arcsin(u) + math.pi / 2)
        out[k] = np.diff(below, axis=1).sum(axis=0) / (length * widths)
    return out


COVER_PIXEL = 0.025  # d: the raster of the covered fraction (tests/test_analysis.py)
SOLID_FRACTIONS = ("phi_projected", "phi_midplane", "phi_covered")


def covered_fraction_snapshots(
    snapshots: list[pd.DataFrame], length: float, edges: np.ndarray, pixel: float = COVER_PIXEL
) -> np.ndarray:
    """The fraction of each bin [edges[j], edges[j+1]) x [0, L) that the grains' projected
    equatorial discs cover (their union: a point under two discs counts once), one row
    per snapshot, on a raster of ``pixel`` d (pixel centres tested against every disc
    within reach; periodic in x). Bin edges must be multiples of ``pixel`` apart."""
    nx = max(1, round(length / pixel))
    px = length / nx
    y_lo = float(edges[0])
    ny = round((float(edges[-1]) - y_lo) / pixel)
    rows = np.round((np.asarray(edges) - y_lo) / pixel).astype(int)
    out = np.empty((len(snapshots), len(edges) - 1))
    for k, frame in enumerate(snapshots):
        x = frame["x"].to_numpy() % length
        y = frame["y"].to_numpy()
        r = frame["radius"].to_numpy()
        covered = np.zeros((ny, nx), dtype=bool)
        reach = math.ceil(r.max() / pixel) + 1
        offs = np.arange(-reach, reach + 1)
        ci = np.floor(x / px).astype(int)
        cj = np.floor((y - y_lo) / pixel).astype(int)
        ii = ci[:, None, None] + offs[None, :, None]
        jj = cj[:, None, None] + offs[None, None, :]
        dx = (ii + 0.5) * px - x[:, None, None]
        dy = (jj + 0.5) * pixel + y_lo - y[:, None, None]
        inside = (dx**2 + dy**2 <= (r**2)[:, None, None]) & (jj >= 0) & (jj < ny)
        jj_b = np.broadcast_to(jj, inside.shape)[inside]
        ii_b = np.broadcast_to(ii, inside.shape)[inside] % nx
        covered[jj_b, ii_b] = True
        per_row = covered.mean(axis=1)
        out[k] = np.add.reduceat(per_row, rows[:-1]) / np.diff(rows)
    return out


def solid_fractions(
    snapshots: list[pd.DataFrame], length: float, edges: np.ndarray
) -> dict[str, np.ndarray]:
    """The three 2D solid fractions of every snapshot per bin (module doc): projected,
    mid-plane section and covered; each n_snapshots x n_bins. Each snapshot's are kept in
    its ``attrs`` for these edges, so that a jackknife over snapshots does not redo them."""
    key = ("solid_fractions", length, tuple(np.round(edges, 9)))
    todo = [f for f in snapshots if f.attrs.get("solid_fractions_key") != key]
    if todo:
        midplane = []
        for f in todo:
            z = f["z"].to_numpy() if "z" in f else np.zeros(len(f))
            r = f["radius"].to_numpy()
            cut = np.sqrt(np.clip(r**2 - z**2, 0.0, None))
            midplane.append(f.assign(radius=np.where(cut > 0, cut, 1e-12)))
        values = {
            "phi_projected": disc_fraction_snapshots(todo, length, edges),
            "phi_midplane": disc_fraction_snapshots(midplane, length, edges),
            "phi_covered": covered_fraction_snapshots(todo, length, edges),
        }
        for k, f in enumerate(todo):
            f.attrs["solid_fractions_key"] = key
            f.attrs["solid_fractions"] = {name: v[k] for name, v in values.items()}
    return {
        name: np.array([f.attrs["solid_fractions"][name] for f in snapshots])
        for name in SOLID_FRACTIONS
    }


DISPLACEMENT_PARTS = 5  # sub-windows whose spread gives the error of vx_disp


def displacement_velocity(
    snapshots: list[pd.DataFrame],
    edges: np.ndarray,
    length: float,
    timestep: float,
    parts: int = DISPLACEMENT_PARTS,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The Lagrangian mean velocity along the flow per bin, from grain displacements:

        V_disp = sum_i m_i (x_i(t_end) - x_i(t_start)) / (T sum_i m_i)

    over the grains whose mean height over the snapshots lies in the bin (x unwrapped
    with the dump's image flag ``ix``, x + ix L; without it, by the nearest image between
    consecutive snapshots, right only where grains move less than L/2 between them).
    Unlike the time average of sampled velocities, whose noise is the grains' rattling,
    this is limited only by the positions at the two ends, so it resolves creep decades
    slower (Komatsu et al. 2001 measured creep from displacements too). The error is the
    spread of V_disp over ``parts`` successive sub-windows / sqrt(parts). None with fewer
    than 2 parts + 1 snapshots.
    """
    if len(snapshots) < 2 * parts + 1:
        return None
    frames = [f.sort_values("id") for f in snapshots]
    ids = frames[0]["id"].to_numpy()
    if any(len(f) != len(ids) or not np.array_equal(f["id"].to_numpy(), ids) for f in frames):
        return None  # grains lost or added between snapshots: no displacements
    steps = np.array([f.attrs["step"] for f in frames], dtype=float)
    if "ix" in frames[0]:
        xu = np.array([f["x"].to_numpy() + f["ix"].to_numpy() * length for f in frames])
    else:
        dx = np.diff(np.array([f["x"].to_numpy() for f in frames]), axis=0)
        dx -= length * np.round(dx / length)
        xu = np.vstack([frames[0]["x"].to_numpy()[None, :], dx]).cumsum(axis=0)
    mass = frames[0]["mass"].to_numpy()
    y_mean = np.mean([f["y"].to_numpy() for f in frames], axis=0)
    which = np.digitize(y_mean, edges) - 1
    nb = len(edges) - 1
    inside = (which >= 0) & (which < nb)
    m_bin = np.bincount(which[inside], weights=mass[inside], minlength=nb)

    def velocity(a: int, b: int) -> np.ndarray:
        moved = mass * (xu[b] - xu[a])
        total = np.bincount(which[inside], weights=moved[inside], minlength=nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / (m_bin * (steps[b] - steps[a]) * timestep)

    v = velocity(0, len(frames) - 1)
    cuts = np.linspace(0, len(frames) - 1, parts + 1).round().astype(int)
    sub = np.array([velocity(a, b) for a, b in itertools.pairwise(cuts)])
    err = sub.std(axis=0, ddof=1) / math.sqrt(parts)
    return v, err


@dataclass(frozen=True)
class Profiles:
    """Window-averaged profiles: ``table`` has one row per bin, a column per quantity and a
    ``<name>_err`` standard error beside each; ``window`` = (first, last step]."""

    table: pd.DataFrame
    window: tuple[int, int]
    n_blocks: int
    n_snapshots: int


PROFILE_COLUMNS = (
    "n_grains", "number_density", "mass_density", "phi_3d", "phi_disc_centre", "vx", "vy",
    "vz", "vx_number", "temperature", "sigma_xx", "sigma_yy", "sigma_zz", "sigma_xy",
    "wall_contacts", "wall_fx", "wall_fy", "wall_fn",
)  # fmt: skip


def build_profiles(
    chunks: pd.DataFrame,
    cell: Cell,
    window: tuple[int, int],
    snapshots: list[pd.DataFrame] | None = None,
    errors: bool = True,
) -> Profiles:
    """Average the blocks with window[0] < step <= window[1] into profiles with errors,
    and derive P, tau, mu, shear rate, inertial number, wall friction and phi_projected.
    ``errors=False``: means only (every ``_err`` column NaN, no displacement velocity),
    for the jackknife's many partial windows."""
    lo, hi = window
    inside = chunks[(chunks["step"] > lo) & (chunks["step"] <= hi)]
    if inside.empty:
        raise AnalysisError(f"no profile blocks in the averaging window ({lo}, {hi}]")
    blocks = block_profiles(inside, cell)

    def average(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if errors:
            return mean_and_error(samples)
        mean = np.asarray(samples, float).mean(axis=0)
        return mean, np.full_like(mean, np.nan)

    table = pd.DataFrame({"y": blocks["coord"][0]})
    for name in PROFILE_COLUMNS:
        table[name], table[f"{name}_err"] = average(blocks[name])
    n_snap = 0
    if snapshots:
        half = cell.bin_width / 2
        edges = np.append(table["y"].to_numpy() - half, table["y"].iloc[-1] + half)
        for name, phi in solid_fractions(snapshots, cell.length, edges).items():
            table[name], table[f"{name}_err"] = average(phi)
        n_snap = len(snapshots)
        moved = (
            displacement_velocity(snapshots, edges, cell.length, cell.timestep) if errors else None
        )
        if moved is not None:
            table["vx_disp"], table["vx_disp_err"] = moved
    derive_rheology(table, cell)
    return Profiles(table=table, window=(lo, hi), n_blocks=len(blocks["coord"]), n_snapshots=n_snap)


def derive_rheology(t: pd.DataFrame, cell: Cell) -> None:
    """Add P, tau, mu = tau/P, gamma_dot = dV_x/dy, I = gamma_dot d / sqrt(P/rho_s) and
    mu_w,eff = -<f_x>/<f_n> at the sidewalls to a profile table (in place; binned or
    coarse-grained columns alike); errors propagated to first order. rho_s is the grains'
    own density m/V in each bin (``grain_density``): under equal_mass a 0.8 d grain is
    1.95 times denser than a 1 d one, and the mean over sizes uniform in [0.8, 1.2] d is
    1.085 x 6/pi, so a single 6/pi would shift I by about 4 %."""
    y = t["y"].to_numpy()
    t["pressure"], t["pressure_err"] = -t["sigma_yy"], t["sigma_yy_err"]
    t["tau"], t["tau_err"] = t["sigma_xy"], t["sigma_xy_err"]
    with np.errstate(invalid="ignore", divide="ignore"):
        p, tau = t["pressure"].to_numpy(), t["tau"].to_numpy()
        mu = np.where(p > 0, tau / p, np.nan)
        t["mu"] = mu
        t["mu_err"] = np.abs(mu) * np.hypot(t["tau_err"] / tau, t["pressure_err"] / p)
        vx, vx_err = t["vx"].to_numpy(), t["vx_err"].to_numpy()
        gamma = np.gradient(vx, y) if len(y) > 1 else np.zeros_like(vx)
        # central difference: var = (e[i+1]^2 + e[i-1]^2) / (2 dy)^2
        e2 = np.square(np.nan_to_num(vx_err))
        g_err = (
            np.sqrt(np.r_[e2[1] + e2[0], e2[2:] + e2[:-2], e2[-1] + e2[-2]])
            / (np.r_[y[1] - y[0], y[2:] - y[:-2], y[-1] - y[-2]])
            if len(y) > 2
            else np.full_like(vx, np.nan)
        )
        t["shear_rate"], t["shear_rate_err"] = gamma, g_err
        # the grains' own density m/V, bin by bin: sum(m) / sum(V) = mass density / phi_3d
        # (cell.rho_s where the bin is empty or the table has no phi_3d); under
        # constant_density it is rho_s, under equal_mass it varies with the local sizes.
        if {"mass_density", "phi_3d"} <= set(t.columns):
            rho, frac = t["mass_density"].to_numpy(), t["phi_3d"].to_numpy()
            rho_s = np.where((frac > 0) & (rho > 0), rho / frac, cell.rho_s)
        else:
            rho_s = np.full_like(p, cell.rho_s)
        t["grain_density"] = rho_s
        inertial = np.where(p > 0, gamma / np.sqrt(p / rho_s), np.nan)
        t["inertial_number"] = inertial
        t["inertial_number_err"] = np.abs(inertial) * np.hypot(
            g_err / np.abs(gamma), 0.5 * t["pressure_err"] / p
        )
        fn = t["wall_fn"].to_numpy()
        t["mu_wall_eff"] = np.where(fn > 0, -t["wall_fx"] / fn, np.nan)
        t["mu_wall_eff_err"] = np.abs(t["mu_wall_eff"]) * np.hypot(
            t["wall_fx_err"] / t["wall_fx"], t["wall_fn_err"] / fn
        )


@dataclass(frozen=True)
class MomentumBalance:
    """Measured stresses against the weight above each height minus the sidewalls' share.

    sigma_xy(y) = integral from y to the top of (rho g_x + f_wall,x) dy'
    sigma_yy(y) = integral from y to the top of (rho g_y + f_wall,y) dy'  (g_y < 0)
    (steady, fully developed flow; f_wall the sidewall force per volume, plus the bed's
    force per volume f_bed where the profiles have it: coarse-grained profiles, which
    treat the frozen bed as a boundary, lammps_heap.analysis.coarse_grain).

    residual_*: the largest |measured - predicted| between y_min and the free surface,
        both averaged over ``smooth`` d (per-grain binning of the virial layers the stress
        on the grain scale, as it does phi), in units of the largest |predicted|.
    mean_ratio_*: mean measured / mean predicted over the same range (1 when stresses and
        walls are all accounted for).
    wall_share_x, wall_share_y: the fraction of the weight's x and y components that the
        sidewalls carry: -int f_wall,x / int rho g_x and int f_wall,y / int rho |g_y|.
    """

    table: pd.DataFrame
    residual_xy: float
    residual_yy: float
    mean_ratio_xy: float
    mean_ratio_yy: float
    wall_share_x: float
    wall_share_y: float
    smooth: float


def momentum_balance(
    profiles: Profiles, cell: Cell, y_min: float, y_max: float | None = None, smooth: float = 2.0
) -> MomentumBalance:
    """Compare the measured sigma_xy, sigma_yy with the momentum balance in [y_min, y_max]
    (y_max: the top of the profile by default; pass the free surface y0)."""
    t = profiles.table
    dy = cell.bin_width
    gx, gy = cell.gravity

    def from_top(density: np.ndarray) -> np.ndarray:
        # integral from the top to each bin's centre
        return np.cumsum(density[::-1])[::-1] * dy - 0.5 * density * dy

    rho = t["mass_density"].to_numpy()
    fx, fy = t["wall_fx"].to_numpy(), t["wall_fy"].to_numpy()
    # coarse-grained profiles treat the bed as a boundary: its force density is known
    bx, by = (t[c].to_numpy() if c in t else np.zeros_like(rho) for c in ("bed_fx", "bed_fy"))
    out = pd.DataFrame({
        "y": t["y"], "sigma_xy": t["sigma_xy"],
        "sigma_xy_predicted": from_top(rho * gx + fx + bx),
        "sigma_yy": t["sigma_yy"], "sigma_yy_predicted": from_top(rho * gy + fy + by),
    })  # fmt: skip
    y = out["y"].to_numpy()
    inside = (y >= y_min) & (y <= (y_max if y_max is not None else y.max()))
    width = max(1, round(smooth / dy))
    kernel = np.ones(width) / width

    def smoothed(name: str) -> np.ndarray:
        return np.convolve(out[name].to_numpy(), kernel, mode="same")

    def residual(comp: str) -> float:
        pred = out[f"{comp}_predicted"].to_numpy()[inside]
        if not inside.any() or not np.abs(pred).max() > 0:
            return math.nan
        diff = (smoothed(comp) - smoothed(f"{comp}_predicted"))[inside]
        return float(np.abs(diff).max() / np.abs(pred).max())

    def ratio(comp: str) -> float:
        pred = out[f"{comp}_predicted"].to_numpy()[inside].mean()
        return float(out[comp].to_numpy()[inside].mean() / pred) if pred else math.nan

    weight_x, weight_y = rho.sum() * dy * gx, rho.sum() * dy * abs(gy)
    return MomentumBalance(
        table=out,
        residual_xy=residual("sigma_xy"),
        residual_yy=residual("sigma_yy"),
        mean_ratio_xy=ratio("sigma_xy"),
        mean_ratio_yy=ratio("sigma_yy"),
        wall_share_x=float(-fx.sum() * dy / weight_x) if weight_x else math.nan,
        wall_share_y=float(fy.sum() * dy / weight_y) if weight_y else math.nan,
        smooth=smooth,
    )
