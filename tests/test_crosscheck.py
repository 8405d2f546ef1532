"""The contact-law cross-check: LAMMPS (as configured) against lammps_heap.reference and
against analytic answers. One full cross-check per configuration (seconds each)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lammps_heap import cli, contact, crosscheck
from lammps_heap.config import load_config
from lammps_heap.deck import environment, render_deck
from lammps_heap.errors import RunError
from lammps_heap.reference import Law, Spheres, coulomb_truncate, rotate_spring

pytestmark = pytest.mark.lammps

DEFAULT = load_config(None)
SCENARIOS = {s.name: s for s in crosscheck.scenarios(DEFAULT)}


def _macros():
    """The cross-check template's macros, for the default material."""
    template = environment().get_template(crosscheck.TEMPLATE)
    return template.make_module({"material": DEFAULT.material})


def _run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def default_rows() -> list[dict]:
    code, out, err = _run_cli(["crosscheck", "--json"])
    rows = json.loads(out)
    failed = [r for r in rows if not r["pass"]]
    assert code == 0, (failed, err)
    return rows


def test_crosscheck_passes_on_the_default_configuration(default_rows):
    assert all(r["pass"] for r in default_rows)
    assert [list(r) for r in default_rows] == [list(crosscheck.COLUMNS)] * len(default_rows)
    assert {r["scenario"] for r in default_rows} == set(SCENARIOS)
    # Both mass models, every pair class of the config, every family of scenario.
    names = " ".join(SCENARIOS)
    for word in ("equal_mass", "constant_density", "sidewall", "frozen bed grain",
                 "oblique", "incline, rolling", "incline, sliding", "packing"):  # fmt: skip
        assert word in names


def _rows(rows: list[dict], name: str) -> dict[str, dict]:
    return {r["quantity"]: r for r in rows if r["scenario"] == name}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario(default_rows, name):
    rows = _rows(default_rows, name)
    assert rows and all(r["pass"] for r in rows.values()), rows
    agreement = [r for q, r in rows.items() if q.startswith("LAMMPS = reference")]
    assert len(agreement) == 1
    for row in rows.values():  # every theory row: both sides agree, not only the worst
        if row["analytic"] is not None:
            assert row["lammps"] == pytest.approx(row["reference"], rel=1e-10, abs=1e-12)
    scenario = SCENARIOS[name]
    if isinstance(scenario, crosscheck.HeadOn):
        n = crosscheck.PHASES
        lo, mean, hi = (rows[f"e, {k} of {n} phases"]["lammps"] for k in ("min", "mean", "max"))
        assert lo < mean < hi  # the contact phase matters for single events...
        e = DEFAULT.material.restitution
        assert abs(mean - e) < min(e - lo, hi - e)  # ...and averages out
        t_c = rows[f"t_c, mean of {n} phases"]
        assert t_c["analytic"] == pytest.approx(scenario.pair.contact_time)
    elif isinstance(scenario, crosscheck.Oblique):
        sliding = [q for q, r in rows.items() if r["analytic"] is not None and "at 0 deg" not in q]
        assert any(q.startswith("v_t'/v_t") for q in sliding)
        assert any(q.startswith("omega R/v_n") for q in sliding)
    elif isinstance(scenario, crosscheck.Incline):
        accel = next(r for q, r in rows.items() if q.startswith("a / g"))
        theta = math.radians(scenario.theta(DEFAULT))
        rolling = 5 / 7 * math.sin(theta)
        if scenario.regime == "rolling":
            assert accel["analytic"] == pytest.approx(rolling)
        else:
            assert accel["lammps"] > rolling  # sliding beats rolling: friction gives way
    else:
        for kind in ("grain-grain", "grain-bed", "grain-sidewall", "grain-floor"):
            assert rows[f"(grain, step) pairs in {kind} contact"]["lammps"] > 0


def test_crosscheck_passes_with_mu_w_1_and_mu_g_0_5():
    code, out, err = _run_cli(
        ["crosscheck", "--set", "material.mu_w=1", "--set", "material.mu_g=0.5"]
    )
    assert code == 0, out + err
    header, *lines = out.splitlines()
    assert header.split() == list(crosscheck.COLUMNS)
    assert lines and all(line.endswith("yes") for line in lines)
    # The friction coefficients reached both sides: gross-sliding spin on the wall.
    kappa = crosscheck.friction_impulse_factor(0.88)
    spin = [line for line in lines if "grain on sidewall" in line and "omega R/v_n at 85" in line]
    assert spin and all(f"{2.5 * 1.0 * kappa:.7g}" in line for line in spin)


def test_a_deck_with_tangential_damping_fails_the_crosscheck():
    selected = [crosscheck.Oblique("sidewall", "equal_mass"), crosscheck.Packing("equal_mass")]
    rows = crosscheck.run_crosscheck(DEFAULT, selected, tangential_damping=1.0)
    failed = {(r.scenario, r.quantity.split(" (")[0]) for r in rows if not r.passed}
    assert ("oblique, grain on sidewall, equal_mass", "LAMMPS = reference") in failed
    assert any(s == "packing, equal_mass" and q.startswith("max |x_L") for s, q in failed)
    # The override is the only difference between the two decks.
    scene = selected[0].scene(DEFAULT)
    macros = _macros()
    right, wrong = str(macros.scene(scene)), str(macros.scene(scene, xt=1.0))
    diff = [(a, b) for a, b in zip(right.splitlines(), wrong.splitlines(), strict=True) if a != b]
    assert diff and all(re.sub(r" 0\.0 ", " 1 ", a, count=1) == b for a, b in diff)


