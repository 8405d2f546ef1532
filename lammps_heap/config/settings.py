"""The configuration of one heap-flow simulation: TOML in, frozen dataclasses out.

Units: lengths in d (the mean grain diameter), masses in m, times in sqrt(d/g), angles in
degrees, stiffness in mg/d. Defaults are the values of Camenen & Richard (Sec. 2) where
the paper gives one; every other default is documented in docs/configuration.md.

Loading goes: TOML -> dict -> ``--set`` overrides -> unknown-key check -> grain count
from a pile height -> typed dataclasses, each validated when built. The defaults that
follow other settings (floor friction, sidewall gap, lattice spacing: DERIVED_DEFAULTS)
are filled in by the dataclasses themselves, so a configuration built in Python is the
same as the one read from TOML. Any broken rule raises :class:`ConfigError` naming the
key, the value and the rule.
"""

from __future__ import annotations

import itertools
import math
import tomllib
import types
import typing
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from lammps_heap.config import contact
from lammps_heap.config.overrides import (
    Overrides,
    apply_overrides,
    override_pairs,
)
from lammps_heap.errors import ConfigError, did_you_mean

# Solid (disc) fraction assumed to turn a pile height into a grain count: the mid-plane
# disc fraction measured in settled reference piles, 0.84-0.87 (shared/notes/physics.md).
SETTLED_DISC_FRACTION = 0.85
DEFAULT_GRAIN_COUNT = 1000
# The paper's "width 1.1d" read as 1.1 times the largest diameter (docs, "Sidewall gap").
GAP_OVER_D_MAX = 1.1
LATTICE_OVER_D_MAX = 1.05
# Kinetic energy per grain, m g d (the height, in d, it could lift the grain), above which a
# pile is still collapsing when the settle stage ends: a tenth, grains at 0.45 sqrt(gd).
# Measured (docs, "Runs"): piles in the last tail of their settling up to 0.06, piles in
# the middle of their collapse from 0.12 on.
SETTLED_ENERGY = 0.1
# The averaging stops once phi0, h and lambda (steady.target_reading) have this relative
# standard error (issue 20): the seed replicas (validation/REPORT.md, "Replicas") put a
# seed-to-seed scatter of 4 % on h (8 % on lambda_top) that no longer window of one pile
# removes, and the stated error of lambda_below_h is about its replicas' spread (SD /
# stated 1.1, four seeds of three configurations). On the paper's pile the three reach it
# within the shortest window, MIN_AVERAGE_STEPS (measured on the replicas: h 2.5-4.4 %,
# lambda_below_h 2.9-4.4 %).
TARGET_REL_ERROR = 0.05
# The shortest averaging window with the target on: 20 blocks of 5e4 steps, 70 sqrt(d/g)
# at the default time step. On the two ageing trajectories of the paper's pile the
# paper's reading scatters between windows of 5e5 steps by 0.52 d (twice its stated
# error), of 1e6 by 0.39 and of 1.5e6 (the committed window) by 0.38: 1e6 is the shortest
# window at the committed window's honest precision (validation/REPORT.md, "The second
# trajectory"). It was 5e5 (the reduced validation reruns' window) until 2026-12-17.
MIN_AVERAGE_STEPS = 1_000_000
# The lambda readings the target can watch (analysis.results.READINGS, not displacements).
TARGET_READINGS = ("lambda_below_h", "lambda_top", "lambda")
# Neighbour skin, in d: a fifth of the mean diameter is the usual choice for granular
# flows (LAMMPS examples use 0.2-0.3 d); flowing grains move < 0.01 d per step here.
NEIGHBOR_SKIN = 0.2

# Size limits (docs, "Limits"): what one run may ask of LAMMPS and of the machine.
# A grain costs about 1 kB in LAMMPS (sphere atom, contact history, neighbour lists).
MAX_GRAINS = 10_000_000
# LAMMPS reads step counts (run N, every N) as 32-bit integers.
MAX_RUN_STEPS = 2**31 - 1
# The initial box, L x H x gap in d^3 (H: the square array's height): LAMMPS bins it for
# its neighbour lists, about 6 bins per d^3; 1e8 d^3 holds 10 million grains at the
# default spacing with room to spare.
MAX_BOX_VOLUME = 1e8
MAX_PROFILE_BINS = 100_000
# A derived default (DERIVED_DEFAULTS): a field left at FOLLOWS takes its value from the
# settings it follows when the dataclass holding them is built (Material for mu_floor,
# SimulationConfig for the gap and the lattice spacing). TOML cannot give NaN.
FOLLOWS = math.nan


def _follows(value: float) -> bool:
    """Is this field left to its derived default (FOLLOWS)?"""
    return isinstance(value, float) and math.isnan(value)


def _require(ok: bool, key: str, value: object, rule: str) -> None:
    if not ok:
        raise ConfigError(key, value, rule)


def _require_steps(key: str, value: int) -> None:
    """A step count LAMMPS can take: at most 2^31 - 1 (``run N``, ``every N``)."""
    _require(
        value <= MAX_RUN_STEPS,
        key,
        value,
        f"must be at most {MAX_RUN_STEPS}: LAMMPS takes step counts as 32-bit integers "
        "(split a longer stage into shorter runs)",
    )


