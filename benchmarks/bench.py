"""Benchmarks of lammps-heap, run by hand (not in CI); results go to benchmarks/results/.

    python benchmarks/bench.py kernels  [--steps N] [--repeats R]   the heap deck's kernels
    python benchmarks/bench.py wrapper  [--steps N]                 lammps-heap run vs lmp -in
    python benchmarks/bench.py instructions [--steps N]             the kernels under callgrind
    python benchmarks/bench.py analysis                             reading and fitting a run
    python benchmarks/bench.py coarse-grain [--run-dir DIR] [--width W]  kernel coarse graining
    python benchmarks/bench.py sweep                                quick sweep, 1 vs 2 workers
    python benchmarks/bench.py pile [--repeats R]                   3 angles, one pile: shared
    python benchmarks/bench.py parallel [--steps N] [--repeats R]   a lone point: ranks or threads
    python benchmarks/bench.py dask-idle [--repeats R]              a sweep's own CPU beside a point

The machines are shared and noisy, so every figure is a ratio against a baseline measured
in the same invocation, the variants interleaved (A B C A B C ...) and the median taken.
LAMMPS's own timing breakdown (Pair, Neigh, Comm, Output, Modify, Other; seconds of the
timed run) comes from the log of each timed run.

``kernels`` needs a dense flowing heap: it makes one per mass model the first time (the
package's deck, 1500 grains at 40 degrees: settle 4e5, flow 2.5e5 steps, ~2-4 minutes) in
benchmarks/work/ and then times every variant from that same restart: the deck of each
kernel (material.kernel) read back onto the restart the way the engine resumes a run,
and a 3D chute-flow reference with pair gran/hooke/history (benchmarks/chute.lmp, the
style of LAMMPS's bench/in.chute) as the kernel's upper reference in Matom-step/s.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import lammps_heap  # first: it preloads the MPI library the lammps module needs

HERE = Path(__file__).resolve().parent
WORK = HERE / "work"
RESULTS = HERE / "results"
SECTIONS = ("Pair", "Neigh", "Comm", "Output", "Modify", "Other")
STATE_SETTINGS = [
    "grains.count=1500", "protocol.theta=40", "protocol.settle_steps=400000",
    "protocol.transient_steps=250000", "protocol.average_steps=50000",
    "protocol.restart_every=0", "steady.mode=fixed", "steady.max_transient_steps=250000",
    "output.dump_every=0",
]  # fmt: skip


def timing_breakdown(log_text: str) -> dict[str, float]:
    """Seconds per section of the last ``MPI task timing breakdown`` of a LAMMPS log."""
    block = log_text.rsplit("MPI task timing breakdown", 1)[-1]
    out = {}
    for name in SECTIONS:
        m = re.search(rf"^{name}\s*\|\s*(?:[\d.e+-]+\s*\|\s*)?([\d.e+-]+)", block, re.M)
        if m:
            out[name] = float(m.group(1))
    return out


def machine() -> dict[str, str]:
    try:
        from importlib.metadata import version

        lmp_version = version("lammps")
    except Exception:  # pragma: no cover
        lmp_version = "unknown"
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "host": platform.node(),
        "cpu": cpu,
        "python": platform.python_version(),
        "lammps": lmp_version,
        "lammps_heap": lammps_heap.__version__,
    }


def save(name: str, data: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({"machine": machine(), **data}, indent=1) + "\n")
    print(f"wrote {path}")
    return path


# ------------------------------------------------------------------ kernels
def dense_state(mass_model: str) -> Path:
    """The final restart of a dense flowing heap of this mass model (made if missing)."""
    from lammps_heap.config import load_config

    run_dir = WORK / f"state-{mass_model}"
    restart = run_dir / "final.restart"
    if restart.exists():
        return restart
    print(f"making the dense flowing state for {mass_model} in {run_dir} (a few minutes)")
    config = load_config(None, [*STATE_SETTINGS, f"material.mass_model={mass_model}"])
    summary = lammps_heap.run_point(config, run_dir, force=True, verbose=False, figures=False)
    if summary["status"] != "done":
        raise SystemExit(f"state run ended {summary['status']}: {summary['message']}")
    return restart


def restart_setup(config, restart: Path) -> list[str]:
    """The commands that put a deck's definitions (contact law, walls, fixes, computes,
    profile sampling) onto a restart of the tilted heap, as the engine resumes a run in
    the measure stage: the deck's grid (BEFORE_RESTART_COMMANDS), read_restart, then the
    commands it replays."""
    from lammps_heap.deck import render_deck, split_stages
    from lammps_heap.engine import BEFORE_RESTART_COMMANDS, REPLAY_COMMANDS, deck_commands

    stages = split_stages(render_deck(config))
    commands = [c for name in ("build", "settle", "glue", "pretilt", "tilt", "flow", "measure")
                for c in deck_commands(stages[name])]  # fmt: skip
    return [
        *(c for c in deck_commands(stages["build"]) if c.split()[0] in BEFORE_RESTART_COMMANDS),
        f"read_restart {restart}",
        *(c for c in commands if c.split()[0] in REPLAY_COMMANDS),
    ]


def time_lammps(setup: list[str], steps: int, log: Path, warmup: int = 1000) -> dict:
    """Run ``setup``, ``warmup`` steps, then ``steps`` timed: steps/s and the breakdown."""
    from lammps import lammps  # loadable: importing lammps_heap preloaded libmpi

    cwd = os.getcwd()
    os.chdir(log.parent)  # the deck's own output files (profiles.dat, ...) land in WORK
    lmp = lammps(cmdargs=["-log", str(log), "-screen", "none", "-nocite"])
    try:
        for command in setup:
            lmp.command(command)
        lmp.command(f"run {warmup}")
        t0 = time.perf_counter()
        lmp.command(f"run {steps}")
        wall = time.perf_counter() - t0
        natoms = int(lmp.get_natoms())
    finally:
        lmp.close()
        os.chdir(cwd)
    return {
        "steps_per_s": steps / wall,
        "matom_steps_per_s": natoms * steps / wall / 1e6,
        "atoms": natoms,
        "breakdown_s": timing_breakdown(log.read_text()),
    }


def heap_setup(model: str, kernel: str) -> list[str]:
    """The heap's deck with this mass model and kernel, put onto its dense flowing state."""
    from lammps_heap.config import load_config

    config = load_config(
        None, [*STATE_SETTINGS, f"material.mass_model={model}", f"material.kernel={kernel}"]
    )
    return restart_setup(config, dense_state(model))


