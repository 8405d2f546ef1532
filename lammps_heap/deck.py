"""Render a configuration into a standalone LAMMPS deck (templates/heap.lmp.j2).

The templates are the only place LAMMPS commands live. This module computes the few
derived numbers a deck needs (:class:`Layout`) and renders the templates with a guard:
only finite numbers, and words from a fixed list, can reach a deck. LAMMPS has a ``shell``
command, so a string from a configuration file or ``--set`` carrying a newline, ``$``,
``&`` or ``#`` must never be written into one. :func:`explain` says in words what a
configuration resolves to (``lammps-heap deck --explain``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jinja2
from markupsafe import Markup

from lammps_heap._version import __version__
from lammps_heap.config import contact
from lammps_heap.config.settings import (
    NEIGHBOR_SKIN,
    SETTLED_DISC_FRACTION,
    SimulationConfig,
    to_toml,
)
from lammps_heap.errors import DeckError

HEAP_TEMPLATE = "heap.lmp.j2"
# Words a template may render from a variable: the configuration's enumerations and the
# template's own identifiers. Anything else that is not a number is refused.
ALLOWED_WORDS = frozenset(
    {
        *contact.MASS_MODELS,
        "NULL",
        "yplane",
        "zplane",
        "sidewalls",
        "floor",
        "mobile",
    }
)
STAGE_MARK = re.compile(r"^# @stage (\w+)\s*$", re.MULTILINE)
STAGES = ("build", "settle", "glue", "pretilt", "tilt", "flow", "measure", "finish")
# The stages that make the pile, before anything depends on the angle (pretilt does).
PILE_STAGES = ("build", "settle", "glue")
# The creep monitor watches the lowest third of the pile (shared/notes/physics.md: the
# creep zone is the slowest part of the flow to settle).
CREEP_MONITOR_FRACTION = 1.0 / 3.0


@dataclass(frozen=True)
class Layout:
    """Numbers derived from a configuration for its deck (lengths in d, times in sqrt(d/g))."""

    spacing: float  # actual array spacing: the periodic length is a whole number of columns
    columns: int
    layers: int  # across the gap (config.InitialArray)
    full_rows: int
    partial_row: int
    partial_columns: int  # x positions of the top row holding every layer
    partial_stack: int  # grains in the lowest layers of the next x position
    partial_stack_right: float
    partial_stack_top: float
    lattice_density: float  # lattice sc in lj units takes a reduced density 1/a^3
    full_rows_top: float
    partial_row_right: float
    lattice_top: float
    box_top: float
    z_lo: float
    z_hi: float
    rho_s: float
    initial_temperature: float
    skin: float
    gravity_x: float
    gravity_y: float
    pretilt_gravity_x: float
    pretilt_gravity_y: float
    pretilt_time: float
    settled_height: float  # expected pile height after settling (disc fraction 0.85)
    creep_monitor_top: float
    profile_top: float
    n_bins: int
    samples_per_block: int
    settle_time: float
    transient_time: float
    average_time: float


def layout(config: SimulationConfig) -> Layout:
    """Derive the deck's geometry and protocol numbers from a validated configuration."""
    g, geo, pr, out = config.grains, config.geometry, config.protocol, config.output
    array = config.initial_array
    columns, spacing = array.columns, array.spacing
    full_rows, partial = array.full_rows, array.partial_row
    stacks, stack = array.partial_stacks
    lattice_top = array.height
    settled = g.count * g.mean_disc_area / (SETTLED_DISC_FRACTION * geo.length)
    profile_top = out.bin_width * math.ceil((lattice_top + 2.0) / out.bin_width)
    # velocity create sets sum(1/2 m v^2) = 3/2 N T: T = <m> v_rms^2 gives each component
    # an rms of v_rms for a grain of mean mass.
    mean_mass = _mean_mass(g.d_min, g.d_max, config.material.mass_model)
    theta = pr.theta_rad
    return Layout(
        spacing=spacing,
        columns=columns,
        layers=array.layers,
        full_rows=full_rows,
        partial_row=partial,
        partial_columns=stacks,
        partial_stack=stack,
        partial_stack_right=(stacks + 1) * spacing,
        # between the last layer of the stack and the next (-layers/2 + stack spacings)
        partial_stack_top=(stack - array.layers / 2) * spacing,
        lattice_density=1.0 / spacing**3,
        full_rows_top=full_rows * spacing,
        partial_row_right=stacks * spacing,
        lattice_top=lattice_top,
        box_top=lattice_top + spacing,
        z_lo=-geo.gap / 2,
        z_hi=geo.gap / 2,
        rho_s=contact.grain_density(config.material.mass_model),
        initial_temperature=mean_mass * pr.initial_speed**2,
        skin=NEIGHBOR_SKIN,
        gravity_x=math.sin(theta),
        gravity_y=-math.cos(theta),
        pretilt_gravity_x=math.sin(math.radians(pr.pretilt_theta)),
        pretilt_gravity_y=-math.cos(math.radians(pr.pretilt_theta)),
        pretilt_time=pr.pretilt_steps * pr.timestep,
        settled_height=settled,
        creep_monitor_top=CREEP_MONITOR_FRACTION * settled,
        profile_top=profile_top,
        n_bins=round(profile_top / out.bin_width),
        samples_per_block=pr.block_steps // pr.sample_every,
        settle_time=pr.settle_steps * pr.timestep,
        transient_time=pr.transient_steps * pr.timestep,
        average_time=pr.average_steps * pr.timestep,
    )


