"""Cross-check of the contact law: LAMMPS as this package configures it, against the
independent implementation in :mod:`lammps_heap.crosscheck.reference` and against analytic answers.

Every scenario is a small :class:`Scene` (spheres, flat walls, frozen bed grains, gravity)
that both sides integrate from the same initial state at the configured time step. The
LAMMPS side is rendered from templates/crosscheck.lmp.j2, which takes the contact law from
templates/partials/contact.lmp.j2 exactly as the heap deck does, and is run in-process
through the ``lammps`` module. Each side's trajectory goes through the same measurement
code, and each measured quantity becomes :class:`Row`\\ s of one table:

* a theory row per quantity with an analytic answer: rel_diff = |L - A| / max(|A|, scale);
* one agreement row per scenario: the worst |L - R| / max(|R|, scale) over every quantity
  it measured (both sides make the same discrete choices, so they must agree to roundoff);
* for the packing, trajectory rows: the largest difference between the two sides over all
  grains and steps (rel_diff holds it, in the unit the quantity names), and the number of
  contacts of each class seen by each side.

Each scenario runs with the kernel (``material.kernel``) that a heap deck of its mass model
uses (:func:`scene_config`), and the reference with that kernel's conventions
(:data:`lammps_heap.crosscheck.reference.CONVENTIONS`); every row names its kernel. One more
scenario, :class:`KernelDifference`, runs the same equal_mass scenes with both kernels and
measures how far apart they end up (on both sides: the difference must be the same).

Scenarios (shared/notes/physics.md, "Checks with exact answers"): head-on impacts for each
pair class (restitution e, contact time t_c), oblique impacts on a wall and between grains
(tangential restitution, spin; gross sliding at large incidence), a sphere on an incline
(rolling and sliding accelerations), a small packing under gravity (step by step).
Tolerances are module constants, justified in the docs ("Cross-check of the contact
law").
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from lammps_heap.analysis.fits import weighted_line
from lammps_heap.config import SimulationConfig, contact
from lammps_heap.crosscheck.reference import Conventions
from lammps_heap.crosscheck.scenes import (
    Grain,
    Scene,
    Trajectory,
    Wall,
    run_lammps,
    run_reference,
    scene_config,
)
from lammps_heap.errors import RunError

IMPACT_SPEED = 1.0  # sqrt(gd): a typical collision speed in the surface flow
PHASES = 16  # head-on runs per pair class, contact starting at (k + 1/2)/PHASES of a step
OBLIQUE_PHASES = 4
OBLIQUE_ANGLES = (0.0, 20.0, 40.0, 60.0, 70.0, 80.0, 85.0)  # incidence from the normal
# Gross sliding throughout a rigid-body impact needs tan(alpha) >= 3.5 mu (1 + e); the
# analytic limit is compared only at angles this factor above that threshold (measured:
# with the tangential spring the limit already holds to 0.5% from 0.55 times it).
SLIDING_MARGIN = 1.5
COPY_SPACING = 4.0  # d between independent copies of one impact in a scene
INCLINE_STEPS = 2000
INCLINE_SKIP = 200  # steps left out of the acceleration fit (the spring loading)
PACKING_GRAINS = (6, 4)  # columns x rows of the small packing
PACKING_STEPS = 3000

# Tolerances (docs, "Cross-check of the contact law"). Impact tolerances are in time
# steps: a contact starts and ends between two steps, which makes one impact's e and t_c
# first order in dt / t_c, with a size that grows with the damping (zeta / e for e, zeta
# for t_c). Each is about 1.3 to 2 times the largest deviation measured with 64 phases for
# e from 0.1 to 1 at dt = 7e-5 and 1e-4 (at the paper's e = 0.88, zeta/e = 0.046: mean
# 0.007, single 0.34 and t_c 0.13 steps). The row's tolerance is the value times dt / t_c.
TOL_AGREE = 1e-10  # LAMMPS = reference, relative, for quantities from one short run


def tol_e_mean(zeta_over_e: float) -> float:
    """Mean e over PHASES phases vs e, in steps: 0.03 + 2 (zeta/e)^2."""
    return 0.03 + 2.0 * zeta_over_e**2


def tol_e_single(zeta_over_e: float) -> float:
    """Any single impact's e vs e, in steps: 0.25 + 4 zeta/e."""
    return 0.25 + 4.0 * zeta_over_e


def tol_contact_time(zeta: float) -> float:
    """Mean t_c over PHASES phases vs the formula, in steps: 0.1 + 1.8 zeta."""
    return 0.1 + 1.8 * zeta


TOL_SLIDING = 1e-2  # tangential restitution and spin vs the gross-sliding limit
TOL_HEAD_ON_SPIN = 1e-12  # spin after a head-on impact (exactly zero)
TOL_INCLINE = 1e-3  # incline accelerations vs (5/7) g sin(theta), g (sin - mu cos)
# Packing, step by step: positions within TOL_PACK_X; a position difference dx shows up
# as dF = k_n dx in the contact forces and dv = omega_c dx in the velocities (omega_c =
# sqrt(k_n / m_eff), the stiffest contact), so those tolerances follow from it (x 2).
TOL_PACK_X = 1e-9  # d (measured <= 5e-12 after 3000 steps over 12 seeds: roundoff growth)
TOL_PACK_KE = 1e-6  # relative, kinetic energy at the last step


