"""Configuration: defaults are the paper's, every validation rule gives exit 2 and says why."""

from __future__ import annotations

import math

import pytest

from lammps_heap import cli
from lammps_heap.config import (
    FOLLOWS,
    GAP_OVER_D_MAX,
    LATTICE_OVER_D_MAX,
    SETTLED_DISC_FRACTION,
    Geometry,
    Grains,
    Material,
    Protocol,
    SimulationConfig,
    config_from_dict,
    load_config,
    parse_override,
    to_toml,
)
from lammps_heap.errors import ConfigError


def test_defaults_are_the_papers_values():
    c = load_config(None)
    assert c.material.k_n == 5.6e6
    assert c.material.k_t == pytest.approx(2 * 5.6e6 / 7)
    assert c.material.restitution == 0.88
    assert (c.material.mu_g, c.material.mu_w) == (0.3, 0.6)
    assert (c.grains.d_min, c.grains.d_max) == (0.8, 1.2)
    assert c.geometry.length == 25.0
    assert c.geometry.gap == pytest.approx(1.1 * 1.2)
    assert c.protocol.timestep == 7e-5


def test_gap_default_follows_d_max():
    c = load_config(None, ["grains.d_max=1.1", "grains.d_min=0.9"])
    assert c.geometry.gap == pytest.approx(GAP_OVER_D_MAX * 1.1)


# The same configuration three ways: TOML text, --set overrides, dataclasses in Python.
SMALL_GRAINS_TOML = """
[material]
mu_g = 0.5
[grains]
count = 300
d_min = 0.7
d_max = 1.0
[geometry]
length = 12.0
[protocol]
theta = 30.0
"""
SMALL_GRAINS_SET = [
    "material.mu_g=0.5", "grains.count=300", "grains.d_min=0.7", "grains.d_max=1.0",
    "geometry.length=12.0", "protocol.theta=30",
]  # fmt: skip


def test_a_configuration_built_in_python_equals_the_same_one_from_toml(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL_GRAINS_TOML)
    built = SimulationConfig(
        material=Material(mu_g=0.5),
        grains=Grains(count=300, d_min=0.7, d_max=1.0),
        geometry=Geometry(length=12.0),
        protocol=Protocol(theta=30.0),
    )
    assert built == load_config(path) == load_config(None, SMALL_GRAINS_SET)
    assert built.to_dict() == load_config(path).to_dict()
    # the derived defaults, by the rules of docs/configuration.md
    assert built.material.mu_floor == 0.5
    assert built.geometry.gap == GAP_OVER_D_MAX * 1.0
    assert built.protocol.lattice_spacing == LATTICE_OVER_D_MAX * 1.0
    assert SimulationConfig() == load_config(None)


def test_a_given_value_wins_over_its_derived_default_in_python_and_toml(tmp_path):
    path = tmp_path / "given.toml"
    path.write_text(
        SMALL_GRAINS_TOML.replace("mu_g = 0.5", "mu_g = 0.5\nmu_floor = 0.2")
        .replace("length = 12.0", "length = 12.0\ngap = 2.0")
        .replace("theta = 30.0", "theta = 30.0\nlattice_spacing = 1.5")
    )
    built = SimulationConfig(
        material=Material(mu_g=0.5, mu_floor=0.2),
        grains=Grains(count=300, d_min=0.7, d_max=1.0),
        geometry=Geometry(length=12.0, gap=2.0),
        protocol=Protocol(theta=30.0, lattice_spacing=1.5),
    )
    assert built == load_config(path)
    assert (built.material.mu_floor, built.geometry.gap, built.protocol.lattice_spacing) == (
        0.2, 2.0, 1.5,
    )  # fmt: skip
    # FOLLOWS asks for the derived value again, e.g. after dataclasses.replace
    assert Material(mu_g=0.7, mu_floor=FOLLOWS).mu_floor == 0.7


def test_paper_defaults_pass_with_a_warning_naming_the_pair_and_count():
    for model, steps in (("equal_mass", "13.4"), ("constant_density", "9.6")):
        c = load_config(None, [f"material.mass_model={model}"])
        (warning,) = c.warnings
        assert "grain 0.8d / grain 0.8d" in warning
        assert f"in {steps} steps" in warning


def test_fine_time_step_gives_no_warning():
    assert load_config(None, ["protocol.timestep=1e-5"]).warnings == []


def test_resolved_toml_round_trips(tmp_path):
    c = load_config(None, ["protocol.theta=41.5", "material.mass_model=constant_density"])
    path = tmp_path / "resolved.toml"
    path.write_text(to_toml(c, header={"lammps_heap": "test"}))
    assert load_config(path) == c


def test_pile_height_gives_a_grain_count():
    c = load_config(None, ["grains.pile_height=40"])
    expected = round(40 * 25 * SETTLED_DISC_FRACTION / (math.pi / 4 * (0.64 + 0.96 + 1.44) / 3))
    assert c.grains.count == expected


def test_overrides_parse_numbers_words_and_reject_malformed():
    assert parse_override("protocol.theta=40") == ("protocol", "theta", 40)
    assert parse_override("material.mass_model=constant_density")[2] == "constant_density"
    assert parse_override('material.mass_model="equal_mass"')[2] == "equal_mass"
    with pytest.raises(ConfigError, match=r"section\.key=value"):
        parse_override("theta=40")


def test_integral_float_accepted_for_step_counts():
    c = load_config(None, ["protocol.average_steps=1.5e6"])
    assert c.protocol.average_steps == 1_500_000
    with pytest.raises(ConfigError, match="must be an integer"):
        load_config(None, ["protocol.average_steps=1.5e-4"])


