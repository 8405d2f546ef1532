"""What every figure shares: axes made without pyplot, the paper's labels, colours, error
bars on log axes, notes on what was left out, saving as PNG and PDF.

Figures are matplotlib ``Figure`` objects rendered by the Agg canvas (no pyplot state, so
they can be drawn in a worker, a test or a notebook alike). Every drawing function takes
``ax=None`` (a new figure) and returns the axes it drew on (after freud's ``plot.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure, SubFigure

MU_G, MU_W = "material.mu_g", "material.mu_w"
LABELS = {
    "y": "$y/d$",
    "vx": r"$V_x/\sqrt{gd}$",
    "phi": r"$\phi$",
    "lambda": r"$\lambda/d$",
    "lambda_below_h": r"$\lambda/d$, below h (the paper's reading)",
    "lambda_top": r"$\lambda/d$, top two decades of creep",
    "h": "$h/d$",
    "l_nu": r"$l_\nu/d$",
    "tan": r"$\tan\theta$",
    "mu": r"$\mu$",
    "I": "$I$",
    "x": "$x/d$",
    "t": r"$t/\sqrt{d/g}$",
}
SHORT = {"protocol.theta": "theta", MU_G: "mu_g", MU_W: "mu_w", "geometry.gap": "gap"}


def new_figure(size: tuple[float, float] = (5.5, 4.5)) -> Figure:
    """A Figure on the Agg canvas, laid out by matplotlib's constrained layout."""
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_axes(ax: Axes | None, size: tuple[float, float] = (5.5, 4.5)) -> Axes:
    """``ax``, or the axes of a new figure of this size."""
    if ax is not None:
        return ax
    return new_figure(size).add_subplot()


def colors(n: int) -> list[Any]:
    """n colours along viridis (its light end left out: it does not show on white)."""
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.0, 0.85, max(n, 1))]


def err(table: pd.DataFrame, name: str) -> np.ndarray | None:
    """The standard-error column of ``name`` (NaN drawn as no bar), None without one."""
    col = f"{name}_err"
    if col not in table:
        return None
    values = table[col].to_numpy(dtype=float)
    return np.where(np.isfinite(values), values, 0.0)


def positive_range(ax: Axes) -> tuple[float | None, float]:
    """The smallest and largest positive x of the lines drawn on ``ax``."""
    xs = [np.asarray(line.get_xdata(), float) for line in ax.get_lines()]
    xs = [x[x > 0] for x in xs if len(x)]
    xs = [x for x in xs if len(x)]
    if not xs:
        return None, 0.0
    return float(min(x.min() for x in xs)), float(max(x.max() for x in xs))


def log_err(value: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Asymmetric error bars for log axes: the lower bar stops at a tenth of the value."""
    return np.vstack([np.minimum(error, 0.9 * value), error])


def note(notes: list[str] | None, text: str) -> None:
    """Say what a figure left out (collected into figures/notes.txt)."""
    if notes is not None:
        notes.append(text)


def label_inset(inset: Axes, xlabel: str, ylabel: str) -> None:
    inset.set_xlabel(xlabel, fontsize="small")
    inset.set_ylabel(ylabel, fontsize="small")
    inset.tick_params(labelsize="x-small")


def save(fig: Figure | SubFigure, folder: Path, name: str, dpi: int = 150) -> list[Path]:
    """Write ``folder/name.png`` and ``folder/name.pdf``; returns both paths. The PDF
    carries no creation date, so that the same figure gives the same bytes."""
    paths = [folder / f"{name}.png", folder / f"{name}.pdf"]
    root = fig if isinstance(fig, Figure) else fig.figure
    engine = root.get_layout_engine()
    root.savefig(paths[0], dpi=dpi)
    # The PNG's draw laid the figure out; the PDF keeps that layout instead of computing
    # it again (plot_run of the tests' tiny run: 7.7 s against 10.4 s, 2026-12-17).
    root.set_layout_engine("none")
    root.savefig(paths[1], metadata={"CreationDate": None})
    root.set_layout_engine(engine)
    return paths