# ------------------------------------------------------------------ rows
@dataclass(frozen=True)
class Row:
    """One line of the table; ``passed`` is the ``pass`` column, ``kernel`` the LAMMPS
    kernel the row checks (set by :func:`run_scenario`)."""

    scenario: str
    quantity: str
    lammps: float | None
    reference: float | None
    analytic: float | None
    rel_diff: float
    tolerance: float
    passed: bool
    kernel: str = ""

    def to_dict(self) -> dict[str, object]:
        """The fields in the order of :data:`COLUMNS`."""
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["pass"] = data.pop("passed")
        return {k: data[k] for k in COLUMNS}


@dataclass(frozen=True)
class Measured:
    """One quantity measured on both sides; ``analytic`` None when there is no answer.
    ``scale`` is the floor of the denominator of rel_diff, for answers that can be 0."""

    quantity: str
    lammps: float
    reference: float
    analytic: float | None = None
    tolerance: float = 0.0
    scale: float = 0.0


def _rel(a: float, b: float, scale: float) -> float:
    denominator = max(abs(b), scale)
    if denominator == 0.0:
        return 0.0 if a == b else math.inf
    return abs(a - b) / denominator


def rows_of(scenario: str, measured: Sequence[Measured], tol_agree: float = TOL_AGREE) -> list:
    """Theory rows for the quantities with an answer, then one agreement row."""
    rows = []
    for q in measured:
        if q.analytic is None:
            continue
        rel = _rel(q.lammps, q.analytic, q.scale)
        rows.append(
            Row(scenario, q.quantity, q.lammps, q.reference, q.analytic, rel, q.tolerance,
                bool(rel <= q.tolerance))
        )  # fmt: skip
    worst = max(measured, key=lambda q: _rel(q.lammps, q.reference, q.scale))
    rel = _rel(worst.lammps, worst.reference, worst.scale)
    rows.append(
        Row(scenario, f"LAMMPS = reference (worst of {len(measured)}: {worst.quantity})",
            worst.lammps, worst.reference, None, rel, tol_agree, bool(rel <= tol_agree))
    )  # fmt: skip
    return rows


# ------------------------------------------------------------------ measurements
def _pair_overlap(traj: Trajectory, radius: np.ndarray, i: int, j: int) -> np.ndarray:
    r = np.linalg.norm(traj.x[:, i] - traj.x[:, j], axis=1)
    return radius[i] + radius[j] - r


def _wall_overlap(traj: Trajectory, radius: np.ndarray, i: int, axis: int, lo: float):
    return radius[i] - (traj.x[:, i, axis] - lo)


def contact_interval(delta: np.ndarray, dt: float) -> tuple[float, float]:
    """(start, end) of the one contact in an overlap series, each interpolated linearly
    between the two steps around delta = 0 (delta is linear in time there to O(dt^2))."""
    touching = np.flatnonzero(delta > 0)
    if len(touching) == 0 or touching[0] == 0 or touching[-1] == len(delta) - 1:
        raise RunError("cross-check scene: the contact does not start and end inside the run")
    a, b = touching[0], touching[-1]
    start = (a - 1 + delta[a - 1] / (delta[a - 1] - delta[a])) * dt
    end = (b + delta[b] / (delta[b] - delta[b + 1])) * dt
    return start, end


def _phase_gaps(timestep: float, phases: int) -> list[float]:
    """Initial gaps (2 + (k + 1/2)/phases) v dt, k < phases: the k-th copy touches at the
    fraction (k + 1/2)/phases of its third step (no force acts before, so exactly)."""
    step = IMPACT_SPEED * timestep
    return [(2.0 + (k + 0.5) / phases) * step for k in range(phases)]


def _steps_for(contact_time: float, timestep: float) -> int:
    """Steps of an impact scene: the approach, the contact with 50% to spare, 4 after."""
    return 4 + math.ceil(1.5 * contact_time / timestep) + 4