def medians(results: list[dict]) -> dict:
    """A variant's repeats (time_lammps results): every steps/s and Matom-step/s, their
    medians and the median timing breakdown."""
    return {
        "steps_per_s_all": [x["steps_per_s"] for x in results],
        "steps_per_s_median": statistics.median(x["steps_per_s"] for x in results),
        "matom_steps_per_s_all": [x["matom_steps_per_s"] for x in results],
        "matom_steps_per_s_median": statistics.median(x["matom_steps_per_s"] for x in results),
        "breakdown_s_median": {
            k: statistics.median(x["breakdown_s"].get(k, 0.0) for x in results) for k in SECTIONS
        },
        "atoms": results[0]["atoms"],
    }


def kernel_variants() -> dict[str, list[str]]:
    """Variant name -> its setup commands."""
    variants = {}
    for model, kernels in (("equal_mass", ("granular", "hooke_history")),
                           ("constant_density", ("granular",))):  # fmt: skip
        for kernel in kernels:
            variants[f"{model}/{kernel}"] = heap_setup(model, kernel)
    chute = (HERE / "chute.lmp").read_text().splitlines()
    variants["chute reference (3D, gran/hooke/history)"] = [
        line for line in chute if line.strip() and not line.lstrip().startswith("#")
    ]
    return variants


def bench_kernels(steps: int, repeats: int) -> dict:
    variants = kernel_variants()
    WORK.mkdir(exist_ok=True)
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    for r in range(repeats):
        for name, setup in variants.items():
            log = WORK / ("kernel-" + re.sub(r"\W+", "_", name) + ".log")
            # the chute reference (32000 grains) settles from a lattice: a warm-up first,
            # and a tenth of the steps (its Matom-step/s is what is compared)
            chute = name.startswith("chute")
            res = time_lammps(setup, steps // 10 if chute else steps, log,
                              warmup=2000 if chute else 1000)  # fmt: skip
            runs[name].append(res)
            print(f"[{r + 1}/{repeats}] {name:45s} {res['steps_per_s']:8.0f} steps/s  "
                  + "  ".join(f"{k} {v:.2f}" for k, v in res["breakdown_s"].items()),
                  flush=True)  # fmt: skip
    table = {name: medians(results) for name, results in runs.items()}
    base = table["equal_mass/granular"]["steps_per_s_median"]
    for row in table.values():
        row["ratio_to_equal_mass_granular"] = row["steps_per_s_median"] / base
    print(f"\nratios to equal_mass/granular (median of {repeats}, {steps} steps each):")
    for name, row in table.items():
        print(f"  {name:45s} {row['ratio_to_equal_mass_granular']:5.2f}x  "
              f"({row['steps_per_s_median']:.0f} steps/s, "
              f"{row['matom_steps_per_s_median']:.2f} Matom-step/s)")  # fmt: skip
    return {"steps": steps, "repeats": repeats, "variants": table}


