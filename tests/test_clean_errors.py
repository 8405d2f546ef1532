"""Bad input anywhere gives exit 2 and one line "lammps-heap: error: ...", never a
traceback (issue 13, items 5 and 6); physics-level nonsense is refused at load time."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from lammps_heap import cli, engine, rundir
from lammps_heap import sweep as sw
from lammps_heap.config import load_config
from lammps_heap.errors import ConfigError

from .conftest import TINY, TINY_SWEEP

MAX_GRAINS = 10_000_000  # the documented limit (README, "[grains]")
SWEEP_TEXT = TINY_SWEEP
LONG_NAME = "x" * 300  # a file name longer than any file system here allows (255 bytes)
BOM = b"\xef\xbb\xbf"  # the UTF-8 byte-order mark some editors write first


# ------------------------------------------------------------------------- item 5
@pytest.mark.parametrize(
    ("overrides", "key", "words"),
    [
        (["protocol.bed_tolerance=100"], "protocol.bed_tolerance", "below d_min"),
        (["protocol.bed_tolerance=0.8"], "protocol.bed_tolerance", "below d_min"),
        ([f"grains.count={MAX_GRAINS + 1}"], "grains.count", "at most 10000000 grains"),
        (["grains.pile_height=1e308"], "grains.pile_height", "at most 10000000 grains"),
        (["grains.pile_height=1e7"], "grains.pile_height", "at most 10000000 grains"),
        (["output.bin_width=1e-308"], "output.bin_width", "profile bins"),
        (["protocol.initial_speed=1e308"], "protocol.initial_speed", "neighbour skin"),
        (["protocol.settle_steps=1e12"], "protocol.settle_steps", "2147483647"),
        (["protocol.restart_every=5e12"], "protocol.restart_every", "2147483647"),
        (["grains.count=5000000", "protocol.lattice_spacing=100"], "grains.count", "initial box"),
        (["geometry.gap=1e9"], "grains.count", "initial box"),
        (["geometry.length=1e300", "grains.count=9000000"], "grains.count", "too few grains"),
    ],
)  # fmt: skip
def test_physics_nonsense_and_sizes_are_refused_at_load_time(overrides, key, words):
    with pytest.raises(ConfigError) as info:
        load_config(None, overrides)
    assert info.value.key == key
    assert words in str(info.value)


def test_the_limits_themselves_are_allowed():
    assert load_config(TINY, ["protocol.bed_tolerance=0.79"]).protocol.bed_tolerance == 0.79
    # The package's own test of a LAMMPS failure throws grains at 1000 sqrt(gd).
    assert load_config(TINY, ["protocol.initial_speed=1000"]).protocol.initial_speed == 1000
    big = load_config(None, ["grains.count=1000000", "geometry.length=1000"])
    assert big.grains.count == 1_000_000


# ------------------------------------------------------------------------- item 6
def _stderr_lines(err: str) -> list[str]:
    """stderr without the configuration's warnings (the paper's own time step warns)."""
    return [line for line in err.splitlines() if not line.startswith("lammps-heap: warning:")]


def _expect_clean_error(argv: list[str], capsys) -> str:
    code = cli.main(argv)
    captured = capsys.readouterr()
    lines = _stderr_lines(captured.err)
    assert code == 2, (argv, captured.err)
    assert len(lines) == 1, (argv, captured.err)
    assert lines[0].startswith("lammps-heap: error: "), (argv, captured.err)
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> dict[str, Path]:
    """Files and directories for the bad inputs (no LAMMPS run needed)."""
    root = tmp_path_factory.mktemp("bad")
    paths: dict[str, Path] = {"root": root}

    def put(name: str, content: str | bytes) -> Path:
        path = root / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        paths[name] = path
        return path

    put("binary.toml", bytes(range(256)) * 4)
    put("broken.toml", "[grains\ncount = \n")
    put("a_file", "not a directory\n")
    (root / "a_dir").mkdir()
    paths["a_dir"] = root / "a_dir"
    put("empty.csv", "")
    put("header.csv", "y,phi,vx\n")
    put("text.csv", "y,phi,vx\na,b,c\n1,0.8,0.1\n")
    put("ragged.csv", "y,phi,vx\n1,0.8,0.1,5\n2,0.8,0.2\n3,0.7\n")
    put("one_row.csv", "y,phi,vx,vx_err\n1,0.8,0.1,0\n")
    put("one_y.csv", "y,phi,vx\n2,0.8,0.1\n2,0.7,0.2\n2,0.6,0.3\n2,0.5,0.4\n2,0.4,0.5\n")
    put("neg_err.csv", "y,phi,vx,vx_err\n1,0.8,0.1,-1\n2,0.8,0.2,0.1\n3,0.7,0.3,0.1\n")
    put("no_phi.csv", "y,vx\n1,0.1\n2,0.2\n")
    put("inf.csv", "y,phi,vx\n1,0.8,inf\n2,0.8,0.2\n")
    put("binary.csv", bytes(range(256)) * 4)
    good = "y,phi,vx\n" + "".join(f"{y},{0.8 if y < 10 else 0.0},{0.01 * y}\n" for y in range(20))
    put("good.csv", good)
    put("sweep.toml", SWEEP_TEXT)
    put("empty_sweep.toml", "")
    put("base_only.toml", "[base.grains]\ncount = 80\n[base.geometry]\nlength = 10.0\n")
    put("no_list.toml", "[axes]\nprotocol.theta = 30\n")
    # A run directory prepared (deck and config written) but never run, and copies of
    # it with the damage a resume must refuse.
    config = load_config(TINY)
    prepared = root / "prepared"
    rundir.prepare_run_dir(config, prepared, force=False)
    paths["prepared"] = prepared

    def damaged(name: str) -> Path:
        path = root / name
        rundir.prepare_run_dir(config, path, force=False)
        (path / "checkpoint.20000.restart").write_bytes(b"x" * 100)
        paths[name] = path
        return path

    shape = damaged("wrong_shape")
    (shape / "state.json").write_text("[1, 2, 3]\n")
    fields = damaged("wrong_fields")
    (fields / "state.json").write_text('{"checkpoint": "soon", "stage": 7}\n')
    no_deck = damaged("no_deck")
    rundir.write_checkpoint_record(no_deck, 20000, {"stage": "settle", "step": 20000})
    (no_deck / "deck.lmp").unlink()
    finished = damaged("finished_damaged")
    (finished / "final.restart").write_bytes(b"x" * 100)
    (finished / "summary.json").write_text('{"status": "do')
    (finished / "state.json").write_text('{"checkpo')
    (finished / "run.log").write_text("2026-01-01 00:00:00 status done: finished\n")
    done = root / "done"
    rundir.prepare_run_dir(config, done, force=False)
    (done / "summary.json").write_text(json.dumps({"status": "done"}))
    paths["done"] = done
    # A sweep directory whose stored tables are damaged.
    for name, text in (("plot_garbage", '"\x00,,\n"\n1,2\n'), ("plot_header", "hash,status\n")):
        out = root / name
        out.mkdir()
        (out / "index.json").write_text(json.dumps({"axes": ["protocol.theta"], "points": []}))
        (out / "results.csv").write_text(text)
        paths[name] = out
    out = root / "plot_no_index"
    out.mkdir()
    (out / "results.csv").write_text("hash,status\nabc,done\n")
    paths["plot_no_index"] = out
    return paths


def bad_inputs() -> list[tuple[str, list[str]]]:
    """(id, argv) of bad inputs; ``{name}`` is replaced by the fixture's path."""
    s = ["--set"]
    return [
        # deck
        ("deck-binary-config", ["deck", "{binary.toml}"]),
        ("deck-directory-config", ["deck", "{a_dir}"]),
        ("deck-missing-config", ["deck", "{root}/missing.toml"]),
        ("deck-broken-toml", ["deck", "{broken.toml}"]),
        ("deck-o-directory", ["deck", "-o", "{a_dir}"]),
        ("deck-o-missing-folder", ["deck", "-o", "{root}/no/such/folder/deck.lmp"]),
        ("deck-o-name-too-long", ["deck", "-o", "{root}/" + LONG_NAME]),
        ("deck-config-name-too-long", ["deck", "{root}/" + LONG_NAME + ".toml"]),
        ("deck-bin-width-tiny", ["deck", *s, "output.bin_width=1e-308"]),
        ("deck-pile-height-huge", ["deck", *s, "grains.pile_height=1e308"]),
        ("deck-initial-speed-huge", ["deck", *s, "protocol.initial_speed=1e308"]),
        ("deck-bed-tolerance", ["deck", *s, "protocol.bed_tolerance=100"]),
        ("deck-count-huge", ["deck", *s, "grains.count=100000000"]),
        ("deck-steps-huge", ["deck", *s, "protocol.settle_steps=1e12"]),
        ("deck-box-huge", ["deck", *s, "grains.count=5e6", *s, "protocol.lattice_spacing=100"]),
        ("deck-nan", ["deck", *s, "material.mu_w=nan"]),
        ("deck-malformed-set", ["deck", *s, "theta"]),
        ("deck-unknown-key", ["deck", *s, "nosuch.key=1"]),
        ("deck-not-integer", ["deck", *s, "grains.count=1.5"]),
        ("deck-unknown-option", ["deck", "--no-such-option"]),
        # run
        ("run-no-out", ["run", "{sweep.toml}"]),
        ("run-out-is-a-file", ["run", str(TINY), "--out", "{a_file}"]),
        ("run-out-name-too-long", ["run", str(TINY), "--out", "{root}/" + LONG_NAME]),
        ("run-out-folder-name-too-long", ["run", str(TINY), "--out",
                                          "{root}/" + LONG_NAME + "/run"]),
        ("resume-name-too-long", ["run", "--resume", "{root}/" + LONG_NAME]),
        ("run-binary-config", ["run", "{binary.toml}", "--out", "{root}/r1"]),
        ("run-directory-config", ["run", "{a_dir}", "--out", "{root}/r2"]),
        ("run-bad-set", ["run", str(TINY), "--out", "{root}/r3", *s, "protocol.bed_tolerance=5"]),
        ("run-ranks-0", ["run", str(TINY), "--out", "{root}/r4", "--ranks", "0"]),
        ("run-ranks-word", ["run", str(TINY), "--out", "{root}/r5", "--ranks", "two"]),
        ("run-over-a-finished-run", ["run", str(TINY), "--out", "{done}"]),
        ("resume-missing-dir", ["run", "--resume", "{root}/missing-run"]),
        ("resume-a-file", ["run", "--resume", "{a_file}"]),
        ("resume-empty-dir", ["run", "--resume", "{a_dir}"]),
        ("resume-state-wrong-shape", ["run", "--resume", "{wrong_shape}"]),
        ("resume-state-wrong-fields", ["run", "--resume", "{wrong_fields}"]),
        ("resume-deck-deleted", ["run", "--resume", "{no_deck}"]),
        ("resume-finished-damaged", ["run", "--resume", "{finished_damaged}"]),
        ("resume-finished", ["run", "--resume", "{done}"]),
        # analyze
        ("analyze-missing", ["analyze", "{root}/missing.csv"]),
        ("analyze-empty-csv", ["analyze", "{empty.csv}"]),
        ("analyze-header-only", ["analyze", "{header.csv}"]),
        ("analyze-non-numeric", ["analyze", "{text.csv}"]),
        ("analyze-ragged", ["analyze", "{ragged.csv}"]),
        ("analyze-one-row", ["analyze", "{one_row.csv}"]),
        ("analyze-one-depth", ["analyze", "{one_y.csv}"]),
        ("analyze-negative-error", ["analyze", "{neg_err.csv}"]),
        ("analyze-no-phi", ["analyze", "{no_phi.csv}"]),
        ("analyze-infinite", ["analyze", "{inf.csv}"]),
        ("analyze-binary", ["analyze", "{binary.csv}"]),
        ("analyze-creep-window-reversed", ["analyze", "{good.csv}", "--creep-window", "5", "2"]),
        ("analyze-creep-window-nan", ["analyze", "{good.csv}", "--creep-window", "nan", "2"]),
        ("analyze-creep-window-word", ["analyze", "{good.csv}", "--creep-window", "a", "2"]),
        ("analyze-empty-run-dir", ["analyze", "{a_dir}"]),
        ("analyze-name-too-long", ["analyze", "{root}/" + LONG_NAME]),
        # sweep
        ("sweep-directory", ["sweep", "{a_dir}", "--out", "{root}/s1"]),
        ("sweep-binary", ["sweep", "{binary.toml}", "--out", "{root}/s2"]),
        ("sweep-empty-file", ["sweep", "{empty_sweep.toml}", "--out", "{root}/s3"]),
        ("sweep-base-only", ["sweep", "{base_only.toml}", "--out", "{root}/s4"]),
        ("sweep-axis-not-a-list", ["sweep", "{no_list.toml}", "--out", "{root}/s5"]),
        ("sweep-set-an-axis", ["sweep", "{sweep.toml}", "--out", "{root}/s6",
                               *s, "protocol.theta=40"]),
        ("sweep-not-a-url", ["sweep", "{sweep.toml}", "--out", "{root}/s7",
                             "--scheduler", "not a url"]),
        ("sweep-url-no-port", ["sweep", "{sweep.toml}", "--out", "{root}/s8",
                               "--scheduler", "tcp://"]),
        ("sweep-out-is-a-file", ["sweep", "{sweep.toml}", "--out", "{a_file}"]),
        ("sweep-workers-0", ["sweep", "{sweep.toml}", "--out", "{root}/s9", "--workers", "0"]),
        ("sweep-bad-set", ["sweep", "{sweep.toml}", "--out", "{root}/s10",
                           *s, "grains.count=-1"]),
        ("sweep-out-name-too-long", ["sweep", "{sweep.toml}", "--out", "{root}/" + LONG_NAME]),
        # crosscheck
        ("crosscheck-binary", ["crosscheck", "{binary.toml}"]),
        ("crosscheck-directory", ["crosscheck", "{a_dir}"]),
        ("crosscheck-bad-friction", ["crosscheck", *s, "material.mu_g=-1"]),
        ("crosscheck-time-step", ["crosscheck", *s, "protocol.timestep=1"]),
        # plot
        ("plot-missing", ["plot", "{root}/missing-sweep"]),
        ("plot-a-file", ["plot", "{a_file}"]),
        ("plot-garbage-results", ["plot", "{plot_garbage}"]),
        ("plot-header-only-results", ["plot", "{plot_header}"]),
        ("plot-no-index", ["plot", "{plot_no_index}"]),
        ("plot-name-too-long", ["plot", "{root}/" + LONG_NAME]),
        ("no-such-command", ["frobnicate"]),
    ]  # fmt: skip


