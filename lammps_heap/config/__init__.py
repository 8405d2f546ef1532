"""The configuration of a run and the contact law it implies.

- :mod:`~lammps_heap.config.settings`: TOML in, frozen dataclasses out (every rule checked
  when a dataclass is built);
- :mod:`~lammps_heap.config.overrides`: dotted setting names, the one way settings are
  changed (``--set``, Python overrides, sweep grids);
- :mod:`~lammps_heap.config.contact`: what the paper's contact law implies (damping,
  contact durations, steps per contact).
"""

from __future__ import annotations

from lammps_heap.config.overrides import (
    Overrides,
    apply_overrides,
    flatten,
    override_pairs,
    parse_override,
)
from lammps_heap.config.settings import (
    ALTERNATIVE_KEYS,
    FOLLOWS,
    GAP_OVER_D_MAX,
    LATTICE_OVER_D_MAX,
    LEGACY_VALUES,
    MAX_GRAINS,
    NEIGHBOR_SKIN,
    SECTIONS,
    SETTLED_DISC_FRACTION,
    STEADY_MODES,
    Geometry,
    Grains,
    InitialArray,
    Material,
    Output,
    Protocol,
    SimulationConfig,
    SteadySettings,
    config_from_dict,
    known_settings,
    load_config,
    older_readings,
    read_toml,
    to_toml,
)

__all__ = [
    "ALTERNATIVE_KEYS",
    "FOLLOWS",
    "GAP_OVER_D_MAX",
    "LATTICE_OVER_D_MAX",
    "LEGACY_VALUES",
    "MAX_GRAINS",
    "NEIGHBOR_SKIN",
    "SECTIONS",
    "SETTLED_DISC_FRACTION",
    "STEADY_MODES",
    "Geometry",
    "Grains",
    "InitialArray",
    "Material",
    "Output",
    "Overrides",
    "Protocol",
    "SimulationConfig",
    "SteadySettings",
    "apply_overrides",
    "config_from_dict",
    "flatten",
    "known_settings",
    "load_config",
    "older_readings",
    "override_pairs",
    "parse_override",
    "read_toml",
    "to_toml",
]
