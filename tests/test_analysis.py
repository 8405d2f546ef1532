"""Profiles from the package's own deck, the analyze CLI, and the exact disc fraction."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

import lammps_heap as lh
from lammps_heap import cli
from lammps_heap.analysis import analyze_table, fits
from lammps_heap.analysis.profiles import disc_fraction_snapshots
from lammps_heap.config import load_config
from lammps_heap.outputs import read_ave_chunk

from .conftest import TINY, Y_CREEP_TOP, two_exponential_creep


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "run"
    config = load_config(TINY, ["steady.mode=fixed", "protocol.average_steps=40000"])
    summary = lh.run_point(config, out, verbose=False, figures=False)
    assert summary["status"] == "done"
    return config, out


def test_disc_fraction_of_one_disc_is_exact():
    # A disc of radius 0.5 centred at y = 1 in a cell of length 2, bins [0.5, 1) and [1, 1.5):
    # each half of the disc (pi/8) falls in one bin of area 2 * 0.5.
    frame = pd.DataFrame({"y": [1.0], "radius": [0.5]})
    phi = disc_fraction_snapshots([frame], 2.0, np.array([0.0, 0.5, 1.0, 1.5, 2.0]))
    np.testing.assert_allclose(phi[0], [0, math.pi / 8, math.pi / 8, 0], atol=1e-12)
    # Off-centre: the segment below y = 0.75 of that disc is r^2 (u sqrt(1-u^2) + asin u + pi/2)
    u = -0.5
    seg = 0.25 * (u * math.sqrt(1 - u * u) + math.asin(u) + math.pi / 2)
    phi = disc_fraction_snapshots([frame], 1.0, np.array([0.0, 0.75]))
    assert phi[0, 0] == pytest.approx(seg / 0.75)


def test_covered_fraction_counts_overlaps_once_and_wraps_in_x():
    from lammps_heap.analysis.profiles import covered_fraction_snapshots, solid_fractions

    edges = np.arange(0.0, 3.01, 0.5)
    apart = pd.DataFrame({"x": [1.0, 3.0, 4.9], "y": [1.0, 1.0, 2.2], "radius": [0.5, 0.5, 0.4]})
    exact = disc_fraction_snapshots([apart], 5.0, edges)
    covered = covered_fraction_snapshots([apart], 5.0, edges)
    # discs apart (one across the periodic end at x = 5): covered = projected, raster error
    np.testing.assert_allclose(covered, exact, atol=3e-3)
    twice = pd.DataFrame({"x": [2.0, 2.0], "y": [1.5, 1.5], "radius": [0.5, 0.5]})
    np.testing.assert_allclose(
        covered_fraction_snapshots([twice], 5.0, edges),
        0.5 * disc_fraction_snapshots([twice], 5.0, edges), atol=3e-3,
    )  # fmt: skip
    # the mid-plane section: a sphere of radius 0.5 at z = 0.3 cuts a disc of radius 0.4
    off = pd.DataFrame({"x": [2.0], "y": [1.5], "z": [0.3], "radius": [0.5]})
    fractions = solid_fractions([off], 5.0, edges)
    assert fractions["phi_midplane"].sum() * 0.5 * 5.0 == pytest.approx(math.pi * 0.16)
    assert fractions["phi_projected"].sum() * 0.5 * 5.0 == pytest.approx(math.pi * 0.25)


@pytest.mark.lammps
@pytest.mark.slow
def test_reads_the_decks_ave_chunk_file_by_its_header(tiny_run):
    config, out = tiny_run
    chunks = read_ave_chunk(out / "profiles.dat")
    assert {
        "step",
        "Chunk",
        "Coord1",
        "Ncount",
        "density/mass",
        "v_mvx",
        "c_virial[4]",
        "v_wall_fn",
    } <= set(chunks.columns)
    n_blocks = chunks["step"].nunique()
    assert n_blocks == (config.protocol.transient_steps + config.protocol.average_steps) // 2000
    # every block counts every grain below the profile top
    totals = chunks.groupby("step")["Ncount"].sum()
    assert (totals <= config.grains.count + 1e-9).all() and (totals > 0.9 * 80).all()


@pytest.mark.lammps
@pytest.mark.slow
def test_run_directory_analysis_text_and_json(tiny_run, capsys):
    _, out = tiny_run
    assert cli.main(["analyze", str(out)]) == 0
    text = capsys.readouterr().out
    assert "averaging window: steps (180000, 220000], 20 blocks" in text
    assert "phi0" in text and "lambda" in text
    assert cli.main(["analyze", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("phi0", "y0", "l_nu", "h", "lambda"):
        assert set(doc[key]) >= {"value", "stderr"}
    assert "creep_window" in doc
    assert doc["phi_column"] == "phi_midplane" and doc["n_snapshots"] == 8
    # phi0 by each 2D definition: the mid-plane section of non-overlapping spheres is a set
    # of non-overlapping discs inside the projected ones, so midplane <= covered <=
    # projected (the sum counts overlaps twice)
    phi0 = {k: doc[f"phi0_{k}"]["value"] for k in ("midplane", "covered", "projected")}
    assert phi0["midplane"] < phi0["covered"] < phi0["projected"], phi0
    assert doc["phi0"]["value"] == pytest.approx(phi0["midplane"])
    table = pd.read_csv(out / "profiles.csv")
    bulk = table[(table["y"] > 2) & (table["y"] < 8)]
    assert (bulk["phi_midplane"] <= bulk["phi_covered"] + 2e-3).all()
    assert (bulk["phi_covered"] <= bulk["phi_projected"] + 2e-3).all()
    assert {
        "y",
        "phi_projected",
        "phi_projected_err",
        "phi_midplane",
        "phi_covered_err",
        "phi_3d",
        "vx",
        "vx_err",
        "pressure",
        "tau",
        "mu",
        "inertial_number",
        "mu_wall_eff",
        "sigma_yy_predicted",
    } <= set(table.columns)
    assert json.loads((out / "analysis.json").read_text())["window"] == [180000, 220000]
    assert {"decay_length", "decay_length_err"} <= set(table.columns)
    assert "lambda_systematic" in doc and "creep_systematics" in doc
    # 8 snapshots are too few for displacements (11 needed): the reason is given.
    assert doc["lambda_displacement"]["value"] is None
    assert "too few snapshots" in doc["lambda_displacement"]["reason"]
    # The drift check cuts the window into three successive parts of whole blocks.
    drift = doc["drift"]
    assert [p["window"] for p in drift] == [[180000, 192000], [192000, 206000], [206000, 220000]]
    assert [p["n_blocks"] for p in drift] == [6, 7, 7]
    assert all(p["h"]["value"] is not None for p in drift)
    # Momentum balance: averaged over the pile, the stresses carry the weight minus what
    # the sidewalls take, which is some but not all of it.
    mb = doc["momentum_balance"]
    assert abs(mb["mean_ratio_yy"] - 1) < 0.1 and abs(mb["mean_ratio_xy"] - 1) < 0.25
    assert 0 < mb["wall_share_x"] < 1 and 0 < mb["wall_share_y"] < 1
    # Mass conservation: the mass density integrates to the mass of the grains below the top.
    mass = table["mass_density"].sum() * 0.5 * 10.0 * load_config(TINY).geometry.gap
    assert mass == pytest.approx(80.0, rel=0.02)
    # Bulk disc fraction is the paper's 2D number (0.8-0.9), the slab's 3D one about half.
    bulk = table[(table["y"] > 2) & (table["y"] < 4)]
    assert 0.75 < bulk["phi_projected"].mean() < 0.95
    assert 0.35 < bulk["phi_3d"].mean() < 0.6


def _synthetic_table(rng) -> pd.DataFrame:
    y = np.arange(0.25, 40, 0.5)
    phi = fits.tanh_profile(y, 0.85, 32.0, 1.5) + rng.normal(0, 0.01, len(y))
    v = np.where(y < 25, 1e-6 * np.exp(y / 2.5), 1e-6 * np.exp(10.0) + 0.3 * (y - 25))
    err = 0.1 * v
    return pd.DataFrame(
        {"y": y, "phi": phi, "phi_err": 0.01, "vx": v + rng.normal(0, err), "vx_err": err}
    )


def test_analyze_a_csv_table(tmp_path, capsys):
    path = tmp_path / "profile.csv"
    _synthetic_table(np.random.default_rng(0)).to_csv(path, index=False)
    assert cli.main(["analyze", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert abs(doc["l_nu"]["value"] - 1.5) < 4 * doc["l_nu"]["stderr"]
    assert abs(doc["h"]["value"] - 3.0) < 4 * doc["h"]["stderr"]
    assert abs(doc["lambda"]["value"] - 2.5) < 4 * doc["lambda"]["stderr"]
    lo, hi = doc["creep_window"]
    assert fits.BED_LAYERS <= lo < hi < 25
    assert cli.main(["analyze", str(path)]) == 0
    assert "lambda, longest creep run" in capsys.readouterr().out


def test_cannot_fit_says_why_in_table_and_json(tmp_path, capsys):
    y = np.arange(0.25, 20, 0.5)
    path = tmp_path / "flat.csv"
    pd.DataFrame({"y": y, "phi": 0.85, "vx": 1.0 + y}).to_csv(path, index=False)
    assert cli.main(["analyze", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["l_nu"]["value"] is None and "flat profile" in doc["l_nu"]["reason"]
    assert doc["lambda"]["value"] is None and "no creep zone" in doc["lambda"]["reason"]
    assert cli.main(["analyze", str(path)]) == 0
    text = capsys.readouterr().out
    assert "cannot fit: flat profile" in text and "cannot fit: no creep zone" in text


def test_bad_inputs_exit_2(tmp_path, capsys):
    assert cli.main(["analyze", str(tmp_path / "nothing")]) == 2
    assert "no such run directory or CSV file" in capsys.readouterr().err
    path = tmp_path / "t.csv"
    pd.DataFrame({"depth": [1, 2]}).to_csv(path, index=False)
    assert cli.main(["analyze", str(path)]) == 2
    assert "needs columns y, phi, vx" in capsys.readouterr().err
    assert cli.main(["analyze", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_lambda_top_reads_the_first_two_decades_below_the_flow(tmp_path, capsys):
    # Creep with lambda = 2 d for its first three decades below the flow, 8 d deeper
    # (conftest.two_exponential_creep, in a table with a tanh phi): the
    # analysis gives lambda_top = 2 d beside the longest-run lambda (> 2.5 d); it is
    # written to analysis.json, read back, printed; an analysis stored without it says so.
    y = np.arange(0.25, 45, 0.5)
    y_c, v = Y_CREEP_TOP, two_exponential_creep(y)
    phi = fits.tanh_profile(y, 0.85, 40.0, 1.5)
    table = pd.DataFrame({"y": y, "phi": phi, "vx": v, "vx_err": 0.02 * v})
    result = analyze_table(table)
    assert result.estimate("lambda_top").value == pytest.approx(2.0, rel=1e-6)
    assert result.value("lambda") > 2.5
    lo, hi = result.creep_top.window
    assert lo == pytest.approx(y_c - 2 * np.log(10) * 2.0, abs=0.5) and y_c - 0.5 <= hi < y_c
    doc = result.to_dict()
    assert doc["lambda_top"]["value"] == pytest.approx(2.0, rel=1e-6)
    back = type(result).from_dict(doc, result.profiles)
    assert back.estimate("lambda_top").value == pytest.approx(2.0, rel=1e-6)
    assert back.creep_top.window == result.creep_top.window
    old = {k: v for k, v in doc.items() if k not in ("lambda_top", "creep_top_window")}
    old["fits"] = {k: v for k, v in doc["fits"].items() if k != "creep_top"}
    stale = type(result).from_dict(old, result.profiles)
    assert stale.estimate("lambda_top") is None and "analyze again" in stale.reason("lambda_top")
    path = tmp_path / "two_exponentials.csv"
    table.to_csv(path, index=False)
    assert cli.main(["analyze", str(path)]) == 0
    assert "lambda, top two decades of creep   2 +- " in capsys.readouterr().out
    flat = analyze_table(pd.DataFrame({"y": y, "phi": phi, "vx": 1.0 + y}))
    assert flat.estimate("lambda_top") is None
    assert "no top of the creep zone" in flat.reason("lambda_top")


def test_creep_window_override_reaches_the_fit():
    # Creep with lambda = 8 d deep down and 2 d in its top three decades (below and above
    # y = 16.2 d: conftest.two_exponential_creep): the window given is the one fitted,
    # and only its bins are: lambda is the one of that part of the profile, exactly (no
    # noise), where the longest-run reading mixes the two.
    y = np.arange(0.25, 45, 0.5)
    v = two_exponential_creep(y)
    phi = fits.tanh_profile(y, 0.85, 40.0, 1.5)
    table = pd.DataFrame({"y": y, "phi": phi, "vx": v, "vx_err": 0.02 * v})
    longest = analyze_table(table).value("lambda")
    assert 2.5 < longest < 7.5
    for window, expected in (((4.0, 14.0), 8.0), ((18.0, 28.0), 2.0)):
        result = analyze_table(table, creep_window=window)
        assert result.creep.window == window
        assert result.creep.n_points == 20  # the bins with centres inside the window
        assert result.value("lambda") == pytest.approx(expected, rel=1e-9)


def _moving_frames(with_images: bool, speed_of_y, n_frames=11, dt_steps=1000, length=10.0):
    """Grains at fixed heights moving along x at speed_of_y(y), wrapped into [0, L)."""
    rng = np.random.default_rng(0)
    y = np.repeat(np.arange(0.25, 10, 0.5), 5)
    x0 = rng.uniform(0, length, len(y))
    frames = []
    for k in range(n_frames):
        xu = x0 + speed_of_y(y) * k * dt_steps * 7e-5
        frame = pd.DataFrame({"id": np.arange(1, len(y) + 1), "x": np.mod(xu, length), "y": y,
                              "mass": 1.0})  # fmt: skip
        if with_images:
            frame["ix"] = np.floor(xu / length)
        frame.attrs["step"] = 5000 + k * dt_steps
        frames.append(frame)
    return frames, y


def test_displacement_velocity_recovers_the_grains_speeds_across_the_periodic_box():
    from lammps_heap.analysis.profiles import displacement_velocity

    edges = np.arange(0.0, 10.5, 0.5)
    speed = lambda y: 1e-6 * np.exp(y / 1.5)  # noqa: E731 - creep over six decades
    frames, _ = _moving_frames(True, lambda y: speed(y) + 0.0)
    v, err = displacement_velocity(frames, edges, 10.0, 7e-5)
    centres = edges[:-1] + 0.25
    np.testing.assert_allclose(v, speed(centres), rtol=1e-9)
    assert np.all(err < 1e-6 * v + 1e-15)  # steady motion: the parts agree
    # Fast grains that wrap round the box many times between snapshots need the image
    # flags; with them the speed is exact even at 140 d per interval.
    fast = lambda y: 2000.0 * np.ones_like(y)  # noqa: E731
    frames, _ = _moving_frames(True, fast)
    v, _ = displacement_velocity(frames, edges, 10.0, 7e-5)
    np.testing.assert_allclose(v, 2000.0, rtol=1e-9)
    # Without image flags, nearest-image unwrapping holds for moves under L/2 per interval.
    frames, _ = _moving_frames(False, lambda y: speed(y) + 0.0)
    v, _ = displacement_velocity(frames, edges, 10.0, 7e-5)
    np.testing.assert_allclose(v, speed(centres), rtol=1e-6)
    assert displacement_velocity(frames[:5], edges, 10.0, 7e-5) is None  # too few snapshots


@pytest.mark.lammps
@pytest.mark.slow
def test_a_run_packed_to_its_raw_archives_is_analysed_again_to_the_same_numbers(tiny_run, tmp_path):
    import shutil

    from lammps_heap.analysis import analyze_run_dir
    from lammps_heap.rundir import raw

    _, out = tiny_run
    before = analyze_run_dir(out).to_dict()
    sizes = raw.pack(out, tuple(before["window"]))
    assert set(sizes) == set(raw.ARCHIVES.values()) and all(n > 0 for n in sizes.values())
    # A fresh clone has the small files and raw/, not LAMMPS's own outputs.
    clone = tmp_path / "clone"
    shutil.copytree(out, clone, ignore=shutil.ignore_patterns("*.dat", "*.dump", "*.restart"))
    assert not (clone / "profiles.dat").exists() and (clone / raw.ARCHIVES["profiles.dat"]).exists()
    after = analyze_run_dir(clone).to_dict()
    after["source"] = before["source"]
    assert after == before
    # the archive keeps only the window's snapshots, cut to the columns the analysis reads
    with raw.raw_files(clone) as files:
        text = files["grains.dump"].read_text()
    assert text.count("ITEM: TIMESTEP") == before["n_snapshots"]
    assert "ITEM: ATOMS " + " ".join(raw.SNAPSHOT_COLUMNS) in text and "omegax" not in text
    (clone / raw.ARCHIVES["profiles.dat"]).write_bytes(b"not xz")
    with pytest.raises(Exception, match="cannot be read"):
        analyze_run_dir(clone)


@pytest.mark.slow
def test_a_committed_point_with_raw_data_is_recomputed_from_a_fresh_clone(tmp_path):
    # What a fresh clone has of a validation point: its small files and raw/ (LAMMPS's own
    # profiles.dat and grains.dump are not committed). Its analysis.json comes back.
    import shutil

    from lammps_heap.analysis import analyze_run_dir

    from .conftest import ROOT

    # The first replica with raw data (a point's directory is named by the hash of its
    # configuration, which a new setting renames: the test finds it by what it holds).
    point = next(
        p for p in sorted((ROOT / "validation/store/replicas/points").iterdir())
        if (p / "raw" / "grains.dump.xz").exists() and (p / "analysis.json").exists()
    )  # fmt: skip
    committed = json.loads((point / "analysis.json").read_text())
    ignored = (ROOT / "validation/store/.gitignore").read_text().split("\n")
    patterns = [line for line in ignored if line and not line.startswith("#")]
    clone = tmp_path / point.name
    shutil.copytree(point, clone, ignore=shutil.ignore_patterns(*patterns))
    assert not (clone / "profiles.dat").exists() and (clone / "raw" / "grains.dump.xz").exists()
    again = analyze_run_dir(clone, solid_fraction="projected").to_dict()
    assert {**again, "source": committed["source"]} == committed