BAD_INPUTS = bad_inputs()


def _names(path: Path) -> list[str]:
    """The files of a directory but its lock file (taking the lock creates it)."""
    return sorted(p.name for p in path.iterdir() if p.name != rundir.LOCK)


def test_the_fuzz_covers_every_subcommand_with_at_least_40_inputs():
    commands = {argv[0] for _, argv in BAD_INPUTS}
    assert {"deck", "run", "analyze", "sweep", "crosscheck", "plot"} <= commands
    assert len(BAD_INPUTS) >= 40


@pytest.fixture
def nothing_runs(monkeypatch):
    """Bad input is refused before anything runs: running anything fails the test."""

    def refuse(*args, **kwargs):
        raise AssertionError("bad input reached a run")

    from lammps_heap import crosscheck

    monkeypatch.setattr(sw.execution, "execute_jobs", refuse)
    monkeypatch.setattr(engine.HeapRun, "execute", refuse)
    monkeypatch.setattr(crosscheck, "crosscheck_report", refuse)


@pytest.mark.parametrize(("name", "argv"), BAD_INPUTS, ids=[n for n, _ in BAD_INPUTS])
def test_bad_input_exits_2_with_one_line_and_no_traceback(bad, name, argv, capsys, nothing_runs):
    args = [re.sub(r"\{([\w.]+)\}", lambda m: str(bad[m.group(1)]), a) for a in argv]
    before = {p: _names(p) for p in bad.values() if p.is_dir()}
    _expect_clean_error(args, capsys)
    # bad input never changes a run directory it was pointed at
    for path, names in before.items():
        if path.name in ("wrong_shape", "wrong_fields", "no_deck", "finished_damaged", "done"):
            assert _names(path) == names, name


