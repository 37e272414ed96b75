"""Wire formats of the fleet runtime: every message on every key, in one table.

One lockstep step k costs 2N + 1 deliveries plus the radio transmissions that
exist and a viewer's frame every few steps (N vessels; ``bench/bench_limit.py``
counts them on a running fleet)::

    plant --truth/tick--> link               truth + on-board data of step k, the vessels' radio tx count of step k-1
    plant --truth/frame-> viz                the same, every viz.scalar_period_s of simulation time only,
                                             viz.frames_per_message of them per message
    link  --step/<i>----> vessel i           its on-board data + every radio delivery of step k
    vessel i --radio/tx/<i>--> link          (only when it transmits, before its command)
    vessel i --cmd/<i>-------> plant
    link  --step/0------> leader             the clock, at the leader's broadcast steps only
    leader --radio/tx/0--> link              its broadcast, and the step of its next one

The leader's beacon depends on nothing but the leader's own path, so at each
broadcast it knows its next one (``LeaderBeacon.next_broadcast_step``, looking at
most ``fleet.leader_lookahead_s`` ahead: without a broadcast by then it is woken
there with nothing to send); the link emulator wakes it at that step only and, in
lockstep, serves the next step once its answer is in. Between wake-ups the
leader costs no message at all.

Paths (``fleet.data_path``): by default every message above except the
viewer's ``truth/frame`` travels on the direct data path, peer to peer: each
vessel's (and the leader's) data session connects straight to the plant's and
the link emulator's listening sessions, which authenticate it and enforce the
run's ACL themselves; the link emulator takes the tick on a session of its own
connected to the plant's. ``truth/frame``, statistics, liveliness and control
always go through the router. With
``fleet.data_path = "router"``, or a run across hosts, everything goes through
the router. Same messages, same order per sender, same run.

The plant owns truth and the clock (step k+1 starts when every command of
step k is in); the link emulator is the only path of radio traffic and
relays each vessel's on-board data unchanged, together with the radio
deliveries of the step, so that a vessel gets one message per step and never
a position.

Sensing costs no message of its own where the vessel knows it in advance. A
vessel's command says whether it will sense at the next step for certain (its
strategy's :meth:`~usvfleet.agents.strategy.Strategy.senses_at`: the
self-triggered schemes at their scheduled crossing time, the periodic ones at
their period, the event-triggered ones at every step); the plant then takes
the vessel's relative measurement as it publishes that step's tick, from the
same state a query would see (for step 0, which no command precedes, it asks
a fresh copy of the vessel's agent built from the same scenario), and the
link emulator relays it unchanged in the vessel's step message. Any other
sensing (a trigger brought forward by a neighbour's message, a request, a
silent sender) is a query to the plant (``sense/<i>``), answered from the
step's state as before. In lockstep the measurement is never taken when the
vessel will not use it: its noise draws stay in the in-process runtime's
order (a paced vessel that skips a step leaves that step's one unused:
``sensed_unused``). ``fleet.sense_in_step`` off: every sensing a query.

Wire formats (little endian, ``struct``), all on keys of :class:`usvfleet.fleet.transport.Keys`:

================== ============================ ==========================================
key                format                       fields
================== ============================ ==========================================
truth/tick         ``<QdI`` + f64 x (2 + 6N)    k, t, radio tx count of the vessels at step k-1,
                   [+ measurements]             leader x y, x y psi per vessel, u v r per vessel;
                                                then, if any vessel senses at step k in advance,
                                                ``<H`` count and count times ``<HH`` vessel, length
                                                + its measurement (the bytes of a sense/<i> reply)
truth/frame        truth/tick x 1..F            the viewer's copies of the ticks of the steps where
                                                ``t >= previous frame + viz.scalar_period_s``,
                                                F = ``viz.frames_per_message`` per message
                                                (fewer when the first has waited ``viz.batch_s``
                                                of wall time, and in the last; the stop tick alone;
                                                never with measurements)
step/<i>, i >= 1   ``<Qd4dHH`` + measurement    k, t, u, v, r, psi of vessel i, number of deliveries m,
                   + deliveries                 length s of its measurement of step k (``0xFFFF``: none);
                                                then the s bytes; then m times ``<HH`` sender, length +
                                                payload bytes, in the step's delivery order
step/0             ``<Qd``                      k, t (the leader's clock, at its broadcast steps)
cmd/<i>, i >= 1    ``<QddIBii``                 k, u_r, r_r (otter model: tau_X N, tau_N N m), radio tx count
                                                of vessel i at step k (at most N: the index and requests),
                                                flags (bit 0: it senses at step k+1 for certain; bit 1: it
                                                triggered at step k), the trigger's index pair (x, y; raw
                                                strategy and no trigger: 0, 0)
sense/<i>          reply f64 x 2 (n_i + l_i)    body-frame neighbour offsets then the leader's (m)
radio/tx/<i>       codec bytes                  the index pair (2 bytes), or a change-code message
                                                (1 or 2 bytes: 1, 3 or 10 information bits, an end
                                                bit, zero padding), or (``self-triggered-lt``) a
                                                request: a spare word of the full pair's width addressed
                                                to one neighbour, sent after the index; attachment
                                                ``<Q`` = step of sending. The leader's (radio/tx/0):
                                                its broadcast, or empty when it has none; attachment
                                                ``<QQ`` = step of sending, step of its next broadcast
                                                (``n_steps``: none)
stats/triggers     ``<QdHii`` x count           the plant: the trigger events of the commands it took since its
                                                last such message (k, t, vessel, index x, index y), in the
                                                order taken, sent just before each ``truth/frame`` message
                                                (and at the end); at most :data:`MAX_MESSAGE_BYTES` each
                                                (:func:`pack_triggers`, :func:`unpack_triggers`)
stats/clock        JSON                         ``{"phase": "start" | "stop", "steps": ...}`` (the plant)
stats/link         ``<QdHBB`` + records         k, t, links, counters per link, drop reasons; per link
                                                ``<HHB`` sender, receiver, state (:data:`LINK_STATES`), the
                                                cumulative counters of the viewer's plots as ``<f8``
                                                (``COUNTER_COLUMNS``, then the drops in ``DROP_REASONS``
                                                order) (the link emulator, while a viewer is in the run;
                                                checked by :func:`unpack_link_stats`)
stats/link/total   JSON                         ``{"t_s", "total": {...}}`` (the link emulator, every 0.5 s of
                                                wall time, for the launcher's progress line; checked by
                                                :func:`unpack_link_total`)
stats/final/<name> JSON                         a process's final figures; longer than
                                                :data:`MAX_MESSAGE_BYTES`: in parts, attachment
                                                ``<HH`` = part, parts (:func:`final_parts`)
================== ============================ ==========================================

The link emulator charges each radio message the information bits its codec reads from the payload
(``info_bits_of``: constant for the index pair, per message for the change code); a payload that is no
message of the run's codec never goes on the air (``transport.tx_unframed``).

``k = STOP_STEP`` on truth/tick and truth/frame (header only, with the last step's tx count) and on step/<i>
tells every process that the run is over.
In paced mode the same messages flow. The plant
does not wait for commands (one missing at the step's wall-clock end is late)
and looks for them every ``fleet.paced_poll_s`` until all are in; the link serves each
tick as it comes with the transmissions that have arrived.
"""

