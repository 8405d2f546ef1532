"""Rendering: the guard on values, --set reaching the deck, stages, golden deck."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
from pathlib import Path

import pytest

from lammps_heap import cli, rundir
from lammps_heap.config import load_config
from lammps_heap.deck import (
    STAGES,
    environment,
    format_value,
    layout,
    render_deck,
    split_stages,
)
from lammps_heap.errors import ConfigError, DeckError

GOLDEN = Path(__file__).parent / "data" / "golden_default_deck.lmp"


@pytest.mark.parametrize(
    "evil", ["equal_mass\nshell rm -rf /", "x $(1)", "a & b", "y # c", "${x}", "shell"]
)
def test_guard_refuses_strings_not_in_the_word_list(evil):
    with pytest.raises(DeckError, match="refusing to render"):
        format_value(evil)


def test_guard_refuses_non_finite_and_booleans():
    for bad in (float("nan"), float("inf"), True):
        with pytest.raises(DeckError):
            format_value(bad)
    assert format_value(7e-5) == "7e-05"
    assert format_value(3) == "3"
    assert format_value("equal_mass") == "equal_mass"


def test_a_string_smuggled_past_validation_never_reaches_the_deck():
    # Forge an invalid mass model behind validation's back: rendering must still refuse.
    c = load_config(None)
    forged_material = dataclasses.replace(c.material)
    object.__setattr__(forged_material, "mass_model", "equal_mass\nshell touch /tmp/pwned")
    forged = dataclasses.replace(c)
    object.__setattr__(forged, "material", forged_material)
    with pytest.raises((DeckError, ValueError)):
        render_deck(forged)
    # And the template environment itself refuses any such string in any template.
    template = environment().from_string("set group all {{ word }} 1.0\n")
    with pytest.raises(DeckError, match="refusing to render"):
        template.render(word="mass 1.0\nshell touch /tmp/pwned")
    assert template.render(word="equal_mass") == "set group all equal_mass 1.0\n"


def test_set_with_shell_payload_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "deck.lmp"
    code = cli.main(
        ["deck", "--set", "material.mass_model=equal_mass\nshell rm -rf ~", "-o", str(out)]
    )
    assert code == 2
    assert not out.exists()
    assert "material.mass_model" in capsys.readouterr().err


def test_overrides_reach_the_deck(tmp_path):
    out = tmp_path / "deck.lmp"
    assert (
        cli.main(
            [
                "deck",
                "--set",
                "material.mu_w=1.0",
                "--set",
                "protocol.theta=45",
                "--set",
                "material.mu_g=0.5",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    text = out.read_text()
    assert re.search(r"fix +sidewalls mobile wall/gran granular hooke .* 0\.0 1 damping", text)
    assert re.search(r"pair_style +hybrid gran/hooke/history .* 0\.0 0\.5 0 gran/hooke", text)
    # The floor's friction follows mu_g.
    assert re.search(r"fix +floor mobile wall/gran granular hooke .* 0\.0 0\.5 damping", text)
    assert "vector 0.707106781187 -0.707106781187 0.0" in text


def test_both_mass_models_render_their_own_mass_command():
    equal = render_deck(load_config(None))
    dens = render_deck(load_config(None, ["material.mass_model=constant_density"]))
    assert "set             group all mass 1.0" in equal and "density" not in _commands(
        equal, "set"
    )
    assert "set             group all density 1.90985931" in dens


def _commands(deck: str, name: str) -> str:
    return "\n".join(line for line in deck.splitlines() if line.startswith(name + " "))


def test_stages_in_order_and_every_run_inside_a_stage():
    stages = split_stages(render_deck(load_config(None)))
    assert tuple(stages) == STAGES
    runs = {name: re.findall(r"^run +(\d+)", body, re.M) for name, body in stages.items()}
    assert runs["settle"] == ["400000"]
    assert runs["flow"] == ["1500000"]
    assert runs["measure"] == ["1500000"]
    assert all(not r for n, r in runs.items() if n not in ("settle", "flow", "measure"))


def test_contact_partial_is_the_only_source_of_the_contact_model():
    model = "hooke 5600000 0.88 tangential linear_history 1600000 0.0"
    granular = render_deck(load_config(None, ["material.kernel=granular"]))
    # pair_coeff, the two sidewalls (one fix) and the floor all carry the same law.
    assert granular.count(model) == 3
    assert "pair_style      granular" in granular
    hooke = render_deck(load_config(None))
    # Default kernel for equal_mass: gran/hooke/history for pairs, the same walls.
    assert hooke.count(model) == 2
    assert "pair_style      granular" not in hooke
    templates = Path(__file__).parents[1] / "templates"
    sources = [p for p in templates.rglob("*.j2") if "linear_history" in p.read_text()]
    assert [p.name for p in sources] == ["contact.lmp.j2"]


def test_layout_fills_the_count_exactly():
    for count in (80, 95, 1000):
        c = load_config(None, [f"grains.count={count}"])
        lay = layout(c)
        assert lay.columns * lay.full_rows + lay.partial_row == count
        assert lay.spacing >= c.protocol.lattice_spacing
        assert lay.columns * lay.spacing == pytest.approx(c.geometry.length)


def test_default_deck_matches_golden_file():
    deck = render_deck(load_config(None))
    if os.environ.get("LAMMPS_HEAP_UPDATE_GOLDEN"):
        GOLDEN.write_text(deck)
    assert deck == GOLDEN.read_text(), (
        "the default deck changed; if on purpose, rerun with LAMMPS_HEAP_UPDATE_GOLDEN=1"
    )


def _files_written(deck: str) -> set[str]:
    """The files a deck's commands write: fix ave/* ... file NAME, dump ID GROUP STYLE N
    NAME, restart N A B, write_restart NAME, write_dump GROUP STYLE NAME."""
    names = set()
    for line in deck.splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        if words[0] == "fix" and "file" in words:
            names.add(words[words.index("file") + 1])
        elif words[0] == "dump":
            names.add(words[5])
        elif words[0] == "restart":
            names.update(words[2:])
        elif words[0] == "write_restart":
            names.add(words[1])
        elif words[0] == "write_dump":
            names.add(words[3])
    return names


def test_the_templates_write_the_files_rundir_names():
    # rundir/files.py names LAMMPS's files; the templates (the only LAMMPS text) name them
    # too: the same set, every output switched on.
    config = load_config(None, {"output.contacts": True, "protocol.restart_every": 500_000})
    assert _files_written(render_deck(config)) == {
        rundir.SERIES, rundir.PROFILES, rundir.SNAPSHOTS, rundir.CONTACTS,
        rundir.FINAL_RESTART, rundir.FINAL_DUMP, *rundir.HAND_RESTARTS,
    }  # fmt: skip
    text = (Path(__file__).parents[1] / "templates" / "engine.lmp.j2").read_text()
    assert f"log             {rundir.LAMMPS_LOG}" in text
    assert f"write_restart   {rundir.checkpoint_name('{{ step }}')}.tmp" in text
    assert f"read_restart    {rundir.checkpoint_name('{{ step }}')}" in text


def test_explain_prints_contact_table(capsys):
    assert cli.main(["deck", "--explain"]) == 0
    out = capsys.readouterr().out
    assert "zeta = 0.040657" in out
    assert re.search(r"grain 0.8d / grain 0.8d +0.5 +136.06 +9.3951e-04 +13.4", out)


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    # each subcommand the parser has, as an entry of its own (4 spaces in), with its help
    commands = next(
        a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)
    )
    listed = re.findall(r"^    (\w+)(?: +(.*))?$", out, re.M)
    assert [name for name, _ in listed] == list(commands.choices)
    assert set(commands.choices) == {"deck", "run", "analyze", "sweep", "crosscheck", "plot"}
    flat = " ".join(out.split())  # the help text as argparse wraps it, rejoined
    for action in commands._choices_actions:
        assert f"{action.dest} {action.help}" in flat, action.dest


def test_hooke_kernel_sets_one_damping_per_contact_class():
    deck = render_deck(load_config(None))
    # gamma_n = 2 zeta sqrt(k_n/m_eff): m_eff = m/2 grain-grain, m for grain-bed (the
    # mobile grain's mass against a frozen grain); zeta = 0.0406570 for e = 0.88.
    zeta = -math.log(0.88) / math.sqrt(math.pi**2 + math.log(0.88) ** 2)
    gg, gb = 2 * zeta * math.sqrt(2 * 5.6e6), 2 * zeta * math.sqrt(5.6e6)
    line = _commands(deck, "pair_style")
    words = line.split()
    assert words[1:3] == ["hybrid", "gran/hooke/history"]
    assert float(words[5]) == pytest.approx(gg, rel=1e-8)
    assert float(words[12]) == pytest.approx(gb, rel=1e-8)
    assert words[6:9] == ["0.0", "0.3", "0"] and words[13:16] == ["0.0", "0.3", "0"]
    coeffs = _commands(deck, "pair_coeff").splitlines()
    assert [c.split()[1:] for c in coeffs] == [
        ["1", "1", "gran/hooke/history", "1"],
        ["1", "2", "gran/hooke/history", "2"],
        ["2", "2", "none"],
    ]
    assert "set             group bed type 2" in deck


def test_kernel_follows_the_mass_model_and_refuses_an_inexact_choice():
    assert load_config(None).material.resolved_kernel == "hooke_history"
    dens = load_config(None, ["material.mass_model=constant_density"])
    assert dens.material.resolved_kernel == "granular"
    assert "pair_style      granular" in render_deck(dens)
    with pytest.raises(ConfigError, match=r"material.kernel = 'hooke_history'.*equal_mass"):
        load_config(None, ["material.mass_model=constant_density", "material.kernel=hooke_history"])
    with pytest.raises(ConfigError, match=r"material.kernel = 'fast'.*must be one of"):
        load_config(None, ["material.kernel=fast"])


def test_the_floor_stays_under_the_bed_with_its_own_friction():
    deck = render_deck(load_config(None, ["material.mu_floor=0.7"]))
    assert "unfix           floor" not in deck
    (floor,) = [line for line in deck.splitlines() if line.startswith("fix             floor")]
    assert " 0.7 damping coeff_restitution yplane 0 NULL" in floor
    # Its default follows mu_g.
    assert load_config(None, ["material.mu_g=0.5"]).material.mu_floor == 0.5