STEP_COUNTS = (
    "settle_steps", "transient_steps", "average_steps", "sample_every", "block_steps",
    "thermo_every",
)  # fmt: skip


@dataclass(frozen=True)
class Material:
    """Contact law and friction (Camenen & Richard, Sec. 2).

    k_n: normal spring constant, mg/d (paper: 5.6e6).
    kt_over_kn: tangential spring k_t / k_n (paper: 2/7, Schafer, Dippel & Wolf 1996).
    restitution: normal restitution e, in (0, 1]; sets the normal damping pair by pair
        (paper: 0.88).
    mu_g: grain-grain (and grain-bed) Coulomb friction, >= 0 (paper: 0.3 in Figs. 2-5,
        varied at mu_w = 1 in Fig. 4b).
    mu_w: grain-sidewall Coulomb friction, >= 0 (paper: 0.3, 0.6, 1; Fig. 5 uses 0.6).
    mass_model: ``equal_mass`` (every grain has mass m, the paper's "with mass m") or
        ``constant_density`` (rho_s = 6m/(pi d^3): a grain of diameter D has mass D^3 m).
    mu_floor: friction of the flat floor that the bed is glued on and that stays under
        it (paper: "the wall and the glued grains form the bumpy bottom"); default mu_g
        (left out, or FOLLOWS in Python: follows mu_g).
        It touches a mobile grain only where the bed leaves a hole wider than that grain.
    kernel: the LAMMPS implementation of the law (docs, "Kernels"): ``auto`` (the
        fastest exact one: ``hooke_history`` for equal_mass, ``granular`` for
        constant_density), ``granular`` (pair granular, damping set pair by pair) or
        ``hooke_history`` (gran/hooke/history with one damping per contact class; exact
        for equal_mass only).
    """

    k_n: float = 5.6e6
    kt_over_kn: float = 2.0 / 7.0
    restitution: float = 0.88
    mu_g: float = 0.3
    mu_w: float = 0.6
    mass_model: str = "equal_mass"
    mu_floor: float = FOLLOWS
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if _follows(self.mu_floor):
            object.__setattr__(self, "mu_floor", self.mu_g)
        _require(self.k_n > 0, "material.k_n", self.k_n, "must be > 0")
        _require(self.kt_over_kn > 0, "material.kt_over_kn", self.kt_over_kn, "must be > 0")
        _require(
            0 < self.restitution <= 1,
            "material.restitution",
            self.restitution,
            "the restitution e must lie in (0, 1]",
        )
        _require(self.mu_g >= 0, "material.mu_g", self.mu_g, "friction must be >= 0")
        _require(self.mu_w >= 0, "material.mu_w", self.mu_w, "friction must be >= 0")
        _require(
            self.mass_model in contact.MASS_MODELS,
            "material.mass_model",
            self.mass_model,
            f"must be one of {', '.join(contact.MASS_MODELS)}",
        )
        _require(self.mu_floor >= 0, "material.mu_floor", self.mu_floor, "friction must be >= 0")
        _require(
            self.kernel in contact.KERNELS,
            "material.kernel",
            self.kernel,
            f"must be one of {', '.join(contact.KERNELS)}",
        )
        _require(
            not (self.kernel == "hooke_history" and self.mass_model != "equal_mass"),
            "material.kernel",
            self.kernel,
            "gran/hooke/history takes one damping per contact class, which gives e exactly "
            "only when every grain has the same mass (mass_model = equal_mass); use "
            "granular or auto",
        )

    @property
    def k_t(self) -> float:
        """Tangential spring constant k_t = (k_t/k_n) k_n, in mg/d."""
        return self.kt_over_kn * self.k_n

    @property
    def resolved_kernel(self) -> str:
        """The kernel the deck uses: ``auto`` resolved by the mass model."""
        if self.kernel != "auto":
            return self.kernel
        return "hooke_history" if self.mass_model == "equal_mass" else "granular"

    @property
    def damping_ratio(self) -> float:
        """zeta = -ln e / sqrt(pi^2 + ln^2 e) (lammps_heap.config.contact)."""
        return contact.damping_ratio(self.restitution)

    @property
    def hooke_gamma_grain(self) -> float:
        """gran/hooke/history's gamma_n for grain-grain contacts, 1/sqrt(d/g): its damping
        force is m_eff gamma_n v_n, so gamma_n = eta_n/m_eff = 2 zeta sqrt(k_n/m_eff)
        with m_eff = m/2 (equal_mass)."""
        return contact.normal_damping(0.5, self.k_n, self.restitution) / 0.5

    @property
    def hooke_gamma_infinite(self) -> float:
        """gamma_n for contacts with an infinite mass (sidewalls, floor, frozen bed
        grains: LAMMPS takes m_eff = m of the mobile grain): 2 zeta sqrt(k_n/m)."""
        return contact.normal_damping(1.0, self.k_n, self.restitution)


