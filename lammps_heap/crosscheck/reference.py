"""An independent implementation of the paper's contact law, in numpy (no LAMMPS).

Camenen & Richard, Sec. 2 (shared/notes/physics.md), for two contacting spheres i, j with
unit normal n pointing from j to i, overlap delta = R_i + R_j - |x_i - x_j| > 0:

    F_n = k_n delta n - gamma_n v_n                 (linear spring-dashpot)
    F_t = -k_t Delta_s - gamma_t v_t,  gamma_t = 0   (tangential spring, no damping)
    |F_t| <= mu |F_n|                                 (Coulomb: Delta_s is truncated)

with gamma_n = eta_n = 2 zeta sqrt(m_eff k_n) set per pair from the restitution e
(:func:`lammps_heap.config.contact.normal_damping`), m_eff = m_i m_j / (m_i + m_j). A sidewall is
a sphere of infinite mass and radius (a plane, m_eff = m_i) with its own mu; a frozen bed
grain has infinite mass (m_eff = m_i) and never moves. Spheres are solid: I = m D^2 / 10.
Newton's equations are integrated by velocity-Verlet at a fixed time step.

Choices where the paper is silent (each is a docstring below, and the cross-check's
step-by-step comparison with LAMMPS tests every one of them). Two of them differ between
the LAMMPS kernels of the law (``material.kernel``) and are parameters, :class:`Conventions`
(presets :data:`GRANULAR`, :data:`HOOKE_HISTORY`, by kernel in :data:`CONVENTIONS`); they
apply to grain-grain and grain-bed contacts (the pair style), while walls are ``fix
wall/gran granular`` with either kernel and always take the granular ones:

* Velocity-dependent forces are evaluated with the velocities available when the forces
  are computed inside a velocity-Verlet step: the half-step velocities v(t + dt/2),
  omega(t + dt/2), at the new positions x(t + dt) (:meth:`Spheres.step`).
* Delta_s is the time integral of the tangential velocity of the contact point, one
  ``v_t dt`` per step, starting from zero at the first step with delta > 0 and forgotten
  when the contact opens. The force evaluation at t = 0 does not advance it: it is a
  force evaluation, not a time step.
* As the contact rotates, Delta_s is carried into the new tangent plane
  (``Conventions.spring_update``). ``rotate_rescale_then_increment`` (pair granular,
  walls): projected on the new plane, rescaled to its former length (Luding, Granular
  Matter 10, 235, 2008, eq. 17), then incremented (:func:`rotate_spring`).
  ``increment_then_project`` (gran/hooke/history): incremented, then projected,
  Delta_s - (Delta_s . n) n, without rescaling (:func:`project_spring`); v_t lies in the
  new plane, so this is the old spring projected, shortened by up to |Delta_s| (1 -
  cos theta) for a turn theta of the normal, plus the increment.
* The Coulomb limit uses the magnitude of the full normal force, spring plus damping,
  not clamped at zero: |F_n| = |k_n delta - eta_n v_n| (during the short attractive tail
  of a contact the limit is the magnitude of the attraction). With gamma_t = 0 the
  tangential force is the spring alone; when |k_t Delta_s| exceeds mu |F_n| the spring is
  shortened to |Delta_s| = mu |F_n| / k_t along its own direction (Cundall-Strack;
  :func:`coulomb_truncate`). Both kernels do this.
* The contact point, where the tangential velocity is taken and the tangential force acts,
  is a lever arm from each centre along the normal: R for the velocity (both kernels), R
  for the torque from a wall, and for the torque between grains
  ``Conventions.torque_lever_grain``: R - delta/2 (pair granular: the middle of the
  overlap) or R (gran/hooke/history) (:data:`LEVER_ARMS`).
* A grain feels every wall it overlaps (the walls here are farther apart than d_max, so
  never more than one of a pair), and frozen grains feel no wall and no other frozen grain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lammps_heap.config.contact import normal_damping
from lammps_heap.errors import ConfigError

# Lever arms from a sphere's centre to the contact point (the paper names neither).
# velocity: the contact point's velocity is that of each sphere's surface,
#   v_c = v_i - v_j - (R_i w_i + R_j w_j) x n (R_i w_i x n alone against a wall).
# torque_grain: between two spheres, Conventions.torque_lever_grain: "R - delta/2" (the
#   middle of the overlap, a_i = R_i - delta/2, a_j = R_j - delta/2) or "R" (a_i = R_i).
# torque_wall: against a flat wall (a sphere of infinite radius, no middle to take) it
#   acts at the sphere's surface, a_i = R_i.
# The alternatives differ by delta/R, at most ~3e-4 here: far below what the analytic
# checks resolve, far above roundoff. The cross-check's step-by-step comparison resolves
# it: these are the conventions LAMMPS measurably makes (pair granular and fix wall/gran;
# gran/hooke/history takes R between grains); the other choices give torque differences
# of ~1e-2 on the first contact step.
LEVER_ARMS = {"velocity": "R", "torque_grain": "Conventions.torque_lever_grain", "torque_wall": "R"}
TORQUE_LEVERS_GRAIN = ("R - delta/2", "R")
SPRING_UPDATES = ("rotate_rescale_then_increment", "increment_then_project")


def normal_force(delta: np.ndarray, v_n: np.ndarray, k_n: float, eta_n: np.ndarray) -> np.ndarray:
    """F_n . n = k_n delta - eta_n v_n (v_n = (v_i - v_j) . n, > 0 when separating).

    Paper: F_n = k_n delta_n n_ij - gamma_n v_n. Not clamped: it can be attractive at the
    end of a contact, where the spring has relaxed and the dashpot still pulls.
    """
    return k_n * delta - eta_n * v_n


def project_spring(spring: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Delta_s - (Delta_s . n) n: the spring's part in the tangent plane of the unit
    normals n, (M, 3) each; its length shrinks by the part along n."""
    return spring - np.sum(spring * n, axis=1)[:, None] * n


