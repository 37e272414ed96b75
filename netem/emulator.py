"""Per-message link emulator in simulation time.

Model of one directed link ``src -> dst``
-----------------------------------------
A message offered at step time ``t_s`` goes through these stages, in this
order; each lives in its own module (:class:`LinkEmulator` only runs them):

1. Link state (:mod:`~usvfleet.netem.conditions`): a link that is ``down``
   or cut by a ``partition`` does not exist at the moment; the message is
   dropped at once (no airtime, no random draw).
2. The transmitter queue (:mod:`~usvfleet.netem.queueing`; only when
   ``rate_bps`` is finite): the message needs ``(info_bits + overhead_bits)
   / rate_bps`` seconds of airtime; ``fifo`` tail-drops beyond
   ``queue_limit`` waiting messages, ``latest`` keeps only the newest waiting
   one (the replaced one is dropped, reason ``queue``).
3. to 6. The air, drawn once when the message is offered, with the link
   conditions and the true positions at ``t_s``:

   3. the channel (:mod:`~usvfleet.netem.channel`): jammers (``jam``), range
      cutoff (``range``), log-distance path loss with shadowing
      (``path-loss``);
   4. loss (:mod:`~usvfleet.netem.loss`): Bernoulli (``loss``) or
      Gilbert-Elliott (``burst``);
   5. bit corruption (:mod:`~usvfleet.netem.corruption`). Corrupted payloads
      are checked with the receiver's ``validate``: rejected ones are
      reported as dropped (reason ``corrupt-rejected``, the receiver discards
      them); accepted ones are delivered with reason ``corrupt-wrong-index``
      (without a validator every corrupted message is accepted);
   6. reordering, delay and jitter, duplication (:mod:`~usvfleet.netem.timing`).

   A message lost on the air still occupies the transmitter for its airtime.
7. Delivery (:mod:`~usvfleet.netem.delivery`) at the first simulation step
   ``k dt_s`` at or after the arrival time ``departure + propagation + delay
   + jitter``, and at least one step after the send step; the counters and the
   fate log row are written when the fate is decided.

A message accepted by a link keeps the fate drawn when it was offered, even
if the link changes before it arrives. Draws are made in the order of the
list above and stop at the first loss; so the Gilbert-Elliott chain moves
once per message that reaches the loss stage (not for messages cut, queued
out, jammed or out of range), as tc-netem's chain moves once per packet it
sees. Every random draw comes from the link's own generator
(:mod:`~usvfleet.netem.draws`) seeded by ``SeedSequence([seed, src, dst])``
and is made only for impairments that are switched on, so a pass-through link
(profile ``ideal``) makes no draw at all, and the fate of every message
depends only on the configuration, the seed and the traffic of its own link.
The per-link state of every stage is gathered in :class:`~usvfleet.netem.link.Link`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from usvfleet.netem.channel import channel_drop
from usvfleet.netem.conditions import LinkConditions, cut_reason
from usvfleet.netem.config import NetworkConfig, ScheduleEvent
from usvfleet.netem.corruption import corrupt_payload
from usvfleet.netem.delivery import (DROP_REASONS, STEP_TOLERANCE, Deliveries, Delivery, counter_row, link_counters,
                                     total_counters)
from usvfleet.netem.link import Link
from usvfleet.netem.loss import loss_drop
from usvfleet.netem.params import ResolvedParams
from usvfleet.netem.queueing import BEFORE_NOW_S
from usvfleet.netem.timing import flight_times_s

__all__ = ["DROP_REASONS", "Delivery", "LinkEmulator"]

class LinkEmulator:
    """Deterministic emulator of the directed radio links of a fleet.

    Parameters
    ----------
    config : NetworkConfig
        The scenario's ``[network]`` section.
    links : sequence of (int, int)
        Directed links ``(src, dst)`` that exist (node 0 is the virtual
        leader, 1..N the vessels). ``send`` on any other pair raises.
    seed : int
        Run seed (>= 0); link ``(src, dst)`` draws from
        ``SeedSequence([seed, src, dst])``.
    dt_s : float
        Simulation step (s); deliveries happen at step times ``k dt_s``.
    validate : callable, optional
        The receiver's payload check (``True`` = decodable), used to classify
        corrupted messages.
    record_fates : bool, optional
        Keep the per-message fate log for :meth:`fate_rows` (default). Sweeps
        that only need :meth:`counters` may switch it off.

    Notes
    -----
    Call order per step ``t_k``: :meth:`advance`, :meth:`deliver_due`, then
    the :meth:`send` calls of that step. Counters and fate rows are written
    when a message's fate is decided (at send, or when a ``latest``-queued
    message enters service), so a delivered row may precede its delivery.
    """

    def __init__(
        self,
        config: NetworkConfig,
        links: Sequence[tuple[int, int]],
        seed: int,
        dt_s: float,
        validate: Callable[[bytes], bool] | None = None,
        *,
        record_fates: bool = True,
    ) -> None:
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        if seed < 0:
            raise ValueError(f"seed: must be >= 0, got {seed!r}")
        self._validate = validate
        self._links: dict[tuple[int, int], Link] = {}
        for src, dst in links:
            key = (int(src), int(dst))
            if key[0] == key[1]:
                raise ValueError(f"links: self loop {key[0]}->{key[1]} is not a link")
            if key in self._links:
                raise ValueError(f"links: duplicate link {key[0]}->{key[1]}")
            self._links[key] = Link(key[0], key[1], int(seed), ResolvedParams(config.params_for(*key)))
        self._ordered = [self._links[k] for k in sorted(self._links)]
        for k, entry in enumerate(config.links):
            if not any(entry.matches(link.src, link.dst) for link in self._ordered):
                raise ValueError(
                    f"network.links[{k}]: no link of the topology matches src={entry.src}, dst={entry.dst}"
                )
        self._conditions = LinkConditions(config, self._ordered)
        self._inv_dt = 1.0 / float(dt_s)
        self._deliveries = Deliveries(float(dt_s), record_fates)
        self._latest_waiting: set[tuple[int, int]] = set()  # links whose ``latest`` queue holds a message

    # ---------------------------------------------------- stage 1: link state
    def advance(self, t_s: float) -> list[str]:
        """Apply the schedule events with ``at_s <= t_s``.

        Parameters
        ----------
        t_s : float
            Current step time (s).

        Returns
        -------
        list of str
            One human-readable line per applied event, for the run log.
        """
        return self._conditions.advance(t_s)

    def apply_event(self, event: ScheduleEvent | Mapping[str, Any]) -> str:
        """Apply one schedule action now (also the run-time control entry point).

        Parameters
        ----------
        event : ScheduleEvent or mapping
            A schedule entry (``at_s`` is ignored here; a mapping may omit it).

        Returns
        -------
        str
            What changed, human-readable.

        Raises
        ------
        usvfleet.netem.config.LinkParamsError
            A mapping that is no valid schedule entry, or a ``set`` that
            cannot be realised (the message names the field; nothing is changed).
        """
        return self._conditions.apply_event(event)

    def set_params(self, src: int | None, dst: int | None, **changes: Any) -> None:
        """Change link parameters at run time (effective for messages sent afterwards).

        The change is validated completely, with the scenario's model
        :class:`usvfleet.netem.LinkParams` and its bounds, before any link is
        changed.

        Parameters
        ----------
        src, dst : int or None
            Selected directed links; ``None`` matches every node.
        **changes
            Fields of :class:`netem.LinkParams`; ``profile="name"`` restarts
            the links from that profile first; ``down=True/False`` cuts or
            restores them. Burst-loss and jitter states are kept.

        Raises
        ------
        usvfleet.netem.config.LinkParamsError
            (a ``ValueError`` and :class:`usvfleet.errors.InvalidInputError`)
            An unknown field, an invalid value (the message names the field
            and the constraint) or no link matching ``src``/``dst``.
        """
        self._conditions.set_params(src, dst, changes)

    # ------------------------------------------------------------- traffic
    def send(
        self,
        t_s: float,
        src: int,
        dst: int,
        payload: bytes,
        info_bits: int,
        positions: Mapping[int, tuple[float, float]],
    ) -> None:
        """Offer a message to the link ``src -> dst``.

        Parameters
        ----------
        t_s : float
            Step time of the transmission (s).
        src, dst : int
            Sender and receiver; ``(src, dst)`` must be a link of the topology.
        payload : bytes
            Encoded message.
        info_bits : int
            Information bits of the payload (charged with ``overhead_bits``).
        positions : mapping of int to (float, float)
            True earth-frame positions (m) of the nodes at ``t_s``; read only
            by position-coupled impairments and jammers.
        """
        link = self._links.get((src, dst))
        if link is None:
            raise ValueError(f"send: {src}->{dst} is not a link of the topology")
        params = link.params
        ledger = link.ledger
        deliveries = self._deliveries
        bits = info_bits + params.overhead_bits
        ledger.sent += 1
        ledger.bits_offered += bits
        seq = link.seq
        link.seq = seq + 1
        send_step = int(t_s * self._inv_dt + STEP_TOLERANCE)  # Deliveries.step_of, inlined (hot path)
        # 1. link state
        if link.passthrough:  # fast path: exactly one step later, no draw
            deliveries.next_step(ledger, t_s, send_step, seq, bits, payload)
            return
        if link.down or link.partitioned:
            deliveries.drop(ledger, t_s, seq, bits, cut_reason(link), None)
            return
        # 2. transmitter queue: when the message gets the transmitter (None: it waits, ``latest``)
        if params.unlimited_rate:
            airtime_s = 0.0
            start_s: float | None = t_s
        else:
            airtime_s = bits / params.rate_bps
            if params.latest:
                previous, previous_start_s, start_s = link.transmitter.offer_latest(t_s, airtime_s)
                if previous is not None:  # the message that waited: served by now, or superseded
                    self._latest_waiting.discard((src, dst))
                    self._settle_waited(link, previous, previous_start_s)
            else:
                start_s = link.transmitter.fifo_start_s(t_s, airtime_s, params.queue_limit)
                if start_s is None:
                    deliveries.drop(ledger, t_s, seq, bits, "queue", None)
                    return
        # 3.-6. the air, drawn now even if the message waits for the transmitter
        outcome = self._air(link, params, payload, info_bits, positions)
        if start_s is None:
            link.transmitter.wait((t_s, send_step, seq, bits, airtime_s, outcome))
            self._latest_waiting.add((src, dst))
            return
        # 7. delivery
        deliveries.settle(ledger, t_s, send_step, seq, bits, start_s, airtime_s, outcome)

    def _serve_latest(self, link: Link, t_s: float) -> None:
        """Settle the waiting ``latest`` message of ``link`` if the transmitter is free by ``t_s``."""
        served = link.transmitter.serve_waiting(t_s)
        if served is not None:
            self._latest_waiting.discard((link.src, link.dst))
            self._settle_waited(link, *served)

    def _settle_waited(self, link: Link, message: tuple, start_s: float | None) -> None:
        """Settle a message that waited in the ``latest`` queue: served at ``start_s``, or superseded (``None``)."""
        send_s, send_step, seq, bits, airtime_s, outcome = message
        if start_s is None:
            self._deliveries.drop(link.ledger, send_s, seq, bits, "queue", None)
        else:
            self._deliveries.settle(link.ledger, send_s, send_step, seq, bits, start_s, airtime_s, outcome)

    def _air(
        self,
        link: Link,
        params: ResolvedParams,
        payload: bytes,
        info_bits: int,
        positions: Mapping[int, tuple[float, float]],
    ) -> tuple:
        """Stages 3 to 6: the outcome ``(reason, payload, wrong, flight_s, dup_flight_s, in_order)``.

        ``reason`` is empty unless the message is lost; see :meth:`Deliveries.settle`.
        """
        draws = link.draws
        distance_m = 0.0
        jams = self._conditions.jams
        if params.needs_distance or jams:
            try:
                xs, ys = positions[link.src]
                xd, yd = positions[link.dst]
            except KeyError as err:
                raise ValueError(f"positions: no position for node {err.args[0]} (link {link.name})") from None
            distance_m = math.hypot(xd - xs, yd - ys)
            # 3. channel
            reason = channel_drop(params, jams.values(), xs, ys, xd, yd, distance_m, draws)
            if reason:
                return (reason, payload, False, 0.0, None, False)
        # 4. loss
        if params.random_loss:
            reason = loss_drop(params, link.chain, draws)
            if reason:
                return (reason, payload, False, 0.0, None, False)
        # 5. corruption
        wrong = False
        if params.corrupting:
            received = corrupt_payload(payload, info_bits, params.corrupt, params.bit_error_rate, draws)
            if received != payload:
                payload = received
                if self._validate is not None and not self._validate(payload):
                    return ("corrupt-rejected", payload, False, 0.0, None, False)
                wrong = True
        # 6. delay, jitter, reordering, duplication
        propagation_s = distance_m / params.propagation_speed_mps if params.needs_distance else 0.0
        flight_s, dup_flight_s = flight_times_s(params, link.jitter, draws, propagation_s)
        return ("", payload, wrong, flight_s, dup_flight_s, params.in_order)

    # ---------------------------------------------------- stage 7: delivery
    def deliver_due(self, t_s: float) -> list[Delivery]:
        """Hand over every message whose delivery step is ``<= t_s``.

        Parameters
        ----------
        t_s : float
            Current step time (s).

        Returns
        -------
        list of Delivery
            Ordered by ``deliver_s``, then ``seq``, then ``src``, ``dst``.
        """
        if self._latest_waiting:
            for key in sorted(self._latest_waiting):
                # strictly before t_s: one starting at t_s may still be superseded by a send at t_s,
                # and it cannot be due at t_s anyway (its airtime is > 0)
                self._serve_latest(self._links[key], t_s - BEFORE_NOW_S)
        return self._deliveries.due(t_s)

    # ----------------------------------------------------------- reporting
    def fate_rows(self) -> list[dict[str, Any]]:
        """Drain the fate log rows decided since the last call.

        Returns
        -------
        list of dict
            Keys ``send_s, src, dst, seq, bits, fate, reason, deliver_s,
            queue_delay_s``. ``bits`` = info + overhead; ``fate`` is
            ``delivered``, ``dropped`` or ``duplicate`` (the extra copy);
            ``reason`` is empty, a drop reason (:data:`DROP_REASONS`) or
            ``corrupt-wrong-index`` (delivered with flipped bits);
            ``deliver_s`` is ``None`` for drops; ``queue_delay_s`` (s) is the
            wait for the transmitter, ``None`` if the message never started
            service.
        """
        return self._deliveries.drain_rows()

    def counters(self) -> dict[str, Any]:
        """Per-link and total counters for ``summary.json``.

        Returns
        -------
        dict
            ``{"links": {"1->2": {...}}, "total": {...}}`` with ``sent``,
            ``delivered`` (originals, including corrupt-wrong-index),
            ``dropped`` (by reason), ``duplicated`` (extra copies),
            ``corrupted_wrong``, ``corrupted_rejected`` (also in
            ``dropped["corrupt-rejected"]``), ``bits_offered``,
            ``bits_delivered``, ``latency_mean_s`` and ``latency_p99_s``
            (send step to delivery step, ``None`` without deliveries),
            ``queue_max`` (most messages waiting) and ``waiting`` (queued,
            fate not decided yet). ``sent = delivered + sum(dropped) + waiting``.
        """
        per_link = {link.name: link_counters(link.ledger, link.transmitter) for link in self._ordered}
        total = total_counters(per_link.values(), (link.ledger.latency_ns for link in self._ordered))
        return {"links": per_link, "total": total}

    def counter_rows(self) -> list[tuple[float, ...]]:
        """The viewer's share of :meth:`counters`, one row of numbers per link in :meth:`links` order.

        Returns
        -------
        list of tuple
            ``src, dst``, the cumulative :data:`~usvfleet.netem.delivery.COUNTER_COLUMNS`
            (``latency_mean_s`` NaN before the first delivery), then the drops
            by reason in :data:`DROP_REASONS` order. Cheaper than
            :meth:`counters`: no dictionaries, no percentile.
        """
        return [counter_row(link.ledger, link.transmitter) for link in self._ordered]

    def link_state(self) -> dict[str, str]:
        """Per link ``"delivering"``, ``"lossy"``, ``"down"`` or ``"partitioned"`` (for the viewer).

        ``partitioned``: cut by a partition of the schedule. ``down``: cut by
        the schedule (down) or the last message was lost to range or a jammer.
        ``lossy``: random loss or corruption is configured, or the last message
        was dropped (other than by a cut that has since been lifted).
        """
        states = {}
        for link in self._ordered:
            last_reason = link.ledger.last_reason
            if link.partitioned and not link.down:
                states[link.name] = "partitioned"
            elif link.down or last_reason in ("range", "jam"):
                states[link.name] = "down"
            elif link.params.lossy or last_reason not in (None, "down", "partition"):
                states[link.name] = "lossy"
            else:
                states[link.name] = "delivering"
        return states

    def params(self, src: int, dst: int) -> dict[str, Any]:
        """Current complete parameter set of the link ``src -> dst`` (a copy)."""
        link = self._links.get((src, dst))
        if link is None:
            raise ValueError(f"params: {src}->{dst} is not a link of the topology")
        return dict(link.params.values)

    @property
    def links(self) -> list[tuple[int, int]]:
        """The directed links, sorted."""
        return [(link.src, link.dst) for link in self._ordered]