from __future__ import annotations

import functools
import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvfleet.netem.delivery import COUNTER_COLUMNS, DROP_REASONS
from usvfleet.viz.linkstats import LinkSnapshot

STOP_STEP = (1 << 64) - 1

TICK_HEAD = struct.Struct("<QdI")
STEP_HEAD = struct.Struct("<Qd4dHH")
LEADER_STEP = struct.Struct("<Qd")
DELIVERY = struct.Struct("<HH")  # sender, payload length
CMD = struct.Struct("<QddIBii")
#: bit of a command's flags: the vessel senses at the next step for certain (the plant measures for it in advance)
CMD_SENSE_NEXT = 1
#: bit of a command's flags: the vessel triggered at its step (the command carries the index pair it sent)
CMD_TRIGGERED = 2
#: every flag a command may carry
CMD_FLAGS = CMD_SENSE_NEXT | CMD_TRIGGERED
#: a step message's measurement length meaning "no measurement attached"
NO_MEASUREMENT = 0xFFFF
SENSED_COUNT = struct.Struct("<H")  # measurements in a tick
SENSED_ENTRY = struct.Struct("<HH")  # vessel, measurement length (bytes)
STEP = struct.Struct("<Q")
LEADER_TX = struct.Struct("<QQ")  # the leader's radio/tx/0 attachment: step of sending, its next broadcast step
#: one trigger event of ``stats/triggers``: step, time (s), vessel, index x, index y
TRIGGER = struct.Struct("<QdHii")


