"""The scenes of the cross-check and their two integrations: LAMMPS as this package
configures it (templates/crosscheck.lmp.j2, which takes the contact law from
templates/partials/contact.lmp.j2 exactly as the heap deck does, run in-process through
lammps_heap.session) and the independent reference (lammps_heap.crosscheck.reference).

A :class:`Scene` (spheres, flat walls, frozen bed grains, gravity) holds only numbers as a
deck writes them, so both sides start from the same state to the last bit; each side
returns a :class:`Trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lammps_heap.config import SimulationConfig
from lammps_heap.crosscheck.reference import CONVENTIONS, Conventions, Law, Plane, Spheres
from lammps_heap.deck import NEIGHBOR_SKIN, environment, format_value
from lammps_heap.errors import ConfigError
from lammps_heap.session import Lammps, translated

TEMPLATE = "crosscheck.lmp.j2"


def as_written(value: float) -> float:
    """The number LAMMPS reads for ``value``: decks carry 12 significant digits
    (:func:`lammps_heap.deck.format_value`). Scenes hold only such numbers, so that both
    sides start from the same state to the last bit."""
    return float(format_value(float(value)))


@dataclass(frozen=True)
class Grain:
    """One sphere: position (d), velocity (sqrt(gd)), spin (sqrt(g/d)), diameter (d),
    mass (m); a frozen grain is a bed grain of infinite mass that never moves."""

    position: tuple[float, float, float]
    diameter: float
    mass: float
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frozen: bool = False

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "omega"):
            object.__setattr__(self, name, tuple(as_written(c) for c in getattr(self, name)))
        object.__setattr__(self, "diameter", as_written(self.diameter))
        object.__setattr__(self, "mass", as_written(self.mass))


@dataclass(frozen=True)
class Wall:
    """Flat walls normal to ``axis`` (``yplane``/``zplane``) at lo and/or hi (None: none),
    one ``fix wall/gran`` with mu_w."""

    fix_id: str
    axis: str
    lo: float | None
    hi: float | None

    def __post_init__(self) -> None:
        for name in ("lo", "hi"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, as_written(getattr(self, name)))

    @property
    def index(self) -> int:
        return {"xplane": 0, "yplane": 1, "zplane": 2}[self.axis]


@dataclass(frozen=True)
class Scene:
    """What both sides integrate: spheres, walls, gravity (None: none), steps."""

    grains: tuple[Grain, ...]
    steps: int
    timestep: float
    walls: tuple[Wall, ...] = ()
    gravity: tuple[float, float, float] | None = None
    skin: float = NEIGHBOR_SKIN

    def __post_init__(self) -> None:
        if self.gravity is not None:
            object.__setattr__(self, "gravity", tuple(as_written(c) for c in self.gravity))

    @property
    def bed_ids(self) -> list[int]:
        """LAMMPS ids (1-based, in creation order) of the frozen grains."""
        return [k + 1 for k, g in enumerate(self.grains) if g.frozen]

    @property
    def box(self) -> tuple[float, ...]:
        """A closed box 5 d around every grain and wall."""
        points = np.array([g.position for g in self.grains])
        lo, hi = points.min(axis=0) - 5.0, points.max(axis=0) + 5.0
        for w in self.walls:
            for value in (w.lo, w.hi):
                if value is not None:
                    lo[w.index] = min(lo[w.index], value - 5.0)
                    hi[w.index] = max(hi[w.index], value + 5.0)
        return tuple(float(v) for pair in zip(lo, hi, strict=True) for v in pair)

    @property
    def diameters(self) -> np.ndarray:
        return np.array([g.diameter for g in self.grains])

    @property
    def masses(self) -> np.ndarray:
        return np.array([g.mass for g in self.grains])


@dataclass(frozen=True)
class Trajectory:
    """Per-step state of a scene, arrays (steps + 1, N, 3): step 0 is the initial state;
    forces and torques are those at each step's positions (zero on frozen grains)."""

    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    f: np.ndarray
    torque: np.ndarray