def rotate_spring(spring: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Delta_s carried into the tangent plane of the unit normals n, keeping its length.

    spring, n: (M, 3). Delta_s - (Delta_s . n) n, rescaled to |Delta_s| (Luding 2008,
    eq. 17); a spring along n (no tangential part left) becomes zero.
    """
    length = np.linalg.norm(spring, axis=1)
    projected = project_spring(spring, n)
    new_length = np.linalg.norm(projected, axis=1)
    scale = np.divide(length, new_length, out=np.zeros_like(length), where=new_length > 0)
    return projected * scale[:, None]


def coulomb_truncate(
    spring: np.ndarray, k_t: float, f_n: np.ndarray, mu: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """(F_t, Delta_s) with F_t = -k_t Delta_s and |F_t| <= mu |F_n| (gamma_t = 0).

    Where |k_t Delta_s| > mu |F_n| the spring is shortened along its own direction to
    |Delta_s| = mu |F_n| / k_t, so that the contact slides with |F_t| = mu |F_n| exactly
    (Cundall & Strack 1979). |F_n| is the full spring + damping normal force, unclamped.
    """
    force = -k_t * spring
    magnitude = np.linalg.norm(force, axis=1)
    limit = mu * np.abs(f_n)
    slide = magnitude > limit
    scale = np.ones_like(magnitude)
    np.divide(limit, magnitude, out=scale, where=slide)
    force = force * scale[:, None]
    return force, np.where(slide[:, None], -force / k_t, spring)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b for (M, 3) arrays (np.cross, without its overhead on tiny arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def tangential_velocity(v_c: np.ndarray, n: np.ndarray) -> np.ndarray:
    """v_t = v_c - (v_c . n) n: the part of the contact point's velocity in the tangent plane."""
    return v_c - np.sum(v_c * n, axis=1)[:, None] * n


@dataclass(frozen=True)
class Conventions:
    """The choices of grain-pair contacts (grain-grain, grain-bed) that differ between
    LAMMPS kernels of the same law; the paper fixes neither.

    torque_lever_grain: lever arm a_i of the tangential force's torque,
        T_i = -a_i n x F_t: ``"R - delta/2"`` (pair granular) or ``"R"``
        (gran/hooke/history, src/GRANULAR/pair_gran_hooke_history.cpp: torque -= radi n x fs).
    spring_update: how Delta_s is carried from step to step, v_t in the new tangent plane:
        ``"rotate_rescale_then_increment"`` (pair granular): Delta_s <- |Delta_s| P/|P| +
        v_t dt, P = Delta_s - (Delta_s . n) n; ``"increment_then_project"``
        (gran/hooke/history: shear += vtr dt; shear -= (shear . n) n):
        Delta_s <- (Delta_s + v_t dt) - ((Delta_s + v_t dt) . n) n.
    """

    torque_lever_grain: str = "R - delta/2"
    spring_update: str = "rotate_rescale_then_increment"

    def __post_init__(self) -> None:
        if self.torque_lever_grain not in TORQUE_LEVERS_GRAIN:
            raise ConfigError("torque_lever_grain", self.torque_lever_grain,
                              f"must be one of {TORQUE_LEVERS_GRAIN}")  # fmt: skip
        if self.spring_update not in SPRING_UPDATES:
            raise ConfigError("spring_update", self.spring_update,
                              f"must be one of {SPRING_UPDATES}")  # fmt: skip

    def advance_spring(
        self, spring: np.ndarray, v_t: np.ndarray, n: np.ndarray, dt: float
    ) -> np.ndarray:
        """Delta_s after one step: (M, 3) springs, tangential velocities, unit normals."""
        if self.spring_update == "rotate_rescale_then_increment":
            return rotate_spring(spring, n) + v_t * dt
        return project_spring(spring + v_t * dt, n)

    def torque_lever(self, radius: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """a = R - delta/2 or R, for spheres of radius R in contacts of overlap delta."""
        if self.torque_lever_grain == "R - delta/2":
            return radius - 0.5 * delta
        return radius


GRANULAR = Conventions("R - delta/2", "rotate_rescale_then_increment")
HOOKE_HISTORY = Conventions("R", "increment_then_project")
CONVENTIONS = {"granular": GRANULAR, "hooke_history": HOOKE_HISTORY}  # by resolved kernel


@dataclass(frozen=True)
class Law:
    """The contact law's constants: k_n, k_t in mg/d, e, and mu for grain pairs (mu_g)."""

    k_n: float
    k_t: float
    restitution: float
    mu_g: float


@dataclass(frozen=True)
class Plane:
    """A flat wall: the plane x[axis] = position; grains live on the side ``side`` (+1 above
    a lower wall, -1 below an upper wall). Infinite mass and radius, friction mu."""

    axis: int
    position: float
    side: int
    mu: float


class Spheres:
    """N solid spheres (some frozen), flat walls, uniform gravity, velocity-Verlet.

    x, v, omega: (N, 3) positions, velocities, angular velocities; diameter, mass: (N,);
    frozen: (N,) bool, grains of infinite mass that never move (the bed). Pairs are all
    i < j not both frozen (O(N^2), for tens of grains). After every :meth:`step`, ``f`` and
    ``torque`` hold the forces at the new positions (zero on frozen grains, as LAMMPS's
    ``fix freeze`` reports them), ``time`` and ``steps`` the clock. ``conventions``: the
    grain-pair choices of the kernel being checked (:data:`CONVENTIONS`); walls always
    take those of :data:`GRANULAR` (``fix wall/gran granular`` with either kernel).
    """

    def __init__(
        self,
        x: np.ndarray,
        v: np.ndarray,
        omega: np.ndarray,
        diameter: np.ndarray,
        mass: np.ndarray,
        frozen: np.ndarray,
        law: Law,
        planes: tuple[Plane, ...] = (),
        gravity: tuple[float, float, float] = (0.0, 0.0, 0.0),
        dt: float = 7e-5,
        conventions: Conventions = GRANULAR,
    ) -> None:
        self.x = np.array(x, dtype=float)
        self.v = np.array(v, dtype=float)
        self.omega = np.array(omega, dtype=float)
        self.radius = 0.5 * np.asarray(diameter, dtype=float)
        self.mass = np.asarray(mass, dtype=float)
        self.frozen = np.asarray(frozen, dtype=bool)
        self.mobile = ~self.frozen
        self.inertia = 0.4 * self.mass * self.radius**2  # I = m D^2 / 10, solid sphere
        self.law, self.planes, self.dt = law, planes, dt
        self.conventions = conventions
        self.gravity = np.asarray(gravity, dtype=float)
        self.v[self.frozen] = 0.0
        self.omega[self.frozen] = 0.0
        i, j = np.triu_indices(len(self.x), 1)
        keep = self.mobile[i] | self.mobile[j]
        # Put the mobile grain first in every grain-bed pair: m_eff = its mass.
        swap = self.frozen[i] & keep
        i[swap], j[swap] = j[swap], i[swap]
        self.pi, self.pj = i[keep], j[keep]
        self.pair_eta = np.array(
            [normal_damping(self._m_eff(a, b), law.k_n, law.restitution) for a, b in self.pairs]
        ).reshape(-1)
        self.wall_eta = np.array([normal_damping(m, law.k_n, law.restitution) for m in self.mass])
        self.pair_spring = np.zeros((len(self.pi), 3))
        self.wall_spring = np.zeros((len(planes), len(self.x), 3))
        self.time, self.steps = 0.0, 0
        self.f, self.torque = self._forces(advance_springs=False)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(zip(self.pi.tolist(), self.pj.tolist(), strict=True))

    def _m_eff(self, i: int, j: int) -> float:
        """m_i m_j / (m_i + m_j); m_i against a frozen grain (infinite mass)."""
        if self.frozen[j]:
            return float(self.mass[i])
        return float(self.mass[i] * self.mass[j] / (self.mass[i] + self.mass[j]))

    def overlaps(self) -> np.ndarray:
        """delta = R_i + R_j - |x_i - x_j| for every pair in :attr:`pairs`."""
        r = np.linalg.norm(self.x[self.pi] - self.x[self.pj], axis=1)
        return self.radius[self.pi] + self.radius[self.pj] - r

    def wall_overlaps(self) -> np.ndarray:
        """delta = R_i - side (x_i[axis] - position), (planes, N)."""
        return np.array(
            [self.radius - p.side * (self.x[:, p.axis] - p.position) for p in self.planes]
        ).reshape(len(self.planes), len(self.x))

    def step(self) -> None:
        """One velocity-Verlet step; forces at x(t+dt) use v(t+dt/2) and omega(t+dt/2).

        v += dt/2 F/m, omega += dt/2 T/I, x += dt v (mobile grains), forces and torques
        at the new positions (springs advanced by one step), v += dt/2 F/m, omega += dt/2 T/I.
        """
        m = self.mobile
        half = 0.5 * self.dt
        self.v[m] += half * self.f[m] / self.mass[m, None]
        self.omega[m] += half * self.torque[m] / self.inertia[m, None]
        self.x[m] += self.dt * self.v[m]
        self.f, self.torque = self._forces(advance_springs=True)
        self.v[m] += half * self.f[m] / self.mass[m, None]
        self.omega[m] += half * self.torque[m] / self.inertia[m, None]
        self.steps += 1
        self.time = self.steps * self.dt

    def run(self, steps: int) -> None:
        for _ in range(steps):
            self.step()

    # ------------------------------------------------------------------ forces
    def _forces(self, advance_springs: bool) -> tuple[np.ndarray, np.ndarray]:
        """Total force and torque on every grain: contacts, walls, gravity (mobile only)."""
        force = np.zeros_like(self.x)
        torque = np.zeros_like(self.x)
        self._pair_forces(force, torque, advance_springs)
        for k, plane in enumerate(self.planes):
            self._wall_forces(k, plane, force, torque, advance_springs)
        force[self.mobile] += self.mass[self.mobile, None] * self.gravity
        force[self.frozen] = 0.0
        torque[self.frozen] = 0.0
        return force, torque

    def _pair_forces(self, force: np.ndarray, torque: np.ndarray, advance: bool) -> None:
        i, j = self.pi, self.pj
        d = self.x[i] - self.x[j]
        r = np.linalg.norm(d, axis=1)
        delta = self.radius[i] + self.radius[j] - r
        touch = delta > 0
        self.pair_spring[~touch] = 0.0
        if not touch.any():
            return
        i, j, d, r, delta = i[touch], j[touch], d[touch], r[touch], delta[touch]
        n = d / r[:, None]
        v_rel = self.v[i] - self.v[j]
        f_n = normal_force(delta, np.sum(v_rel * n, axis=1), self.law.k_n, self.pair_eta[touch])
        spin = self.radius[i, None] * self.omega[i] + self.radius[j, None] * self.omega[j]
        v_t = tangential_velocity(v_rel - cross(spin, n), n)
        spring = self.pair_spring[touch]
        if advance:
            spring = self.conventions.advance_spring(spring, v_t, n, self.dt)
        f_t, spring = coulomb_truncate(spring, self.law.k_t, f_n, self.law.mu_g)
        self.pair_spring[touch] = spring
        f = f_n[:, None] * n + f_t
        n_x_ft = cross(n, f_t)
        np.add.at(force, i, f)
        np.add.at(force, j, -f)
        lever = self.conventions.torque_lever
        np.add.at(torque, i, -lever(self.radius[i], delta)[:, None] * n_x_ft)
        np.add.at(torque, j, -lever(self.radius[j], delta)[:, None] * n_x_ft)

    def _wall_forces(
        self, k: int, plane: Plane, force: np.ndarray, torque: np.ndarray, advance: bool
    ) -> None:
        delta = self.radius - plane.side * (self.x[:, plane.axis] - plane.position)
        touch = (delta > 0) & self.mobile
        self.wall_spring[k][~touch] = 0.0
        if not touch.any():
            return
        n = np.zeros((int(touch.sum()), 3))
        n[:, plane.axis] = plane.side
        v = self.v[touch]
        delta = delta[touch]
        radius = self.radius[touch]
        f_n = normal_force(delta, np.sum(v * n, axis=1), self.law.k_n, self.wall_eta[touch])
        v_t = tangential_velocity(v - cross(radius[:, None] * self.omega[touch], n), n)
        spring = self.wall_spring[k][touch]
        if advance:
            spring = GRANULAR.advance_spring(spring, v_t, n, self.dt)  # fix wall/gran granular
        f_t, spring = coulomb_truncate(spring, self.law.k_t, f_n, plane.mu)
        self.wall_spring[k][touch] = spring
        force[touch] += f_n[:, None] * n + f_t
        torque[touch] += -radius[:, None] * cross(n, f_t)
