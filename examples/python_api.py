# ---
# jupytext:
#   text_representation:
#     extension: .py
#     format_name: percent
# ---

# %% [markdown]
# # lammps-heap from Python
#
# One point and a small sweep with result objects, as a notebook would do them. Run it as
# it is (`python examples/python_api.py`, about a minute on 2 cores) or open it as a
# notebook (`jupytext --to notebook examples/python_api.py`). It runs a tiny pile (80
# grains in a 10 d cell, seconds per point) so that it finishes quickly; drop `TINY` for
# the 400-grain heap of examples/quick.toml (a couple of minutes per point).

# %%
from pathlib import Path

from matplotlib.figure import Figure

import lammps_heap as lh

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path("examples")
OUT = Path("runs") / "python-api"
TINY = {
    "grains.count": 80,
    "geometry.length": 10.0,
    "protocol.settle_steps": 160_000,
    "protocol.transient_steps": 20_000,
    "protocol.average_steps": 10_000,
    "protocol.block_steps": 2_000,
    "protocol.thermo_every": 2_000,
    "protocol.restart_every": 0,
    "output.dump_every": 5_000,
}

# %% [markdown]
# ## One point
#
# A configuration is a frozen dataclass; overrides are dotted setting names. The deck is
# the standalone LAMMPS input that `lmp -in` runs.

# %%
config = lh.load_config(HERE / "quick.toml", {**TINY, "protocol.theta": 36.0})
deck = lh.render_deck(config)
print(deck.splitlines()[1])
summary = lh.run_point(config, OUT / "point", force=True, verbose=False)
print(summary.status, summary.averaging_window, f"{summary.timings.steps_per_s:.0f} steps/s")

# %% [markdown]
# The analysis is a result object: the profiles as a DataFrame, every fit with its value
# and standard error. It is written into the run directory (analysis.json,
# profiles.csv) and can be read back without recomputing it.

# %%
result = lh.analyze(OUT / "point")
for name in ("phi0", "h", "lambda"):
    print(name, result.estimate(name) or result.reason(name))
print(result.profiles[["y", "phi_projected", "vx", "vx_err"]].head())
assert lh.Analysis.load(OUT / "point").to_dict() == result.to_dict()

# %% [markdown]
# The run drew its pictures when it ended (profiles.png, time_series.png, snapshot.png in
# the run directory); the same drawings go onto axes of your own:

# %%
fig = Figure(figsize=(9, 4), layout="constrained")
left, right = fig.subplots(1, 2)
lh.plot_velocity([lh.ProfileSeries.of(result, label="36 degrees")], ax=left)
lh.plot_snapshot(lh.plots.last_snapshot(OUT / "point")[1], config.geometry.length, ax=right)
fig.savefig(OUT / "point-figure.png", dpi=80)

# %% [markdown]
# ## A small sweep
#
# A sweep is a grid of validated configurations; running it fills a store of run
# directories and gathers the results into DataFrames.

# %%
sweep = lh.load_sweep(HERE / "sweep-quick.toml", TINY)
print(len(sweep.points), "points:", [p.label for p in sweep.points])
report = lh.run_sweep(sweep, OUT / "sweep", workers=2, verbose=False)
print(report.counts, "exit status", report.exit_code)
results = lh.load_results(OUT / "sweep")
print(results.table[["protocol.theta", "status", "h", "h_err", "lambda"]])

# %% [markdown]
# Each point's analysis is an object too, and the sweep's figures can be drawn onto any
# axes: here the velocity profiles of every angle.

# %%
first = results.table.iloc[0]
print(results.analysis(first["hash"]).estimate("phi0"))
fig = Figure(figsize=(5, 4), layout="constrained")
lh.plot_velocity(lh.sweep_series(results, results.table), ax=fig.subplots())
fig.savefig(OUT / "sweep-velocity.png", dpi=80)
