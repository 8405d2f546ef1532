"""Kernel coarse-grained profiles in y (the height above the floor) from per-grain
snapshots and per-contact data.

Binning each grain at its centre layers every profile on the grain scale (a dense pile is
made of layers about one diameter apart) and cannot place a contact's stress between the
two grains that carry it. Coarse graining (Goldhirsch 2010; Weinhart, Thornton, Luding &
Bokhove 2012, as in MercuryDPM's MercuryCG) spreads each grain's mass and momentum with a
smooth kernel psi of width w, and each contact's stress along its branch vector. Here the
fields depend on the height y only: averaged over the periodic length L and the gap W, the
kernel is one-dimensional, psi(y) with integral 1, and every density is per slab area
A = L W (so that A dy is the volume of a slab, as for the binned profiles).

Fields at height y (frame by frame, then averaged over the frames with standard errors):

    rho(y)     = sum_i m_i psi(y - y_i) / A                    mass density
    p_a(y)     = sum_i m_i v_ia psi(y - y_i) / A               momentum density
    V_a        = <p_a> / <rho>                                 Favre (mass-weighted) velocity
    phi_projected   = sum_i int chord_i(y') psi(y - y') dy' / L     equatorial-disc area fraction
    sigma^k_ab = -sum_i m_i (v_ia - V_a)(v_ib - V_b) psi(y - y_i) / A
    sigma^c_ab = -sum_c f_ca b_cb  int_0^1 psi(y - y_i + s b_cy) ds / A
    f_wall,a   = sum_i F^wall_ia psi(y - y_i) / A              sidewall force density

Stresses are tension positive (P = -sigma_yy, tau = sigma_xy, as in
lammps_heap.analysis.profiles). A contact c between grains i and j carries the force f_c on
i and the branch vector b_c = x_i - x_j; the line integral of the kernel along the branch
is exact for both kernels, (F(y - y_j) - F(y - y_i)) / (y_i - y_j) with F the kernel's
cumulative distribution (psi at the midpoint when the branch is level). The frozen bed,
the floor and the sidewalls are boundaries: a contact of a mobile grain with one of them
enters sigma^c with the branch from the contact point to the grain's centre (Weinhart et
al. 2012, Sec. 3), and its force enters the boundary force densities (``wall_f*`` for the
sidewalls, ``bed_f*`` for the bed and the floor). Bed grains count in phi_projected (they are
part of the geometry) but not in the mass, momentum and stress of the flowing material.
The kinetic stress is taken about the time-averaged Favre velocity, so that the window
averages close the steady momentum balance d sigma_xy/dy + rho g_x + f_wall,x = 0.

Kernels (w is the standard deviation of both, so they smooth alike):

- ``gaussian``: psi(u) = exp(-u^2 / 2w^2) / (sqrt(2 pi) w erf(3/sqrt 2)) for |u| < 3w
  (cut at 3w and renormalised);
- ``lucy``: psi(u) = 5/(4c) (1 + 3|u|/c)(1 - |u|/c)^3 for |u| < c, c = sqrt(10.5) w
  (Lucy 1977; a polynomial with a compact support).

The disc fraction is the kernel average of the exact equatorial-disc area fraction
(each disc's chord length): as w -> 0 it becomes the exact circle-segment area fraction of a
thin bin (checked in the tests). It is computed from exact circle-segment areas in slices
of min(0.05 d, w/8), averaged with the kernel.

Everything is vectorised over grains, contacts and heights (numpy, a kernel matrix per
frame); no Python loop runs over grains or contacts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.special import erf

from lammps_heap.analysis.profiles import disc_fraction_snapshots
from lammps_heap.analysis.stats import mean_and_error
from lammps_heap.config import contact
from lammps_heap.errors import AnalysisError

KERNELS = ("gaussian", "lucy")
DEFAULT_WIDTH = 0.5  # d: the kernel's standard deviation unless told otherwise
GAUSSIAN_CUT = 3.0  # the Gaussian is cut at 3 w
LUCY_RANGE = math.sqrt(10.5)  # c / w: the Lucy kernel of standard deviation w
DISC_SLICE = 0.05  # d: the thickest slice of the exact disc fraction under the kernel
LEVEL = 1e-9  # d: a branch this level is integrated as a point at its midpoint
BED_TYPE = 2  # the frozen bed's atom type (templates/heap.lmp.j2, stage glue)
_ERF_CUT = float(erf(GAUSSIAN_CUT / math.sqrt(2.0)))


@dataclass(frozen=True)
class Kernel:
    """A one-dimensional coarse-graining kernel of standard deviation ``width`` (d)."""

    name: str = "gaussian"
    width: float = DEFAULT_WIDTH

    def __post_init__(self) -> None:
        if self.name not in KERNELS:
            raise AnalysisError(f"unknown kernel {self.name!r}; one of {', '.join(KERNELS)}")
        if not (math.isfinite(self.width) and self.width > 0):
            raise AnalysisError(f"the kernel width must be a number > 0 (d), not {self.width}")

    @property
    def support(self) -> float:
        """Half-width of the kernel's support, d (3 w or c)."""
        return self.width * (GAUSSIAN_CUT if self.name == "gaussian" else LUCY_RANGE)

    def density(self, u: np.ndarray) -> np.ndarray:
        """psi(u), 1/d; integral 1 over its support."""
        u = np.asarray(u, dtype=float)
        if self.name == "gaussian":
            w = self.width
            value = np.exp(-0.5 * (u / w) ** 2) / (math.sqrt(2 * math.pi) * w * _ERF_CUT)
            return np.where(np.abs(u) < GAUSSIAN_CUT * w, value, 0.0)
        c = self.support
        s = np.minimum(np.abs(u) / c, 1.0)
        return 1.25 / c * (1.0 + 3.0 * s) * (1.0 - s) ** 3

    def cumulative(self, u: np.ndarray) -> np.ndarray:
        """F(u) = integral of psi from -inf to u (0 below the support, 1 above)."""
        u = np.asarray(u, dtype=float)
        if self.name == "gaussian":
            cut = GAUSSIAN_CUT * self.width
            inner = erf(np.clip(u, -cut, cut) / (math.sqrt(2.0) * self.width)) / _ERF_CUT
            return 0.5 * (1.0 + inner)
        s = np.clip(u / self.support, -1.0, 1.0)
        a = np.abs(s)
        return 0.5 + np.sign(s) * 1.25 * (a - 2 * a**3 + 2 * a**4 - 0.6 * a**5)

    def along(self, y: np.ndarray, y_a: np.ndarray, y_b: np.ndarray) -> np.ndarray:
        """int_0^1 psi(y - y_a - s (y_b - y_a)) ds for each height (rows) and segment from
        y_a to y_b (columns), 1/d: the kernel averaged along a branch."""
        y = np.asarray(y, float)[:, None]
        y_a, y_b = np.asarray(y_a, float)[None, :], np.asarray(y_b, float)[None, :]
        span = y_b - y_a
        level = np.abs(span) < LEVEL
        safe = np.where(level, 1.0, span)
        exact = (self.cumulative(y - y_a) - self.cumulative(y - y_b)) / safe
        return np.where(level, self.density(y - 0.5 * (y_a + y_b)), exact)