def test_config_is_frozen():
    c = load_config(None)
    with pytest.raises(AttributeError):
        c.material.mu_w = 1.0  # type: ignore[misc]


BAD_INPUTS = [
    (["materal.mu_w=0.6"], "materal", "unknown section (did you mean [material]?)"),
    (["material.mu_ww=0.6"], "material.mu_ww", "unknown setting (did you mean material.mu_w?)"),
    (["material.mu_g=-0.1"], "material.mu_g", "friction must be >= 0"),
    (["material.mu_w=-1"], "material.mu_w", "friction must be >= 0"),
    (["material.restitution=0"], "material.restitution", "must lie in (0, 1]"),
    (["material.restitution=1.2"], "material.restitution", "must lie in (0, 1]"),
    (["grains.d_min=0"], "grains.d_min", "0 < d_min <= d_max"),
    (["grains.d_min=1.3"], "grains.d_max", "0 < d_min <= d_max"),
    (["geometry.gap=1.1"], "geometry.gap", "must exceed the largest diameter d_max = 1.2"),
    (["geometry.gap=1.2"], "geometry.gap", "must exceed the largest diameter"),
    (["protocol.timestep=2e-4"], "protocol.timestep", "at least 8 are needed"),
    (["grains.count=40"], "grains.count", "too few grains to cover the bed"),
    (["protocol.theta=0"], "protocol.theta", "must lie in (0, 90)"),
    (["protocol.theta=90"], "protocol.theta", "must lie in (0, 90)"),
    (["protocol.theta=-5"], "protocol.theta", "must lie in (0, 90)"),
    (["protocol.initial_speed=0"], "protocol.initial_speed", "never touch a sidewall"),
    (
        ["material.mass_model=heavy"],
        "material.mass_model",
        "must be one of equal_mass, constant_density",
    ),
    (["material.mu_w=high"], "material.mu_w", "must be a number"),
    (
        ["protocol.average_steps=12345"],
        "protocol.average_steps",
        "multiple of protocol.block_steps",
    ),
    (["protocol.sample_every=300"], "protocol.block_steps", "multiple of protocol.sample_every"),
    (["protocol.block_steps=55000"], "protocol.block_steps", "multiple of protocol.thermo_every"),
    (["protocol.restart_every=60000"], "protocol.restart_every", "multiple of protocol.block_"),
    (["steady.mode=sometimes"], "steady.mode", "must be one of detect, fixed"),
    (["steady.max_transient_steps=100000"], "steady.max_transient_steps", "must be >="),
    (
        ["steady.creep_watch_steps=12345"],
        "steady.creep_watch_steps",
        "multiple of protocol.block_steps",
    ),
    (["steady.creep_watch_steps=-50000"], "steady.creep_watch_steps", "must be >= 0 (0: off)"),
    (
        ["steady.mode=fixed", "steady.creep_watch_steps=500000"],
        "steady.creep_watch_steps",
        "with steady.mode = detect",
    ),
    (["steady.creep_max_z=0"], "steady.creep_max_z", "must be > 0"),
    (["protocol.lattice_spacing=1.1"], "protocol.lattice_spacing", "must not overlap"),
    (["grains.count=100", "grains.pile_height=10"], "grains.pile_height", "not both"),
]


@pytest.mark.parametrize(("overrides", "key", "rule"), BAD_INPUTS)
def test_each_bad_input_exits_2_naming_key_value_and_rule(overrides, key, rule, capsys):
    args = ["deck"]
    for o in overrides:
        args += ["--set", o]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"lammps-heap: error: {key} = ")
    assert rule in line
    assert "Traceback" not in err


def test_constant_density_time_step_error_names_the_count():
    with pytest.raises(ConfigError, match=r"grain 0.8d / grain 0.8d.* in 6\.7 steps"):
        load_config(None, ["material.mass_model=constant_density", "protocol.timestep=1e-4"])


def test_bad_file_and_bad_toml_exit_2(tmp_path, capsys):
    assert cli.main(["deck", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[material\nmu_w = 1\n")
    assert cli.main(["deck", str(bad)]) == 2
    assert "is not valid TOML" in capsys.readouterr().err


def test_unknown_key_in_a_file_is_rejected(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[protocol]\ntheat = 30\n")
    with pytest.raises(ConfigError, match=r"protocol.theat.*did you mean protocol.theta"):
        load_config(path)


def test_dataclasses_validate_when_built_directly():
    from lammps_heap.config import Geometry, Grains, Material

    with pytest.raises(ConfigError, match=r"geometry\.gap"):
        config_from_dict({"geometry": {"gap": 1.0}})
    # Built in Python, without the TOML loader, the same rules hold.
    with pytest.raises(ConfigError, match=r"geometry\.gap"):
        SimulationConfig(grains=Grains(d_max=1.5), geometry=Geometry(gap=1.4))
    with pytest.raises(ConfigError, match=r"material\.mu_w"):
        Material(mu_w=-0.1)
    # The defaults built directly are the loader's defaults.
    assert SimulationConfig() == load_config(None)


def test_every_setting_has_its_meaning_in_its_dataclass_docstring():
    # the documentation's configuration tables are made from these (docs/_ext/heapdocs.py)
    from dataclasses import fields

    from lammps_heap.config.settings import ALTERNATIVE_KEYS, SECTIONS, setting_docs

    for section, cls in SECTIONS.items():
        docs = setting_docs(section)
        names = [f.name for f in fields(cls)] + [k for s, k in ALTERNATIVE_KEYS if s == section]
        assert sorted(docs) == sorted(names), section
        assert all(len(text) > 10 for text in docs.values()), section