# ------------------------------------------------------------------ scenarios
@dataclass(frozen=True)
class HeadOn:
    """Head-on impacts of one pair class at IMPACT_SPEED, PHASES copies side by side.

    Answer: e (the damping is set from it pair by pair) and
    t_c = pi / sqrt(k_n/m_eff - (eta_n/2 m_eff)^2) (lammps_heap.config.contact.contact_time).
    """

    pair: contact.PairClass
    mass_model: str

    @property
    def name(self) -> str:
        return f"head-on {self.pair.name}, {self.mass_model}"

    def scene(self, config: SimulationConfig) -> Scene:
        dt, v = config.protocol.timestep, IMPACT_SPEED
        p, grains = self.pair, []
        r_i = p.d_i / 2
        for k, gap in enumerate(_phase_gaps(dt, PHASES)):
            y = k * COPY_SPACING
            m_i = contact.grain_mass(p.d_i, self.mass_model)
            if p.partner == "sidewall":
                grains.append(Grain((0.0, y, r_i + gap), p.d_i, m_i, (0.0, 0.0, -v)))
                continue
            d_j = p.d_j if p.d_j is not None else 1.0  # a bed grain of diameter d
            grains.append(Grain((-(r_i + d_j / 2 + gap), y, 0.0), p.d_i, m_i, (v, 0.0, 0.0)))
            m_j = contact.grain_mass(d_j, self.mass_model)
            grains.append(Grain((0.0, y, 0.0), d_j, m_j, frozen=p.partner == "bed"))
        walls = (Wall("sidewalls", "zplane", 0.0, None),) if p.partner == "sidewall" else ()
        return Scene(tuple(grains), _steps_for(p.contact_time, dt), dt, walls)

    def measure(self, scene: Scene, traj: Trajectory) -> dict[str, np.ndarray]:
        radius, dt = scene.diameters / 2, scene.timestep
        e, t_c, spin = [], [], []
        per_copy = 1 if self.pair.partner == "sidewall" else 2
        for k in range(PHASES):
            i = per_copy * k
            if per_copy == 1:
                delta = _wall_overlap(traj, radius, i, 2, 0.0)
                v_after = traj.v[-1, i, 2]
            else:
                delta = _pair_overlap(traj, radius, i, i + 1)
                v_after = -(traj.v[-1, i, 0] - traj.v[-1, i + 1, 0])
            start, end = contact_interval(delta, dt)
            e.append(v_after / IMPACT_SPEED)
            t_c.append(end - start)
            spin.append(np.abs(traj.omega[-1, i : i + per_copy]).max())
        return {"e": np.array(e), "t_c": np.array(t_c), "spin": np.array(spin)}

    def rows(self, config: SimulationConfig, scene: Scene, lmp: Trajectory, ref: Trajectory):
        L, R = self.measure(scene, lmp), self.measure(scene, ref)
        e = config.material.restitution
        t_c = self.pair.contact_time
        per_step = scene.timestep / t_c  # tolerances are in steps
        zeta = contact.damping_ratio(e)
        n = f"{PHASES} phases"
        measured = [
            Measured(f"e, mean of {n}", L["e"].mean(), R["e"].mean(), e,
                     tol_e_mean(zeta / e) * per_step),
            Measured(f"e, min of {n}", L["e"].min(), R["e"].min(), e,
                     tol_e_single(zeta / e) * per_step),
            Measured(f"e, max of {n}", L["e"].max(), R["e"].max(), e,
                     tol_e_single(zeta / e) * per_step),
            Measured(f"t_c, mean of {n}", L["t_c"].mean(), R["t_c"].mean(), t_c,
                     tol_contact_time(zeta) * per_step),
            Measured("spin after impact, max |omega|", L["spin"].max(), R["spin"].max(), 0.0,
                     TOL_HEAD_ON_SPIN, scale=1.0),
        ]  # fmt: skip
        for name in ("e", "t_c"):
            measured += [
                Measured(f"{name}, phase {k}/{PHASES}", a, b)
                for k, (a, b) in enumerate(zip(L[name], R[name], strict=True))
            ]
        return rows_of(self.name, measured)


def friction_impulse_factor(e: float) -> float:
    """kappa = (integral of |F_n| dt) / (m_eff v_n) over one impact = 1 - e + 2 e_max.

    The overlap of a damped linear spring obeys delta'' = -omega^2 delta - 2 zeta omega
    delta'. The normal force -m_eff delta'' repels until the separation speed peaks at
    e_max v_n (where delta'' = 0: omega_d t = pi - 2 asin(zeta)), then attracts while the
    speed falls back to e v_n. So the integral of F_n is (1 + e) m_eff v_n and that of
    |F_n| is (1 - e + 2 e_max) m_eff v_n, with e_max = e exp(2 zeta asin(zeta) /
    sqrt(1 - zeta^2)). The Coulomb limit uses |F_n| (lammps_heap.crosscheck.reference): the friction
    impulse of a contact that slides throughout is mu kappa m_eff v_n. kappa = 1.885841
    for e = 0.88 (1 + e = 1.88), 1 for e = 1.
    """
    zeta = contact.damping_ratio(e)
    e_max = e * math.exp(2 * zeta * math.asin(zeta) / math.sqrt(1 - zeta**2))
    return 1 - e + 2 * e_max