@dataclass(frozen=True)
class Grains:
    """The grains: how many and how big.

    count: number of grains, bed included; at least 2 ceil(L / d_min), a bed row of the
        smallest grains and as many on it (paper: not given).
    pile_height: instead of ``count``: the settled pile height in d; count = H L phi /
        <pi D^2/4> with a disc fraction phi = 0.85 (measured in settled piles).
    d_min, d_max: diameters uniform in [d_min, d_max], 0 < d_min <= d_max, in d (paper:
        0.8d to 1.2d).
    """

    count: int = DEFAULT_GRAIN_COUNT
    d_min: float = 0.8
    d_max: float = 1.2

    def __post_init__(self) -> None:
        _require(self.d_min > 0, "grains.d_min", self.d_min, "diameters need 0 < d_min <= d_max")
        _require(
            self.d_min <= self.d_max,
            "grains.d_max",
            self.d_max,
            f"diameters need 0 < d_min <= d_max (d_min = {self.d_min})",
        )
        _require(self.count > 0, "grains.count", self.count, "must be > 0")
        _require(
            self.count <= MAX_GRAINS,
            "grains.count",
            self.count,
            f"at most {MAX_GRAINS} grains (about 1 kB each in LAMMPS)",
        )

    @property
    def mean_disc_area(self) -> float:
        """<pi D^2/4> for D uniform in [d_min, d_max], in d^2."""
        a, b = self.d_min, self.d_max
        return math.pi / 4 * (a * a + a * b + b * b) / 3


@dataclass(frozen=True)
class Geometry:
    """The cell: periodic along the flow x, sidewalls at z = +-gap/2.

    length: periodic length along the flow x, in d (paper: 25d).
    gap: distance between the sidewalls (z), in d; must exceed d_max. The paper's "width
        1.1d" cannot hold its 1.2d grains; the default is 1.1 d_max (1.32d; left out, or
        FOLLOWS in Python: set from d_max when the configuration is built).
    """

    length: float = 25.0
    gap: float = FOLLOWS

    def __post_init__(self) -> None:
        _require(self.length > 0, "geometry.length", self.length, "must be > 0")
        _require(_follows(self.gap) or self.gap > 0, "geometry.gap", self.gap, "must be > 0")


@dataclass(frozen=True)
class Protocol:
    """Preparation and run lengths (Camenen & Richard, Sec. 2; shared/notes/physics.md).

    timestep: velocity-Verlet step, sqrt(d/g) (paper: 7e-5).
    theta: tilt of gravity from the bed normal, degrees, in (0, 90); g = (sin theta,
        -cos theta, 0).
    seed: random seed (diameters, initial velocities), in [1, 2^31).
    initial_speed: rms of each component of the initial random velocities, sqrt(gd);
        must be > 0: grains without out-of-plane velocity stay in the mid-plane and never
        load the sidewalls.
    lattice_spacing: minimum spacing of the initial square array, in d (> d_max; default
        1.05 d_max, set from d_max when the configuration is built); the actual spacing
        fits a whole number of columns in the length.
    settle_steps: steps under vertical gravity on a flat floor before gluing the bed.
    bed_tolerance: a grain whose lowest point is within this distance of the floor after
        settling joins the bed, in d; must be below d_min (more glues grains lying on
        other grains, and a large value every grain).
    transient_steps: steps after the tilt before averaging may start.
    average_steps: length of the averaging window, steps.
    sample_every: steps between profile samples (ave/chunk Nevery).
    block_steps: steps per written profile block (ave/chunk Nfreq: the mean of
        block_steps / sample_every samples); the averaging window is a whole number of
        blocks, which give the error bars.
    thermo_every: steps between thermo lines, time-series samples and the engine's checks.
    restart_every: steps between checkpoints (0: none but at the end): the engine's
        checkpoint.STEP.restart, or the deck's restart.a/b.lmp under a stock lmp -in.
    pretilt_theta, pretilt_steps: preparation from a flowing state: after the glue, tilt
        to pretilt_theta degrees for pretilt_steps (a multiple of block_steps), then to
        theta (stage ``pretilt``; 0 steps: tilted from rest, the paper's protocol).
    """

    timestep: float = 7e-5
    theta: float = 34.0
    seed: int = 20260
    initial_speed: float = 1.0
    lattice_spacing: float = FOLLOWS
    settle_steps: int = 400_000
    bed_tolerance: float = 0.01
    transient_steps: int = 1_500_000
    average_steps: int = 1_500_000
    sample_every: int = 100
    block_steps: int = 50_000
    thermo_every: int = 10_000
    restart_every: int = 500_000
    pretilt_theta: float = 0.0
    pretilt_steps: int = 0

    def __post_init__(self) -> None:
        p = "protocol."
        _require(self.timestep > 0, p + "timestep", self.timestep, "must be > 0")
        _require(
            0 < self.theta < 90, p + "theta", self.theta, "the tilt must lie in (0, 90) degrees"
        )
        _require(0 < self.seed < 2**31, p + "seed", self.seed, "must be an integer in [1, 2^31)")
        _require(
            self.initial_speed > 0,
            p + "initial_speed",
            self.initial_speed,
            "must be > 0: grains with no out-of-plane velocity never touch a sidewall",
        )
        _require(self.bed_tolerance >= 0, p + "bed_tolerance", self.bed_tolerance, "must be >= 0")
        for name in STEP_COUNTS:
            _require(getattr(self, name) > 0, p + name, getattr(self, name), "must be > 0")
        _require(self.restart_every >= 0, p + "restart_every", self.restart_every, "must be >= 0")
        for name in (*STEP_COUNTS, "restart_every", "pretilt_steps"):
            _require_steps(p + name, getattr(self, name))
        _require(self.pretilt_steps >= 0, p + "pretilt_steps", self.pretilt_steps, "must be >= 0")
        if self.pretilt_steps:
            _require(
                0 < self.pretilt_theta < 90,
                p + "pretilt_theta",
                self.pretilt_theta,
                "the pre-tilt must lie in (0, 90) degrees when protocol.pretilt_steps > 0",
            )
            _require(
                self.pretilt_steps % self.block_steps == 0,
                p + "pretilt_steps",
                self.pretilt_steps,
                f"must be a multiple of protocol.block_steps ({self.block_steps})",
            )
        _require(
            self.block_steps % self.thermo_every == 0,
            p + "block_steps",
            self.block_steps,
            f"must be a multiple of protocol.thermo_every ({self.thermo_every}): the engine "
            "watches the run every thermo_every steps and stops only at block boundaries",
        )
        _require(
            self.restart_every % self.block_steps == 0,
            p + "restart_every",
            self.restart_every,
            f"must be a multiple of protocol.block_steps ({self.block_steps}) (or 0)",
        )
        _require(
            self.block_steps % self.sample_every == 0,
            p + "block_steps",
            self.block_steps,
            f"must be a multiple of protocol.sample_every ({self.sample_every})",
        )
        for name in ("settle_steps", "transient_steps", "average_steps"):
            _require(
                getattr(self, name) % self.block_steps == 0,
                p + name,
                getattr(self, name),
                f"must be a multiple of protocol.block_steps ({self.block_steps}) so that "
                "every profile block lies inside one stage",
            )

    @property
    def theta_rad(self) -> float:
        return math.radians(self.theta)


