"""Derived contact quantities against the formulas of shared/notes/physics.md."""

from __future__ import annotations

import math

import pytest

from lammps_heap.config import contact, load_config


def test_damping_ratio_for_e_088():
    assert contact.damping_ratio(0.88) == pytest.approx(0.040657, abs=5e-7)


@pytest.mark.parametrize("e", [0.1, 0.5, 0.88, 0.99])
def test_restitution_round_trip(e):
    assert contact.restitution_from_damping_ratio(contact.damping_ratio(e)) == pytest.approx(e)


def test_elastic_limit_has_no_damping():
    assert contact.damping_ratio(1.0) == 0.0
    assert contact.contact_time(1.0, 1.0, 1.0) == pytest.approx(math.pi)


def test_contact_time_formula():
    m_eff, k_n, e = 0.256, 5.6e6, 0.88
    eta = contact.normal_damping(m_eff, k_n, e)
    assert eta == pytest.approx(2 * contact.damping_ratio(e) * math.sqrt(m_eff * k_n))
    expected = math.pi / math.sqrt(k_n / m_eff - (eta / (2 * m_eff)) ** 2)
    assert contact.contact_time(m_eff, k_n, e) == pytest.approx(expected)


def _by_name(config):
    return {c.name: c for c in config.pair_classes}


def test_steps_per_contact_match_the_notes():
    # physics.md: 9.6 dt for a 0.8d pair at constant density, 19 dt for a 1d grain on a wall.
    dens = _by_name(load_config(None, ["material.mass_model=constant_density"]))
    assert dens["grain 0.8d / grain 0.8d"].steps_per_contact == pytest.approx(9.6, abs=0.05)
    assert dens["grain 0.8d / grain 0.8d"].m_eff == pytest.approx(0.8**3 / 2)
    assert dens["grain 1d / grain 1d"].steps_per_contact == pytest.approx(9.6 / 0.8**1.5, rel=1e-2)
    equal = _by_name(load_config(None))
    assert equal["grain 0.8d / grain 0.8d"].steps_per_contact == pytest.approx(13.4, abs=0.05)
    assert equal["grain 1.2d / sidewall"].steps_per_contact == pytest.approx(19.0, abs=0.05)
    assert dens["grain 1d / grain 1d"].m_eff == pytest.approx(0.5)


def test_wall_and_bed_use_the_mobile_mass():
    dens = _by_name(load_config(None, ["material.mass_model=constant_density"]))
    assert dens["grain 0.8d / sidewall"].m_eff == pytest.approx(0.512)
    assert dens["grain 1.2d / frozen bed grain"].m_eff == pytest.approx(1.728)


def test_shortest_contact_is_the_lightest_pair():
    c = load_config(None, ["material.mass_model=constant_density"])
    assert c.shortest_contact.name == "grain 0.8d / grain 0.8d"


def test_tangential_and_normal_periods_equal_for_kt_2_7():
    # Schafer, Dippel & Wolf 1996: for a solid sphere on a contact, the tangential
    # oscillation has effective mass (2/7) m (rolling), so k_t = 2 k_n / 7 gives
    # omega_t^2 = k_t / (2m/7) = k_n / m = omega_n^2.
    c = load_config(None)
    omega_n2 = c.material.k_n / 1.0
    omega_t2 = c.material.k_t / (2.0 / 7.0)
    assert omega_t2 == pytest.approx(omega_n2)


def test_grain_mass_models():
    assert contact.grain_mass(1.2, "equal_mass") == 1.0
    assert contact.grain_mass(1.2, "constant_density") == pytest.approx(1.728)
    assert contact.grain_density("equal_mass") == pytest.approx(6 / math.pi)
    with pytest.raises(ValueError, match="unknown mass model"):
        contact.grain_mass(1.0, "heavy")