def bench_chute(lammps_bench: Path, steps: int, repeats: int) -> dict:
    """LAMMPS's own bench/in.chute (32 000 grains read from its data.chute, 3D,
    gran/hooke/history; ``lammps_bench`` is a LAMMPS source tree's bench/ directory,
    which the wheel does not ship) against the heap's deck on its dense flowing state
    (equal_mass, the default hooke_history kernel), interleaved, in Matom-step/s: how
    close the heap's per-grain cost comes to LAMMPS's own granular benchmark. in.chute
    runs a tenth of ``steps`` (it has 12 times the grains)."""
    deck = (lammps_bench / "in.chute").read_text().splitlines()
    data = lammps_bench / "data.chute"
    if not data.exists():
        raise SystemExit(f"{data}: missing (LAMMPS's bench/data.chute is needed)")
    chute = [line.replace("data.chute", str(data.resolve())) for line in deck
             if line.split() and not line.startswith("#") and line.split()[0] != "run"]  # fmt: skip
    # (setup, steps timed, warm-up steps)
    variants = {
        "LAMMPS bench/in.chute": (chute, steps // 10, 200),
        "heap (hooke_history)": (heap_setup("equal_mass", "hooke_history"), steps, 1000),
    }
    WORK.mkdir(exist_ok=True)
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    for r in range(repeats):
        for name, (setup, n, warmup) in variants.items():
            log = WORK / ("chute-" + re.sub(r"\W+", "_", name) + ".log")
            res = time_lammps(setup, n, log, warmup=warmup)
            runs[name].append(res)
            print(
                f"[{r + 1}/{repeats}] {name:28s} {res['matom_steps_per_s']:6.2f} Matom-step/s "
                f"({res['steps_per_s']:.0f} steps/s, {res['atoms']} grains)",
                flush=True,
            )
    table = {name: medians(results) for name, results in runs.items()}
    pairs = [h["matom_steps_per_s"] / c["matom_steps_per_s"]
             for h, c in zip(runs["heap (hooke_history)"], runs["LAMMPS bench/in.chute"],
                             strict=True)]  # fmt: skip
    ratio = statistics.median(pairs)
    print(
        f"heap / in.chute per grain-step: {ratio:.2f} (pairs: "
        + ", ".join(f"{x:.2f}" for x in pairs)
        + ")"
    )
    return {"steps": steps, "repeats": repeats, "variants": table, "heap_over_chute": ratio,
            "pairs": pairs}  # fmt: skip


# ------------------------------------------------------------------ instructions
def run_variant(name: str, steps: int) -> None:
    """Run one kernel variant (setup, 500 warm-up steps, ``steps``): the target that
    ``instructions`` runs under callgrind."""
    from lammps import lammps

    setup = kernel_variants()[name]
    WORK.mkdir(exist_ok=True)
    os.chdir(WORK)
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    for command in setup:
        lmp.command(command)
    lmp.command("run 500")
    if steps:
        lmp.command(f"run {steps}")
    lmp.close()


def _callgrind(name: str, steps: int) -> tuple[int, dict[str, int]]:
    """Instructions of one variant run under valgrind's callgrind: the total and, per
    function, the self cost of the heaviest ones."""
    out = WORK / f"callgrind-{re.sub(r'[^A-Za-z0-9]+', '_', name)}-{steps}.out"
    subprocess.run(
        ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable,
         str(Path(__file__)), "_variant", name, str(steps)],
        check=True, capture_output=True,
    )  # fmt: skip
    text = subprocess.run(["callgrind_annotate", str(out)], check=True, capture_output=True,
                          text=True).stdout  # fmt: skip
    total = int(re.search(r"([\d,]+) \(100.0%\)\s+PROGRAM TOTALS", text).group(1).replace(",", ""))
    functions = {}
    for m in re.finditer(
        r"^\s*([\d,]+) \(\s*[\d.]+%\)\s+\S*?:(?:LAMMPS_NS::)?([^\s(]+)", text, re.M
    ):
        functions[m.group(2)] = int(m.group(1).replace(",", ""))
    return total, functions


def bench_instructions(steps: int) -> dict:
    """Instructions per step of each kernel variant, counted by callgrind: repeatable
    whatever else the machine is doing (the same binary, input and environment give the
    same count). Each variant runs twice, with ``steps`` and with none, and the difference
    is the cost of the steps."""
    table = {}
    for name in kernel_variants():
        if name.startswith("chute"):
            continue
        total, functions = _callgrind(name, steps)
        base, base_functions = _callgrind(name, 0)
        per_step = (total - base) / steps
        loop = {k: (v - base_functions.get(k, 0)) / steps for k, v in functions.items()}
        top = dict(sorted(loop.items(), key=lambda kv: -kv[1])[:12])
        table[name] = {"instructions_per_step": per_step, "top_functions_per_step": top}
        print(f"{name:30s} {per_step / 1e6:8.2f} M instructions/step", flush=True)
    base = table["equal_mass/granular"]["instructions_per_step"]
    for name, row in table.items():
        row["ratio_to_equal_mass_granular"] = base / row["instructions_per_step"]
        print(f"  {name:30s} {row['ratio_to_equal_mass_granular']:.2f}x fewer instructions")
    return {"steps": steps, "variants": table}


# ------------------------------------------------------------------ wrapper
def bench_wrapper(steps: int) -> dict:
    """The same deck and steps through ``lammps-heap run`` (chunked runs, monitoring,
    steady checks off: steady.mode = fixed) and through a stock ``lmp -in deck.lmp``."""
    from lammps_heap.config import load_config
    from lammps_heap.deck import write_deck

    settings = ["grains.count=1000", "protocol.theta=34", f"protocol.settle_steps={steps}",
                f"protocol.transient_steps={steps}", f"protocol.average_steps={steps}",
                "protocol.restart_every=0", "steady.mode=fixed",
                f"steady.max_transient_steps={steps}"]  # fmt: skip
    config = load_config(None, settings)
    WORK.mkdir(exist_ok=True)
    lmp_dir = WORK / "wrapper-lmp"
    lmp_dir.mkdir(exist_ok=True)
    deck = write_deck(config, lmp_dir / "deck.lmp")
    lmp = Path(sys.executable).parent / "lmp"
    out: dict[str, list[float]] = {"lmp -in": [], "lammps-heap run": []}
    for _ in range(2):
        t0 = time.perf_counter()
        subprocess.run([str(lmp), "-in", str(deck)], cwd=lmp_dir, check=True,
                       capture_output=True)  # fmt: skip
        out["lmp -in"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "lammps_heap", "run", "--out", str(WORK / "wrapper-run"),
             "--force", "--quiet", *[w for s in settings for w in ("--set", s)]],
            check=True, capture_output=True,
        )  # fmt: skip
        out["lammps-heap run"].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in out.items()}
    overhead = med["lammps-heap run"] / med["lmp -in"] - 1
    print(f"lmp -in {med['lmp -in']:.1f} s, lammps-heap run {med['lammps-heap run']:.1f} s: "
          f"overhead {overhead:+.1%} ({3 * steps} steps, 1000 grains)")  # fmt: skip
    return {"steps_total": 3 * steps, "wall_s": out, "overhead": overhead}


