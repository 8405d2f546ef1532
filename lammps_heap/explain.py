"""Human-readable account of a configuration: resolved settings and the contact law."""

from __future__ import annotations

from lammps_heap import contact
from lammps_heap.config import SimulationConfig, to_toml
from lammps_heap.deck import layout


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
        f"{config.grains.count} grains on a {lay.columns}-column square array of spacing "
        f"{lay.spacing:.4g} d, {lay.lattice_top:.4g} d tall; expected settled pile "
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
