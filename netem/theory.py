"""Closed-form statistics of the link models (used by the emulator and its tests).

All functions are pure; probabilities are per message.
"""

from __future__ import annotations

import math

__all__ = [
    "PARETO_SHAPE",
    "gilbert_elliott_mean_burst",
    "gilbert_elliott_stationary_loss",
    "gilbert_transitions",
    "jitter_std_s",
    "log_distance_packet_error_rate",
    "log_distance_rx_power_dbm",
    "normal_cdf",
    "standard_pareto",
]

#: Shape of the pareto jitter (as tc-netem's ``paretotable``); its variance is finite.
PARETO_SHAPE = 3.0
_PARETO_MEAN = PARETO_SHAPE / (PARETO_SHAPE - 1.0)  # of x_m * U**(-1/a) with x_m = 1
_PARETO_STD = math.sqrt(PARETO_SHAPE / ((PARETO_SHAPE - 1.0) ** 2 * (PARETO_SHAPE - 2.0)))
_SQRT2 = math.sqrt(2.0)


def normal_cdf(z: float) -> float:
    """Standard normal CDF."""
    return 0.5 * math.erfc(-z / _SQRT2)


def standard_pareto(upper_tail: float) -> float:
    """Pareto (shape :data:`PARETO_SHAPE`) quantile at ``1 - upper_tail``, standardised to mean 0, std 1.

    Parameters
    ----------
    upper_tail : float
        Probability mass above the returned value, in (0, 1].
    """
    return (upper_tail ** (-1.0 / PARETO_SHAPE) - _PARETO_MEAN) / _PARETO_STD


def jitter_std_s(jitter_s: float, distribution: str) -> float:
    """Standard deviation (s) of the delay for a jitter parameter ``jitter_s`` (s).

    ``uniform`` is tc-netem's ``delay +- jitter`` (std ``jitter / sqrt(3)``);
    the others use ``jitter_s`` as the standard deviation. Clipping at zero
    delay is not accounted for.
    """
    return jitter_s / math.sqrt(3.0) if distribution == "uniform" else jitter_s


def gilbert_transitions(loss: float, burst_length: float) -> tuple[float, float]:
    """Transition probabilities ``(p, r)`` of the simple Gilbert model.

    Parameters
    ----------
    loss : float
        Mean loss rate in [0, 1).
    burst_length : float
        Mean number of consecutive losses (>= 1).

    Returns
    -------
    tuple of float
        ``p`` (good -> bad) and ``r`` (bad -> good), with loss only in the bad
        state: ``loss = p / (p + r)`` and ``burst_length = 1 / r``.
    """
    r = 1.0 / burst_length
    p = loss * r / (1.0 - loss)
    return p, r


def gilbert_elliott_stationary_loss(p: float, r: float, loss_bad: float, loss_good: float) -> float:
    """Stationary loss rate ``(r (1-k) + p (1-h)) / (p + r)`` of the Gilbert-Elliott chain."""
    if p + r == 0.0:
        return loss_good  # the chain never leaves its (good) initial state
    return (r * loss_good + p * loss_bad) / (p + r)


def gilbert_elliott_mean_burst(p: float, r: float, loss_bad: float, loss_good: float) -> float:
    """Mean length (messages) of a run of consecutive losses of the Gilbert-Elliott chain.

    Loss of message n depends on the state at n, which then moves to the
    state of message n + 1. The mean run length is ``P(L_n) / P(L_n, not L_n+1)``.
    """
    if p + r == 0.0:
        return math.inf if loss_good == 1.0 else 1.0 / (1.0 - loss_good)
    pi_bad = p / (p + r)
    pi_good = 1.0 - pi_bad
    # P(next message not lost | current state)
    keep_after_good = (1.0 - p) * (1.0 - loss_good) + p * (1.0 - loss_bad)
    keep_after_bad = r * (1.0 - loss_good) + (1.0 - r) * (1.0 - loss_bad)
    loss_then_keep = pi_good * loss_good * keep_after_good + pi_bad * loss_bad * keep_after_bad
    loss_rate = pi_good * loss_good + pi_bad * loss_bad
    return math.inf if loss_then_keep == 0.0 else loss_rate / loss_then_keep


def log_distance_rx_power_dbm(
    distance_m: float, tx_power_dbm: float, ref_loss_db: float, ref_distance_m: float, exponent: float
) -> float:
    """Mean received power (dBm) of the log-distance model (no shadowing).

    Distances below ``ref_distance_m`` are treated as ``ref_distance_m``.
    """
    d = max(distance_m, ref_distance_m)
    return tx_power_dbm - ref_loss_db - 10.0 * exponent * math.log10(d / ref_distance_m)


def log_distance_packet_error_rate(
    distance_m: float,
    tx_power_dbm: float,
    ref_loss_db: float,
    ref_distance_m: float,
    exponent: float,
    shadowing_std_db: float,
    sensitivity_dbm: float,
) -> float:
    """Packet error rate ``Q((P_mean(d) - sensitivity) / sigma)`` under log-normal shadowing."""
    margin_db = log_distance_rx_power_dbm(distance_m, tx_power_dbm, ref_loss_db, ref_distance_m, exponent) - sensitivity_dbm
    if shadowing_std_db == 0.0:
        return 0.0 if margin_db >= 0.0 else 1.0
    return normal_cdf(-margin_db / shadowing_std_db)
