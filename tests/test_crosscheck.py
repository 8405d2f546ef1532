"""The contact-law cross-check: LAMMPS (as configured) against lammps_heap.reference and
against analytic answers. One full cross-check per configuration (seconds each): the
default (kernel auto: hooke_history for equal_mass scenes, granular for constant_density),
kernel granular everywhere, and other friction coefficients."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lammps_heap import cli, crosscheck
from lammps_heap.config import contact, load_config
from lammps_heap.crosscheck import reference
from lammps_heap.crosscheck.reference import (
    CONVENTIONS,
    GRANULAR,
    HOOKE_HISTORY,
    Conventions,
    Law,
    Spheres,
    coulomb_truncate,
    project_spring,
    rotate_spring,
)
from lammps_heap.deck import environment, render_deck
from lammps_heap.errors import RunError

DEFAULT = load_config(None)
SCENARIOS = {s.name: s for s in crosscheck.scenarios(DEFAULT)}
# The configured kernels every full cross-check runs with: auto (the default: hooke_history
# for equal_mass, granular for constant_density) and granular for both mass models.
KERNEL_SETTINGS = ("auto", "granular")


def _config(kernel: str = "auto", mass_model: str = "equal_mass"):
    """The default configuration with this kernel and mass model."""
    return load_config(None, [f"material.kernel={kernel}", f"material.mass_model={mass_model}"])


def _macros(config=DEFAULT):
    """The cross-check template's macros, for this configuration's material."""
    template = environment().get_template(crosscheck.TEMPLATE)
    return template.make_module({"material": config.material})


def _run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module", params=KERNEL_SETTINGS, ids=lambda k: f"kernel={k}")
def kernel_rows(request) -> tuple[str, list[dict]]:
    """(configured kernel, rows) of one full cross-check through the command line."""
    code, out, err = _run_cli(["crosscheck", "--json", "--set", f"material.kernel={request.param}"])
    rows = json.loads(out)
    failed = [r for r in rows if not r["pass"]]
    assert code == 0, (failed, err)
    return request.param, rows


def _kernel_of(setting: str, scenario) -> str:
    """The kernel a scenario runs with when ``setting`` is configured."""
    if isinstance(scenario, crosscheck.KernelDifference):
        return "hooke_history - granular"
    if setting == "granular":
        return "granular"
    return {"equal_mass": "hooke_history", "constant_density": "granular"}[scenario.mass_model]


@pytest.mark.slow
@pytest.mark.lammps
def test_crosscheck_passes_with_either_kernel(kernel_rows):
    setting, rows = kernel_rows
    assert all(r["pass"] for r in rows)
    assert [list(r) for r in rows] == [list(crosscheck.COLUMNS)] * len(rows)
    assert {r["scenario"] for r in rows} == set(SCENARIOS)
    assert len(rows) == 150  # 142 rows of the two kernels' scenarios, 8 of their difference
    # Both mass models, every pair class of the config, every family of scenario.
    names = " ".join(SCENARIOS)
    for word in ("equal_mass", "constant_density", "sidewall", "frozen bed grain", "oblique",
                 "incline, rolling", "incline, sliding", "packing", "kernels"):  # fmt: skip
        assert word in names
    # Every row names the kernel its scene ran with: that of a heap deck of its mass model.
    for row in rows:
        assert row["kernel"] == _kernel_of(setting, SCENARIOS[row["scenario"]]), row
    used = {r["kernel"] for r in rows if not r["scenario"].startswith("kernels")}
    assert used == ({"granular"} if setting == "granular" else {"granular", "hooke_history"})


def _rows(rows: list[dict], name: str) -> dict[str, dict]:
    return {r["quantity"]: r for r in rows if r["scenario"] == name}


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.lammps
@pytest.mark.slow
def test_scenario(kernel_rows, name):
    rows = _rows(kernel_rows[1], name)
    assert rows and all(r["pass"] for r in rows.values()), rows
    scenario = SCENARIOS[name]
    if isinstance(scenario, crosscheck.KernelDifference):
        _check_kernel_difference(rows)
        return
    agreement = [r for q, r in rows.items() if q.startswith("LAMMPS = reference")]
    assert len(agreement) == 1
    for row in rows.values():  # every theory row: both sides agree, not only the worst
        if row["analytic"] is not None:
            assert row["lammps"] == pytest.approx(row["reference"], rel=1e-10, abs=1e-12)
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


def _check_kernel_difference(rows: dict[str, dict]) -> None:
    """The kernels differ measurably (grain-pair torques and springs), the same on both sides."""
    spin = next(r for q, r in rows.items() if "omega R/v_n" in q)
    ratio = next(r for q, r in rows.items() if "v_t'/v_t" in q)
    # Measured on the defaults: D(omega R/v_n) = 9.7e-5 at 60 deg, D(v_t'/v_t) = 8.2e-5 at
    # 20 deg: the size of delta/(2R), far above roundoff, far below the analytic tolerances.
    for row in (spin, ratio):
        assert 1e-5 < abs(row["lammps"]) < crosscheck.TOL_SLIDING / 10, row
        assert row["lammps"] == pytest.approx(row["reference"], rel=1e-8)
    x = next(r for q, r in rows.items() if "max |x_h - x_g|" in q)
    # The packing: 3000 steps of chaotic growth turn it into 2e-4 d (defaults).
    assert 1e3 * crosscheck.TOL_PACK_X < x["lammps"] < 1e-2, x
    assert len(rows) == 8


@pytest.mark.slow
@pytest.mark.lammps
def test_crosscheck_passes_with_mu_w_1_and_mu_g_0_5():
    code, out, err = _run_cli(
        ["crosscheck", "--set", "material.mu_w=1", "--set", "material.mu_g=0.5"]
    )
    assert code == 0, out + err
    header, *lines = out.splitlines()
    assert header.split() == list(crosscheck.COLUMNS)
    assert lines and all(line.endswith("yes") for line in lines)
    assert "hooke_history for equal_mass, granular for constant_density" in err
    # The friction coefficients reached both sides: gross-sliding spin on the wall.
    kappa = crosscheck.friction_impulse_factor(0.88)
    spin = [line for line in lines if "grain on sidewall" in line and "omega R/v_n at 85" in line]
    assert spin and all(f"{2.5 * 1.0 * kappa:.7g}" in line for line in spin)


def _tangentially_damped(line: str) -> str:
    """A deck line with the tangential damping switched on (xt = 1), as the partial writes
    it: granular's multiplier 0.0 -> 1; gran/hooke/history's gamma_t 0.0 -> gamma_n and
    its dampflag 0 -> 1."""
    if line.startswith("pair_style      hybrid gran/hooke/history"):
        return re.sub(r" (\S+) 0\.0 (\S+) 0(?= |$)", r" \1 \1 \2 1", line)
    return re.sub(r" 0\.0 ", " 1 ", line, count=1)


@pytest.mark.parametrize("kernel", KERNEL_SETTINGS)
@pytest.mark.lammps
def test_a_deck_with_tangential_damping_fails_the_crosscheck(kernel):
    config = _config(kernel)
    selected = [crosscheck.Oblique("sidewall", "equal_mass"), crosscheck.Packing("equal_mass")]
    rows = crosscheck.run_crosscheck(config, selected, tangential_damping=1.0)
    assert {r.kernel for r in rows} == {"hooke_history" if kernel == "auto" else "granular"}
    failed = {(r.scenario, r.quantity.split(" (")[0]) for r in rows if not r.passed}
    assert ("oblique, grain on sidewall, equal_mass", "LAMMPS = reference") in failed
    assert any(s == "packing, equal_mass" and q.startswith("max |x_L") for s, q in failed)
    # The override is the only difference between the two decks: walls and pair style.
    scene = selected[1].scene(config)
    macros = _macros(config)
    right, wrong = str(macros.scene(scene)), str(macros.scene(scene, xt=1.0))
    diff = [(a, b) for a, b in zip(right.splitlines(), wrong.splitlines(), strict=True) if a != b]
    assert len(diff) == 3 and all(_tangentially_damped(a) == b for a, b in diff)


@pytest.mark.parametrize("kernel", KERNEL_SETTINGS)
@pytest.mark.lammps
def test_a_bed_grain_without_fix_freeze_fails_the_crosscheck(kernel):
    config = _config(kernel)
    bed = [s for s in SCENARIOS.values() if isinstance(s, crosscheck.HeadOn)]
    bed = [s for s in bed if s.pair.partner == "bed" and s.mass_model == "equal_mass"]
    rows = crosscheck.run_crosscheck(config, bed, freeze_bed=False)
    means = [r for r in rows if r.quantity.startswith("e, mean")]
    assert means and not any(r.passed for r in means)
    # LAMMPS then takes m_eff = m/2 (the bed grain's own mass) instead of m. granular:
    # eta_n = 2 zeta sqrt(k_n m/2), an effective damping ratio zeta/sqrt(2): e = 0.914
    # (notes). gran/hooke/history: eta_n = (m/2) gamma_n of the bed class, zeta/2: e = 0.938.
    zeta = contact.damping_ratio(config.material.restitution)
    factor = 0.5 if kernel == "auto" else math.sqrt(0.5)
    e = contact.restitution_from_damping_ratio(zeta * factor)
    assert e == pytest.approx(0.938 if kernel == "auto" else 0.914, abs=5e-4)
    assert all(r.lammps == pytest.approx(e, abs=0.002) for r in means)


@pytest.mark.parametrize("kernel", KERNEL_SETTINGS)
def test_scene_deck_takes_the_contact_law_from_the_heap_partial(kernel):
    config = _config(kernel)
    heap = render_deck(config)
    scene = crosscheck.Packing("equal_mass").scene(config)
    deck = str(_macros(config).scene(scene)).splitlines()
    pair = [line for line in heap.splitlines() if line.startswith(("pair_style", "pair_coeff"))]
    assert pair == [line for line in deck if line.startswith(("pair_style", "pair_coeff"))]
    if kernel == "auto":  # equal_mass: gran/hooke/history, one instance per contact class
        assert pair[0].startswith("pair_style      hybrid gran/hooke/history")
        assert len(pair) == 4
    else:
        assert pair[0] == "pair_style      granular" and len(pair) == 2
    # Walls take the granular form with either kernel, as the heap's sidewalls do.
    sidewalls = next(line for line in heap.splitlines() if line.split()[:2] == ["fix", "sidewalls"])
    law = re.search(r"granular hooke .* linear_history \S+ 0\.0 \S+ damping \S+", sidewalls)
    walls = [line for line in deck if "wall/gran" in line]
    assert len(walls) == 2 and all(law.group(0) in w for w in walls)
    assert "fix             bed_frozen bed freeze" in deck
    assert "set             group bed type 2" in deck


@pytest.mark.parametrize("kernel", ("auto", "granular", "hooke_history"))
@pytest.mark.parametrize("mass_model", contact.MASS_MODELS)
def test_each_scene_runs_the_kernel_of_its_mass_model(kernel, mass_model):
    """The configured kernel where it is valid for the scene's mass model, else auto:
    hooke_history falls back to granular for constant_density, as a heap deck must."""
    config = load_config(None, [f"material.kernel={kernel}"])  # equal_mass: any kernel valid
    material = crosscheck.scene_config(config, mass_model).material
    fallback = kernel == "hooke_history" and mass_model == "constant_density"
    assert material == replace(
        config.material, mass_model=mass_model, kernel="auto" if fallback else kernel
    )
    hooke = mass_model == "equal_mass" and kernel != "granular"
    assert material.resolved_kernel == ("hooke_history" if hooke else "granular")


# --------------------------------------------------------------- the conventions
WRONG = {  # the other choice of one convention, or of both
    "torque lever": lambda c: replace(c, torque_lever_grain=_other(c.torque_lever_grain)),
    "spring update": lambda c: replace(c, spring_update=_other(c.spring_update)),
    "both": lambda c: Conventions(_other(c.torque_lever_grain), _other(c.spring_update)),
}


def _other(choice: str) -> str:
    for options in (reference.TORQUE_LEVERS_GRAIN, reference.SPRING_UPDATES):
        if choice in options:
            return next(o for o in options if o != choice)
    raise AssertionError(choice)


@pytest.fixture(scope="module")
def equal_mass_lammps() -> dict[str, list]:
    """{kernel: [(scenario, config, scene, LAMMPS trajectory)]}: the grain-pair scenes
    (oblique grain on grain, packing), equal_mass, run once per kernel."""
    out = {}
    for kernel in ("hooke_history", "granular"):
        config = crosscheck.scene_config(_config(kernel), "equal_mass")
        runs = []
        for scenario in (
            crosscheck.Oblique("grain", "equal_mass"),
            crosscheck.Packing("equal_mass"),
        ):
            scene = scenario.scene(config)
            runs.append((scenario, config, scene, crosscheck.run_lammps(config, scene)))
        out[kernel] = runs
    return out


def _rows_with(runs: list, conventions: Conventions) -> dict[tuple[str, str], crosscheck.Row]:
    rows = {}
    for scenario, config, scene, lmp in runs:
        ref = crosscheck.run_reference(config, scene, conventions)
        for r in scenario.rows(config, scene, lmp, ref):
            rows[r.scenario.split(",")[0], r.quantity.split(" (")[0].split(",")[0]] = r
    return rows


def test_conventions_presets_cover_the_kernels():
    assert set(CONVENTIONS) == set(contact.KERNELS) - {"auto"}
    assert CONVENTIONS["granular"] == GRANULAR == Conventions()
    assert Conventions("R", "increment_then_project") == HOOKE_HISTORY
    with pytest.raises(ValueError, match="torque_lever_grain"):
        Conventions("R - delta")
    with pytest.raises(ValueError, match="spring_update"):
        Conventions("R", "rotate")


@pytest.mark.parametrize("kernel", ("hooke_history", "granular"))
@pytest.mark.lammps
@pytest.mark.slow
def test_the_kernel_conventions_pass_the_grain_pair_scenes(equal_mass_lammps, kernel):
    rows = _rows_with(equal_mass_lammps[kernel], CONVENTIONS[kernel])
    assert all(r.passed for r in rows.values()), [r for r in rows.values() if not r.passed]


@pytest.mark.parametrize("wrong", list(WRONG))
@pytest.mark.parametrize("kernel", ("hooke_history", "granular"))
@pytest.mark.lammps
def test_a_reference_with_the_wrong_conventions_fails_the_step_by_step_rows(
    equal_mass_lammps, kernel, wrong
):
    """Each convention is resolved: the torque lever (delta/2R ~ 1e-4 in every torque) by
    every step-by-step row; the spring update (second order in the normal's turn per
    step) by the oblique agreement row (10x its tolerance) and the packing positions (5x)."""
    conventions = WRONG[wrong](CONVENTIONS[kernel])
    assert conventions != CONVENTIONS[kernel]
    rows = _rows_with(equal_mass_lammps[kernel], conventions)
    failed = {key for key, r in rows.items() if not r.passed}
    assert ("oblique", "LAMMPS = reference") in failed
    assert ("packing", "max |x_L - x_R|") in failed
    if wrong != "spring update":
        for label in ("x", "v", "F"):
            assert ("packing", f"max |{label}_L - {label}_R|") in failed
        assert ("packing", "max |omega_L - omega_R| R") in failed
        assert ("packing", "max |T_L - T_R| / R") in failed


def test_bad_input_exits_2():
    code, out, err = _run_cli(["crosscheck", "--set", "material.mu_w=-1"])
    assert code == 2 and out == ""
    assert "material.mu_w" in err


@pytest.mark.lammps
def test_a_lammps_error_is_a_run_error_and_the_next_scene_runs():
    lost = crosscheck.Grain((0.0, 0.0, 0.0), 1.0, 1.0, velocity=(1e5, 0.0, 0.0))
    with pytest.raises(RunError, match="Lost atoms"):
        crosscheck.run_lammps(DEFAULT, crosscheck.Scene((lost,), 3, 7e-5))
    still = crosscheck.Grain((0.0, 0.0, 0.0), 1.0, 1.0, velocity=(1.0, 0.0, 0.0))
    traj = crosscheck.run_lammps(DEFAULT, crosscheck.Scene((still,), 3, 7e-5))
    assert traj.x[-1, 0, 0] == pytest.approx(3 * 7e-5)


# --------------------------------------------------------------- the reference alone
def test_project_spring_drops_the_normal_part_and_shortens():
    rng = np.random.default_rng(2)
    spring = rng.normal(size=(50, 3))
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    projected = project_spring(spring, n)
    assert np.allclose(np.sum(projected * n, axis=1), 0.0, atol=1e-14)
    along = np.sum(spring * n, axis=1)
    assert np.allclose(np.sum(projected**2, axis=1), np.sum(spring**2, axis=1) - along**2)
    assert np.allclose(rotate_spring(spring, n), projected * (
        np.linalg.norm(spring, axis=1) / np.linalg.norm(projected, axis=1))[:, None])  # fmt: skip


def test_conventions_advance_the_spring_and_set_the_lever():
    """increment_then_project = project the old spring, add v_t dt (v_t in the new plane);
    rotate_rescale_then_increment keeps the old length before adding."""
    rng = np.random.default_rng(3)
    spring, n = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    v_t = project_spring(rng.normal(size=(20, 3)), n)
    dt = 7e-5
    hooke = HOOKE_HISTORY.advance_spring(spring, v_t, n, dt)
    assert np.allclose(hooke, project_spring(spring, n) + v_t * dt, rtol=1e-13, atol=1e-15)
    granular = GRANULAR.advance_spring(spring, v_t, n, dt) - v_t * dt
    assert np.allclose(np.linalg.norm(granular, axis=1), np.linalg.norm(spring, axis=1))
    assert np.allclose(np.sum(granular * n, axis=1), 0.0, atol=1e-14)
    radius, delta = np.array([0.5, 0.6]), np.array([1e-4, 2e-4])
    assert np.array_equal(HOOKE_HISTORY.torque_lever(radius, delta), radius)
    assert np.allclose(GRANULAR.torque_lever(radius, delta), radius - delta / 2)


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