def test_a_refused_resume_says_what_it_found_and_what_to_do(bad, capsys, nothing_runs):
    line = _expect_clean_error(["run", "--resume", str(bad["finished_damaged"])], capsys)
    assert "summary.json" in line and "final.restart" in line and "--force" in line
    line = _expect_clean_error(["run", "--resume", str(bad["no_deck"])], capsys)
    assert "deck.lmp" in line and "lammps-heap deck" in line
    line = _expect_clean_error(["run", "--resume", str(bad["wrong_shape"])], capsys)
    assert "state.json" in line and "checkpoint.20000.restart" in line and "--force" in line


def test_messages_name_the_rule(bad, capsys, nothing_runs):
    line = _expect_clean_error(
        [
            "sweep",
            str(bad["sweep.toml"]),
            "--out",
            str(bad["root"] / "s20"),
            "--set",
            "protocol.theta=40",
        ],
        capsys,
    )
    assert "protocol.theta" in line and "axis" in line
    line = _expect_clean_error(["sweep", str(bad["empty_sweep.toml"])], capsys)
    assert "no [axes]" in line
    line = _expect_clean_error(["analyze", str(bad["ragged.csv"])], capsys)
    assert "line 2" in line
    line = _expect_clean_error(["analyze", str(bad["neg_err.csv"])], capsys)
    assert "vx_err" in line and ">= 0" in line
    line = _expect_clean_error(["analyze", str(bad["one_y.csv"])], capsys)
    assert "1 distinct y" in line and "4 or more depths" in line
    assert not (bad["root"] / "s20").exists()