# ------------------------------------------------------------------ analysis
def bench_estimators(run_dir: Path, repeats: int) -> dict:
    """analyze_run_dir of a copy of ``run_dir`` with the statistical inefficiencies of
    mean_and_error computed at once (the package's) and with pymbar one series at a time
    (before 2026-12-17), interleaved; the two give the same analysis bit for bit."""
    import shutil
    import tempfile

    import numpy as np

    from lammps_heap import analysis
    from lammps_heap.analysis import stats

    vectorised = stats.statistical_inefficiencies

    def one_by_one(samples: np.ndarray) -> np.ndarray:
        samples = np.asarray(samples, dtype=float)
        return np.array([stats.statistical_inefficiency(samples[:, j])
                         for j in range(samples.shape[1])])  # fmt: skip

    times: dict[str, list[float]] = {"pymbar one by one": [], "at once": []}
    found = {}
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "run"
        shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("*.restart", "run.lock"))
        analysis.analyze_run_dir(copy)  # warm: imports, file cache
        for _ in range(repeats):
            for name, estimator in (("pymbar one by one", one_by_one), ("at once", vectorised)):
                stats.statistical_inefficiencies = estimator
                t0 = time.perf_counter()
                found[name] = json.dumps(
                    analysis.analyze_run_dir(copy).to_dict(), sort_keys=True, default=str
                )  # NaN == NaN here
                times[name].append(time.perf_counter() - t0)
        stats.statistical_inefficiencies = vectorised
    ratio = float(np.median(times["pymbar one by one"]) / np.median(times["at once"]))
    for name, values in times.items():
        print(f"{name}: " + ", ".join(f"{v:.2f}" for v in values) + " s")
    print(f"ratio (medians): {ratio:.2f}; the same analysis: "
          f"{found['pymbar one by one'] == found['at once']}")  # fmt: skip
    return {"run_dir": str(run_dir), "times_s": times, "ratio": ratio,
            "same_result": found["pymbar one by one"] == found["at once"]}  # fmt: skip


def bench_analysis() -> dict:
    """Reading and fitting one run directory; reading its snapshots per frame and grain."""
    from lammps_heap import analysis
    from lammps_heap.outputs import read_snapshots

    run_dir = WORK / "state-equal_mass"
    if not (run_dir / "profiles.dat").exists():
        dense_state("equal_mass")
    # the state run has no snapshots; make a short one with snapshots for the reader
    snap_dir = WORK / "analysis-run"
    if not (snap_dir / "grains.dump").exists():
        from lammps_heap.config import load_config

        config = load_config(None, ["grains.count=1000", "protocol.settle_steps=100000",
                                    "protocol.transient_steps=50000",
                                    "protocol.average_steps=200000", "protocol.restart_every=0",
                                    "steady.mode=fixed", "steady.max_transient_steps=50000",
                                    "output.dump_every=5000"])  # fmt: skip
        lammps_heap.run_point(config, snap_dir, force=True, verbose=False, figures=False)
    t0 = time.perf_counter()
    result = analysis.analyze_run_dir(snap_dir)
    analyse_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    frames = read_snapshots(snap_dir / "grains.dump", 0, 10**12)
    read_s = time.perf_counter() - t0
    grains = sum(len(f) for f in frames)
    print(f"analyze_run_dir: {analyse_s:.2f} s ({result.n_blocks} blocks, "
          f"{result.n_snapshots} snapshots); snapshots: {len(frames)} frames in "
          f"{read_s:.2f} s, {read_s / len(frames) * 1e3:.1f} ms/frame, "
          f"{read_s / grains * 1e6:.2f} us/grain")  # fmt: skip
    return {"analyze_run_dir_s": analyse_s, "n_blocks": result.n_blocks,
            "n_snapshots": result.n_snapshots, "snapshot_frames": len(frames),
            "snapshot_read_s": read_s, "us_per_grain": read_s / grains * 1e6}  # fmt: skip