@dataclass(frozen=True)
class Output:
    """What the deck writes.

    bin_width: thickness of the profile bins along y, in d.
    dump_every: steps between per-grain snapshots from the tilt on (0: none); the exact
        disc-area solid fraction and the displacement velocity are built from them.
    contacts: also write, at the same steps, every contact (contacts.dump: the two grains,
        the branch vector, the full contact force) and each grain's total force and
        sidewall and floor contacts in grains.dump, for kernel coarse graining
        (``lammps-heap analyze --coarse-grain``; docs, "Coarse graining"). Needs
        dump_every > 0. About 0.3 MB per snapshot per 1000 grains.
    """

    bin_width: float = 0.5
    dump_every: int = 50_000
    contacts: bool = False

    def __post_init__(self) -> None:
        _require(self.bin_width > 0, "output.bin_width", self.bin_width, "must be > 0")
        _require(self.dump_every >= 0, "output.dump_every", self.dump_every, "must be >= 0")
        _require_steps("output.dump_every", self.dump_every)
        _require(
            isinstance(self.contacts, bool), "output.contacts", self.contacts,
            "must be true or false",
        )  # fmt: skip
        _require(
            not (self.contacts and self.dump_every == 0), "output.contacts", self.contacts,
            "needs output.dump_every > 0 (contacts are written with the snapshots)",
        )  # fmt: skip


STEADY_MODES = ("detect", "fixed")