def test_an_over_long_file_name_names_the_argument_and_the_limit(bad, capsys, nothing_runs):
    out = str(bad["root"] / LONG_NAME)
    line = _expect_clean_error(["run", str(TINY), "--out", out], capsys)
    assert "argument --out" in line and "300 bytes" in line and "at most 255 bytes" in line
    line = _expect_clean_error(["deck", "-o", str(bad["root"]) + "/a" * 3000], capsys)
    assert "argument -o/--output" in line and "at most 4096 bytes" in line


def test_a_toml_file_with_a_byte_order_mark_is_read(tmp_path):
    """Some editors start a UTF-8 file with a byte-order mark: configs and sweeps still load."""
    config, sweep = tmp_path / "bom.toml", tmp_path / "bom-sweep.toml"
    config.write_bytes(BOM + TINY.read_bytes())
    sweep.write_bytes(BOM + SWEEP_TEXT.encode())
    assert load_config(config) == load_config(TINY)
    assert [p.key for p in sw.load_sweep(sweep).points] == [
        p.key for p in sw.sweep_from_dict(tomllib.loads(SWEEP_TEXT)).points
    ]
    assert cli.main(["deck", str(config), "-o", str(tmp_path / "deck.lmp")]) == 0


def test_sweep_set_on_an_axis_or_a_point_key_is_refused():
    data = {"axes": {"protocol.theta": [30, 34]}, "points": [{"material.mu_w": 0.3}]}
    for text in ("protocol.theta=20", "material.mu_w=1"):
        with pytest.raises(ConfigError, match="varies in the sweep"):
            sw.sweep_from_dict(data, [text])
    assert len(sw.sweep_from_dict(data, ["material.mu_g=0.5"]).points) == 2