# ------------------------------------------------------------------ coarse graining
def bench_coarse_grain(run_dir: Path | None, width: float) -> dict:
    """Kernel coarse graining of a run made with output.contacts = true: reading the
    window's snapshots and contacts, the per-frame fields (frames and contacts per second),
    the window averages with errors, and the whole analyze --coarse-grain. Without
    --run-dir, a short 1000-grain run is made in benchmarks/work/cg-run (a few minutes)."""
    import numpy as np

    from lammps_heap.analysis import coarse_grain as cg
    from lammps_heap.analysis import measure
    from lammps_heap.config import load_config
    from lammps_heap.outputs import read_snapshots

    if run_dir is None:
        run_dir = WORK / "cg-run"
        if not (run_dir / "contacts.dump").exists():
            settings = [
                "grains.count=1000", "protocol.settle_steps=100000",
                "protocol.transient_steps=50000", "protocol.average_steps=200000",
                "protocol.restart_every=0", "steady.mode=fixed", "output.dump_every=5000",
                "output.contacts=true",
            ]  # fmt: skip
            config = load_config(None, settings)
            lammps_heap.run_point(config, run_dir, force=True, verbose=False, figures=False)
    config = load_config(run_dir / "config.toml")
    analysis = measure.analyze_run_dir(run_dir)
    window = analysis.window
    assert window is not None
    t0 = time.perf_counter()
    snapshots = read_snapshots(run_dir / "grains.dump", *window)
    read_grains_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    contacts = measure.read_contact_window(run_dir, window, snapshots)
    read_contacts_s = time.perf_counter() - t0
    n_contacts = sum(len(c) for c in contacts.values())
    m = config.material
    law = cg.ContactLaw(m.k_n, m.restitution, m.mu_g, config.protocol.timestep,
                        config.geometry.length)  # fmt: skip
    y = analysis.profiles["y"].to_numpy()
    kernel = cg.Kernel("gaussian", width)
    t0 = time.perf_counter()
    frames = [
        cg.coarse_grain_frame(
            s,
            contacts[s.attrs["step"]],
            y,
            kernel,
            config.geometry.length,
            config.geometry.gap,
            law,
            s.attrs["step"],
        )
        for s in snapshots
    ]
    fields_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cg.average_frames(frames, y, kernel, n_contacts)
    average_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    measure.analyze_run_dir(run_dir, kernel=kernel)
    analyze_s = time.perf_counter() - t0
    out = {
        "run_dir": str(run_dir), "width": width, "frames": len(frames),
        "grains_per_frame": float(np.mean([len(s) for s in snapshots])),
        "contacts_per_frame": n_contacts / len(frames), "depths": len(y),
        "read_snapshots_s": read_grains_s, "read_contacts_s": read_contacts_s,
        "fields_s": fields_s, "frames_per_s": len(frames) / fields_s,
        "contacts_per_s": n_contacts / fields_s, "average_s": average_s,
        "analyze_coarse_grain_s": analyze_s,
    }  # fmt: skip
    print(f"{len(frames)} frames of {out['grains_per_frame']:.0f} grains and "
          f"{out['contacts_per_frame']:.0f} contacts on {len(y)} depths: fields "
          f"{out['frames_per_s']:.1f} frames/s ({out['contacts_per_s']:.3g} contacts/s); "
          f"reading {read_grains_s:.1f} s (snapshots) + {read_contacts_s:.1f} s (contacts); "
          f"averaging {average_s:.1f} s; analyze --coarse-grain {analyze_s:.1f} s")  # fmt: skip
    return out


# ------------------------------------------------------------------ sweep scaling
def bench_sweep() -> dict:
    """The quick sweep (examples/sweep-quick.toml) with 1 and with 2 workers."""
    root = HERE.parent
    out: dict[str, float] = {}
    for workers in (1, 2):
        store = WORK / f"sweep-quick-{workers}"
        subprocess.run(["rm", "-rf", str(store)], check=True)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "lammps_heap", "sweep", str(root / "examples/sweep-quick.toml"),
             "--out", str(store), "--workers", str(workers), "--quiet"],
            check=True, capture_output=True,
        )  # fmt: skip
        out[f"{workers} workers"] = time.perf_counter() - t0
        print(f"{workers} workers: {out[f'{workers} workers']:.0f} s", flush=True)
    speedup = out["1 workers"] / out["2 workers"]
    print(f"speed-up with 2 workers: {speedup:.2f}x")
    return {"wall_s": out, "speedup": speedup}


# ------------------------------------------------------------------ shared settle
# Three angles of one small pile (tests/data/tiny.toml, the tests' 80-grain heap: settle
# 1.6e5 steps, then a fixed protocol of 3e4 steps): issue 20's example.
TINY = HERE.parent / "tests" / "data" / "tiny.toml"


def pile_sweep() -> str:
    """tiny.toml as the [base] of a sweep of three angles, with the fixed protocol."""
    lines = [("[base." + line[1:] if line.startswith("[") else line)
             for line in TINY.read_text().splitlines()
             if not line.startswith("#") and not line.startswith("theta")]  # fmt: skip
    return "\n".join([*lines, "[base.steady]", 'mode = "fixed"', "[axes]",
                      "protocol.theta = [30.0, 32.0, 34.0]", ""])  # fmt: skip


def bench_pile(repeats: int) -> dict:
    """The three-angle sweep on one worker with the shared settle and without
    (--no-share-settle), interleaved; wall time of the whole command and the points' own
    LAMMPS stage times (summary.json)."""
    WORK.mkdir(parents=True, exist_ok=True)
    sweep_file = WORK / "pile.toml"
    sweep_file.write_text(pile_sweep())
    variants = {"shared": [], "straight": ["--no-share-settle"]}
    wall: dict[str, list[float]] = {name: [] for name in [*variants, "one by one"]}
    settle: dict[str, list[float]] = {name: [] for name in variants}
    runs_s: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(repeats):
        # the baseline: the three points as three `lammps-heap run` commands, each
        # with its analysis and pictures, as a user runs them one by one
        t0 = time.perf_counter()
        for theta in (30.0, 32.0, 34.0):
            run_dir = WORK / f"pile-one-{theta:g}"
            subprocess.run(
                [sys.executable, "-m", "lammps_heap", "run", str(TINY), "--out", str(run_dir),
                 "--force", "--quiet", "--set", f"protocol.theta={theta:g}",
                 "--set", "steady.mode=fixed"],
                check=True, capture_output=True,
            )  # fmt: skip
        wall["one by one"].append(time.perf_counter() - t0)
        print(f"one by one: {wall['one by one'][-1]:.1f} s", flush=True)
        for name, flags in variants.items():
            store = WORK / f"pile-{name}"
            subprocess.run(["rm", "-rf", str(store)], check=True)
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "lammps_heap", "sweep", str(sweep_file), "--out",
                 str(store), "--workers", "1", "--quiet", *flags],
                check=True, capture_output=True,
            )  # fmt: skip
            wall[name].append(time.perf_counter() - t0)
            # the settle LAMMPS ran: once in the pile, or once in every point
            runs = list((store / "piles").glob("*")) if name == "shared" else []
            runs = runs or list((store / "points").glob("*"))
            settle[name].append(sum(
                json.loads((d / "summary.json").read_text())["timings"]["stages"]["settle"][
                    "wall_time_s"] for d in runs
            ))  # fmt: skip
            # every run process's own wall time (summary.json): the pile's and the points'
            dirs = [*(store / "piles").glob("*"), *(store / "points").glob("*")]
            runs_s[name].append(sum(
                json.loads((d / "summary.json").read_text())["timings"]["wall_time_s"]
                for d in dirs
            ))  # fmt: skip
            print(f"{name}: {wall[name][-1]:.1f} s (runs {runs_s[name][-1]:.1f} s, settling "
                  f"{settle[name][-1]:.1f} s)", flush=True)  # fmt: skip
    median = {name: statistics.median(v) for name, v in wall.items()}
    ratio = median["straight"] / median["shared"]
    against_runs = median["one by one"] / median["shared"]
    print(f"median: shared {median['shared']:.1f} s, straight {median['straight']:.1f} s: "
          f"{ratio:.2f}x; one by one {median['one by one']:.1f} s: "
          f"{against_runs:.2f}x")  # fmt: skip
    return {"wall_s": wall, "runs_s": runs_s, "settle_s": settle, "median_s": median,
            "speedup": ratio, "speedup_against_runs": against_runs}  # fmt: skip