class WireError(ValueError):
    """A payload does not have the layout of its key; the receiver counts it and drops it."""


#: The longest payload sent as one message. Zenoh's low-latency transport (``fleet.zenoh_lowlatency``) does
#: not fragment messages (eclipse-zenoh/zenoh#1087) and a long one can be lost without an error: the 53.7 kB
#: final statistics of a 50-vessel link emulator never reached the launcher (they did with the low-latency
#: transport off). Final statistics longer than this go in parts (:func:`final_parts`); the plant sends fewer
#: frames per ``truth/frame`` message when a fleet's ticks are long.
MAX_MESSAGE_BYTES = 16 * 1024
#: attachment of a part of a ``stats/final/<name>`` message: part, parts
FINAL_PART = struct.Struct("<HH")
_MAX_FINAL_PARTS = 1024


def final_parts(payload: bytes) -> list[tuple[bytes, bytes | None]]:
    """``(payload, attachment)`` of each message of a ``stats/final/<name>``: the payload alone (no attachment)
    up to :data:`MAX_MESSAGE_BYTES`, else parts of that size, each with its :data:`FINAL_PART` attachment."""
    if len(payload) <= MAX_MESSAGE_BYTES:
        return [(payload, None)]
    pieces = [payload[o:o + MAX_MESSAGE_BYTES] for o in range(0, len(payload), MAX_MESSAGE_BYTES)]
    if len(pieces) > _MAX_FINAL_PARTS:
        raise ValueError(f"final statistics of {len(payload)} bytes: more than {_MAX_FINAL_PARTS} parts")
    return [(piece, FINAL_PART.pack(k, len(pieces))) for k, piece in enumerate(pieces)]


class FinalParts:
    """Puts the parts of each process's ``stats/final/<name>`` back together (:func:`final_parts`)."""

    def __init__(self) -> None:
        self._parts: dict[str, tuple[int, dict[int, bytes]]] = {}

    def add(self, name: str, payload: bytes, attachment: bytes | None) -> bytes | None:
        """The whole payload once every part of ``name``'s message is in, else None.

        Raises
        ------
        WireError
            If the attachment is not a part of a message of at most the parts :func:`final_parts` makes, or
            its count differs from the other parts' (that message is forgotten).
        """
        if attachment is None:
            return payload
        if len(attachment) != FINAL_PART.size:
            raise WireError(f"stats/final/{name}: a part attachment of {len(attachment)} bytes")
        k, count = FINAL_PART.unpack(attachment)
        have_count, have = self._parts.get(name, (count, {}))
        if not (0 <= k < count <= _MAX_FINAL_PARTS) or count != have_count:
            self._parts.pop(name, None)
            raise WireError(f"stats/final/{name}: part {k} of {count}")
        have[k] = payload
        if len(have) < count:
            self._parts[name] = (count, have)
            return None
        self._parts.pop(name, None)
        return b"".join(have[i] for i in range(count))


@dataclass(frozen=True, slots=True)
class Tick:
    """The plant's message of one step (truth: for the link emulator and the viewer only)."""

    k: int
    t_s: float
    tx_prev: int
    leader_xy: tuple[float, float]
    xy: np.ndarray  # (N, 2) true positions (m)
    psi: np.ndarray  # (N,) true headings (rad)
    onboard: np.ndarray  # (N, 3) u, v, r of every vessel
    sensed: dict[int, bytes]  # vessel -> its relative measurement of this step (the vessels that asked for one)


