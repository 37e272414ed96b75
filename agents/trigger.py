"""Self-triggering: threshold G(t), the crossing time phi and the Steps 1-4 scheduler.

Per axis the next trigger is the first time the accumulated drift of the
sampled relative state leaves a shrinking band (eq. 11-17)::

    tau* = inf{tau > 0 : |c + a tau| > b exp(-omega tau)}

with ``a`` the drift rate (m/s), ``b`` the band (m) and ``c`` the drift already
accumulated (m). :func:`phi_correct` returns tau* in every case (algorithm.md
§3); :func:`phi_paper` is eq. (12) taken literally, kept as a switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from scipy.special import lambertw

PhiVariant = Literal["correct", "paper"]

# Above this exponent exp() overflows; W is then found by Newton in the log domain.
_EXP_SAFE = 700.0


def threshold_g(t_s: float, *, g0_m: float, gamma_inf: float, omega: float, m_bound: float, gamma: float) -> float:
    """G(t) = 2 Gamma_inf G0 e^{-omega t} + 2 M / gamma (eq. 5), in metres."""
    return 2.0 * gamma_inf * g0_m * math.exp(-omega * t_s) + 2.0 * m_bound / gamma


def lambertw0_of_exp(log_y: float) -> float:
    """Principal branch W0(e^L) for any real L, without overflow.

    Uses ``w + ln w = L``: for large L a Newton solve from ``L - ln L``; for very
    negative L, W0(e^L) = e^L to double precision.
    """
    if log_y < -_EXP_SAFE:
        return math.exp(log_y)
    if log_y < _EXP_SAFE:
        return float(lambertw(math.exp(log_y), 0).real)
    w = log_y - math.log(log_y)
    for _ in range(50):
        step = (w + math.log(w) - log_y) / (1.0 + 1.0 / w)
        w -= step
        if abs(step) <= 1e-15 * w:
            break
    return w


def lambertw_m1_of_negexp(log_y: float) -> float:
    """X = -W_{-1}(-e^L) >= 1 for L <= -1: the larger root of ``X - ln X = -L``.

    Newton's method from above (f is convex, so the iterates decrease
    monotonically onto the root); near the branch point L = -1 the start
    ``1 + sqrt(2 (-L - 1))`` comes from ``X - ln X ~ 1 + (X - 1)^2 / 2``.
    """
    if log_y > -1.0:
        raise ValueError("W_{-1}(-e^L) is real only for L <= -1")
    m = -log_y
    x = 1.0 + math.sqrt(2.0 * (m - 1.0)) * 1.5 if m < 3.0 else m + math.log(m) + 1.0
    for _ in range(200):
        if x <= 1.0:
            return 1.0
        f = x - math.log(x) - m
        step = f / (1.0 - 1.0 / x)
        x -= step
        if abs(step) <= 4e-16 * x:
            break
    return max(x, 1.0)


def _log_w(w: float, log_y: float) -> float:
    # ln W0(e^L) = L - W0(e^L); exact identity, safe when W underflows
    return math.log(w) if w > 1e-300 else log_y - w


def phi_correct(a: float, b: float, c: float, omega: float) -> float:
    """First crossing time of ``|c + a tau| = b e^{-omega tau}`` (s); ``inf`` if never.

    Parameters
    ----------
    a : float
        Drift rate of the sampled relative state (m/s).
    b : float
        Band at the reference time, b >= 0 (m).
    c : float
        Drift accumulated before the reference time (m).
    omega : float
        Decay rate of the band (1/s), > 0.

    Returns
    -------
    float
        tau* >= 0. Zero if ``|c| >= b`` (trigger now).
    """
    if abs(c) >= b:
        return 0.0
    if a == 0.0:
        if c == 0.0:
            return math.inf
        return (math.log(b) - math.log(abs(c))) / omega  # b / |c| may overflow for subnormal c
    ap = abs(a)
    cp = c if a > 0 else -c
    log_r = math.log(omega * b) - math.log(ap)  # ln(omega b / |a|) without overflow for tiny |a|
    drift = omega * cp / ap
    if not math.isfinite(drift) or not math.isfinite(log_r):
        # |a| so small that the drift term is beyond double range: the a -> 0 limit
        return math.inf if c == 0.0 else (math.log(b) - math.log(abs(c))) / omega
    big_l = log_r + drift
    # lower crossing: error shrinking, band shrinking faster (algorithm.md §3)
    if cp < 0.0 and log_r > 0.0 and cp <= -(ap / omega) * (1.0 + log_r):
        x = lambertw_m1_of_negexp(big_l)
        return max(0.0, (log_r - math.log(x)) / omega)
    w = lambertw0_of_exp(big_l)
    return max(0.0, (log_r - _log_w(w, big_l)) / omega)


def phi_paper(a: float, b: float, c: float, omega: float) -> float:
    """Eq. (12) literally: (1/omega) W((omega b/|a|) e^{omega c/a}) - c/a, inf for a = 0.

    Evaluated in the log domain so that it does not overflow; it may return a
    negative value (for |c| >= b), which the candidate clamp turns into tau_min.
    """
    if a == 0.0:
        return math.inf
    ap = abs(a)
    big_l = math.log(omega * b / ap) + omega * c / a if b > 0 else -math.inf
    if big_l == -math.inf:
        return -c / a
    w = lambertw0_of_exp(big_l)
    return (math.log(omega * b / ap) - _log_w(w, big_l)) / omega


def phi(a: float, b: float, c: float, omega: float, variant: PhiVariant = "correct") -> float:
    """Dispatch to :func:`phi_correct` or :func:`phi_paper`."""
    return phi_correct(a, b, c, omega) if variant == "correct" else phi_paper(a, b, c, omega)


def tau_min_bound(*, omega: float, delta: float, m_bound: float, gamma: float, degree: int, v0_mps: float, levels: int) -> float:
    """Zeno-freedom lower bound on inter-event times (algorithm.md §4), in seconds.

    ``(1/omega) W0(omega delta (2M/gamma) / A)`` with ``A = 2 d_i h_max`` and
    ``h_max = 2 P0 V0 / P`` the largest quantized speed per axis.
    """
    p0 = (levels - 1) // 2
    h_max = 2.0 * p0 * v0_mps / levels
    if h_max == 0.0 or degree == 0:
        return math.inf
    a_i = 2.0 * degree * h_max
    return float(lambertw(omega * delta * (2.0 * m_bound / gamma) / a_i, 0).real) / omega


@dataclass(frozen=True)
class TriggerParams:
    """Constants of one vessel's trigger (SI units)."""

    omega: float
    delta: float
    tau_min_s: float
    tau_max_s: float
    g0_m: float
    gamma_inf: float
    gamma: float
    m_bound: float
    phi_variant: PhiVariant = "correct"

    def band(self, t_s: float) -> float:
        """b = delta_i G(t) (m)."""
        return self.delta * threshold_g(
            t_s, g0_m=self.g0_m, gamma_inf=self.gamma_inf, omega=self.omega, m_bound=self.m_bound, gamma=self.gamma
        )