@dataclass(frozen=True)
class ContactLaw:
    """What restores the force LAMMPS applied from the dumped one (see
    :func:`applied_contact_forces`): k_n (mg/d), e, mu_g, dt (sqrt(d/g)), L (d)."""

    k_n: float
    restitution: float
    mu_g: float
    timestep: float
    length: float  # d: the periodic length along x (tells a ghost image from a grain)

    def __post_init__(self) -> None:
        ok = (
            self.k_n > 0 and 0 < self.restitution <= 1 and self.mu_g >= 0
            and self.timestep >= 0 and self.length > 0
        )  # fmt: skip
        if not ok:
            raise AnalysisError(
                f"contact law needs k_n > 0, 0 < e <= 1, mu_g >= 0, dt >= 0 and L > 0: {self}"
            )


def applied_contact_forces(
    grains: pd.DataFrame, contacts: pd.DataFrame, law: ContactLaw
) -> np.ndarray:
    """The contact forces on grain i as LAMMPS applied them at the dump's step (n x 3).

    ``compute pair/local`` calls Pair::single after the step, with the end-of-step
    velocities v(t); the force was applied with the half-step velocities
    v(t - dt/2) = v(t) - f(t) dt / 2m (velocity Verlet). Only the normal damping
    -eta_n v_n depends on them (no tangential damping here), and the Coulomb cap
    ``|F_t| = mu |F_n|`` of a sliding contact through F_n; both are restored here, with
    eta_n = 2 zeta sqrt(m_eff k_n) (m_eff = m_i m_j/(m_i+m_j), the mobile grain's mass
    against a frozen bed grain) as both kernels set it. A pair across the periodic
    boundary is evaluated with grain j's ghost image, whose velocity LAMMPS last
    communicated at the half step: only grain i's velocity is restored there. (With several
    MPI ranks the ghosts at subdomain boundaries are not told apart: their pairs keep the
    end-of-step damping, about 1 % of the force.) Needs the grains' total forces (fx, fy,
    fz in the snapshot); without them the dumped forces are returned as they are.
    """
    fn = contacts[["fnx", "fny", "fnz"]].to_numpy()
    ft = contacts[["ftx", "fty", "ftz"]].to_numpy()
    if not {"fx", "fy", "fz"} <= set(grains.columns) or len(contacts) == 0:
        return fn + ft
    i, j = _rows(grains, contacts)
    mass = grains["mass"].to_numpy()
    frozen = grains["type"].to_numpy() == BED_TYPE
    acc = grains[["fx", "fy", "fz"]].to_numpy() / mass[:, None]
    acc[frozen] = 0.0
    b = contacts[["bx", "by", "bz"]].to_numpy()
    n = b / np.linalg.norm(b, axis=1)[:, None]
    m_i, m_j = mass[i], mass[j]
    m_eff = np.where(frozen[j], m_i, np.where(frozen[i], m_j, m_i * m_j / (m_i + m_j)))
    zeta = contact.damping_ratio(law.restitution)
    eta = 2.0 * zeta * np.sqrt(m_eff * law.k_n)
    x = grains["x"].to_numpy()
    ghost_j = np.abs(x[i] - x[j]) > 0.5 * law.length  # j seen through the periodic boundary
    acc_j = np.where(ghost_j[:, None], 0.0, acc[j])
    dv_n = 0.5 * law.timestep * np.einsum("ka,ka->k", acc[i] - acc_j, n)
    fn_dumped = np.einsum("ka,ka->k", fn, n)
    fn_applied = fn_dumped + eta * dv_n
    ft_mag = np.linalg.norm(ft, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        capped = (ft_mag >= law.mu_g * np.abs(fn_dumped) * (1 - 1e-9)) & (
            np.abs(fn_applied) > np.abs(fn_dumped)
        )
        scale = np.where(capped, np.abs(fn_applied) / np.abs(fn_dumped), 1.0)
    return fn_applied[:, None] * n + ft * scale[:, None]


def _rows(grains: pd.DataFrame, contacts: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Row numbers in ``grains`` of each contact's grains i and j."""
    ids = grains["id"].to_numpy()
    order = np.argsort(ids)
    rows = []
    for col in ("id_i", "id_j"):
        want = contacts[col].to_numpy()
        at = np.searchsorted(ids, want, sorter=order)
        at = np.minimum(at, len(ids) - 1)
        found = order[at]
        if not np.array_equal(ids[found], want):
            raise AnalysisError("a contact names a grain that is not in the snapshot")
        rows.append(found)
    return rows[0], rows[1]


def grain_forces(grains: pd.DataFrame, contacts: pd.DataFrame, forces: np.ndarray) -> np.ndarray:
    """Sum of the contact forces on each grain (n_grains x 3): +f on i, -f on j."""
    i, j = _rows(grains, contacts)
    total = np.zeros((len(grains), 3))
    np.add.at(total, i, forces)
    np.add.at(total, j, -forces)
    return total


@dataclass(frozen=True)
class Frame:
    """The coarse-grained fields of one snapshot at the heights ``y``: a dict of arrays
    (one value per height), densities per slab area A = L W."""

    step: int
    fields: dict[str, np.ndarray]


# Fields summed frame by frame (kinetic sums before the mean velocity is removed).
_SUMS = (
    "mass_density", "number_density", "phi_projected", "px", "py", "pz",
    "kxx", "kyy", "kzz", "kxy", "cxx", "cyy", "czz", "cxy",
    "wall_contacts", "wall_fx", "wall_fy", "wall_fn", "bed_fx", "bed_fy",
)  # fmt: skip


def coarse_grain_frame(
    grains: pd.DataFrame,
    contacts: pd.DataFrame | None,
    y: np.ndarray,
    kernel: Kernel,
    length: float,
    gap: float,
    law: ContactLaw | None = None,
    step: int = 0,
) -> Frame:
    """Coarse-grained fields of one snapshot (module doc). ``grains``: a snapshot table
    (id, type, y, radius, mass, vx, vy, vz; optionally fx fy fz and the f_sidewalls[k],
    f_floor[k] contact columns of output.contacts); ``contacts``: a contacts.dump frame
    (None: no contact stress); ``law``: restores the applied forces
    (:func:`applied_contact_forces`; None: the dumped forces as they are)."""
    y = np.asarray(y, dtype=float)
    area = length * gap
    yi = grains["y"].to_numpy()
    radius = grains["radius"].to_numpy()
    mobile = grains["type"].to_numpy() != BED_TYPE
    mass = np.where(mobile, grains["mass"].to_numpy(), 0.0)
    v = grains[["vx", "vy", "vz"]].to_numpy()
    psi = kernel.density(y[:, None] - yi[None, :])  # n_y x n_grains
    out: dict[str, np.ndarray] = {}
    out["mass_density"] = psi @ mass / area
    out["number_density"] = psi @ mobile.astype(float) / area
    out["phi_projected"] = _disc_fraction(grains, y, kernel, length)
    mv = mass[:, None] * v
    for a, k in enumerate("xyz"):
        out[f"p{k}"] = psi @ mv[:, a] / area
    for ab, (a, b) in (("xx", (0, 0)), ("yy", (1, 1)), ("zz", (2, 2)), ("xy", (0, 1))):
        out[f"k{ab}"] = psi @ (mv[:, a] * v[:, b]) / area
    # Contact stress: pairs of mobile grains along their branch; contacts with the bed,
    # the floor and the sidewalls from the contact point to the grain's centre.
    ya, yb, fb = [], [], []  # segment ends and f_a b_b per segment (4 components)
    bed_force = []  # (y of the contact point, force on the mobile grain) for bed_f*
    if contacts is not None and len(contacts):
        f = applied_contact_forces(grains, contacts, law) if law else (
            contacts[["fnx", "fny", "fnz", "ftx", "fty", "ftz"]].to_numpy().reshape(-1, 2, 3).sum(1)
        )  # fmt: skip
        i, j = _rows(grains, contacts)
        b = contacts[["bx", "by", "bz"]].to_numpy()
        pair = mobile[i] & mobile[j]
        ya.append(yi[i[pair]])
        yb.append(yi[j[pair]])
        fb.append(_products(f[pair], b[pair]))
        # one grain frozen: the mobile grain m, the force on it, the branch from the
        # contact point c to its centre (c at r_m - delta/2 from the bed grain's surface)
        on_i = mobile[i] & ~mobile[j]
        on_j = mobile[j] & ~mobile[i]
        dist = np.linalg.norm(b, axis=1)
        overlap = radius[i] + radius[j] - dist
        unit = b / dist[:, None]  # from j to i
        for sel, m_rows, sign in ((on_i, i, 1.0), (on_j, j, -1.0)):
            reach = radius[m_rows[sel]] - 0.5 * overlap[sel]
            branch = sign * unit[sel] * reach[:, None]  # centre - contact point
            y_m = yi[m_rows[sel]]
            force = sign * f[sel]
            ya.append(y_m)
            yb.append(y_m - branch[:, 1])
            fb.append(_products(force, branch))
            bed_force.append((y_m - branch[:, 1], force))
    out_wall = _wall_contacts(grains, "f_sidewalls", mobile)
    out_floor = _wall_contacts(grains, "f_floor", mobile)
    if out_floor is not None:
        centre, point, force = out_floor
        ya.append(centre[:, 1])
        yb.append(point[:, 1])
        fb.append(_products(force, centre - point))
        bed_force.append((point[:, 1], force))
    if out_wall is not None:
        # a flat sidewall touches a grain at its own height: the branch is along z only
        centre, point, force = out_wall
        y_m = centre[:, 1]
        ya.append(y_m)
        yb.append(point[:, 1])
        fb.append(_products(force, centre - point))
        psi_w = kernel.density(y[:, None] - y_m[None, :])
        out["wall_contacts"] = psi_w.sum(axis=1)  # grains on a wall per d of height
        out["wall_fx"] = psi_w @ force[:, 0] / area
        out["wall_fy"] = psi_w @ force[:, 1] / area
        out["wall_fn"] = psi_w @ np.abs(force[:, 2]) / area
    else:
        for name in ("wall_contacts", "wall_fx", "wall_fy", "wall_fn"):
            out[name] = np.zeros_like(y)
    if ya:
        line = kernel.along(y, np.concatenate(ya), np.concatenate(yb))
        products = np.concatenate(fb, axis=0)
        stress = -(line @ products) / area
        for col, ab in enumerate(("xx", "yy", "zz", "xy")):
            out[f"c{ab}"] = stress[:, col]
    else:
        for ab in ("xx", "yy", "zz", "xy"):
            out[f"c{ab}"] = np.zeros_like(y)
    out["bed_fx"], out["bed_fy"] = np.zeros_like(y), np.zeros_like(y)
    for y_c, force in bed_force:
        psi_b = kernel.density(y[:, None] - y_c[None, :])
        out["bed_fx"] = out["bed_fx"] + psi_b @ force[:, 0] / area
        out["bed_fy"] = out["bed_fy"] + psi_b @ force[:, 1] / area
    return Frame(step=step, fields=out)


def _products(force: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """f_a b_b for ab = xx, yy, zz, xy (rows: contacts)."""
    return np.column_stack([
        force[:, 0] * branch[:, 0], force[:, 1] * branch[:, 1],
        force[:, 2] * branch[:, 2], force[:, 0] * branch[:, 1],
    ])  # fmt: skip


def _wall_contacts(
    grains: pd.DataFrame, prefix: str, mobile: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(grain centre, contact point, force) of the grains touching a wall fix with the
    ``contacts`` keyword (columns PREFIX[1] flag, [2-4] force, [5-7] contact point);
    None without those columns."""
    names = [f"{prefix}[{k}]" for k in range(1, 8)]
    if not set(names) <= set(grains.columns):
        return None
    touching = (grains[names[0]].to_numpy() > 0) & mobile
    rows = grains[touching]
    return (
        rows[["x", "y", "z"]].to_numpy(),
        rows[names[4:7]].to_numpy(),
        rows[names[1:4]].to_numpy(),
    )


def _disc_fraction(
    grains: pd.DataFrame, y: np.ndarray, kernel: Kernel, length: float
) -> np.ndarray:
    """phi_projected(y) = int phi_exact(t) psi(y - t) dt: the exact circle-segment disc fraction
    (lammps_heap.analysis.profiles.disc_fraction_snapshots) in thin slices of
    h = min(DISC_SLICE, w / 8), then averaged with the kernel (midpoint rule: the slices add
    h^2/12 to the kernel's variance, under 0.2 %)."""
    yi, radius = grains["y"].to_numpy(), grains["radius"].to_numpy()
    if len(yi) == 0:
        return np.zeros(len(y))
    h = min(DISC_SLICE, kernel.width / 8.0)
    lo = math.floor(float((yi - radius).min()) / h) * h
    hi = math.ceil(float((yi + radius).max()) / h) * h
    edges = lo + h * np.arange(round((hi - lo) / h) + 1)
    phi = disc_fraction_snapshots([grains], length, edges)[0]
    centres = 0.5 * (edges[1:] + edges[:-1])
    return kernel.density(y[:, None] - centres[None, :]) @ (phi * h)


@dataclass(frozen=True)
class CoarseProfiles:
    """Window-averaged coarse-grained profiles: ``table`` has one row per height y and the
    binned profiles' column names (mass_density, phi_projected, vx, sigma_xy, ..., wall_fx)
    with a ``<name>_err`` standard error beside each, plus the parts of the stress
    (``sigma_k_*`` kinetic, ``sigma_c_*`` contact) and the bed's force density.
    ``fine``: the same fields (means only) at heights ``refine`` times closer, for
    integrals such as the momentum balance when w is small against the bin spacing
    (None when refine = 1)."""

    table: pd.DataFrame
    kernel: Kernel
    n_frames: int
    n_contacts: int  # contacts in all frames together
    fine: pd.DataFrame | None = None


def refinement(spacing: float, kernel: Kernel) -> int:
    """The odd factor that makes heights ``spacing`` apart at most w/2 apart."""
    k = max(1, math.ceil(spacing / (0.5 * kernel.width) - 1e-9))
    return k if k % 2 else k + 1


def coarse_grain(
    snapshots: Iterable[pd.DataFrame],
    contacts: dict[int, pd.DataFrame] | None,
    y: np.ndarray,
    kernel: Kernel,
    length: float,
    gap: float,
    law: ContactLaw | None = None,
    refine: int = 1,
) -> CoarseProfiles:
    """Coarse-grain each snapshot (its step in ``frame.attrs["step"]``) with the contacts
    of the same step, and average over the frames (errors: lammps_heap.analysis.stats).
    Snapshots without a contact frame are left out when ``contacts`` is given. With an
    odd ``refine`` > 1 (evenly spaced ``y``), the fields are also computed on a grid
    refine times finer that holds ``y`` (``CoarseProfiles.fine``, means only)."""
    y = np.asarray(y, dtype=float)
    if refine < 1 or refine % 2 == 0:
        raise AnalysisError(f"refine must be an odd number >= 1, not {refine}")
    if refine > 1:
        spacing = (y[1] - y[0]) / refine
        half = (refine - 1) // 2
        grid = y[0] - half * spacing + spacing * np.arange(len(y) * refine)
        at_y = half + refine * np.arange(len(y))
    else:
        grid, at_y = y, np.arange(len(y))
    frames, n_contacts = [], 0
    for snap in snapshots:
        step = int(snap.attrs.get("step", 0))
        c = None
        if contacts is not None:
            if step not in contacts:
                continue
            c = contacts[step]
            n_contacts += len(c)
        frames.append(coarse_grain_frame(snap, c, grid, kernel, length, gap, law, step))
    if not frames:
        raise AnalysisError("no snapshot with its contacts to coarse-grain")
    on_y = [Frame(f.step, {k: v[at_y] for k, v in f.fields.items()}) for f in frames]
    result = average_frames(on_y, y, kernel, n_contacts)
    if refine == 1:
        return result
    fine = average_frames(frames, grid, kernel, n_contacts, errors=False).table
    return CoarseProfiles(result.table, kernel, result.n_frames, n_contacts, fine)


def average_frames(
    frames: list[Frame], y: np.ndarray, kernel: Kernel, n_contacts: int = 0, errors: bool = True
) -> CoarseProfiles:
    """Window means and errors (NaN with ``errors=False``) of per-frame fields; the Favre
    velocity is the ratio of the mean momentum and mass densities, the kinetic stress is
    taken about it."""
    stack = {name: np.array([f.fields[name] for f in frames]) for name in _SUMS}
    rho = stack["mass_density"]
    rho_mean = rho.mean(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        velocity = {
            k: np.where(rho_mean > 0, stack[f"p{k}"].mean(0) / rho_mean, 0.0) for k in "xyz"
        }
        per_frame_v = {k: np.where(rho > 0, stack[f"p{k}"] / rho, np.nan) for k in "xyz"}
    table = pd.DataFrame({"y": y})

    def put(name: str, samples: np.ndarray, value: np.ndarray | None = None) -> None:
        # frames where a height holds no mass (velocity undefined) take the other frames'
        # mean there; a height empty in every frame gets 0
        seen = np.isfinite(samples)
        count = seen.sum(axis=0)
        fill = np.where(count > 0, np.where(seen, samples, 0.0).sum(0) / np.maximum(count, 1), 0)
        filled = np.where(seen, samples, fill[None, :])
        if errors:
            mean, err = mean_and_error(filled)
        else:
            mean, err = filled.mean(axis=0), np.full(filled.shape[1], np.nan)
        table[name] = mean if value is None else value
        # an error needs at least two frames with a value there (a velocity where the
        # kernel reaches grains in one frame only has none)
        table[f"{name}_err"] = np.where(count >= 2, err, np.nan)

    for name in ("mass_density", "phi_projected"):
        put(name, stack[name])
    put("number_density", stack["number_density"])
    for k in "xyz":
        put(f"v{k}", per_frame_v[k], velocity[k])
    for ab in ("xx", "yy", "zz", "xy"):
        a, b = ab
        kinetic = -(stack[f"k{ab}"] - rho * (velocity[a] * velocity[b])[None, :])
        put(f"sigma_k_{ab}", kinetic)
        put(f"sigma_c_{ab}", stack[f"c{ab}"])
        put(f"sigma_{ab}", kinetic + stack[f"c{ab}"])
    with np.errstate(invalid="ignore", divide="ignore"):
        temperature = np.where(
            rho > 0,
            sum(stack[f"k{a}{a}"] - rho * velocity[a][None, :] ** 2 for a in "xyz") / (3 * rho),
            np.nan,
        )
    put("temperature", temperature)
    for name in ("wall_contacts", "wall_fx", "wall_fy", "wall_fn", "bed_fx", "bed_fy"):
        put(name, stack[name])
    return CoarseProfiles(table=table, kernel=kernel, n_frames=len(frames), n_contacts=n_contacts)
