"""Guidance law (23) and extended state observer (22), with the fixes of algorithm.md §5.

Error dynamics in the transformed body frame (derived from eq. 2)::

    d/dt zbar = C [u, r]^T - r B zbar + sigma,   C = diag{d_i, Delta0},  B = [[0, -1], [1, 0]]

``rotation`` switch:

* ``eso``    (fixed): the known term -r B zbar is given to the observer, the law omits +r B zbar.
* ``lumped``: observer (22) verbatim, sigma-hat absorbs -r B zbar; law without +r B zbar.
* ``paper``:  observer (22) verbatim and the law (23) literally, with +r B zbar (r measured).

The observer is discretised exactly (zero-order hold of its linear part), so it
is stable at any step; forward Euler would need p1 dt < 2.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.linalg import expm

Rotation = Literal["eso", "lumped", "paper"]


def eso_zoh_matrices(p1: float, p2: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of one observer axis.

    State ``[zhat, sigmahat]``, inputs ``[w, y]`` (known drift, measured zbar)::

        zhat'     = -p1 zhat + sigmahat + w + p1 y
        sigmahat' = -p2 zhat            + p2 y

    Returns ``(Ad, Bd)`` with ``x+ = Ad x + Bd [w, y]``.
    """
    a = np.array([[-p1, 1.0], [-p2, 0.0]])
    b = np.array([[1.0, p1], [0.0, p2]])
    m = np.zeros((4, 4))
    m[:2, :2] = a
    m[:2, 2:] = b
    e = expm(m * dt_s)
    return e[:2, :2].copy(), e[:2, 2:].copy()


class FormationGuidance:
    """Per-vessel observer state and guidance law (pure floats, no I/O).

    Parameters
    ----------
    degree : int
        d_i, counting the leader link.
    delta0_m : float
        Delta_0 of the error transformation (20), m.
    gain : (float, float)
        O_i = diag{o_x, o_y} (m/s).
    beta : float
        Smoothing beta_i of the law (m).
    p1, p2 : float
        Observer gains (1/s, 1/s^2).
    dt_s : float
        Control step (s).
    surge_max_mps, yaw_rate_max_radps : float
        Saturation of the commands.
    rotation : {"eso", "lumped", "paper"}
    use_disturbance_estimate : bool
        ``[switches] observer``: True (``"eso"``) subtracts the observer's sigma-hat in the law;
        False (``"none"``, the ablation) runs the law on the error alone (the observer still runs,
        so the figures of both are comparable, but its estimate is not used). ``"feedforward"``
        passes the known part of sigma to :meth:`command` instead (``sigma_known``).
    """

    __slots__ = ("d", "delta0", "ox", "oy", "beta2", "u_max", "r_max", "rotation",
                 "a11", "a12", "a21", "a22", "b11", "b12", "b21", "b22", "zh", "sh", "initialised", "use_sigma")

    def __init__(self, degree: int, delta0_m: float, gain: tuple[float, float], beta: float, p1: float, p2: float,
                 dt_s: float, surge_max_mps: float, yaw_rate_max_radps: float, rotation: Rotation = "eso",
                 use_disturbance_estimate: bool = True) -> None:
        self.d = float(degree)
        self.delta0 = float(delta0_m)
        self.ox, self.oy = float(gain[0]), float(gain[1])
        self.beta2 = float(beta) ** 2
        self.u_max = float(surge_max_mps)
        self.r_max = float(yaw_rate_max_radps)
        self.rotation = rotation
        ad, bd = eso_zoh_matrices(p1, p2, dt_s)
        self.a11, self.a12, self.a21, self.a22 = (float(v) for v in ad.ravel())
        self.b11, self.b12, self.b21, self.b22 = (float(v) for v in bd.ravel())
        self.zh = [0.0, 0.0]  # zhat per axis
        self.sh = [0.0, 0.0]  # sigmahat per axis
        self.initialised = False
        self.use_sigma = bool(use_disturbance_estimate)

    def command(self, z1: float, z2: float, r_meas_radps: float,
                sigma_known: tuple[float, float] | None = None) -> tuple[float, float]:
        """Saturated (u_r, r_r) for the transformed error ``zbar = (z1, z2)`` (m).

        ``sigma_known`` (m/s, body frame): when given, the law subtracts it instead of the observer's
        sigma-hat (``[switches] observer = "feedforward"``).
        """
        if not self.initialised:
            self.zh = [z1, z2]
            self.initialised = True
        den = math.sqrt(z1 * z1 + z2 * z2 + self.beta2)
        if sigma_known is not None:
            v1 = -self.ox * z1 / den - sigma_known[0]
            v2 = -self.oy * z2 / den - sigma_known[1]
        elif self.use_sigma:
            v1 = -self.ox * z1 / den - self.sh[0]
            v2 = -self.oy * z2 / den - self.sh[1]
        else:  # ablation [switches] observer = "none": no disturbance compensation
            v1 = -self.ox * z1 / den
            v2 = -self.oy * z2 / den
        if self.rotation == "paper":  # + r B zbar with the measured yaw rate, (23) verbatim
            v1 += -r_meas_radps * z2
            v2 += r_meas_radps * z1
        u = v1 / self.d
        r = v2 / self.delta0
        u = -self.u_max if u < -self.u_max else (self.u_max if u > self.u_max else u)
        r = -self.r_max if r < -self.r_max else (self.r_max if r > self.r_max else r)
        return u, r

    def observe(self, z1: float, z2: float, u_mps: float, r_radps: float) -> None:
        """Advance the observer one step with the applied (u, r) and measured zbar held."""
        w1 = self.d * u_mps
        w2 = self.delta0 * r_radps
        if self.rotation == "eso":  # known rotation term -r B zbar
            w1 += r_radps * z2
            w2 -= r_radps * z1
        for k, (w, y) in enumerate(((w1, z1), (w2, z2))):
            zh, sh = self.zh[k], self.sh[k]
            self.zh[k] = self.a11 * zh + self.a12 * sh + self.b11 * w + self.b12 * y
            self.sh[k] = self.a21 * zh + self.a22 * sh + self.b21 * w + self.b22 * y