def test_a_bed_grain_without_fix_freeze_fails_the_crosscheck():
    bed = [s for s in SCENARIOS.values() if isinstance(s, crosscheck.HeadOn)]
    bed = [s for s in bed if s.pair.partner == "bed" and s.mass_model == "equal_mass"]
    rows = crosscheck.run_crosscheck(DEFAULT, bed, freeze_bed=False)
    means = [r for r in rows if r.quantity.startswith("e, mean")]
    assert means and not any(r.passed for r in means)
    # LAMMPS then uses the bed grain's own mass in m_eff: e = 0.914 (notes), not 0.880.
    assert all(r.lammps == pytest.approx(0.914, abs=0.002) for r in means)


def test_scene_deck_takes_the_contact_law_from_the_heap_partial():
    heap = render_deck(DEFAULT)
    macros = _macros()
    scene = crosscheck.Packing("equal_mass").scene(DEFAULT)
    deck = str(macros.scene(scene))
    pair = [line for line in heap.splitlines() if line.startswith("pair_coeff")]
    assert len(pair) == 1 and pair[0] in deck.splitlines()
    law = re.search(r"hooke .* linear_history \S+ 0\.0 ", pair[0]).group(0)
    walls = [line for line in deck.splitlines() if "wall/gran" in line]
    assert len(walls) == 2 and all(f"granular {law}{DEFAULT.material.mu_w:g} " in w for w in walls)
    assert "fix             bed_frozen bed freeze" in deck


def test_bad_input_exits_2():
    code, out, err = _run_cli(["crosscheck", "--set", "material.mu_w=-1"])
    assert code == 2 and out == ""
    assert "material.mu_w" in err


def test_a_lammps_error_is_a_run_error_and_the_next_scene_runs():
    lost = crosscheck.Grain((0.0, 0.0, 0.0), 1.0, 1.0, velocity=(1e5, 0.0, 0.0))
    with pytest.raises(RunError, match="Lost atoms"):
        crosscheck.run_lammps(DEFAULT, crosscheck.Scene((lost,), 3, 7e-5))
    still = crosscheck.Grain((0.0, 0.0, 0.0), 1.0, 1.0, velocity=(1.0, 0.0, 0.0))
    traj = crosscheck.run_lammps(DEFAULT, crosscheck.Scene((still,), 3, 7e-5))
    assert traj.x[-1, 0, 0] == pytest.approx(3 * 7e-5)


# --------------------------------------------------------------- the reference alone
def test_rotate_spring_keeps_length_and_leaves_the_normal():
    rng = np.random.default_rng(1)
    spring = rng.normal(size=(50, 3))
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    rotated = rotate_spring(spring, n)
    assert np.allclose(np.sum(rotated * n, axis=1), 0.0, atol=1e-14)
    assert np.allclose(np.linalg.norm(rotated, axis=1), np.linalg.norm(spring, axis=1))


def test_coulomb_truncate_caps_the_force_at_mu_abs_fn():
    spring = np.array([[1e-4, 0.0, 0.0], [1e-6, 0.0, 0.0], [0.0, 2e-4, 0.0]])
    f_n = np.array([100.0, 100.0, -50.0])  # the last one attractive: |F_n| counts
    force, new = coulomb_truncate(spring, 1.6e6, f_n, 0.3)
    assert np.linalg.norm(force, axis=1) == pytest.approx([30.0, 1.6, 15.0])
    assert np.allclose(force, -1.6e6 * new)
    assert np.allclose(new[1], spring[1])


def _damped_spring(t: float, y: np.ndarray, zeta: float) -> list[float]:
    """delta'' = -delta - 2 zeta delta' (omega = 1), and the running integral of |F_n|."""
    delta, rate, _ = y
    accel = -delta - 2 * zeta * rate
    return [rate, accel, abs(accel)]


def _contact_ends(t: float, y: np.ndarray, zeta: float) -> float:
    return y[0]


_contact_ends.terminal, _contact_ends.direction = True, -1


def test_friction_impulse_factor_is_the_integral_of_abs_fn():
    """kappa against a direct integration of the damped spring (no time step)."""
    for e in (0.5, 0.88, 0.99):
        zeta = contact.damping_ratio(e)
        sol = solve_ivp(_damped_spring, (0, 10), [0.0, 1.0, 0.0], events=_contact_ends,
                        args=(zeta,), rtol=1e-11, atol=1e-13)  # fmt: skip
        assert -sol.y[1, -1] == pytest.approx(e, rel=1e-7)
        assert sol.y[2, -1] == pytest.approx(crosscheck.friction_impulse_factor(e), rel=1e-7)


def test_reference_restitution_converges_at_a_fine_step():
    """The reference alone, dt = 1e-6 (about 1000 steps per contact): e and t_c exact."""
    k_n, e = 5.6e6, 0.88
    spheres = Spheres(
        x=[[-1.0 - 2e-6, 0, 0], [0, 0, 0]], v=[[1.0, 0, 0], [0, 0, 0]], omega=np.zeros((2, 3)),
        diameter=[1.0, 1.0], mass=[1.0, 1.0], frozen=[False, False],
        law=Law(k_n, 2 * k_n / 7, e, 0.3), dt=1e-6,
    )  # fmt: skip
    overlaps = []
    for _ in range(1100):
        spheres.step()
        overlaps.append(spheres.overlaps()[0])
    start, end = crosscheck.contact_interval(np.array([-1.0, *overlaps]), 1e-6)
    assert -(spheres.v[0, 0] - spheres.v[1, 0]) == pytest.approx(e, rel=1e-3)
    assert end - start == pytest.approx(contact.contact_time(0.5, k_n, e), rel=1e-3)