@dataclass(frozen=True)
class SteadySettings:
    """The ``[steady]`` table: how ``lammps-heap run`` decides that the flow is steady (a
    deck run by ``lmp -in`` always uses the fixed protocol: transient_steps, then
    average_steps).

    mode: ``detect`` (watch the flow and start averaging where it is stationary:
        equilibration detection on the monitored series, lammps_heap.engine.steady) or
        ``fixed`` (average after exactly transient_steps, as ``lmp -in`` does).
    max_transient_steps: in ``detect`` mode, give up with status ``not_steady`` when the
        flow is not stationary this many steps after the tilt.
    min_effective_samples: uncorrelated samples each monitored series needs after its
        detected start.
    arrested_speed: rms grain speed, sqrt(gd), below which the pile has stopped: status
        ``arrested``.
    arrested_drift: mean drift along the flow U = <flow rate> L / M_mobile, sqrt(gd),
        below which the pile has stopped, whatever its rms speed (grains that rock in
        place keep an rms speed but carry no flow).
    settled_energy: translational kinetic energy per mobile grain, m g d, above which the
        pile is still collapsing at the end of the settle stage: the run fails (status
        ``failed``) instead of tilting it (0: off). The default, a tenth of m g d (grains
        at 0.45 sqrt(gd) rms), lies between piles in the last tail of their settling (up
        to 0.06 measured) and piles in the middle of their collapse (0.12 to 1; docs,
        "Runs").
    target_rel_error: stop averaging once the relative standard errors of phi0, h and
        lambda (target_reading) are all at or below this (0: off, always
        protocol.average_steps, which is then the longest window); checked once the
        window is min_average_steps long, then where the worst error would reach the
        target if it fell as 1/sqrt(window); run.log has a line per check, summary.json
        ``steps.stopped_at_target_precision``. The default,
        5 %, is where one pile's errors reach the seed-to-seed scatter of h the replicas
        measured (docs, "Analysis").
    target_reading: the lambda reading the target watches (lambda_below_h, the paper's;
        lambda_top; lambda, the longest run); a sweep sets it from its [analysis] reading.
    min_average_steps: the shortest averaging window when target_rel_error is on (a
        multiple of block_steps, at most average_steps); 0: min(1 000 000,
        protocol.average_steps), the shortest window whose paper's reading scatters no
        more than the committed 1.5e6-step window's on the ageing trajectories.
    creep_watch_steps: in ``detect`` mode, steps (a multiple of block_steps; 0: off) of the
        windows over which the creep is watched: once the monitored series are steady,
        the flow is steady only when target_reading over the two latest whole windows of
        this length after the tilt agrees within creep_max_z combined stated errors, and
        the averaging window then starts where that check passed (the windows that
        decided are not averaged: no selection bias). Off by default: on the two ageing
        trajectories it helps one and hurts the other, the first 5e6 steps after the
        tilt being a response both piles share (validation/REPORT.md, "The second
        trajectory"; validation/results/ageing*/creep_watch.csv).
    creep_max_z: the largest abs(z), z = (lambda_2 - lambda_1) / sqrt(e_1^2 + e_2^2), of two
        successive creep windows that counts as settled.
    """

    mode: str = "detect"
    max_transient_steps: int = 6_000_000
    min_effective_samples: float = 10.0
    arrested_speed: float = 1e-3
    arrested_drift: float = 1e-3
    settled_energy: float = SETTLED_ENERGY
    target_rel_error: float = TARGET_REL_ERROR
    target_reading: str = "lambda_below_h"
    min_average_steps: int = 0
    creep_watch_steps: int = 0
    creep_max_z: float = 1.0

    def __post_init__(self) -> None:
        _require(
            self.mode in STEADY_MODES,
            "steady.mode",
            self.mode,
            f"must be one of {', '.join(STEADY_MODES)}",
        )
        _require(
            self.max_transient_steps > 0,
            "steady.max_transient_steps",
            self.max_transient_steps,
            "must be > 0",
        )
        _require_steps("steady.max_transient_steps", self.max_transient_steps)
        _require(
            self.min_effective_samples >= 2,
            "steady.min_effective_samples",
            self.min_effective_samples,
            "must be >= 2",
        )
        _require(
            self.arrested_speed >= 0, "steady.arrested_speed", self.arrested_speed, "must be >= 0"
        )
        _require(
            self.arrested_drift >= 0, "steady.arrested_drift", self.arrested_drift, "must be >= 0"
        )
        _require(
            self.settled_energy >= 0, "steady.settled_energy", self.settled_energy,
            "must be >= 0 (0: off)",
        )  # fmt: skip
        _require(
            0 <= self.target_rel_error < 1,
            "steady.target_rel_error",
            self.target_rel_error,
            "must lie in [0, 1) (0: off)",
        )
        _require(
            self.target_reading in TARGET_READINGS,
            "steady.target_reading",
            self.target_reading,
            f"must be one of {', '.join(TARGET_READINGS)}",
        )
        _require(
            self.min_average_steps >= 0,
            "steady.min_average_steps",
            self.min_average_steps,
            "must be >= 0 (0: min(500000, protocol.average_steps))",
        )
        if self.min_average_steps:
            _require_steps("steady.min_average_steps", self.min_average_steps)
        _require(
            self.creep_watch_steps >= 0, "steady.creep_watch_steps", self.creep_watch_steps,
            "must be >= 0 (0: off)",
        )  # fmt: skip
        _require_steps("steady.creep_watch_steps", self.creep_watch_steps)
        _require(self.creep_max_z > 0, "steady.creep_max_z", self.creep_max_z, "must be > 0")


@dataclass(frozen=True)
class InitialArray:
    """The initial square array: ``columns`` per row along x at ``spacing`` (the periodic
    length holds a whole number of them) and ``layers`` across the gap at the same
    spacing, centred on the mid-plane z = 0: as many as the gap holds with every grain of
    diameter up to d_max clear of both sidewalls, (layers - 1) spacing + d_max <= gap (one
    for the paper's gap). ``full_rows`` rows of columns x layers grains, then a last row
    of ``partial_row`` grains filled x position by x position (all the layers at one x,
    then the next). Lengths in d."""

    columns: int
    spacing: float
    full_rows: int
    partial_row: int
    layers: int = 1

    @classmethod
    def of(
        cls, count: int, length: float, min_spacing: float, gap: float, d_max: float
    ) -> InitialArray:
        columns = max(1, math.floor(length / min_spacing))
        spacing = length / columns
        layers = 1 + max(0, math.floor((gap - d_max) / spacing))
        full_rows, partial = divmod(count, columns * layers)
        return cls(columns, spacing, full_rows, partial, layers)

    @property
    def partial_stacks(self) -> tuple[int, int]:
        """The last row as (x positions holding every layer, grains in the lowest layers
        of the next x position)."""
        return divmod(self.partial_row, self.layers)

    @property
    def rows(self) -> int:
        return self.full_rows + (1 if self.partial_row else 0)

    @property
    def height(self) -> float:
        """Top of the array: rows x spacing."""
        return self.rows * self.spacing

    @property
    def box_height(self) -> float:
        """Height of the box LAMMPS builds: one spacing above the array."""
        return self.height + self.spacing