@dataclass(frozen=True)
class Oblique:
    """Oblique impacts at IMPACT_SPEED over OBLIQUE_ANGLES, no initial spin: a grain of
    d_max on a sidewall (mu_w), or a grain of d_min on a resting grain of d_max (mu_g).

    Gross sliding (the contact slides throughout, tan(alpha) >= 3.5 mu (1+e) for rigid
    spheres): the tangential impulse is mu times the integral of |F_n|, so v_t'/v_t =
    1 - mu kappa v_n/v_t and the spin of the incoming grain is omega R / v_n = 2.5 mu kappa
    m_eff/m_i (I = 2/5 m R^2; m_eff = m_i on a wall), with kappa from
    :func:`friction_impulse_factor` (the notes' 1 + e if F_n never turned attractive;
    1.885841 instead of 1.88 for e = 0.88). v_t and v_n are relative velocities of the
    centres in the frame of the contact normal at first touch; the spin is taken about
    n x t (positive: rolling-like).
    """

    partner: str
    mass_model: str

    @property
    def name(self) -> str:
        return f"oblique, grain on {self.partner}, {self.mass_model}"

    def masses(self, config: SimulationConfig) -> tuple[float, float, float | None]:
        """(d, m) of the incoming grain and m of the target (None: the wall)."""
        g = config.grains
        if self.partner == "sidewall":
            return g.d_max, contact.grain_mass(g.d_max, self.mass_model), None
        m_target = contact.grain_mass(g.d_max, self.mass_model)
        return g.d_min, contact.grain_mass(g.d_min, self.mass_model), m_target

    def mu(self, config: SimulationConfig) -> float:
        return config.material.mu_w if self.partner == "sidewall" else config.material.mu_g

    def m_ratio(self, config: SimulationConfig) -> float:
        """m_eff / m_i of the incoming grain."""
        _, m_i, m_j = self.masses(config)
        return contact.effective_mass(m_i, m_j) / m_i

    def scene(self, config: SimulationConfig) -> Scene:
        dt, v, mat = config.protocol.timestep, IMPACT_SPEED, config.material
        d_i, m_i, m_j = self.masses(config)
        d_j = config.grains.d_max
        t_c = contact.contact_time(contact.effective_mass(m_i, m_j), mat.k_n, mat.restitution)
        grains = []
        for k, alpha in enumerate(OBLIQUE_ANGLES):
            a = math.radians(alpha)
            for p, gap in enumerate(_phase_gaps(dt, OBLIQUE_PHASES)):
                y = (k * OBLIQUE_PHASES + p) * COPY_SPACING
                if m_j is None:  # normal gap gap cos(alpha) closes at v cos(alpha)
                    z = d_i / 2 + gap * math.cos(a)
                    velocity = (v * math.sin(a), 0.0, -v * math.cos(a))
                    grains.append(Grain((0.0, y, z), d_i, m_i, velocity))
                    continue
                # Along x at the impact parameter that makes the normal at touch alpha.
                reach = (d_i + d_j) / 2
                position = (-reach * math.cos(a) - gap, y + reach * math.sin(a), 0.0)
                grains.append(Grain(position, d_i, m_i, (v, 0.0, 0.0)))
                grains.append(Grain((0.0, y, 0.0), d_j, m_j))
        walls = (Wall("sidewalls", "zplane", 0.0, None),) if m_j is None else ()
        return Scene(tuple(grains), _steps_for(t_c, dt), dt, walls)

    def frame(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """(n, t) at first touch: n from the partner to the incoming grain, t along v_t."""
        a = math.radians(alpha)
        if self.partner == "sidewall":
            return np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
        return np.array([-math.cos(a), math.sin(a), 0.0]), np.array([math.sin(a), math.cos(a), 0])

    def measure(self, scene: Scene, traj: Trajectory) -> dict[float, tuple[float, float]]:
        """{alpha: (v_t'/v_t, omega R / v_n)}, each the mean over OBLIQUE_PHASES copies."""
        radius = scene.diameters / 2
        per_copy = 1 if self.partner == "sidewall" else 2
        out, copy = {}, 0
        for alpha in OBLIQUE_ANGLES:
            n, t = self.frame(alpha)
            axis = np.cross(n, t)
            a = math.radians(alpha)
            ratios, spins = [], []
            for _ in range(OBLIQUE_PHASES):
                i = per_copy * copy
                copy += 1
                if per_copy == 1:
                    delta = _wall_overlap(traj, radius, i, 2, 0.0)
                    v_rel = traj.v[-1, i]
                else:
                    delta = _pair_overlap(traj, radius, i, i + 1)
                    v_rel = traj.v[-1, i] - traj.v[-1, i + 1]
                contact_interval(delta, scene.timestep)  # one complete contact, or an error
                v_t = IMPACT_SPEED * math.sin(a)
                ratios.append(float(v_rel @ t) / v_t if alpha > 0 else 0.0)
                v_n = IMPACT_SPEED * math.cos(a)
                spins.append(float(traj.omega[-1, i] @ axis) * radius[i] / v_n)
            out[alpha] = (float(np.mean(ratios)), float(np.mean(spins)))
        return out

    def sliding(self, config: SimulationConfig, alpha: float) -> bool:
        """Gross sliding throughout, with margin: tan(alpha) >= 1.5 * 3.5 mu (1 + e)."""
        e = config.material.restitution
        threshold = SLIDING_MARGIN * 3.5 * self.mu(config) * (1 + e)
        return alpha > 0 and math.tan(math.radians(alpha)) >= threshold

    def rows(self, config: SimulationConfig, scene: Scene, lmp: Trajectory, ref: Trajectory):
        L, R = self.measure(scene, lmp), self.measure(scene, ref)
        mu, e = self.mu(config), config.material.restitution
        measured = []
        for alpha in OBLIQUE_ANGLES:
            (lr, ls), (rr, rs) = L[alpha], R[alpha]
            ratio_a = spin_a = None
            if alpha == 0:
                spin_a = 0.0
            elif self.sliding(config, alpha):
                kappa = friction_impulse_factor(e)
                ratio_a = 1 - mu * kappa / math.tan(math.radians(alpha))
                spin_a = 2.5 * mu * kappa * self.m_ratio(config)
            if alpha > 0:
                measured.append(
                    Measured(f"v_t'/v_t at {alpha:g} deg", lr, rr, ratio_a, TOL_SLIDING, 1.0)
                )
            measured.append(
                Measured(f"omega R/v_n at {alpha:g} deg", ls, rs, spin_a, TOL_SLIDING, 1.0)
            )
        return rows_of(self.name, measured)


@dataclass(frozen=True)
class Incline:
    """A 1d sphere released at rest on a plane wall (mu_w) under gravity tilted by theta:
    g = (sin theta, -cos theta, 0) on the wall y = 0.

    Rolling without slip iff tan(theta) <= (7/2) mu: a = (5/7) g sin(theta), and the spin
    follows, -d(omega_z)/dt R = a. Sliding otherwise: a = g (sin(theta) - mu cos(theta)),
    -d(omega_z)/dt R = (5/2) mu g cos(theta). Both fitted as straight lines over steps
    INCLINE_SKIP.. INCLINE_STEPS (the undamped tangential spring rings about the static
    load; the fit averages it out).
    """

    regime: str
    mass_model: str

    def theta(self, config: SimulationConfig) -> float:
        """Degrees: a quarter of the rolling limit's tangent, or twice it (30 if mu = 0)."""
        mu = config.material.mu_w
        if mu == 0:
            return 30.0
        factor = 0.25 if self.regime == "rolling" else 2.0
        return math.degrees(math.atan(factor * 3.5 * mu))

    @property
    def name(self) -> str:
        return f"incline, {self.regime}, {self.mass_model}"

    def scene(self, config: SimulationConfig) -> Scene:
        th = math.radians(self.theta(config))
        m = contact.grain_mass(1.0, self.mass_model)
        # Start at the static overlap m g cos(theta) / k_n: no normal ringing.
        y = 0.5 - m * math.cos(th) / config.material.k_n
        grain = Grain((0.0, y, 0.0), 1.0, m)
        return Scene(
            (grain,), INCLINE_STEPS, config.protocol.timestep,
            (Wall("floor", "yplane", 0.0, None),), (math.sin(th), -math.cos(th), 0.0),
        )  # fmt: skip

    def measure(self, scene: Scene, traj: Trajectory) -> tuple[float, float]:
        t = np.arange(scene.steps + 1) * scene.timestep
        window = slice(INCLINE_SKIP, None)
        accel = weighted_line(t[window], traj.v[window, 0, 0]).slope
        spin = weighted_line(t[window], -traj.omega[window, 0, 2] * 0.5).slope
        return accel, spin

    def rows(self, config: SimulationConfig, scene: Scene, lmp: Trajectory, ref: Trajectory):
        (la, ls), (ra, rs) = self.measure(scene, lmp), self.measure(scene, ref)
        mu, th = config.material.mu_w, math.radians(self.theta(config))
        if self.regime == "rolling":
            accel = spin = 5.0 / 7.0 * math.sin(th)
        else:
            accel = math.sin(th) - mu * math.cos(th)
            spin = 2.5 * mu * math.cos(th)
        label = f"theta = {math.degrees(th):.2f} deg"
        measured = [
            Measured(f"a / g at {label}", la, ra, accel, TOL_INCLINE),
            Measured(f"-(d omega_z/dt) R / g at {label}", ls, rs, spin, TOL_INCLINE, 0.1),
        ]
        return rows_of(self.name, measured)


@dataclass(frozen=True)
class Packing:
    """PACKING_GRAINS grains (random diameters, 3D random velocities of rms initial_speed)
    on a square array between the sidewalls, above a floor (mu_w), two of the bottom row
    frozen, under gravity tilted by theta, for PACKING_STEPS steps. Compared step by step:
    no analytic answer, the two sides must follow the same trajectory to roundoff growth.
    """

    mass_model: str

    @property
    def name(self) -> str:
        return f"packing, {self.mass_model}"

    def scene(self, config: SimulationConfig) -> Scene:
        g, pr, half_gap = config.grains, config.protocol, config.geometry.gap / 2
        rng = np.random.default_rng(pr.seed)
        columns, rows = PACKING_GRAINS
        grains = []
        for row in range(rows):
            # Rows d_max + 0.02 apart; along a row, neighbours 0.005 to 0.05 d apart.
            y = g.d_max / 2 + 0.02 + row * (g.d_max + 0.02)
            x, previous = 0.0, None
            for col in range(columns):
                d = float(rng.uniform(g.d_min, g.d_max))
                if previous is not None:
                    x += (previous + d) / 2 + float(rng.uniform(0.005, 0.05))
                previous = d
                frozen = row == 0 and col in (1, columns - 2)
                room = half_gap - d / 2
                z = 0.0 if frozen else float(rng.uniform(-0.9, 0.9) * room)
                vx, vy, vz = (0.0, 0.0, 0.0) if frozen else rng.normal(0, pr.initial_speed, 3)
                grains.append(
                    Grain((x, y, z), d, contact.grain_mass(d, self.mass_model),
                          (float(vx), float(vy), float(vz)), frozen=frozen)
                )  # fmt: skip
        walls = (
            Wall("sidewalls", "zplane", -half_gap, half_gap),
            Wall("floor", "yplane", 0.0, None),
        )
        th = pr.theta_rad
        return Scene(tuple(grains), PACKING_STEPS, pr.timestep, walls,
                     (math.sin(th), -math.cos(th), 0.0))  # fmt: skip

    @staticmethod
    def contact_steps(scene: Scene, traj: Trajectory) -> dict[str, int]:
        """(grain, step) or (pair, step) counts in contact, by class."""
        radius = scene.diameters / 2
        frozen = np.array([g.frozen for g in scene.grains])
        i, j = np.triu_indices(len(radius), 1)
        keep = ~(frozen[i] & frozen[j])
        i, j = i[keep], j[keep]
        r = np.linalg.norm(traj.x[:, i] - traj.x[:, j], axis=2)
        touch = (radius[i] + radius[j] - r) > 0
        bed = frozen[i] | frozen[j]
        z = traj.x[:, ~frozen, 2]
        half_gap = scene.walls[0].hi
        side = (np.abs(z) + radius[~frozen] > half_gap).sum()
        floor = (traj.x[:, ~frozen, 1] < radius[~frozen]).sum()
        return {
            "grain-grain": int(touch[:, ~bed].sum()),
            "grain-bed": int(touch[:, bed].sum()),
            "grain-sidewall": int(side),
            "grain-floor": int(floor),
        }

    @staticmethod
    def differences(
        config: SimulationConfig, scene: Scene, a: Trajectory, b: Trajectory, names: str = "LR"
    ) -> list[tuple[str, float, float]]:
        """(label, max |a - b| over grains and steps, tolerance) for x, v, omega R, F, T / R.

        Tolerances: TOL_PACK_X for x; 2 TOL_PACK_X omega_c for v and omega R (omega_c =
        sqrt(k_n / m_eff) of the lightest pair); 2 TOL_PACK_X k_n for F and T / R.
        ``names``: the subscripts of a and b in the labels.
        """
        mobile = ~np.array([g.frozen for g in scene.grains])
        radius = scene.diameters[mobile, None] / 2
        k_n, m = config.material.k_n, scene.masses[mobile].min()
        tol_v = 2 * TOL_PACK_X * math.sqrt(k_n / (m / 2))  # omega_c of the lightest pair
        tol_f = 2 * TOL_PACK_X * k_n
        p, q = names[0], names[1]
        return [
            (f"max |x_{p} - x_{q}|, d", float(np.abs(a.x - b.x).max()), TOL_PACK_X),
            (f"max |v_{p} - v_{q}|, sqrt(gd)", float(np.abs(a.v - b.v).max()), tol_v),
            (f"max |omega_{p} - omega_{q}| R, sqrt(gd)",
             float(np.abs((a.omega - b.omega)[:, mobile] * radius).max()), tol_v),
            (f"max |F_{p} - F_{q}|, mg", float(np.abs(a.f - b.f).max()), tol_f),
            (f"max |T_{p} - T_{q}| / R, mg",
             float(np.abs((a.torque - b.torque)[:, mobile] / radius).max()), tol_f),
        ]  # fmt: skip

    @staticmethod
    def kinetic_energy(scene: Scene, traj: Trajectory) -> float:
        """sum m v^2 / 2 at the last step, in mgd (translation only)."""
        return float(0.5 * (scene.masses[:, None] * traj.v[-1] ** 2).sum())

    def rows(self, config: SimulationConfig, scene: Scene, lmp: Trajectory, ref: Trajectory):
        n = scene.steps
        rows = [
            Row(self.name, f"{label}, steps 0..{n}", None, None, None, value, float(tol),
                bool(value <= tol))
            for label, value, tol in self.differences(config, scene, lmp, ref)
        ]  # fmt: skip
        ke_l, ke_r = self.kinetic_energy(scene, lmp), self.kinetic_energy(scene, ref)
        cl, cr = self.contact_steps(scene, lmp), self.contact_steps(scene, ref)
        for kind in cl:
            # Counted from each side's positions: the same contacts at the same steps.
            rel = _rel(cl[kind], cr[kind], 1.0)
            label = f"(grain, step) pairs in {kind} contact"
            rows.append(
                Row(self.name, label, float(cl[kind]), float(cr[kind]), None, rel, 0.0,
                    bool(rel == 0.0))
            )  # fmt: skip
        measured = [Measured(f"kinetic energy at step {n}, mgd", ke_l, ke_r)]
        return rows + rows_of(self.name, measured, tol_agree=TOL_PACK_KE)


KERNEL_PAIR = ("granular", "hooke_history")  # compared by KernelDifference: second - first


@dataclass(frozen=True)
class KernelDifference:
    """The two kernels on the same equal_mass scenes (gran/hooke/history is exact there
    only): the oblique grain-on-grain impacts and the packing, each run in LAMMPS with
    pair granular and with gran/hooke/history, and in the reference with the conventions
    of each (lammps_heap.crosscheck.reference.CONVENTIONS).

    Rows report D = hooke_history - granular, LAMMPS's in the lammps column, the
    reference's in the reference column: for the impacts, D of omega R/v_n and of v_t'/v_t
    at the angle where |D| is largest; for the packing, max |a_h - a_g| over grains and
    steps for a = x, v, omega R, F, T / R, and D of the last kinetic energy over its value.
    The size of D is what they measure (no row checks a kernel: each has its own rows);
    a row passes when both sides find the same D, |D_L - D_R| <= twice the tolerance of
    the per-kernel row (each side follows each kernel to that tolerance, so the triangle
    inequality bounds |D_L - D_R| by the sum).
    """

    mass_model: str = "equal_mass"

    @property
    def name(self) -> str:
        return f"kernels, {KERNEL_PAIR[1]} - {KERNEL_PAIR[0]}, {self.mass_model}"

    @property
    def kernel(self) -> str:
        return f"{KERNEL_PAIR[1]} - {KERNEL_PAIR[0]}"

    def run(
        self,
        config: SimulationConfig,
        tangential_damping: float | None = None,
        freeze_bed: bool = True,
    ) -> list[Row]:
        """Both scenes, both kernels, both sides; the rows of the differences."""
        oblique, packing = Oblique("grain", self.mass_model), Packing(self.mass_model)
        runs: dict[tuple[str, str], tuple[Scene, Trajectory, Trajectory]] = {}
        for kernel in KERNEL_PAIR:
            material = replace(config.material, mass_model=self.mass_model, kernel=kernel)
            cfg = replace(config, material=material)
            for scenario in (oblique, packing):
                scene = scenario.scene(cfg)
                lmp = run_lammps(cfg, scene, tangential_damping, freeze_bed)
                runs[kernel, scenario.name] = (scene, lmp, run_reference(cfg, scene))
        g, h = KERNEL_PAIR
        rows = self._oblique_rows(oblique, runs[g, oblique.name], runs[h, oblique.name])
        rows += self._packing_rows(config, packing, runs[g, packing.name], runs[h, packing.name])
        return [replace(r, kernel=self.kernel) for r in rows]

    def _oblique_rows(self, oblique: Oblique, g: tuple, h: tuple) -> list[Row]:
        (scene, lmp_g, ref_g), (_, lmp_h, ref_h) = g, h
        measured = [oblique.measure(scene, t) for t in (lmp_g, lmp_h, ref_g, ref_h)]
        rows = []
        for index, label in ((1, "omega R/v_n"), (0, "v_t'/v_t")):
            angles = [a for a in OBLIQUE_ANGLES if index == 1 or a > 0]
            lg, lh, rg, rh = ({a: m[a][index] for a in angles} for m in measured)
            alpha = max(angles, key=lambda a: abs(lh[a] - lg[a]))
            d_l, d_r = lh[alpha] - lg[alpha], rh[alpha] - rg[alpha]
            # Each side's value is within TOL_AGREE max(|R|, 1) of the other's, per kernel.
            rel = abs(d_l - d_r) / max(abs(rg[alpha]), 1.0)
            rows.append(
                Row(self.name, f"{oblique.name}: {label} at {alpha:g} deg, D (largest |D|)",
                    d_l, d_r, None, rel, 2 * TOL_AGREE, bool(rel <= 2 * TOL_AGREE))
            )  # fmt: skip
        return rows

    def _packing_rows(
        self, config: SimulationConfig, packing: Packing, g: tuple, h: tuple
    ) -> list[Row]:
        (scene, lmp_g, ref_g), (_, lmp_h, ref_h) = g, h
        n, rows = scene.steps, []
        lammps = packing.differences(config, scene, lmp_h, lmp_g, names="hg")
        reference = packing.differences(config, scene, ref_h, ref_g, names="hg")
        for (label, d_l, tol), (_, d_r, _) in zip(lammps, reference, strict=True):
            rel = abs(d_l - d_r)
            rows.append(
                Row(self.name, f"{packing.name}: {label}, steps 0..{n}", d_l, d_r, None, rel,
                    2 * tol, bool(rel <= 2 * tol))
            )  # fmt: skip
        ke = {k: packing.kinetic_energy(scene, t) for k, t in
              (("lg", lmp_g), ("lh", lmp_h), ("rg", ref_g), ("rh", ref_h))}  # fmt: skip
        d_l = (ke["lh"] - ke["lg"]) / ke["lg"]
        d_r = (ke["rh"] - ke["rg"]) / ke["rg"]
        rel = abs(d_l - d_r)
        rows.append(
            Row(self.name, f"{packing.name}: kinetic energy at step {n}, D / granular's",
                d_l, d_r, None, rel, 2 * TOL_PACK_KE, bool(rel <= 2 * TOL_PACK_KE))
        )  # fmt: skip
        return rows


Scenario = HeadOn | Oblique | Incline | Packing | KernelDifference


def scenarios(config: SimulationConfig) -> tuple[Scenario, ...]:
    """Every scenario for this configuration: both mass models wherever masses matter,
    then the kernel difference."""
    m, g, dt = config.material, config.grains, config.protocol.timestep
    out: list[Scenario] = []
    for model in contact.MASS_MODELS:
        for pair in contact.pair_classes(m.k_n, m.restitution, g.d_min, g.d_max, model, dt):
            out.append(HeadOn(pair, model))
    for model in contact.MASS_MODELS:
        out += [Oblique("sidewall", model), Oblique("grain", model)]
    regimes = ("sliding",) if m.mu_w == 0 else ("rolling", "sliding")
    out += [Incline(regime, m.mass_model) for regime in regimes]
    out += [Packing(model) for model in contact.MASS_MODELS]
    out.append(KernelDifference())
    return tuple(out)


def run_scenario(
    config: SimulationConfig,
    scenario: Scenario,
    tangential_damping: float | None = None,
    freeze_bed: bool = True,
    conventions: Conventions | None = None,
) -> list[Row]:
    """Both sides of one scenario, measured and compared, with the kernel of its mass model
    (:func:`scene_config`); every row names that kernel. ``tangential_damping``,
    ``freeze_bed`` (a wrong deck) and ``conventions`` (a wrong reference) are test-only."""
    if isinstance(scenario, KernelDifference):
        return scenario.run(config, tangential_damping, freeze_bed)
    config = scene_config(config, scenario.mass_model)
    scene = scenario.scene(config)
    lmp = run_lammps(config, scene, tangential_damping, freeze_bed)
    ref = run_reference(config, scene, conventions)
    kernel = config.material.resolved_kernel
    return [replace(r, kernel=kernel) for r in scenario.rows(config, scene, lmp, ref)]


def run_crosscheck(
    config: SimulationConfig,
    selected: Sequence[Scenario] | None = None,
    tangential_damping: float | None = None,
    freeze_bed: bool = True,
    conventions: Conventions | None = None,
) -> list[Row]:
    """Every row of the cross-check (or of the ``selected`` scenarios)."""
    rows: list[Row] = []
    for scenario in selected if selected is not None else scenarios(config):
        rows += run_scenario(config, scenario, tangential_damping, freeze_bed, conventions)
    return rows


# ------------------------------------------------------------------ output
COLUMNS = ("scenario", "kernel", "quantity", "lammps", "reference", "analytic", "rel_diff",
           "tolerance", "pass")  # fmt: skip
LEFT_COLUMNS = 3  # the words, left-justified


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float | int | np.floating):
        return f"{float(value):.7g}"
    return str(value)