# ------------------------------------------------------------------ a lone point's cores
# The paper's pile (2670 grains, 100 d, mu_w 1 at 64 deg: the replicas' configuration),
# flowing: settled 6e5 steps and tilted for 1e5, the state every variant starts from.
PAPER_SETTINGS = [
    "grains.pile_height=100", "material.mu_w=1.0", "protocol.theta=64",
    "protocol.settle_steps=600000", "protocol.transient_steps=100000",
    "protocol.average_steps=50000", "protocol.restart_every=0", "steady.mode=fixed",
    "steady.settled_energy=0", "steady.target_rel_error=0", "output.dump_every=0",
]  # fmt: skip
# (MPI ranks, OpenMP threads per rank); threads through LAMMPS's own command-line switches
# (-sf omp -pk omp N: gran/hooke/history/omp, nve/sphere/omp, gravity/omp; wall/gran and
# pair granular have no omp style), so the deck is the same in every variant.
PARALLEL_VARIANTS = {"1 rank": (1, 1), "2 MPI ranks": (2, 1), "2 OpenMP threads": (1, 2)}


def paper_settings(pile_height: float) -> list[str]:
    """PAPER_SETTINGS on a pile of this height (d); a lower pile settles for fewer steps
    (2e5 below 50 d: the bench times a flowing state, it measures nothing on the pile)."""
    if pile_height == 100.0:
        return PAPER_SETTINGS
    settle = 600000 if pile_height >= 50 else 200000
    return [*PAPER_SETTINGS, f"grains.pile_height={pile_height:g}",
            f"protocol.settle_steps={settle}"]  # fmt: skip


def paper_state(pile_height: float = 100.0) -> Path:
    """The final restart of the flowing paper pile (made if missing, ~5-8 minutes), or of
    the same heap on a lower pile."""
    from lammps_heap.config import load_config

    name = "state-paper" if pile_height == 100.0 else f"state-paper-{pile_height:g}d"
    run_dir = WORK / name
    restart = run_dir / "final.restart"
    if restart.exists():
        return restart
    print(f"making the flowing pile in {run_dir} (minutes)", flush=True)
    config = load_config(None, paper_settings(pile_height))
    summary = lammps_heap.run_point(config, run_dir, force=True, verbose=False, figures=False)
    if summary["status"] != "done":
        raise SystemExit(f"state run ended {summary['status']}: {summary['message']}")
    return restart


def run_timed(restart: str, steps: int, threads: int, pile_height: float) -> None:
    """One variant, on however many ranks mpiexec gave it: the state's restart, the
    deck's definitions, 1000 warm-up steps and ``steps`` timed; rank 0 prints a JSON line."""
    from lammps import lammps

    from lammps_heap.config import load_config

    setup = restart_setup(load_config(None, paper_settings(pile_height)), Path(restart))
    omp = ["-sf", "omp", "-pk", "omp", str(threads)] if threads > 1 else []
    WORK.mkdir(exist_ok=True)
    os.chdir(WORK)
    log = WORK / f"parallel-{threads}-threads.log"
    lmp = lammps(cmdargs=["-log", str(log), "-screen", "none", "-nocite", *omp])
    for command in setup:
        lmp.command(command)
    lmp.command("run 1000")
    t0 = time.perf_counter()
    lmp.command(f"run {steps}")
    wall = time.perf_counter() - t0
    rank = lmp.extract_setting("world_rank")
    ranks = lmp.extract_setting("world_size")
    natoms = int(lmp.get_natoms())
    lmp.close()
    if rank == 0:
        text = log.read_text()
        # LAMMPS's own account of what ran: "2 by 1 by 1 MPI processor grid", the /omp styles
        grid = re.findall(r"(\d+ by \d+ by \d+) MPI processor grid", text)
        omp_styles = sorted(set(re.findall(r"\b([\w/]+/omp)\b", text)))
        omp_styles += re.findall(r"Last active /omp style is (.+)", text)
        print(
            json.dumps(
                {
                    "steps_per_s": steps / wall,
                    "atoms": natoms,
                    "ranks": ranks,
                    "grid": grid[-1] if grid else None,
                    "omp_styles": omp_styles,
                }
            )
        )


