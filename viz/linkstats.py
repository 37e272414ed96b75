"""Cumulative link counters at one instant, in columns: what the network plots take.

The in-process runtime has the link emulator's :meth:`~usvfleet.netem.LinkEmulator.counters`
(dictionaries); the fleet's viz process gets the same numbers on the wire
(:func:`usvfleet.fleet.wire.unpack_link_stats`). Both become a :class:`LinkSnapshot`, so
that :meth:`usvfleet.viz.logger.FleetLogger.log_link_stats` has one way of
logging them, in array operations over the links rather than a loop of dictionary
look-ups per link and field.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from usvfleet.netem.delivery import COUNTER_COLUMNS, DROP_REASONS

__all__ = ["COLUMN", "COUNTER_COLUMNS", "LinkSnapshot", "parse_link_key"]

#: Column of each counter in :attr:`LinkSnapshot.values`.
COLUMN: dict[str, int] = {name: k for k, name in enumerate(COUNTER_COLUMNS)}


@dataclass(frozen=True, eq=False)
class LinkSnapshot:
    """Cumulative counters of the directed radio links at one simulation time.

    Attributes
    ----------
    t_s : float
        Simulation time of the snapshot (s).
    src, dst : numpy.ndarray of int, shape (L,)
        The links (0 is the leader).
    values : numpy.ndarray of float, shape (L, len(COUNTER_COLUMNS))
        :data:`~usvfleet.netem.delivery.COUNTER_COLUMNS` per link: messages
        sent and delivered, bits offered and delivered, mean latency (s) and
        the longest queue; NaN where a counter is unknown (no latency before
        the first delivery).
    dropped : numpy.ndarray of float, shape (L, len(reasons))
        Messages dropped per link and reason.
    reasons : tuple of str
        The drop reasons of ``dropped``'s columns.
    states : tuple of str, or None
        Each link's state (``"delivering"``, ``"lossy"``, ``"down"``,
        ``"partitioned"``), or None when not known.
    total : Mapping or None
        The emulator's own totals (``counters()["total"]``) when it gave them;
        None: :attr:`totals` sums the links.
    """

    t_s: float
    src: np.ndarray
    dst: np.ndarray
    values: np.ndarray
    dropped: np.ndarray
    reasons: tuple[str, ...] = DROP_REASONS
    states: tuple[str, ...] | None = None
    total: Mapping[str, Any] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """``"i->j"`` of each link (the keys of the emulator's counters); the same tuple object for the same
        links, so that a receiver can keep what it derived from them."""
        return _link_names(tuple(self.src.tolist()), tuple(self.dst.tolist()))

    @property
    def link_state(self) -> dict[str, str] | None:
        """``{"i->j": state}`` (the map's colours), or None when the states are not known."""
        return None if self.states is None else dict(zip(self.names, self.states))

    @property
    def totals(self) -> Mapping[str, Any]:
        """Totals over the links: the emulator's own if it gave them, else sums of the per-link counters
        (``dropped`` then a count). Both agree on every counter the plots take."""
        if self.total is not None:
            return self.total
        sums = np.nansum(self.values, axis=0)
        out: dict[str, Any] = {f: float(sums[COLUMN[f]]) for f in ("sent", "delivered", "bits_offered",
                                                                  "bits_delivered")}
        out["dropped"] = float(self.dropped.sum())
        return out

    @classmethod
    def from_rows(cls, t_s: float, rows: Sequence[Sequence[float]], states: Sequence[str] | None = None) -> LinkSnapshot:
        """Build a snapshot from the emulator's :meth:`~usvfleet.netem.LinkEmulator.counter_rows` (and its
        :meth:`~usvfleet.netem.LinkEmulator.link_state` values, in the same order): the cheap way.

        Parameters
        ----------
        t_s : float
            Simulation time (s).
        rows : sequence of sequence of float
            ``src, dst``, :data:`COUNTER_COLUMNS`, the drops in :data:`DROP_REASONS` order, per link.
        states : sequence of str, optional
            Each link's state.

        Returns
        -------
        LinkSnapshot
        """
        c = len(COUNTER_COLUMNS)
        a = np.asarray(rows, dtype=np.float64).reshape(len(rows), 2 + c + len(DROP_REASONS))
        return cls(float(t_s), a[:, 0].astype(np.int64), a[:, 1].astype(np.int64), a[:, 2:2 + c], a[:, 2 + c:],
                   DROP_REASONS, None if states is None else tuple(states))

    @classmethod
    def from_counters(cls, t_s: float, counters: Mapping[str, Any],
                      link_state: Mapping[str, str] | None = None) -> LinkSnapshot:
        """Build a snapshot from the emulator's ``counters()`` dictionaries.

        Parameters
        ----------
        t_s : float
            Simulation time (s).
        counters : Mapping
            ``{"links": {"i->j": {field: value, "dropped": {reason: n}}}, "total": {...}}``;
            missing fields become NaN (``queue_depth`` stands in for
            ``queue_max``), keys that are not ``"i->j"`` are skipped.
        link_state : Mapping, optional
            ``{"i->j": state}``.

        Returns
        -------
        LinkSnapshot
        """
        links: Mapping[str, Mapping[str, Any]] = counters.get("links", {}) or {}
        pairs, rows, reasons = [], [], []
        for key, st in links.items():
            pair = parse_link_key(key)
            if pair is None:
                continue
            pairs.append(pair)
            rows.append(st)
            for r in (st.get("dropped") or {}):
                if r not in reasons:
                    reasons.append(r)
        values = np.full((len(rows), len(COUNTER_COLUMNS)), math.nan)
        dropped = np.zeros((len(rows), len(reasons)))
        col_of = {r: k for k, r in enumerate(reasons)}
        for i, st in enumerate(rows):
            for name, k in COLUMN.items():
                v = st.get(name, st.get("queue_depth") if name == "queue_max" else None)
                if v is not None:
                    values[i, k] = float(v)
            for r, n in (st.get("dropped") or {}).items():
                dropped[i, col_of[r]] = float(n)
        src = np.array([p[0] for p in pairs], dtype=np.int64)
        dst = np.array([p[1] for p in pairs], dtype=np.int64)
        states = None
        if link_state:
            states = tuple(str(link_state.get(f"{a}->{b}", "unknown")) for a, b in pairs)
        total = counters.get("total")
        return cls(float(t_s), src, dst, values, dropped, tuple(reasons), states,
                   total if isinstance(total, Mapping) else {})


@functools.lru_cache(maxsize=64)  # a run has one link set: its names are built once
def _link_names(src: tuple[int, ...], dst: tuple[int, ...]) -> tuple[str, ...]:
    return tuple(f"{i}->{j}" for i, j in zip(src, dst))


@functools.lru_cache(maxsize=4096)  # a run has a few dozen keys
def parse_link_key(key: str) -> tuple[int, int] | None:
    """``(i, j)`` of a link key ``"i->j"``, or None if it is not one."""
    parts = key.replace(" ", "").split("->")
    if len(parts) != 2:
        return None
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        return None