@dataclass(frozen=True)
class SimulationConfig:
    """One parameter point: every setting of a heap-flow simulation."""

    material: Material = field(default_factory=Material)
    grains: Grains = field(default_factory=Grains)
    geometry: Geometry = field(default_factory=Geometry)
    protocol: Protocol = field(default_factory=Protocol)
    output: Output = field(default_factory=Output)
    steady: SteadySettings = field(default_factory=SteadySettings)

    def __post_init__(self) -> None:
        self._fill_derived_defaults()
        g, geo, pr, st = self.grains, self.geometry, self.protocol, self.steady
        if st.target_rel_error:
            _require(
                st.min_average_steps % pr.block_steps == 0
                and st.min_average_steps <= pr.average_steps,
                "steady.min_average_steps",
                st.min_average_steps,
                f"must be a multiple of protocol.block_steps ({pr.block_steps}) and at most "
                f"protocol.average_steps ({pr.average_steps}), the longest window",
            )
        if st.creep_watch_steps:
            _require(
                st.mode == "detect" and st.creep_watch_steps % pr.block_steps == 0,
                "steady.creep_watch_steps",
                st.creep_watch_steps,
                f"must be 0 (off) or, with steady.mode = detect, a multiple of "
                f"protocol.block_steps ({pr.block_steps})",
            )
        _require(
            st.max_transient_steps >= pr.transient_steps
            and st.max_transient_steps % pr.block_steps == 0,
            "steady.max_transient_steps",
            st.max_transient_steps,
            f"must be >= protocol.transient_steps ({pr.transient_steps}) and a multiple of "
            f"protocol.block_steps ({pr.block_steps})",
        )
        _require(
            geo.gap > g.d_max,
            "geometry.gap",
            geo.gap,
            f"the sidewall gap must exceed the largest diameter d_max = {g.d_max:g} "
            "(a grain wider than the gap cannot fit; the paper's 1.1d is read as 1.1 d_max)",
        )
        _require(
            geo.length >= 2 * g.d_max,
            "geometry.length",
            geo.length,
            f"the periodic length must be at least 2 d_max = {2 * g.d_max:g}",
        )
        _require(
            pr.lattice_spacing > g.d_max,
            "protocol.lattice_spacing",
            pr.lattice_spacing,
            f"the initial square array must not overlap: spacing > d_max = {g.d_max:g}",
        )
        need = self.min_grains
        _require(
            g.count >= need,
            "grains.count",
            g.count,
            f"too few grains to cover the bed: a {geo.length:g}d bed takes up to "
            f"{need // 2} grains of d_min = {g.d_min:g}, and at least as many must lie on it "
            f"(count >= {need})",
        )
        _require(
            pr.bed_tolerance < g.d_min,
            "protocol.bed_tolerance",
            pr.bed_tolerance,
            f"must be below d_min = {g.d_min:g}: a grain whose lowest point is within it of "
            "the floor is glued, so a tolerance of a grain or more glues grains resting on "
            "other grains (a large one glues every grain and nothing is left to flow)",
        )
        array = self.initial_array
        volume = geo.length * array.box_height * geo.gap
        _require(
            volume <= MAX_BOX_VOLUME,
            "grains.count",
            g.count,
            f"the initial box (L x H x gap = {geo.length:.4g} x {array.box_height:.4g} x "
            f"{geo.gap:.4g} d, H for {array.rows} rows of {array.columns * array.layers} grains "
            f"at spacing {array.spacing:.4g} d) is {volume:.3g} d^3, more than the "
            f"{MAX_BOX_VOLUME:g} d^3 LAMMPS is given here (it bins the box for its neighbour "
            "lists)",
        )
        bins = (array.height + 2.0) / self.output.bin_width
        _require(
            bins <= MAX_PROFILE_BINS,
            "output.bin_width",
            self.output.bin_width,
            f"gives {bins:.3g} profile bins over the {array.height + 2.0:.4g} d the profiles "
            f"span; at most {MAX_PROFILE_BINS}",
        )
        short = self.shortest_contact
        _require(
            short.steps_per_contact >= contact.MIN_STEPS_PER_CONTACT,
            "protocol.timestep",
            pr.timestep,
            f"resolves the shortest contact ({short.name}, t_c = {short.contact_time:.3g}) in "
            f"{short.steps_per_contact:.1f} steps; at least {contact.MIN_STEPS_PER_CONTACT:g} "
            "are needed",
        )
        _require(
            pr.initial_speed * pr.timestep < NEIGHBOR_SKIN,
            "protocol.initial_speed",
            pr.initial_speed,
            f"a grain must move less than the neighbour skin ({NEIGHBOR_SKIN:g} d) in a time "
            f"step (initial_speed x timestep < {NEIGHBOR_SKIN:g}, here "
            f"{NEIGHBOR_SKIN / pr.timestep:.4g} sqrt(gd)), or LAMMPS's neighbour lists "
            "miss contacts",
        )

    def _fill_derived_defaults(self) -> None:
        """The gap and the lattice spacing left to follow d_max, the shortest averaging
        window to follow the longest (DERIVED_DEFAULTS)."""
        if not self.steady.min_average_steps:
            pr = self.protocol
            shortest = min(MIN_AVERAGE_STEPS, pr.average_steps) // pr.block_steps * pr.block_steps
            steady = replace(self.steady, min_average_steps=max(shortest, pr.block_steps))
            object.__setattr__(self, "steady", steady)
        d_max = self.grains.d_max
        if _follows(self.geometry.gap):
            geometry = replace(self.geometry, gap=GAP_OVER_D_MAX * d_max)
            object.__setattr__(self, "geometry", geometry)
        if _follows(self.protocol.lattice_spacing):
            protocol = replace(self.protocol, lattice_spacing=LATTICE_OVER_D_MAX * d_max)
            object.__setattr__(self, "protocol", protocol)

    @property
    def initial_array(self) -> InitialArray:
        """The square array the grains start on (the deck's build stage)."""
        g, geo = self.grains, self.geometry
        return InitialArray.of(g.count, geo.length, self.protocol.lattice_spacing, geo.gap, g.d_max)

    @property
    def min_grains(self) -> int:
        """Grains needed for one bed row of the smallest grains and one row on top of it."""
        return 2 * math.ceil(self.geometry.length / self.grains.d_min)

    @property
    def pair_classes(self) -> tuple[contact.PairClass, ...]:
        m, g = self.material, self.grains
        return contact.pair_classes(
            m.k_n, m.restitution, g.d_min, g.d_max, m.mass_model, self.protocol.timestep
        )

    @property
    def shortest_contact(self) -> contact.PairClass:
        return contact.shortest_contact(self.pair_classes)

    @property
    def warnings(self) -> list[str]:
        """Settings that are allowed but deserve a look."""
        out = []
        short = self.shortest_contact
        if short.steps_per_contact < contact.WARN_STEPS_PER_CONTACT:
            out.append(
                f"protocol.timestep = {self.protocol.timestep:g} resolves the shortest contact "
                f"({short.name}) in {short.steps_per_contact:.1f} steps, fewer than "
                f"{contact.WARN_STEPS_PER_CONTACT:g}: single-collision restitution scatters "
                "with the phase at which a contact starts (the paper's own step does this)"
            )
        return out

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {f.name: asdict(getattr(self, f.name)) for f in fields(self)}