class SelfTriggerScheduler:
    """Event-driven state machine of Steps 1-4 (Section III-A), both axes.

    ``on_own_trigger`` is Step 1 (c = 0, new a); ``on_message`` is Step 3-a (c
    accumulates the drift since the last event, a is recomputed). Both return
    the absolute candidate time ``t_n + clamp(min_xy phi + (t_lk - t_n), tau_min, tau_max)``.
    """

    __slots__ = ("p", "t_n", "t_last", "ax", "ay", "cx", "cy", "deadline_s")

    def __init__(self, params: TriggerParams) -> None:
        self.p = params
        self.t_n = 0.0
        self.t_last = 0.0
        self.ax = self.ay = 0.0
        self.cx = self.cy = 0.0
        self.deadline_s = 0.0  # every vessel triggers at t = 0

    def _candidate(self, t_s: float) -> float:
        p = self.p
        b = p.band(t_s)
        tau = min(phi(self.ax, b, self.cx, p.omega, p.phi_variant), phi(self.ay, b, self.cy, p.omega, p.phi_variant))
        tau = tau + (t_s - self.t_n)
        tau = min(max(tau, p.tau_min_s), p.tau_max_s)
        self.deadline_s = self.t_n + tau
        return self.deadline_s

    def on_own_trigger(self, t_s: float, slope_x: float, slope_y: float) -> float:
        """Step 1: a new sample at ``t_s`` with drift rates (m/s); returns the next deadline (s)."""
        self.t_n = self.t_last = t_s
        self.cx = self.cy = 0.0
        self.ax, self.ay = slope_x, slope_y
        return self._candidate(t_s)

    def on_message(self, t_s: float, slope_x: float, slope_y: float) -> float:
        """Step 3-a: neighbour indices changed at ``t_s``; returns the recomputed deadline (s)."""
        dt = t_s - self.t_last
        self.cx += dt * self.ax
        self.cy += dt * self.ay
        self.t_last = t_s
        self.ax, self.ay = slope_x, slope_y
        return self._candidate(t_s)