_FIELDS = ("x", "v", "omega", "f", "torque")


def run_lammps(
    config: SimulationConfig,
    scene: Scene,
    tangential_damping: float | None = None,
    freeze_bed: bool = True,
) -> Trajectory:
    """Integrate the scene in LAMMPS, one ``run 1`` at a time, reading the state by id.

    ``tangential_damping`` and ``freeze_bed`` exist only to show that a wrong deck fails
    the cross-check: leave them at their defaults for the deck the heap runs use.
    """
    module = environment().get_template(TEMPLATE).make_module({"material": config.material})
    macros: Any = module  # its attributes are the template's macros
    deck = str(macros.scene(scene, xt=tangential_damping, freeze_bed=freeze_bed))
    step = str(macros.advance(1))
    n = len(scene.grains)
    lmp = Lammps()
    try:
        with translated("cross-check scene failed in LAMMPS"):
            lmp.commands(deck)
            frames = [_lammps_state(lmp, n)]
            for _ in range(scene.steps):
                lmp.command(step)
                frames.append(_lammps_state(lmp, n))
    finally:
        lmp.close()
    return Trajectory(*(np.array([frame[k] for frame in frames]) for k in range(len(_FIELDS))))


def _lammps_state(lmp: Lammps, n: int) -> list[np.ndarray]:
    order = np.argsort(lmp.atoms("id", n))
    return [np.array(lmp.atoms(name, n))[order] for name in _FIELDS]


def scene_config(config: SimulationConfig, mass_model: str) -> SimulationConfig:
    """The configuration a heap deck of ``mass_model`` would run: material.mass_model =
    mass_model, and material.kernel as configured if it is valid for that mass model, else
    ``auto`` (which resolves by the mass model: hooke_history is exact for equal_mass only)."""
    material = config.material
    try:
        material = replace(material, mass_model=mass_model)
    except ConfigError as exc:
        if exc.key != "material.kernel":
            raise
        material = replace(material, mass_model=mass_model, kernel="auto")
    return replace(config, material=material)


def run_reference(
    config: SimulationConfig, scene: Scene, conventions: Conventions | None = None
) -> Trajectory:
    """Integrate the scene with :class:`lammps_heap.crosscheck.reference.Spheres`, with the
    conventions of the configured kernel (``conventions`` overrides them: test-only)."""
    m = config.material
    if conventions is None:
        conventions = CONVENTIONS[m.resolved_kernel]
    planes = []
    for w in scene.walls:
        if w.lo is not None:
            planes.append(Plane(w.index, w.lo, +1, as_written(m.mu_w)))
        if w.hi is not None:
            planes.append(Plane(w.index, w.hi, -1, as_written(m.mu_w)))
    gravity = (0.0, 0.0, 0.0)
    if scene.gravity is not None:
        g = np.asarray(scene.gravity, dtype=float)
        gravity = tuple(g / np.linalg.norm(g))
    spheres = Spheres(
        x=np.array([g.position for g in scene.grains]),
        v=np.array([g.velocity for g in scene.grains]),
        omega=np.array([g.omega for g in scene.grains]),
        diameter=scene.diameters,
        mass=scene.masses,
        frozen=np.array([g.frozen for g in scene.grains]),
        law=Law(*(as_written(c) for c in (m.k_n, m.k_t, m.restitution, m.mu_g))),
        planes=tuple(planes),
        gravity=gravity,
        dt=scene.timestep,
        conventions=conventions,
    )
    frames = [[getattr(spheres, name).copy() for name in _FIELDS]]
    for _ in range(scene.steps):
        spheres.step()
        frames.append([getattr(spheres, name).copy() for name in _FIELDS])
    return Trajectory(*(np.array([frame[k] for frame in frames]) for k in range(len(_FIELDS))))