def bench_parallel(steps: int, repeats: int, pile_height: float = 100.0) -> dict:
    """A lone point on two cores: 2 MPI ranks against 2 OpenMP threads against 1 rank,
    interleaved, from the same flowing state of the paper's pile (or of a lower pile);
    steps/s per variant and each one's ratio to 1 rank."""
    from lammps_heap._mpi import mpiexec_command

    restart = paper_state(pile_height)
    runs: dict[str, list[float]] = {name: [] for name in PARALLEL_VARIANTS}
    layout: dict[str, dict] = {}
    natoms = 0
    for r in range(repeats):
        for name, (ranks, threads) in PARALLEL_VARIANTS.items():
            argv = [str(Path(__file__)), "_timed", str(restart), str(steps), str(threads),
                    f"{pile_height:g}"]  # fmt: skip
            command, env = mpiexec_command(ranks, [])
            # this script, not the package; one rank without mpiexec, as `run` starts it
            start = command.index("-m") if ranks > 1 else command.index(sys.executable)
            command = [*command[:start], *([] if ranks > 1 else [sys.executable]), *argv]
            env["OMP_NUM_THREADS"] = str(threads)
            out = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
            result = json.loads(out.stdout.strip().splitlines()[-1])
            runs[name].append(result["steps_per_s"])
            natoms = result["atoms"]
            layout[name] = {k: result[k] for k in ("ranks", "grid", "omp_styles")}
            print(f"[{r + 1}/{repeats}] {name:18s} {result['steps_per_s']:7.0f} steps/s "
                  f"({result['atoms']} grains; grid {result['grid']}; "
                  f"{', '.join(result['omp_styles']) or 'no omp styles'})", flush=True)  # fmt: skip
    median = {name: statistics.median(v) for name, v in runs.items()}
    base = median["1 rank"]
    print(f"\nmedian of {repeats}, {steps} steps each, against 1 rank:")
    for name, sps in median.items():
        print(f"  {name:18s} {sps:7.0f} steps/s  {sps / base:5.2f}x")
    return {"steps": steps, "repeats": repeats, "pile_height": pile_height,
            "grains": natoms, "steps_per_s": runs, "layout": layout,
            "median": median,
            "ratio_to_1_rank": {name: sps / base for name, sps in median.items()}}  # fmt: skip


def bench_lone(repeats: int, pile_height: float) -> dict:
    """A lone `lammps-heap run` on one rank (--ranks 1) and as it starts by default (2
    ranks from 500 grains on 2 cores, the pile built on one), interleaved: the command's
    wall time, and its LAMMPS stages before and after the tilt (summary.json)."""
    WORK.mkdir(parents=True, exist_ok=True)
    settings = [f"grains.pile_height={pile_height:g}", "material.mu_w=1.0",
                "protocol.theta=64", "protocol.settle_steps=200000",
                "protocol.transient_steps=200000", "protocol.average_steps=100000",
                "steady.mode=fixed", "steady.settled_energy=0"]  # fmt: skip
    variants = {"1 rank": ["--ranks", "1"], "default": []}
    out: dict[str, dict[str, list[float]]] = {
        name: {"wall_s": [], "pile_s": [], "after_tilt_s": []} for name in variants
    }
    grains, ranks = 0, {}
    for r in range(repeats):
        for name, flags in variants.items():
            run_dir = WORK / f"lone-{'one' if flags else 'default'}"
            argv = [sys.executable, "-m", "lammps_heap", "run", "--out", str(run_dir),
                    "--force", "--quiet", *flags]  # fmt: skip
            for setting in settings:
                argv += ["--set", setting]
            t0 = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            summary = json.loads((run_dir / "summary.json").read_text())
            stages = summary["timings"]["stages"]
            pile = sum(stages[k]["wall_time_s"] for k in ("build", "settle", "glue"))
            after = sum(t["wall_time_s"] for k, t in stages.items()
                        if k not in ("build", "settle", "glue"))  # fmt: skip
            ranks[name] = {k: t.get("ranks") for k, t in stages.items()}
            grains = summary["bed"]["grains"] + summary["bed"]["mobile"]
            for key, value in zip(out[name], (wall, pile, after), strict=True):
                out[name][key].append(value)
            print(f"[{r + 1}/{repeats}] {name:8s} {wall:6.1f} s (pile {pile:5.1f} s, after "
                  f"the tilt {after:5.1f} s)", flush=True)  # fmt: skip
    median = {name: {k: statistics.median(v) for k, v in d.items()} for name, d in out.items()}
    ratio = {k: median["1 rank"][k] / median["default"][k] for k in median["default"]}
    print(f"{grains} grains; median ratios 1 rank / default: " +
          ", ".join(f"{k} {v:.2f}x" for k, v in ratio.items()))  # fmt: skip
    return {"pile_height": pile_height, "grains": grains, "settings": settings, "runs": out,
            "ranks": ranks, "median": median, "speedup": ratio}  # fmt: skip