def pack_tick(k: int, t_s: float, tx_prev: int, leader_xy, x, y, psi, u, v, r) -> bytes:
    """Bytes of ``truth/tick`` (arrays of length N, bit-exact float64)."""
    n = len(x)
    body = np.empty(2 + 6 * n)
    body[0], body[1] = leader_xy
    body[2 : 2 + 3 * n : 3], body[3 : 3 + 3 * n : 3], body[4 : 4 + 3 * n : 3] = x, y, psi
    o = 2 + 3 * n
    body[o::3], body[o + 1 :: 3], body[o + 2 :: 3] = u, v, r
    return TICK_HEAD.pack(k, t_s, tx_prev) + body.astype("<f8").tobytes()


def pack_sensed(sensed: dict[int, bytes]) -> bytes:
    """The measurement section of a ``truth/tick`` (appended to :func:`pack_tick`'s bytes; empty if none)."""
    if not sensed:
        return b""
    parts = [SENSED_COUNT.pack(len(sensed))]
    for vid in sorted(sensed):
        parts.append(SENSED_ENTRY.pack(vid, len(sensed[vid])))
        parts.append(sensed[vid])
    return b"".join(parts)


def _unpack_sensed(payload: bytes, pos: int, n: int) -> dict[int, bytes]:
    """The measurement section of a tick from ``pos`` on; raises :class:`WireError` if it is not one."""
    if pos == len(payload):
        return {}
    try:
        (count,) = SENSED_COUNT.unpack_from(payload, pos)
        pos += SENSED_COUNT.size
        sensed: dict[int, bytes] = {}
        for _ in range(count):
            vid, size = SENSED_ENTRY.unpack_from(payload, pos)
            pos += SENSED_ENTRY.size
            if not 1 <= vid <= n or vid in sensed or size == NO_MEASUREMENT or pos + size > len(payload):
                raise WireError(f"measurement entry of vessel {vid} ({size} bytes) in a tick of {n} vessels")
            sensed[vid] = payload[pos : pos + size]
            pos += size
    except struct.error as err:
        raise WireError(str(err)) from None
    if pos != len(payload):
        raise WireError(f"{len(payload) - pos} trailing bytes in a tick")
    return sensed


def pack_stop_tick(t_s: float, tx_prev: int) -> bytes:
    """The tick that ends the run (with the radio tx count of the last step)."""
    return TICK_HEAD.pack(STOP_STEP, t_s, tx_prev)


def tick_step(payload: bytes) -> int:
    """Step number of a tick (``STOP_STEP`` at the end); raises :class:`WireError` if too short."""
    if len(payload) < TICK_HEAD.size:
        raise WireError(f"tick of {len(payload)} bytes")
    return TICK_HEAD.unpack_from(payload)[0]


def unpack_tick(payload: bytes, n: int) -> Tick:
    """Parse a ``truth/tick`` of a fleet of ``n`` vessels (a frame copy: without measurements); raises
    :class:`WireError` on any other layout."""
    size = tick_size(n)
    if len(payload) < size:
        raise WireError(f"tick of {len(payload)} bytes for {n} vessels")
    sensed = _unpack_sensed(payload, size, n)
    k, t, tx = TICK_HEAD.unpack_from(payload)
    body = np.frombuffer(payload, dtype="<f8", offset=TICK_HEAD.size, count=2 + 6 * n)
    pose = body[2 : 2 + 3 * n].reshape(n, 3)
    return Tick(k, t, tx, (float(body[0]), float(body[1])), pose[:, :2], pose[:, 2], body[2 + 3 * n :].reshape(n, 3),
                sensed)


def tick_size(n: int) -> int:
    """Bytes of one ``truth/tick`` of a fleet of ``n`` vessels without measurements (the stop tick is its
    header only)."""
    return TICK_HEAD.size + 8 * (2 + 6 * n)


@dataclass(frozen=True, slots=True)
class Frames:
    """The ticks of one ``truth/frame`` message, in columns (what the viewer draws of them)."""

    k: np.ndarray  # (F,) steps
    t_s: np.ndarray  # (F,) simulation times (s)
    leader_xy: np.ndarray  # (F, 2) leader positions (m)
    xy: np.ndarray  # (F, N, 2) true positions (m)
    psi: np.ndarray  # (F, N) true headings (rad)


