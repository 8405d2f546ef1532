"""Kernel coarse graining (lammps_heap.analysis.coarse_grain) on configurations whose fields
are known exactly: kernels, a uniform lattice, a sheared lattice, two pressed grains, a
grain on the bed and on a sidewall, the disc fraction's w -> 0 limit."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from lammps_heap.analysis import coarse_grain as cg
from lammps_heap.analysis.profiles import disc_fraction_snapshots
from lammps_heap.errors import AnalysisError

GAP = 1.32


def grains_table(x, y, radius=0.5, mass=1.0, v=(0.0, 0.0, 0.0), kind=1, **extra) -> pd.DataFrame:
    n = len(x)
    frame = pd.DataFrame({
        "id": np.arange(1, n + 1), "type": np.broadcast_to(kind, n).astype(int),
        "x": x, "y": y, "z": np.zeros(n), "radius": np.broadcast_to(radius, n).astype(float),
        "mass": np.broadcast_to(mass, n).astype(float),
    })  # fmt: skip
    for a, comp in zip("xyz", v, strict=True):
        frame[f"v{a}"] = np.broadcast_to(comp, n).astype(float)
    for name, values in extra.items():
        frame[name] = values
    return frame


def contacts_table(i, j, branch, force) -> pd.DataFrame:
    n = len(np.atleast_1d(i))
    branch = np.broadcast_to(np.asarray(branch, float), (n, 3))
    force = np.broadcast_to(np.asarray(force, float), (n, 3))
    return pd.DataFrame({
        "id_i": i, "id_j": j, "bx": branch[:, 0], "by": branch[:, 1], "bz": branch[:, 2],
        "fnx": force[:, 0], "fny": force[:, 1], "fnz": force[:, 2],
        "ftx": 0.0, "fty": 0.0, "ftz": 0.0,
    })  # fmt: skip


def lattice(a: float, length: float, rows: int, v_of_y=None) -> pd.DataFrame:
    cols = round(length / a)
    x, y = np.meshgrid((np.arange(cols) + 0.5) * a, (np.arange(rows) + 0.5) * a)
    x, y = x.ravel(), y.ravel()
    vx = np.zeros_like(y) if v_of_y is None else v_of_y(y)
    return grains_table(x, y, radius=0.45 * a, v=(vx, 0.0, 0.0))


@pytest.mark.parametrize("name", cg.KERNELS)
def test_kernels_have_unit_integral_a_matching_cdf_and_standard_deviation_w(name):
    kernel = cg.Kernel(name, 0.3)
    u = np.linspace(-2, 2, 400_001)
    psi = kernel.density(u)
    du = u[1] - u[0]
    assert psi.sum() * du == pytest.approx(1.0, abs=1e-6)
    assert (psi[np.abs(u) > kernel.support + 1e-9] == 0).all()
    std = math.sqrt((u**2 * psi).sum() * du)
    # the cut Gaussian's variance is 0.973 w^2; Lucy's is w^2 exactly
    assert std == pytest.approx(0.3 * (0.98653 if name == "gaussian" else 1.0), rel=1e-3)
    cdf = np.cumsum(psi) * du
    np.testing.assert_allclose(kernel.cumulative(u), cdf, atol=2e-5)


def test_a_contact_law_refuses_a_restitution_above_one():
    with pytest.raises(AnalysisError, match="contact law"):
        cg.ContactLaw(k_n=5.6e6, restitution=1.2, mu_g=0.3, timestep=7e-5, length=10.0)


def test_a_kernel_refuses_an_unknown_name_or_a_width_of_zero():
    with pytest.raises(AnalysisError, match="unknown kernel"):
        cg.Kernel("tophat", 0.5)
    with pytest.raises(AnalysisError, match="width"):
        cg.Kernel("gaussian", 0.0)


@pytest.mark.parametrize("name", cg.KERNELS)
def test_a_uniform_lattice_gives_uniform_density_disc_fraction_and_contact_stress(name):
    a, length, rows, force = 1.0, 10.0, 20, 3.0
    grains = lattice(a, length, rows)
    cols = round(length / a)
    # every grain pushed apart from the one above by `force` along y (a compressed column)
    ids = grains["id"].to_numpy().reshape(rows, cols)
    lower, upper = ids[:-1].ravel(), ids[1:].ravel()
    contacts = contacts_table(upper, lower, [0.0, a, 0.0], [0.0, force, 0.0])
    y = 9.0 + (np.arange(64) + 0.5) * a / 64  # one lattice period, deep inside
    kernel = cg.Kernel(name, 0.8 * a)
    frame = cg.coarse_grain_frame(grains, contacts, y, kernel, length, GAP).fields
    expected = {
        "mass_density": 1.0 / (a * a * GAP),
        "phi_projected": math.pi * (0.45 * a) ** 2 / a**2,
        "cyy": -force / (a * GAP),
    }
    for name, value in expected.items():
        # exact over a period; the lattice shows through by < 1 % at w = 0.8 a
        assert frame[name].mean() == pytest.approx(value, rel=2e-4), name
        np.testing.assert_allclose(frame[name], value, rtol=1e-2, err_msg=name)
    np.testing.assert_allclose(frame["cxy"], 0.0, atol=1e-12)
    np.testing.assert_allclose(frame["px"], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", cg.KERNELS)
def test_a_sheared_lattice_gives_its_velocity_and_the_kernels_own_kinetic_stress(name):
    """V_x = gamma y is reproduced; with no fluctuation about it, the kinetic stress about
    the coarse-grained velocity is the kernel's smearing, -rho gamma^2 <u^2>_psi."""
    a, length, rows, gamma = 1.0, 10.0, 24, 0.2
    grains = lattice(a, length, rows, v_of_y=lambda y: gamma * y)
    y = 11.0 + (np.arange(64) + 0.5) * a / 64  # one lattice period, deep inside
    width = 0.7
    kernel = cg.Kernel(name, width)
    prof = cg.coarse_grain([grains], None, y, kernel, length, GAP).table
    np.testing.assert_allclose(prof["vx"], gamma * y, rtol=2e-3)
    np.testing.assert_allclose(prof["vy"], 0.0, atol=1e-12)
    variance = (0.98653 * width) ** 2 if name == "gaussian" else width**2
    rho = 1.0 / (a * a * GAP)
    assert prof["sigma_k_xx"].mean() == pytest.approx(-rho * gamma**2 * variance, rel=2e-3)
    np.testing.assert_allclose(prof["sigma_xy"], 0.0, atol=1e-10)
    np.testing.assert_allclose(prof["sigma_k_yy"], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", cg.KERNELS)
@pytest.mark.parametrize("width", [0.05, 0.3, 1.0])
def test_two_pressed_grains_give_a_stress_that_integrates_to_force_times_branch(name, width):
    """Grain 2 at (0.3, 1.0) pushed by grain 1 at (0, 0) with F = (2, 5): the contact
    stress integrates over y to -F_a b_b / A, and between the centres, for a narrow
    kernel, it is -F_a b_b / (A b_y) everywhere."""
    grains = grains_table([0.0, 0.3], [0.0, 1.0], radius=0.55)
    f = np.array([2.0, 5.0, 0.0])  # on grain 2 (i) from grain 1 (j)
    b = np.array([0.3, 1.0, 0.0])  # x_i - x_j
    contacts = contacts_table([2], [1], b, f)
    y = np.linspace(-4, 5, 9001)
    length = 10.0
    fields = cg.coarse_grain_frame(grains, contacts, y, cg.Kernel(name, width), length, GAP).fields
    area = length * GAP
    dy = y[1] - y[0]
    assert fields["cyy"].sum() * dy == pytest.approx(-f[1] * b[1] / area, rel=1e-6)
    assert fields["cxy"].sum() * dy == pytest.approx(-f[0] * b[1] / area, rel=1e-6)
    assert fields["cxx"].sum() * dy == pytest.approx(-f[0] * b[0] / area, rel=1e-6)
    if width == 0.05:
        mid = (y > 0.3) & (y < 0.7)
        np.testing.assert_allclose(fields["cyy"][mid], -f[1] / area, rtol=1e-9)
        np.testing.assert_allclose(fields["cxy"][mid], -f[0] / area, rtol=1e-9)


def test_a_level_branch_is_integrated_as_a_point_at_its_midpoint():
    kernel = cg.Kernel("gaussian", 0.4)
    y = np.linspace(-0.9, 0.9, 10)
    level = kernel.along(y, np.array([0.2]), np.array([0.2]))[:, 0]
    nearly = kernel.along(y, np.array([0.2]), np.array([0.2 + 1e-6]))[:, 0]
    np.testing.assert_allclose(level, kernel.density(y - 0.2))
    np.testing.assert_allclose(nearly, level, rtol=1e-5)


def test_a_grain_on_the_bed_and_a_sidewall_loads_the_boundaries_through_its_contact_points():
    """A mobile grain (r = 0.5, at y = 1.4) on a frozen bed grain (r = 0.5, at y = 0.5):
    the bed pushes it up with F; a sidewall at z = -0.66 pushes it with (f_x, f_y, f_n).
    The bed's force density integrates to F / A at the contact point, the contact stress
    runs from that point to the centre only, and the wall force density integrates to the
    wall's force / A at the grain's depth."""
    overlap = 0.1
    ys = [0.5, 1.5 - overlap]
    wall = {
        "f_sidewalls[1]": [0.0, 1.0], "f_sidewalls[2]": [0.0, -0.2],
        "f_sidewalls[3]": [0.0, 0.1], "f_sidewalls[4]": [0.0, 0.7],
        "f_sidewalls[5]": [0.0, 0.0], "f_sidewalls[6]": [0.0, ys[1]],
        "f_sidewalls[7]": [0.0, -0.66],
    }  # fmt: skip
    grains = grains_table([0.0, 0.0], ys, kind=np.array([cg.BED_TYPE, 1]), **wall)
    force = 4.0  # on the mobile grain (i = 2) from the bed grain (j = 1)
    contacts = contacts_table([2], [1], [0.0, ys[1] - ys[0], 0.0], [0.0, force, 0.0])
    y = np.linspace(-1, 3, 4001)
    dy = y[1] - y[0]
    length = 5.0
    area = length * GAP
    fields = cg.coarse_grain_frame(grains, contacts, y, cg.Kernel("lucy", 0.02), length, GAP).fields
    point = ys[1] - (0.5 - overlap / 2)  # the contact point's depth
    assert fields["bed_fy"].sum() * dy == pytest.approx(force / area, rel=1e-6)
    centre = (fields["bed_fy"] * y).sum() / fields["bed_fy"].sum()
    assert centre == pytest.approx(point, abs=1e-6)
    # the stress between the contact point and the centre, none below the point
    inside = (y > point + 0.1) & (y < ys[1] - 0.1)
    np.testing.assert_allclose(fields["cyy"][inside], -force / area, rtol=1e-9)
    assert np.abs(fields["cyy"][y < point - 0.1]).max() < 1e-12
    # the bed grain itself carries no mass of the flowing material, but fills the disc area
    assert fields["mass_density"].sum() * dy == pytest.approx(1.0 / area, rel=1e-6)
    assert fields["phi_projected"].sum() * dy == pytest.approx(
        2 * math.pi * 0.25 / length, rel=1e-6
    )
    assert fields["wall_fx"].sum() * dy == pytest.approx(-0.2 / area, rel=1e-6)
    assert fields["wall_fn"].sum() * dy == pytest.approx(0.7 / area, rel=1e-6)
    assert fields["wall_contacts"].sum() * dy == pytest.approx(1.0, rel=1e-6)


def test_the_disc_fraction_tends_to_the_exact_circle_segment_fraction_as_w_goes_to_zero():
    rng = np.random.default_rng(3)
    n, length = 40, 8.0
    grains = grains_table(rng.uniform(0, length, n), rng.uniform(1, 9, n), rng.uniform(0.4, 0.6, n))
    edges = np.linspace(0.0, 10.0, 41)  # bins of 0.25 d
    exact = disc_fraction_snapshots([grains], length, edges)[0]
    centres = 0.5 * (edges[1:] + edges[:-1])
    errors = []
    for width in (0.2, 0.05, 0.0125):
        # the kernel field averaged over each bin (a fine grid inside the bins)
        fine = np.linspace(0, 10, 2001)
        phi = cg.coarse_grain_frame(grains, None, fine, cg.Kernel("gaussian", width), length, GAP)
        in_bins = np.digitize(fine, edges) - 1
        keep = (in_bins >= 0) & (in_bins < len(centres))
        sums = np.bincount(in_bins[keep], weights=phi.fields["phi_projected"][keep], minlength=40)
        mean = sums / np.bincount(in_bins[keep], minlength=40)
        errors.append(np.abs(mean - exact).max())
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.01


def test_dumped_forces_are_restored_to_the_applied_ones_from_the_half_step_velocities():
    """A pair whose dumped damping used v(t): with f(t) on each grain, the applied
    force (v(t - dt/2)) differs by eta_n dt/2 (a_i - a_j).n along n."""
    law = cg.ContactLaw(k_n=5.6e6, restitution=0.88, mu_g=0.3, timestep=7e-5, length=10.0)
    grains = grains_table([0.0, 0.0], [0.0, 0.99], fx=[0.0, 0.0], fy=[-10.0, 10.0], fz=[0, 0])
    contacts = contacts_table([2], [1], [0.0, 0.99, 0.0], [0.0, 50.0, 0.0])
    applied = cg.applied_contact_forces(grains, contacts, law)
    eta = 2 * 0.040657 * math.sqrt(0.5 * 5.6e6)
    assert applied[0, 1] == pytest.approx(50.0 + eta * 0.5 * 7e-5 * 20.0, rel=1e-4)
    forces = cg.grain_forces(grains, contacts, applied)
    np.testing.assert_allclose(forces[0], -forces[1])


def test_coarse_grain_refuses_a_window_without_contact_frames():
    grains = grains_table([0.0], [1.0])
    grains.attrs["step"] = 10
    with pytest.raises(AnalysisError, match="no snapshot"):
        cg.coarse_grain([grains], {20: contacts_table([], [], np.zeros((0, 3)), np.zeros((0, 3)))},
                        np.linspace(0, 2, 5), cg.Kernel(), 5.0, GAP)  # fmt: skip


def test_a_refined_grid_holds_the_profile_depths_and_gives_the_same_fields_there():
    kernel = cg.Kernel("gaussian", 0.1)
    assert cg.refinement(0.5, kernel) == 11 and cg.refinement(0.5, cg.Kernel("lucy", 0.5)) == 3
    rng = np.random.default_rng(5)
    grains = grains_table(rng.uniform(0, 6, 30), rng.uniform(0.5, 6, 30), v=(1.0, 0.0, 0.0))
    grains.attrs["step"] = 1
    y = np.arange(0.25, 7, 0.5)
    coarse = cg.coarse_grain([grains], None, y, kernel, 6.0, GAP)
    fine = cg.coarse_grain([grains], None, y, kernel, 6.0, GAP, refine=11)
    assert fine.fine is not None and len(fine.fine) == 11 * len(y)
    np.testing.assert_allclose(fine.fine["y"].to_numpy()[5::11], y)
    np.testing.assert_allclose(fine.table["mass_density"], coarse.table["mass_density"])
    np.testing.assert_allclose(fine.fine["mass_density"].to_numpy()[5::11],
                               coarse.table["mass_density"])  # fmt: skip
    # the fine grid integrates the mass that the coarse one aliases at w = 0.1 d
    dy = fine.fine["y"].iloc[1] - fine.fine["y"].iloc[0]
    assert fine.fine["mass_density"].sum() * dy == pytest.approx(30 / (6.0 * GAP), rel=1e-3)
    with pytest.raises(AnalysisError, match="odd"):
        cg.coarse_grain([grains], None, y, kernel, 6.0, GAP, refine=2)
