"""Body-frame relative sensing (what a GPS-denied vessel can measure)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RelativeMeasurement:
    """Body-frame relative positions (m) from vessel ``i`` to its neighbours and the leader.

    ``neighbours[k]`` is ``J(psi_i)^T (eta_j - eta_i)`` for the k-th neighbour j
    (in the order of the vessel's sorted neighbour list); ``leader`` the same for
    the leader, or None if the vessel does not see it.
    """

    neighbours: tuple[tuple[float, float], ...]
    leader: tuple[float, float] | None


def body_frame(dx_m: float, dy_m: float, psi_rad: float) -> tuple[float, float]:
    """Rotate an earth-frame vector into the body frame: J(psi)^T [dx, dy]."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * dx_m + s * dy_m, -s * dx_m + c * dy_m


def measure(
    own_xy: tuple[float, float],
    psi_rad: float,
    neighbour_xy: Sequence[tuple[float, float]],
    leader_xy: tuple[float, float] | None,
    noise_std_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> RelativeMeasurement:
    """Relative measurement from ground truth, with optional seeded Gaussian noise."""
    nb = [body_frame(x - own_xy[0], y - own_xy[1], psi_rad) for x, y in neighbour_xy]
    ld = body_frame(leader_xy[0] - own_xy[0], leader_xy[1] - own_xy[1], psi_rad) if leader_xy is not None else None
    if noise_std_m > 0.0:
        if rng is None:
            raise ValueError("noise needs a seeded generator")
        k = len(nb) + (1 if ld is not None else 0)
        e = rng.normal(0.0, noise_std_m, size=(k, 2))
        nb = [(a + e[n, 0], b + e[n, 1]) for n, (a, b) in enumerate(nb)]
        if ld is not None:
            ld = (ld[0] + e[-1, 0], ld[1] + e[-1, 1])
    return RelativeMeasurement(tuple(nb), ld)
