"""Kinematics of the under-actuated USV, eq. (2), integrated exactly over a step.

With surge u, sway v and yaw rate r constant over a step of length dt, eq. (2)
has the closed form used here (no integration error)::

    psi1 = psi0 + r dt
    k    = dt sinc(r dt / 2),  psi_m = psi0 + r dt / 2
    dx   = k (u cos psi_m - v sin psi_m)
    dy   = k (u sin psi_m + v cos psi_m)
"""

from __future__ import annotations

import math

import numpy as np


def step_displacement(psi0_rad: float, u_mps: float, v_mps: float, r_radps: float, dt_s: float) -> tuple[float, float]:
    """Earth-frame displacement (m) over one step with constant (u, v, r); scalar version.

    Used by a vessel to dead-reckon its own motion from on-board data.
    """
    h = 0.5 * r_radps * dt_s
    k = dt_s * (math.sin(h) / h if h != 0.0 else 1.0)
    pm = psi0_rad + h
    cm, sm = math.cos(pm), math.sin(pm)
    return k * (u_mps * cm - v_mps * sm), k * (u_mps * sm + v_mps * cm)


def integrate_fleet(
    x_m: np.ndarray, y_m: np.ndarray, psi_rad: np.ndarray, u_mps: np.ndarray, v_mps: np.ndarray, r_radps: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised exact step of eq. (2) for the whole fleet; returns new (x, y, psi)."""
    h = 0.5 * r_radps * dt_s
    with np.errstate(invalid="ignore", divide="ignore"):
        k = dt_s * np.where(h != 0.0, np.sin(h) / np.where(h != 0.0, h, 1.0), 1.0)
    pm = psi_rad + h
    cm, sm = np.cos(pm), np.sin(pm)
    return x_m + k * (u_mps * cm - v_mps * sm), y_m + k * (u_mps * sm + v_mps * cm), psi_rad + 2.0 * h


def saturate(value: float, limit: float) -> float:
    """Clip ``value`` to [-limit, limit] (actuator saturation)."""
    return -limit if value < -limit else (limit if value > limit else value)


def wrap_angle(a_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    return math.atan2(math.sin(a_rad), math.cos(a_rad))