def test_an_empty_sweep_is_refused_but_replicas_alone_are_a_sweep():
    for data in ({}, {"base": {"grains": {"count": 80}}}, {"points": [{}]}, {"axes": {}}):
        with pytest.raises(ConfigError, match="nothing to sweep"):
            sw.sweep_from_dict(data)
    assert len(sw.sweep_from_dict({"axes": {"replicas": 3}}).points) == 3


# ------------------------------------------------------------------------- processes
def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lammps_heap", *args], capture_output=True, text=True,
        timeout=120, **kw,
    )  # fmt: skip


@pytest.mark.slow
def test_bad_input_through_the_real_command_line(bad):
    for args in (["deck", str(bad["binary.toml"])], ["sweep", str(bad["a_dir"])],
                 ["analyze", str(bad["ragged.csv"])], ["deck", "--bogus"]):  # fmt: skip
        result = _cli(*args)
        lines = _stderr_lines(result.stderr)
        assert result.returncode == 2, result.stderr
        assert len(lines) == 1 and lines[0].startswith("lammps-heap: error: "), result.stderr
        assert "Traceback" not in result.stderr


# From about 0.1 s on the package's own code runs (its imports, the lock, the deck, LAMMPS);
# before that is the interpreter's start-up, which no code of ours can answer (measured:
# a KeyboardInterrupt traceback from runpy or site in 2 of 200 starts at 0.08-0.17 s; none
# in 280 at 0.15-0.8 s: lammps_heap._interrupt). On a loaded machine the start-up takes
# longer (a traceback from site at 0.15 s with load 4 on 2 cores), so the delays count from
# the end of a bare interpreter's start-up measured here and now.
@pytest.fixture(scope="module")
def interpreter_startup() -> float:
    """Seconds a bare `python -c pass` takes here (the fastest of 3)."""
    times = []
    for _ in range(3):
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        times.append(time.monotonic() - t0)
    return min(times)