def unpack_frames(payload: bytes, n: int) -> Frames | None:
    """The ticks of a ``truth/frame`` message of a fleet of ``n`` vessels, decoded together; None for the stop
    tick (the end of the run).

    Raises
    ------
    WireError
        If the payload is not a whole number of ticks of ``n`` vessels, or a tick has
        a step of the end or a time that is not finite.
    """
    size = tick_size(n)
    if len(payload) == TICK_HEAD.size and tick_step(payload) == STOP_STEP:
        return None
    if not payload or len(payload) % size:
        raise WireError(f"frame message of {len(payload)} bytes for ticks of {size}")
    rec = np.frombuffer(payload, dtype=_frame_record(n))
    k, t = rec["k"], rec["t"]
    if (k == STOP_STEP).any() or not np.isfinite(t).all():
        raise WireError("a frame of the end of the run or at a time that is not finite")
    body = rec["body"]
    pose = body[:, 2 : 2 + 3 * n].reshape(len(rec), n, 3)
    return Frames(k.astype(np.int64), t.copy(), body[:, 0:2].copy(), pose[:, :, :2].copy(), pose[:, :, 2].copy())


@functools.lru_cache(maxsize=8)
def _frame_record(n: int) -> np.dtype:
    """One tick of ``n`` vessels as a record (header fields, then the float64 body of :func:`pack_tick`)."""
    return np.dtype([("k", "<u8"), ("t", "<f8"), ("tx", "<u4"), ("body", "<f8", (2 + 6 * n,))])


def pack_step(k: int, t_s: float, u: float, v: float, r: float, psi: float,
              deliveries: list[tuple[int, bytes]], sensed: bytes | None = None) -> bytes:
    """Bytes of ``step/<i>``: on-board data, the vessel's relative measurement of the step if the plant
    took one for it (``sensed``), and the step's deliveries ``[(sender, payload)]`` in order."""
    if sensed is not None and len(sensed) >= NO_MEASUREMENT:
        raise ValueError(f"a measurement of {len(sensed)} bytes does not fit a step message")
    parts = [STEP_HEAD.pack(k, t_s, u, v, r, psi, len(deliveries), NO_MEASUREMENT if sensed is None else len(sensed))]
    if sensed:
        parts.append(sensed)
    for src, data in deliveries:
        parts.append(DELIVERY.pack(src, len(data)))
        parts.append(data)
    return b"".join(parts)


def unpack_step(payload: bytes) -> tuple[int, float, float, float, float, float, list[tuple[int, bytes]], bytes | None]:
    """Parse ``step/<i>``: (k, t, u, v, r, psi, deliveries, measurement bytes or None); raises
    :class:`WireError` if malformed."""
    try:
        k, t, u, v, r, psi, m, s = STEP_HEAD.unpack_from(payload)
        pos = STEP_HEAD.size
        sensed = None
        if s != NO_MEASUREMENT:
            if pos + s > len(payload):
                raise WireError("measurement beyond the end of the step message")
            sensed = payload[pos : pos + s]
            pos += s
        deliveries = []
        for _ in range(m):
            src, size = DELIVERY.unpack_from(payload, pos)
            pos += DELIVERY.size
            if pos + size > len(payload):
                raise WireError("delivery beyond the end of the step message")
            deliveries.append((src, payload[pos : pos + size]))
            pos += size
    except struct.error as err:
        raise WireError(str(err)) from None
    if pos != len(payload):
        raise WireError(f"{len(payload) - pos} trailing bytes in a step message")
    return k, t, u, v, r, psi, deliveries, sensed


def pack_triggers(events: Sequence[tuple[int, float, int, int, int]]) -> list[bytes]:
    """Messages of ``stats/triggers`` for trigger events ``(k, t_s, vessel, ix, iy)``, in order: as few as fit
    :data:`MAX_MESSAGE_BYTES` each (none for no events)."""
    per_message = MAX_MESSAGE_BYTES // TRIGGER.size
    return [b"".join(TRIGGER.pack(*e) for e in events[i : i + per_message])
            for i in range(0, len(events), per_message)]