SECTIONS: dict[str, type] = {
    "material": Material,
    "grains": Grains,
    "geometry": Geometry,
    "protocol": Protocol,
    "output": Output,
    "steady": SteadySettings,
}
# Keys accepted in a file but resolved away before the dataclasses are built.
ALTERNATIVE_KEYS = {("grains", "pile_height")}
# Defaults that follow other settings (FOLLOWS: the dataclasses fill them in), in words.
DERIVED_DEFAULTS = {
    ("geometry", "gap"): f"{GAP_OVER_D_MAX:g} d_max",
    ("material", "mu_floor"): "mu_g",
    ("protocol", "lattice_spacing"): f"{LATTICE_OVER_D_MAX:g} d_max",
    ("grains", "pile_height"): "(unset)",
    ("steady", "min_average_steps"): f"min({MIN_AVERAGE_STEPS}, protocol.average_steps)",
}


# Settings added after runs were made, with the value that gives the behaviour of the
# versions before them (their default turns the new behaviour on): a config.toml written
# before one of them existed ran at this value (:func:`older_readings`).
LEGACY_VALUES = {
    ("steady", "target_rel_error"): 0.0,  # the precision stop: the whole window averaged
    ("steady", "settled_energy"): 0.0,  # the settle check: none
    ("steady", "arrested_drift"): 0.0,  # arrest by the mean drift: none (rms speed only)
    # the shortest window the first versions with the precision stop resolved (it does
    # nothing with the stop off, as every older run had it)
    ("steady", "min_average_steps"): 500_000,
}


def setting_docs(section: str) -> dict[str, str]:
    """The meaning of each setting of a section, from its dataclass's docstring (lines
    ``name: text`` or ``a, b: text``, continued by deeper-indented lines): the text the
    documentation's configuration tables show."""
    import inspect

    doc = inspect.getdoc(SECTIONS[section]) or ""
    out: dict[str, str] = {}
    names: list[str] = []
    for line in doc.splitlines():
        head, sep, text = line.partition(": ")
        keys = [k.strip() for k in head.split(",")]
        if sep and not line.startswith(" ") and all(k.isidentifier() for k in keys):
            names = keys
            for k in names:
                out[k] = text.strip()
        elif names and line.startswith(" "):
            for k in names:
                out[k] += " " + line.strip()
        else:
            names = []
    return out


def setting_default(section: str, name: str) -> str:
    """A setting's default as the documentation shows it."""
    if (section, name) in DERIVED_DEFAULTS:
        return DERIVED_DEFAULTS[(section, name)]
    value = next(f.default for f in fields(SECTIONS[section]) if f.name == name)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(key: str, value: Any, annotation: Any) -> Any:
    """Check a raw TOML value against a field's annotation (int accepts integral floats)."""
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, value, "must be a number")
        if not math.isfinite(value):
            raise ConfigError(key, value, "must be a finite number")
        return float(value)
    if annotation is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, value, "must be an integer")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a word")
        return value
    if isinstance(annotation, types.UnionType):  # pragma: no cover - no such fields yet
        raise TypeError(annotation)
    return value


def known_settings() -> list[str]:
    """Every dotted setting name a configuration (or a sweep) may set."""
    names = [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls)]
    return names + [f"{s}.{k}" for s, k in sorted(ALTERNATIVE_KEYS)]


