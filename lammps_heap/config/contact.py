"""What the paper's contact law implies: damping, contact durations, steps per contact.

The law (Camenen & Richard, Sec. 2; shared/notes/physics.md): linear spring-dashpot
normal force F_n = k_n delta_n - eta_n v_n with eta_n set pair by pair so that the normal
restitution is e; a tangential history spring k_t truncated at |F_t| = mu |F_n|; no
tangential damping. Sidewalls are spheres of infinite mass and radius; a frozen bed grain
has infinite mass as well. Units: lengths in d, masses in m, times in sqrt(d/g), k_n in
mg/d.

For a damped linear oscillator of effective mass m_eff:

    zeta  = -ln(e) / sqrt(pi^2 + ln^2 e)                 damping ratio
    eta_n = 2 zeta sqrt(m_eff k_n)                         (LAMMPS damping coeff_restitution)
    t_c   = pi / sqrt(k_n/m_eff - (eta_n / 2 m_eff)^2)   contact duration
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lammps_heap.errors import ConfigError

MASS_MODELS = ("equal_mass", "constant_density")
# LAMMPS implementations of the law (docs, "Kernels"): auto picks the fastest exact one.
KERNELS = ("auto", "granular", "hooke_history")

# Bounds on how finely the time step must resolve the shortest binary contact.
MIN_STEPS_PER_CONTACT = 8.0
WARN_STEPS_PER_CONTACT = 20.0


def damping_ratio(e: float) -> float:
    """zeta = -ln e / sqrt(pi^2 + ln^2 e); e = exp(-pi zeta / sqrt(1 - zeta^2))."""
    log_e = math.log(e)
    return -log_e / math.sqrt(math.pi**2 + log_e**2)


def restitution_from_damping_ratio(zeta: float) -> float:
    """e = exp(-pi zeta / sqrt(1 - zeta^2)), the inverse of :func:`damping_ratio`."""
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))


def normal_damping(m_eff: float, k_n: float, e: float) -> float:
    """eta_n = 2 zeta sqrt(m_eff k_n), in m sqrt(g/d)."""
    return 2.0 * damping_ratio(e) * math.sqrt(m_eff * k_n)


def contact_time(m_eff: float, k_n: float, e: float) -> float:
    """t_c = pi / sqrt(k_n/m_eff - (eta_n / 2 m_eff)^2), in sqrt(d/g)."""
    eta = normal_damping(m_eff, k_n, e)
    return math.pi / math.sqrt(k_n / m_eff - (eta / (2.0 * m_eff)) ** 2)


def _unknown_mass_model(mass_model: str) -> ConfigError:
    rule = f"unknown mass model; expected one of {', '.join(MASS_MODELS)}"
    return ConfigError("material.mass_model", mass_model, rule)


def grain_mass(diameter: float, mass_model: str) -> float:
    """Mass of a grain of this diameter, in m.

    ``equal_mass``: every grain has mass m (the paper's literal "with mass m").
    ``constant_density``: rho_s = 6 m / (pi d^3), so a grain of diameter D has mass D^3.
    """
    if mass_model == "equal_mass":
        return 1.0
    if mass_model == "constant_density":
        return diameter**3
    raise _unknown_mass_model(mass_model)


def grain_density(mass_model: str) -> float:
    """rho_s used in the inertial number, in m/d^3: the density of a grain of diameter d.

    Under ``equal_mass`` grains of other sizes have other densities; rho_s is then the
    density of the reference grain, 6/pi, as for ``constant_density``.
    """
    if mass_model not in MASS_MODELS:
        raise _unknown_mass_model(mass_model)
    return 6.0 / math.pi


def effective_mass(m_i: float, m_j: float | None) -> float:
    """m_eff = m_i m_j / (m_i + m_j); m_j = None is an infinite mass (wall, frozen grain)."""
    if m_j is None:
        return m_i
    return m_i * m_j / (m_i + m_j)


@dataclass(frozen=True)
class PairClass:
    """One class of binary contact and what the law gives for it.

    ``partner`` is ``"grain"``, ``"sidewall"`` or ``"bed"``; ``d_j`` is the partner's
    diameter (None for a sidewall). Masses in m, times in sqrt(d/g).
    """

    name: str
    partner: str
    d_i: float
    d_j: float | None
    m_eff: float
    eta_n: float
    contact_time: float
    steps_per_contact: float


def pair_classes(
    k_n: float, e: float, d_min: float, d_max: float, mass_model: str, timestep: float
) -> tuple[PairClass, ...]:
    """The contact classes of the heap: grain pairs at the extremes of the size range,
    grains on a sidewall, grains on a frozen bed grain (LAMMPS uses the mobile grain's
    mass there, as for an infinite mass; shared/notes/lammps-granular.md)."""
    sizes = sorted({d_min, 1.0, d_max}) if d_min <= 1.0 <= d_max else sorted({d_min, d_max})
    grain_pairs = [(a, a) for a in sizes]
    if d_min != d_max:
        grain_pairs.append((d_min, d_max))
    specs: list[tuple[str, str, float, float | None, float | None]] = []
    for a, b in grain_pairs:
        specs.append((f"grain {a:g}d / grain {b:g}d", "grain", a, b, grain_mass(b, mass_model)))
    for a in sorted({d_min, d_max}):
        specs.append((f"grain {a:g}d / sidewall", "sidewall", a, None, None))
    for a in sorted({d_min, d_max}):
        specs.append((f"grain {a:g}d / frozen bed grain", "bed", a, None, None))
    classes = []
    for name, partner, d_i, d_j, m_j in specs:
        m_eff = effective_mass(grain_mass(d_i, mass_model), m_j)
        t_c = contact_time(m_eff, k_n, e)
        classes.append(
            PairClass(
                name=name,
                partner=partner,
                d_i=d_i,
                d_j=d_j,
                m_eff=m_eff,
                eta_n=normal_damping(m_eff, k_n, e),
                contact_time=t_c,
                steps_per_contact=t_c / timestep,
            )
        )
    return tuple(classes)


def shortest_contact(classes: tuple[PairClass, ...]) -> PairClass:
    """The class with the shortest contact duration (the one the time step must resolve)."""
    return min(classes, key=lambda c: c.contact_time)