def format_table(rows: Sequence[Row]) -> str:
    """Fixed-width text table, one line per row, columns :data:`COLUMNS`."""
    cells = [COLUMNS] + [tuple(_cell(v) for v in r.to_dict().values()) for r in rows]
    widths = [max(len(line[k]) for line in cells) for k in range(len(COLUMNS))]
    lines = []
    for line in cells:
        parts = [
            c.ljust(w) if k < LEFT_COLUMNS else c.rjust(w)
            for k, (c, w) in enumerate(zip(line, widths, strict=True))
        ]
        lines.append("  ".join(parts).rstrip())
    return "\n".join(lines) + "\n"


def format_json(rows: Sequence[Row]) -> str:
    """The rows as a JSON list of objects with the fields :data:`COLUMNS`."""

    def clean(value: object) -> object:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value

    data = [{k: clean(v) for k, v in r.to_dict().items()} for r in rows]
    return json.dumps(data, indent=1) + "\n"


@dataclass(frozen=True)
class Report:
    """Every row of a cross-check and the kernel each mass model ran with."""

    rows: tuple[Row, ...]
    kernels: dict[str, str]

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if not r.passed]

    @property
    def passed(self) -> bool:
        return not self.failed

    @property
    def exit_status(self) -> int:
        """0 if every row passes, else 1 (``lammps-heap crosscheck``)."""
        return 0 if self.passed else 1

    def summary(self) -> str:
        """``N of M rows pass (kernels: ...)``."""
        used = ", ".join(f"{k} for {model}" for model, k in self.kernels.items())
        n = len(self.rows)
        return f"{n - len(self.failed)} of {n} rows pass (kernels: {used})"

    def text(self, as_json: bool = False) -> str:
        """The table (:func:`format_table`) or its JSON (:func:`format_json`)."""
        return format_json(self.rows) if as_json else format_table(self.rows)


def crosscheck_report(config: SimulationConfig) -> Report:
    """Run every scenario of the cross-check (:func:`run_crosscheck`)."""
    rows = run_crosscheck(config)
    kernels = {model: scene_config(config, model).material.resolved_kernel
               for model in contact.MASS_MODELS}  # fmt: skip
    return Report(tuple(rows), kernels)