def unpack_triggers(payload: bytes, n: int) -> list[tuple[int, float, int, int, int]]:
    """The trigger events ``(k, t_s, vessel, ix, iy)`` of a ``stats/triggers`` message of a fleet of ``n``
    vessels; raises :class:`WireError` (the message is refused whole) unless every record is one: whole
    records, finite times >= 0, vessels 1..n."""
    if not payload or len(payload) % TRIGGER.size:
        raise WireError(f"{len(payload)} bytes are no whole number of {TRIGGER.size}-byte trigger events")
    events = list(TRIGGER.iter_unpack(payload))
    for k, t, vid, _ix, _iy in events:
        if not (math.isfinite(t) and t >= 0.0):
            raise WireError(f"trigger event at t = {t} s")
        if not 1 <= vid <= n:
            raise WireError(f"trigger event of vessel {vid} in a run of {n} vessels")
    return events


def step_of(attachment: bytes | None) -> int | None:
    """Step number carried in an attachment, or None if absent/malformed."""
    if attachment is None or len(attachment) != STEP.size:
        return None
    return STEP.unpack(attachment)[0]


def sender_of(key: str) -> int | None:
    """Sender id from the last chunk of a ``radio/tx/<i>`` or ``cmd/<i>`` key."""
    tail = key.rsplit("/", 1)[-1]
    return int(tail) if tail.isdigit() else None


def _finite_number(x: object) -> bool:
    """Whether ``x`` is a finite int or float (JSON's numbers; not a bool)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_counters(key: str, name: str, entry: object) -> None:
    """Raise :class:`WireError` unless ``entry`` is the counters of one link (or the ``total``): every field
    a finite number or null, ``dropped`` a map of reason -> count (in ``total`` also a count)."""
    if not isinstance(entry, dict):
        raise WireError(f"{key}: counters of {name!r} are not an object")
    for field, value in entry.items():
        if field == "dropped" and isinstance(value, dict):
            if not all(isinstance(r, str) and _finite_number(n) for r, n in value.items()):
                raise WireError(f"{key}: {name!r} dropped: counts by reason expected")
        elif value is not None and not _finite_number(value):
            raise WireError(f"{key}: {name!r} {field}: a number expected")
    if isinstance(entry.get("dropped"), (int, float)) and name != "total":
        raise WireError(f"{key}: {name!r} dropped: counts by reason expected")


#: ``stats/link``'s header: step, simulation time (s), links, counter columns, drop reasons
LINK_STATS_HEAD = struct.Struct("<QdHBB")
#: the link states a ``stats/link`` record can carry, by code
LINK_STATES: tuple[str, ...] = ("delivering", "lossy", "down", "partitioned")
_STATE_CODE = {s: k for k, s in enumerate(LINK_STATES)}


def _link_record(columns: int, reasons: int) -> np.dtype:
    """One link's record in ``stats/link``: sender, receiver, state code, counters, drops by reason."""
    return np.dtype([("src", "<u2"), ("dst", "<u2"), ("state", "u1"), ("values", "<f8", (columns,)),
                     ("dropped", "<f8", (reasons,))])


_LINK_RECORD = _link_record(len(COUNTER_COLUMNS), len(DROP_REASONS))


def pack_link_stats(k: int, t_s: float, rows: Sequence[Sequence[float]], states: Sequence[str]) -> bytes:
    """A ``stats/link`` message: the link emulator's :meth:`~usvfleet.netem.LinkEmulator.counter_rows`
    and each link's state (its :meth:`~usvfleet.netem.LinkEmulator.link_state`, in the same order)."""
    rec = np.zeros(len(rows), dtype=_LINK_RECORD)
    if len(rows):
        a = np.asarray(rows, dtype=np.float64)
        c = len(COUNTER_COLUMNS)
        rec["src"], rec["dst"] = a[:, 0], a[:, 1]
        rec["state"] = [_STATE_CODE.get(st, 255) for st in states]
        rec["values"], rec["dropped"] = a[:, 2:2 + c], a[:, 2 + c:]
    return LINK_STATS_HEAD.pack(k, t_s, len(rows), len(COUNTER_COLUMNS), len(DROP_REASONS)) + rec.tobytes()


