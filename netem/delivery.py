"""Stage 7 of the link pipeline: delivery steps, the fate log and the counters.

When a message's fate is decided (at send, or for a ``latest``-queued one
when it gets the transmitter) this stage

- for a drop: counts the reason and writes a ``dropped`` row;
- for a delivery: computes the arrival ``departure + flight time``, holds it
  back to the latest earlier arrival of the link when ``in_order`` is set,
  rounds it up to the first step ``k dt_s`` at or after it, but at least one
  step after the send step, counts it and its latency, writes a ``delivered``
  row (reason ``corrupt-wrong-index`` if bits were flipped) and files the
  :class:`Delivery` under that step; a duplicate gets its own arrival and a
  ``duplicate`` row.

:meth:`Deliveries.due` hands over what is due by a step, in order.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from usvfleet.netem.queueing import Transmitter

__all__ = ["COUNTER_COLUMNS", "DROP_REASONS", "STEP_TOLERANCE", "Deliveries", "Delivery", "LinkLedger", "counter_row",
           "latency_stats", "link_counters", "total_counters"]

#: Every reason a message can be dropped for (keys of ``counters()[...]["dropped"]``).
DROP_REASONS: tuple[str, ...] = (
    "loss",
    "burst",
    "range",
    "path-loss",
    "queue",
    "down",
    "partition",
    "jam",
    "corrupt-rejected",
)

#: The counters of one link in a :func:`counter_row`, after ``src`` and ``dst`` and before the drops by
#: reason (:data:`DROP_REASONS`): what the viewer plots, without building :func:`link_counters`.
COUNTER_COLUMNS: tuple[str, ...] = ("sent", "delivered", "bits_offered", "bits_delivered", "latency_mean_s", "queue_max")

STEP_TOLERANCE = 1e-6  # fraction of a step: absorbs float error of k * dt_s

#: Counters summed over the links in ``counters()["total"]``.
_SUMMED = ("sent", "delivered", "duplicated", "corrupted_wrong", "corrupted_rejected", "bits_offered",
           "bits_delivered", "waiting")


@dataclass(frozen=True, slots=True)
class Delivery:
    """A message handed to its receiver.

    Attributes
    ----------
    src, dst : int
        Sender and receiver node ids.
    payload : bytes
        Payload as received (bits may be flipped by corruption).
    send_s : float
        Step time at which it was sent (s).
    deliver_s : float
        Step time at which it is delivered (s).
    seq : int
        Per-link sequence number of the message (0, 1, ... in send order);
        a duplicate carries the number of its original.
    """

    src: int
    dst: int
    payload: bytes
    send_s: float
    deliver_s: float
    seq: int


class LinkLedger:
    """What the delivery stage keeps per link: counters, the latest arrival, the last drop reason.

    Attributes
    ----------
    src, dst : int
        The link.
    sent, delivered, duplicated, corrupted_wrong, corrupted_rejected : int
        Message counts (see :meth:`usvfleet.netem.LinkEmulator.counters`).
    bits_offered, bits_delivered : int
        Bits (info + overhead) of the messages sent and delivered.
    dropped : dict of str to int
        Drops by reason (:data:`DROP_REASONS`).
    latency_ns : dict of int to int
        Histogram of send-to-delivery latencies (ns): they are few distinct step multiples.
    last_arrival : float
        Latest arrival time so far (s), for ``in_order``.
    last_reason : str or None
        Drop reason of the last decided message (``None``: delivered).
    """

    __slots__ = (
        "src",
        "dst",
        "sent",
        "delivered",
        "duplicated",
        "corrupted_wrong",
        "corrupted_rejected",
        "bits_offered",
        "bits_delivered",
        "dropped",
        "latency_ns",
        "last_arrival",
        "last_reason",
    )

    def __init__(self, src: int, dst: int) -> None:
        self.src, self.dst = src, dst
        self.sent = 0
        self.delivered = 0
        self.duplicated = 0
        self.corrupted_wrong = 0
        self.corrupted_rejected = 0
        self.bits_offered = 0
        self.bits_delivered = 0
        self.dropped = dict.fromkeys(DROP_REASONS, 0)
        self.latency_ns: dict[int, int] = {}
        self.last_arrival = -math.inf
        self.last_reason: str | None = None


class Deliveries:
    """The messages on their way to the receivers, filed by delivery step, and the fate log.

    Parameters
    ----------
    dt_s : float
        Simulation step (s).
    record_fates : bool
        Keep the per-message fate log rows.
    """

    def __init__(self, dt_s: float, record_fates: bool) -> None:
        self._dt_s = dt_s
        self._inv_dt = 1.0 / dt_s
        self._record = record_fates
        self._pending: dict[int, list[Delivery]] = {}  # delivery step -> messages
        self._pending_steps: list[int] = []  # heap of the keys of _pending
        self.rows: list[dict[str, Any]] = []

    def step_of(self, t_s: float) -> int:
        """Index of the step at time ``t_s`` (s)."""
        return int(t_s * self._inv_dt + STEP_TOLERANCE)

    def next_step(self, ledger: LinkLedger, send_s: float, send_step: int, seq: int, bits: int,
                  payload: bytes) -> None:
        """Deliver a message of a pass-through link exactly one step after it was sent."""
        deliver_step = send_step + 1
        deliver_s = deliver_step * self._dt_s
        ledger.delivered += 1
        ledger.bits_delivered += bits
        key = round((deliver_s - send_s) * 1e9)
        ledger.latency_ns[key] = ledger.latency_ns.get(key, 0) + 1
        ledger.last_reason = None
        delivery = Delivery(ledger.src, ledger.dst, payload, send_s, deliver_s, seq)
        bucket = self._pending.get(deliver_step)  # _file, inlined: the pass-through path is the hottest
        if bucket is None:
            self._pending[deliver_step] = [delivery]
            heapq.heappush(self._pending_steps, deliver_step)
        else:
            bucket.append(delivery)
        if self._record:
            self.rows.append(_fate_row(ledger, send_s, seq, bits, "delivered", "", deliver_s, 0.0))

    def drop(self, ledger: LinkLedger, send_s: float, seq: int, bits: int, reason: str,
             queue_delay_s: float | None) -> None:
        """Record a dropped message (``queue_delay_s`` ``None``: it never got the transmitter)."""
        ledger.dropped[reason] += 1
        ledger.last_reason = reason
        if self._record:
            self.rows.append(_fate_row(ledger, send_s, seq, bits, "dropped", reason, None, queue_delay_s))

    def settle(self, ledger: LinkLedger, send_s: float, send_step: int, seq: int, bits: int, start_s: float,
               airtime_s: float, outcome: tuple) -> None:
        """Record the fate of a message that got the transmitter at ``start_s`` (s).

        Parameters
        ----------
        ledger : LinkLedger
            The link's ledger (updated).
        send_s : float
            Send step time (s).
        send_step : int
            Its step index.
        seq, bits : int
            Sequence number and bits (info + overhead).
        start_s, airtime_s : float
            Service start (s) and airtime (s) at the transmitter.
        outcome : tuple
            What the air stages decided: ``(reason, payload, wrong,
            flight_s, dup_flight_s, in_order)``; ``reason`` non-empty for a
            drop, ``wrong`` for a delivered payload with flipped bits,
            ``dup_flight_s`` ``None`` without a duplicate.
        """
        reason, payload, wrong, flight_s, dup_flight_s, in_order = outcome
        queue_delay_s = start_s - send_s
        if reason:
            if reason == "corrupt-rejected":
                ledger.corrupted_rejected += 1
            self.drop(ledger, send_s, seq, bits, reason, queue_delay_s)
            return
        departure_s = start_s + airtime_s
        deliver_step = self._arrival_step(ledger, departure_s + flight_s, send_step, in_order)
        deliver_s = deliver_step * self._dt_s
        ledger.delivered += 1
        ledger.bits_delivered += bits
        ledger.last_reason = None
        if wrong:
            ledger.corrupted_wrong += 1
        key = round((deliver_s - send_s) * 1e9)
        ledger.latency_ns[key] = ledger.latency_ns.get(key, 0) + 1
        self._file(deliver_step, Delivery(ledger.src, ledger.dst, payload, send_s, deliver_s, seq))
        if self._record:
            row_reason = "corrupt-wrong-index" if wrong else ""
            self.rows.append(_fate_row(ledger, send_s, seq, bits, "delivered", row_reason, deliver_s, queue_delay_s))
        if dup_flight_s is not None:
            dup_step = self._arrival_step(ledger, departure_s + dup_flight_s, send_step, in_order)  # same rules
            dup_deliver_s = dup_step * self._dt_s
            ledger.duplicated += 1
            self._file(dup_step, Delivery(ledger.src, ledger.dst, payload, send_s, dup_deliver_s, seq))
            if self._record:
                self.rows.append(_fate_row(ledger, send_s, seq, bits, "duplicate", "", dup_deliver_s, queue_delay_s))

    def _arrival_step(self, ledger: LinkLedger, arrival_s: float, send_step: int, in_order: bool) -> int:
        """Step at which a message arriving at ``arrival_s`` (s) is delivered; updates the link's last arrival.

        The arrival is held back to the latest earlier one of the link when ``in_order``; the delivery is
        the first step at or after it, and at least the step after the send step.
        """
        if in_order and arrival_s < ledger.last_arrival:
            arrival_s = ledger.last_arrival
        if arrival_s > ledger.last_arrival:
            ledger.last_arrival = arrival_s
        return max(send_step + 1, math.ceil(arrival_s * self._inv_dt - STEP_TOLERANCE))

    def _file(self, step: int, delivery: Delivery) -> None:
        bucket = self._pending.get(step)
        if bucket is None:
            self._pending[step] = [delivery]
            heapq.heappush(self._pending_steps, step)
        else:
            bucket.append(delivery)

    def due(self, t_s: float) -> list[Delivery]:
        """Remove and return every message filed under a step ``<= t_s`` (s).

        Ordered by step, then ``seq``, ``src``, ``dst``.
        """
        now_step = int(t_s * self._inv_dt + STEP_TOLERANCE)
        steps = self._pending_steps
        if not steps or steps[0] > now_step:
            return []
        due: list[Delivery] = []
        while steps and steps[0] <= now_step:
            bucket = self._pending.pop(heapq.heappop(steps))
            if len(bucket) > 1:
                bucket.sort(key=lambda d: (d.seq, d.src, d.dst))
            due.extend(bucket)
        return due

    def drain_rows(self) -> list[dict[str, Any]]:
        """Remove and return the fate log rows written so far."""
        rows, self.rows = self.rows, []
        return rows


def _fate_row(ledger: LinkLedger, send_s: float, seq: int, bits: int, fate: str, reason: str,
              deliver_s: float | None, queue_delay_s: float | None) -> dict[str, Any]:
    """One row of the fate log (``radio.csv``): what became of one message on one link."""
    return {"send_s": send_s, "src": ledger.src, "dst": ledger.dst, "seq": seq, "bits": bits, "fate": fate,
            "reason": reason, "deliver_s": deliver_s, "queue_delay_s": queue_delay_s}


def _latency_mean_ns(histogram_ns: Mapping[int, int]) -> tuple[int, float]:
    """Deliveries and their mean latency (ns; NaN without any) of a latency histogram: a few distinct step
    multiples, so cheap (unlike the p99's sort)."""
    count = sum(histogram_ns.values())
    return count, (sum(k * n for k, n in histogram_ns.items()) / count if count else math.nan)


def latency_stats(histogram_ns: Mapping[int, int]) -> dict[str, float | None]:
    """Mean and nearest-rank 99th percentile (s) of a latency histogram in ns."""
    count, mean_ns = _latency_mean_ns(histogram_ns)
    if count == 0:
        return {"latency_mean_s": None, "latency_p99_s": None}
    rank = math.ceil(0.99 * count)
    cumulative = 0
    p99_ns = 0
    for key in sorted(histogram_ns):
        cumulative += histogram_ns[key]
        if cumulative >= rank:
            p99_ns = key
            break
    return {"latency_mean_s": mean_ns * 1e-9, "latency_p99_s": p99_ns * 1e-9}


def link_counters(ledger: LinkLedger, transmitter: Transmitter) -> dict[str, Any]:
    """The ``counters()`` entry of one link."""
    return {
        "sent": ledger.sent,
        "delivered": ledger.delivered,
        "dropped": dict(ledger.dropped),
        "duplicated": ledger.duplicated,
        "corrupted_wrong": ledger.corrupted_wrong,
        "corrupted_rejected": ledger.corrupted_rejected,
        "bits_offered": ledger.bits_offered,
        "bits_delivered": ledger.bits_delivered,
        **latency_stats(ledger.latency_ns),
        "queue_max": transmitter.queue_max,
        "waiting": 0 if transmitter.waiting is None else 1,
    }


def counter_row(ledger: LinkLedger, transmitter: Transmitter) -> tuple[float, ...]:
    """One link's cumulative counters as numbers: ``src, dst``, then :data:`COUNTER_COLUMNS`, then the drops
    in :data:`DROP_REASONS` order; ``latency_mean_s`` is NaN before the first delivery."""
    mean_s = _latency_mean_ns(ledger.latency_ns)[1] * 1e-9
    dropped = ledger.dropped
    return (ledger.src, ledger.dst, ledger.sent, ledger.delivered, ledger.bits_offered, ledger.bits_delivered, mean_s,
            transmitter.queue_max, *(dropped[r] for r in DROP_REASONS))


def total_counters(entries: Iterable[dict[str, Any]], histograms: Iterable[Mapping[int, int]]) -> dict[str, Any]:
    """The ``counters()["total"]`` entry: sums of the per-link entries, the largest queue, pooled latencies."""
    total: dict[str, Any] = {
        "sent": 0,
        "delivered": 0,
        "dropped": dict.fromkeys(DROP_REASONS, 0),
        "duplicated": 0,
        "corrupted_wrong": 0,
        "corrupted_rejected": 0,
        "bits_offered": 0,
        "bits_delivered": 0,
        "queue_max": 0,
        "waiting": 0,
    }
    for entry in entries:
        for name in _SUMMED:
            total[name] += entry[name]
        total["queue_max"] = max(total["queue_max"], entry["queue_max"])
        for reason, n in entry["dropped"].items():
            total["dropped"][reason] += n
    all_latency: dict[int, int] = {}
    for histogram in histograms:
        for key, n in histogram.items():
            all_latency[key] = all_latency.get(key, 0) + n
    total.update(latency_stats(all_latency))
    return total