def _mean_mass(d_min: float, d_max: float, mass_model: str) -> float:
    """<m> for D uniform in [d_min, d_max]: 1 (equal_mass) or <D^3> (constant_density)."""
    if mass_model == "equal_mass" or d_min == d_max:
        return contact.grain_mass(d_min, mass_model)
    return (d_max**4 - d_min**4) / (4 * (d_max - d_min))


def format_value(value: object) -> str:
    """The one way a template value becomes deck text (Jinja's ``finalize``).

    Numbers are written with 12 significant digits; words must be in ALLOWED_WORDS;
    Markup is text the templates themselves produced (macro output). Anything else is a
    DeckError, so no configuration string can smuggle LAMMPS commands into a deck.
    """
    if isinstance(value, Markup):
        return value
    if isinstance(value, bool):
        raise DeckError(f"refusing to render a boolean {value!r} into a deck")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DeckError(f"refusing to render a non-finite number {value!r} into a deck")
        text = f"{value:.12g}"
        return text
    if isinstance(value, str) and value in ALLOWED_WORDS:
        return value
    raise DeckError(
        f"refusing to render {value!r} into a deck: only numbers and the words "
        f"{sorted(ALLOWED_WORDS)} may reach LAMMPS"
    )


def environment() -> jinja2.Environment:
    """The Jinja2 environment of every deck: strict, guarded, whitespace-trimmed.

    autoescape is on only so that macro output comes back as Markup, which is how
    :func:`format_value` tells template text from values; deck values never contain
    characters it would escape, since they are numbers or ALLOWED_WORDS.
    """
    loader = jinja2.FileSystemLoader(str(resources.files("lammps_heap.templates")))
    return jinja2.Environment(
        loader=loader,
        undefined=jinja2.StrictUndefined,
        finalize=format_value,
        autoescape=True,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_deck(config: SimulationConfig) -> str:
    """The complete LAMMPS deck for this configuration, as text."""
    template = environment().get_template(HEAP_TEMPLATE)
    try:
        text = template.render(
            version=Markup(__version__),
            material=config.material,
            grains=config.grains,
            geometry=config.geometry,
            protocol=config.protocol,
            output=config.output,
            layout=layout(config),
        )
    except jinja2.UndefinedError as exc:
        raise DeckError(f"template {HEAP_TEMPLATE}: {exc}") from None
    return str(text)


def split_stages(deck: str) -> dict[str, str]:
    """Split a deck at its ``# @stage NAME`` lines: {stage name: commands}, in order."""
    marks = list(STAGE_MARK.finditer(deck))
    if not marks:
        raise DeckError("the deck has no '# @stage' lines")
    stages = {}
    for mark, following in zip(marks, [*marks[1:], None], strict=True):
        end = following.start() if following else len(deck)
        stages[mark.group(1)] = deck[mark.end() : end]
    return stages


def deck_commands(text: str) -> list[str]:
    """The command lines of a stage (comments and blank lines dropped)."""
    return [line.strip() for line in text.splitlines() if line.strip() and line.strip()[0] != "#"]


def pile_key(deck: str, settled_energy: float) -> str:
    """The pile a deck makes: first 12 hex digits of sha256 of the command lines of its
    stages before the tilt (:data:`PILE_STAGES`; comments dropped) and of the settle
    check's limit (``steady.settled_energy``, the one setting the engine applies before
    the tilt that the deck does not hold). Two decks with the same key make the same pile,
    bit for bit: everything that acts before the tilt is in it by construction."""
    stages = split_stages(deck)
    commands = {name: deck_commands(stages.get(name, "")) for name in PILE_STAGES}
    text = json.dumps({"stages": commands, "settled_energy": settled_energy}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def config_pile_key(config: SimulationConfig) -> str:
    """:func:`pile_key` of the deck this configuration renders."""
    return pile_key(render_deck(config), config.steady.settled_energy)


def write_deck(config: SimulationConfig, path: str | Path) -> Path:
    """Render and write the deck to ``path``; returns the path."""
    path = Path(path)
    path.write_text(render_deck(config))
    return path


def explain(config: SimulationConfig) -> str:
    """The resolved settings (TOML) and what the contact law implies for each pair class."""
    m = config.material
    lay = layout(config)
    lines = ["# Resolved configuration", to_toml(config).rstrip(), ""]
    lines.append("# Contact law (Camenen & Richard, Sec. 2)")
    lines.append(
        f"damping ratio zeta = {contact.damping_ratio(m.restitution):.6f}"
        f" for e = {m.restitution:g}; k_t = {m.k_t:.6g} mg/d;"
        f" dt = {config.protocol.timestep:g} sqrt(d/g)"
    )
    header = (
        f"{'pair class':34s} {'m_eff [m]':>10s} {'eta_n [m sqrt(g/d)]':>20s}"
        f" {'t_c [sqrt(d/g)]':>16s} {'steps':>7s}"
    )
    lines.append(header)
    for c in config.pair_classes:
        lines.append(
            f"{c.name:34s} {c.m_eff:10.4g} {c.eta_n:20.5g} {c.contact_time:16.4e}"
            f" {c.steps_per_contact:7.1f}"
        )
    short = config.shortest_contact
    lines.append(f"shortest contact: {short.name}, {short.steps_per_contact:.1f} steps")
    lines.append("")
    lines.append("# Layout")
    lines.append(
        f"{config.grains.count} grains on a {lay.columns}-column, {lay.layers}-layer array of "
        f"spacing {lay.spacing:.4g} d, {lay.lattice_top:.4g} d tall; expected settled pile "
        f"{lay.settled_height:.4g} d; profiles over 0 <= y <= {lay.profile_top:g} d in "
        f"{lay.n_bins} bins"
    )
    pr = config.protocol
    total = pr.settle_steps + pr.transient_steps + pr.average_steps
    lines.append(
        f"stages: settle {pr.settle_steps} + transient {pr.transient_steps} + average "
        f"{pr.average_steps} = {total} steps ({total * pr.timestep:.4g} sqrt(d/g))"
    )
    return "\n".join(lines) + "\n"