def unpack_link_stats(payload: bytes, n: int) -> tuple[int, LinkSnapshot]:
    """``(step, snapshot)`` of a ``stats/link`` message, checked to be the link emulator's counters of a fleet of
    ``n`` vessels.

    Every link is a sender in ``0..n`` to another vessel in ``1..n``, at most once; every counter and
    drop a finite number >= 0 (the mean latency may be NaN: none delivered yet); every state one of
    :data:`LINK_STATES`.

    Raises
    ------
    WireError
        On anything else (another layout, a truncated or padded message): its receiver (the viz process)
        counts it and drops it whole.
    """
    if len(payload) < LINK_STATS_HEAD.size:
        raise WireError(f"stats/link: {len(payload)} bytes, shorter than its header")
    k, t_s, links, columns, reasons = LINK_STATS_HEAD.unpack_from(payload)
    if (columns, reasons) != (len(COUNTER_COLUMNS), len(DROP_REASONS)):
        raise WireError(f"stats/link: {columns} counters and {reasons} drop reasons per link, "
                        f"not {len(COUNTER_COLUMNS)} and {len(DROP_REASONS)}")
    if len(payload) != LINK_STATS_HEAD.size + links * _LINK_RECORD.itemsize:
        raise WireError(f"stats/link: {len(payload)} bytes for {links} links")
    if not math.isfinite(t_s) or k == STOP_STEP:
        raise WireError(f"stats/link: step {k} at t = {t_s}")
    rec = np.frombuffer(payload, dtype=_LINK_RECORD, offset=LINK_STATS_HEAD.size)
    src, dst = _checked_links(rec, n)
    if (rec["state"] >= len(LINK_STATES)).any():
        raise WireError("stats/link: an unknown link state")
    values, dropped = rec["values"], rec["dropped"]
    counts = values[:, _COUNT_COLUMNS]
    latency = values[:, _LATENCY_COLUMN]
    # NaN fails every comparison: the counts must be finite and >= 0, the latency NaN (none yet) or >= 0
    if not ((counts >= 0).all() and (counts < np.inf).all() and (dropped >= 0).all() and (dropped < np.inf).all()
            and (np.isnan(latency) | ((latency >= 0) & (latency < np.inf))).all()):
        raise WireError("stats/link: a counter that is not a finite number >= 0")
    states = tuple(LINK_STATES[c] for c in rec["state"].tolist())
    return int(k), LinkSnapshot(float(t_s), src, dst, values.copy(), dropped.copy(), DROP_REASONS, states)


_COUNT_COLUMNS = np.array([k for k, name in enumerate(COUNTER_COLUMNS) if name != "latency_mean_s"])
_LATENCY_COLUMN = COUNTER_COLUMNS.index("latency_mean_s")


def _checked_links(rec: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The senders and receivers of ``stats/link`` records, checked (and kept for the next message: a run's
    snapshots all have the same links)."""
    links = len(rec)
    key = (n, rec[["src", "dst"]].tobytes())
    known = _LINK_SETS.get(key)
    if known is not None:
        return known
    src, dst = rec["src"].astype(np.int64), rec["dst"].astype(np.int64)
    if links and not ((src <= n).all() and (dst >= 1).all() and (dst <= n).all() and (src != dst).all()):
        raise WireError(f"stats/link: a link that is not between two of the {n} vessels or the leader")
    if len(np.unique(src * (n + 1) + dst)) != links:
        raise WireError("stats/link: a link twice")
    if len(_LINK_SETS) > 16:
        _LINK_SETS.clear()
    _LINK_SETS[key] = (src, dst)
    return src, dst


_LINK_SETS: dict[tuple[int, bytes], tuple[np.ndarray, np.ndarray]] = {}


def unpack_link_total(payload: bytes) -> tuple[float, dict[str, Any]]:
    """``(t_s, total)`` of a ``stats/link/total`` message (the launcher's progress line), checked like the
    ``total`` of :func:`unpack_link_stats`; raises :class:`WireError` on anything else."""
    try:
        d = json.loads(payload)
    except (ValueError, RecursionError) as err:
        raise WireError(f"stats/link/total: not JSON ({type(err).__name__})") from None
    if not isinstance(d, dict) or set(d) != {"t_s", "total"} or not _finite_number(d["t_s"]):
        raise WireError("stats/link/total: an object of a finite t_s and total expected")
    _check_counters("stats/link/total", "total", d["total"])
    return float(d["t_s"]), d["total"]
