"""The bumpy bed: how well the glued grains cover the floor under them.

After settling, the grains touching the flat floor are glued and form, with the floor
that stays under them, the bumpy bottom (Camenen & Richard, Sec. 2). Units: lengths in d.

Along the periodic length L the bed grains sit side by side. Between neighbours i, j
(centres x_i < x_j, radii r_i, r_j, both resting on the floor) the free gap is

    gap_ij = (x_j - x_i) - r_i - r_j                 (periodic in x)

and a mobile grain of radius r reaches the floor through that hole when it fits between
the two bed grains while touching the floor:

    x_j - x_i >= 2 sqrt(r r_i) + 2 sqrt(r r_j)

(each resting sphere pair r, r_k touching the floor and each other has centres
2 sqrt(r r_k) apart along x). Offsets across the gap (z) are ignored: this is the
mid-plane picture, a slight overestimate of the holes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class BedCoverage:
    """How the glued bed covers the floor (lengths in d).

    grains: number of bed grains; largest_gap: the widest free gap between neighbouring
    bed grains; mean_spacing: L / grains; floor_holes: the holes through which a grain of
    the smallest diameter d_min touches the floor.
    """

    grains: int
    largest_gap: float
    mean_spacing: float
    floor_holes: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def bed_coverage(x: np.ndarray, radius: np.ndarray, length: float, d_min: float) -> BedCoverage:
    """Coverage of a bed of grains at ``x`` (along the flow) with ``radius``, on a
    periodic length ``length``; ``d_min`` is the smallest grain diameter."""
    x = np.mod(np.asarray(x, dtype=float), length)
    radius = np.asarray(radius, dtype=float)
    n = len(x)
    if n == 0:
        return BedCoverage(0, float(length), math.inf, 0)
    order = np.argsort(x)
    x, radius = x[order], radius[order]
    spacing = np.diff(np.append(x, x[0] + length))  # to the next grain, periodic
    r_next = np.roll(radius, -1)
    gaps = spacing - radius - r_next
    r = d_min / 2
    holes = spacing >= 2 * np.sqrt(r * radius) + 2 * np.sqrt(r * r_next)
    return BedCoverage(
        grains=n,
        largest_gap=float(gaps.max()),
        mean_spacing=float(length / n),
        floor_holes=int(holes.sum()),
    )