def _check_keys(data: dict[str, Any]) -> None:
    for section, table in data.items():
        if section not in SECTIONS:
            rule = "unknown section" + did_you_mean(section, SECTIONS, lambda s: f"[{s}]")
            raise ConfigError(section, table if not isinstance(table, dict) else "...", rule)
        if not isinstance(table, dict):
            raise ConfigError(section, table, "must be a table of settings")
        known = [f.name for f in fields(SECTIONS[section])]
        known += [k for s, k in ALTERNATIVE_KEYS if s == section]
        for key in table:
            if key not in known:
                hint = did_you_mean(key, known, f"{section}.".__add__)
                raise ConfigError(f"{section}.{key}", table[key], "unknown setting" + hint)


def config_from_dict(data: dict[str, Any], overrides: Overrides = ()) -> SimulationConfig:
    """Build a validated configuration from a TOML-shaped dict and overrides: ``--set``
    texts (``["protocol.theta=40"]``) or a mapping (``{"protocol.theta": 40}``); see
    :mod:`lammps_heap.config.overrides`."""
    merged: dict[str, Any] = {s: dict(t) if isinstance(t, dict) else t for s, t in data.items()}
    pairs = override_pairs(overrides)
    if pairs:
        merged = apply_overrides(merged, pairs)
    _check_keys(merged)

    typed: dict[str, dict[str, Any]] = {}
    for section, cls in SECTIONS.items():
        hints = _field_types(cls)
        typed[section] = {
            key: _coerce(f"{section}.{key}", value, hints[key])
            for key, value in merged.get(section, {}).items()
            if key in hints
        }

    _resolve_pile_height(merged, typed, Grains(**typed["grains"]))
    return SimulationConfig(
        material=Material(**typed["material"]),
        grains=Grains(**typed["grains"]),
        geometry=Geometry(**typed["geometry"]),
        protocol=Protocol(**typed["protocol"]),
        output=Output(**typed["output"]),
        steady=SteadySettings(**typed["steady"]),
    )


def _resolve_pile_height(merged: dict, typed: dict, grains: Grains) -> None:
    """grains.pile_height (in d) -> grains.count = H L phi / <pi D^2/4>, phi = 0.85."""
    height = merged.get("grains", {}).get("pile_height")
    if height is None:
        return
    height = _coerce("grains.pile_height", height, float)
    if "count" in typed["grains"]:
        raise ConfigError(
            "grains.pile_height", height, "give grains.count or grains.pile_height, not both"
        )
    _require(height > 0, "grains.pile_height", height, "must be > 0")
    length = typed["geometry"].get("length", Geometry.length)
    count = height * length * SETTLED_DISC_FRACTION / grains.mean_disc_area
    _require(
        count <= MAX_GRAINS,
        "grains.pile_height",
        height,
        f"gives {count:.3g} grains in a {length:g} d cell; at most {MAX_GRAINS} grains "
        "(about 1 kB each in LAMMPS)",
    )
    typed["grains"]["count"] = max(1, round(count))


def load_config(path: str | Path | None = None, overrides: Overrides = ()) -> SimulationConfig:
    """Read a TOML configuration (None: the defaults) and apply overrides (``--set`` texts
    or a mapping of dotted setting names to values, see :func:`config_from_dict`).

    >>> load_config(None, {"protocol.theta": 40}).protocol.theta
    40.0
    """
    data = read_toml(path, "{path|CONFIG}") if path is not None else {}
    return config_from_dict(data, overrides)


def older_readings(path: str | Path) -> list[SimulationConfig]:
    """A config.toml as the version that wrote it may have run it: each setting of
    LEGACY_VALUES that the file lacks (a file written before the setting existed) at its
    default or at its legacy value, every valid combination of them (at most 16); the
    first is :func:`load_config`'s reading, every missing setting at its default (its
    ConfigError is the file's). A combination its rules refuse (the legacy shortest window
    above a short average_steps) is left out: the default reading is then the older one."""
    data = read_toml(path, "{path|CONFIG}")
    missing = [
        (section, key, value)
        for (section, key), value in LEGACY_VALUES.items()
        if isinstance(data.get(section, {}), dict) and key not in data.get(section, {})
    ]
    readings = [config_from_dict(data)]
    for chosen in itertools.product((False, True), repeat=len(missing)):
        pairs = zip(chosen, missing, strict=True)
        legacy = {f"{section}.{key}": value for use, (section, key, value) in pairs if use}
        if not legacy:
            continue  # the default reading, first
        try:
            readings.append(config_from_dict(data, legacy))
        except ConfigError:
            continue
    return readings


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """A TOML file as a dict; a missing or malformed file is a ConfigError named ``what``.
    The file is UTF-8; a leading byte-order mark (some editors write one) is dropped."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise ConfigError(what, str(path), "no such file") from None
    except IsADirectoryError:
        raise ConfigError(what, str(path), "is a directory, not a TOML file") from None
    except UnicodeDecodeError:
        raise ConfigError(what, str(path), "is not a text (UTF-8) TOML file") from None
    except OSError as exc:
        raise ConfigError(what, str(path), f"cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(what, str(path), f"is not valid TOML: {exc}") from None


def to_toml(config: SimulationConfig, header: dict[str, Any] | None = None) -> str:
    """The resolved configuration as TOML (loadable again by :func:`load_config`)."""
    import tomli_w

    text = tomli_w.dumps(config.to_dict())
    if header:
        lines = [f"# {k}: {v}" for k, v in header.items()]
        text = "\n".join(lines) + "\n\n" + text
    return text