# ------------------------------------------------------------------ the sweep's own CPU
def _sleeper(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _idle_cpu(config: dict, dashboard: str | None, seconds: float) -> tuple[float, float]:
    """% of a core used by this process (client and scheduler) and by the one worker of a
    LocalCluster like the sweep's while its task sleeps, the client polling as the sweep
    does (a future every POLL_S, the scheduler's processing every STATUS_POLL_S)."""
    import dask
    from dask.distributed import Client, LocalCluster

    from lammps_heap.sweep.execution import POLL_S, STATUS_POLL_S

    options = {"dashboard": dashboard is not None, "dashboard_address": dashboard or "127.0.0.1:0"}
    with dask.config.set(config):
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                               silence_logs=40, scheduler_kwargs=options)  # fmt: skip
    client = Client(cluster)
    try:
        future = client.submit(_sleeper, seconds + 10, pure=False)
        time.sleep(5)  # the task started
        worker = next(iter(client.run(os.getpid).values()))
        me0, w0, t0 = _cpu_s(os.getpid()), _cpu_s(worker), time.monotonic()
        last = t0
        while time.monotonic() - t0 < seconds:
            time.sleep(POLL_S)
            future.done()
            if time.monotonic() - last > STATUS_POLL_S:
                last = time.monotonic()
                client.processing()
        wall = time.monotonic() - t0
        return (100 * (_cpu_s(os.getpid()) - me0) / wall, 100 * (_cpu_s(worker) - w0) / wall)
    finally:
        client.close()
        cluster.close()


def bench_dask_idle(repeats: int, seconds: float = 30.0) -> dict:
    """The CPU a sweep's own processes take from a running point: Dask's defaults (and
    the dashboard the sweep used to start) against the sweep's QUIET_DASK, interleaved."""
    from lammps_heap.sweep.execution import QUIET_DASK

    variants = {
        "dask defaults, dashboard": ({"distributed.scheduler.worker-saturation": 1.0},
                                     "127.0.0.1:0"),
        "QUIET_DASK, no dashboard": (QUIET_DASK, None),
    }  # fmt: skip
    runs: dict[str, list[list[float]]] = {name: [] for name in variants}
    for r in range(repeats):
        for name, (config, dashboard) in variants.items():
            parent, worker = _idle_cpu(config, dashboard, seconds)
            runs[name].append([parent, worker])
            print(f"[{r + 1}/{repeats}] {name:26s} client+scheduler {parent:4.1f} %, worker "
                  f"{worker:4.1f} % of a core", flush=True)  # fmt: skip
    total = {name: statistics.median(p + w for p, w in v) for name, v in runs.items()}
    for name, pct in total.items():
        print(f"  {name:26s} {pct:4.1f} % of a core (median of {repeats})")
    return {
        "seconds": seconds,
        "repeats": repeats,
        "percent_of_a_core": runs,
        "median_total_percent": total,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    k = sub.add_parser("kernels")
    k.add_argument("--steps", type=int, default=20000)
    k.add_argument("--repeats", type=int, default=3)
    w = sub.add_parser("wrapper")
    w.add_argument("--steps", type=int, default=200000)
    sub.add_parser("analysis")
    ch = sub.add_parser("chute")
    ch.add_argument("lammps_bench", type=Path, help="a LAMMPS source tree's bench/")
    ch.add_argument("--steps", type=int, default=20000)
    ch.add_argument("--repeats", type=int, default=5)
    es = sub.add_parser("estimators")
    es.add_argument("run_dir", type=Path)
    es.add_argument("--repeats", type=int, default=3)
    c = sub.add_parser("coarse-grain")
    c.add_argument("--run-dir", type=Path, default=None)
    c.add_argument("--width", type=float, default=0.5)
    sub.add_parser("sweep")
    pl = sub.add_parser("pile")
    pl.add_argument("--repeats", type=int, default=2)
    i = sub.add_parser("instructions")
    i.add_argument("--steps", type=int, default=4000)
    di = sub.add_parser("dask-idle")
    di.add_argument("--repeats", type=int, default=3)
    par = sub.add_parser("parallel")
    par.add_argument("--steps", type=int, default=20000)
    par.add_argument("--repeats", type=int, default=3)
    par.add_argument("--pile-height", type=float, default=100.0)
    lo = sub.add_parser("lone")
    lo.add_argument("--repeats", type=int, default=2)
    lo.add_argument("--pile-height", type=float, default=35.0)
    t = sub.add_parser("_timed")  # internal: one variant of parallel, on its ranks
    t.add_argument("restart")
    t.add_argument("steps", type=int)
    t.add_argument("threads", type=int)
    t.add_argument("pile_height", type=float)
    v = sub.add_parser("_variant")  # internal: the target run under callgrind
    v.add_argument("name")
    v.add_argument("steps", type=int)
    args = parser.parse_args(argv)
    if args.what == "_variant":
        run_variant(args.name, args.steps)
    elif args.what == "_timed":
        run_timed(args.restart, args.steps, args.threads, args.pile_height)
    elif args.what == "dask-idle":
        save("dask-idle", bench_dask_idle(args.repeats))
    elif args.what == "parallel":
        name = "parallel" if args.pile_height == 100.0 else f"parallel-{args.pile_height:g}d"
        save(name, bench_parallel(args.steps, args.repeats, args.pile_height))
    elif args.what == "lone":
        save("lone", bench_lone(args.repeats, args.pile_height))
    elif args.what == "instructions":
        save("instructions", bench_instructions(args.steps))
    elif args.what == "kernels":
        save("kernels", bench_kernels(args.steps, args.repeats))
    elif args.what == "wrapper":
        save("wrapper", bench_wrapper(args.steps))
    elif args.what == "analysis":
        save("analysis", bench_analysis())
    elif args.what == "chute":
        save("chute", bench_chute(args.lammps_bench, args.steps, args.repeats))
    elif args.what == "estimators":
        save(f"estimators-{args.run_dir.name}", bench_estimators(args.run_dir, args.repeats))
    elif args.what == "coarse-grain":
        save("coarse-grain", bench_coarse_grain(args.run_dir, args.width))
    elif args.what == "pile":
        save("pile", bench_pile(args.repeats))
    else:
        save("sweep", bench_sweep())
    return 0


if __name__ == "__main__":
    sys.exit(main())