@pytest.mark.lammps
@pytest.mark.parametrize("delay", [0.12, 0.3, 0.5, 0.8])
def test_ctrl_c_in_the_first_fraction_of_a_second_is_a_clean_exit(
    tmp_path, delay, interpreter_startup
):
    out = tmp_path / "r"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "run", str(TINY), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(interpreter_startup + delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    # clean: exit 130 and one line saying so (after the configuration's warnings, if it
    # got that far), no traceback
    assert proc.returncode == 130, (proc.returncode, err)
    lines = [line for line in err.splitlines() if not line.startswith("lammps-heap: warning:")]
    assert lines == ["lammps-heap: interrupted"], err
    # and the run directory, if it was made, holds nothing half done: no live lock, and
    # nothing run (pending) or a run that resumes (interrupted; summary.json says so)
    if out.exists():
        found = rundir.inspect(out)
        assert found.status in ("pending", "interrupted"), found
        summary = rundir.read_json(out / "summary.json")
        assert summary is None or summary["status"] == "interrupted"


@pytest.mark.lammps
@pytest.mark.slow
def test_sigterm_to_the_parent_of_two_ranks_stops_the_ranks(tmp_path):
    import psutil

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lammps_heap", "run", str(TINY), "--out", str(out), "--quiet",
         "--ranks", "2", "--set", "steady.mode=fixed",
         "--set", "protocol.transient_steps=4000000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # The pile is built on one rank in the parent; the ranks start after it, from the
    # tilt on: wait until they run (their grid in the log).
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        log = out / "log.lammps"
        if log.exists() and "2 by 1 by 1" in log.read_text(errors="replace"):
            break
        time.sleep(0.1)
    family = psutil.Process(proc.pid).children(recursive=True)
    assert any("--execute" in " ".join(p.cmdline()) for p in family)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    _, alive = psutil.wait_procs(family, timeout=60)
    assert alive == [], [p.cmdline() for p in alive]
    assert rundir.read_json(out / "summary.json")["status"] == "interrupted"
    assert not rundir.is_locked(out)
