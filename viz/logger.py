"""Decimated, column-batched logging of a fleet run to a Rerun recording.

:class:`FleetLogger` turns the run's ground truth, trigger events, link
statistics and text events into the entities of :mod:`viz.entities`. It never
holds the caller for long and writes recordings that load fast:

* the map is sampled every ``map_period_s`` of simulation time (5 Hz by
  default) and the scalar plots every ``scalar_period_s`` (20 Hz); other truth
  frames are skipped after one comparison (:meth:`FleetLogger.state_due` lets
  a caller skip building them at all);
* frames come one at a time (:meth:`FleetLogger.log_state`) or several
  together (:meth:`FleetLogger.log_states`: their plots in a few array
  operations); the map frames are drawn at the flush, all of them together;
* trigger events and text events are always logged, never decimated; a map
  frame draws the triggers and drops up to its own time, whatever came first;
* link statistics come as the emulator's counters or a
  :class:`viz.linkstats.LinkSnapshot` (several at once:
  :meth:`FleetLogger.log_link_snapshots`); a drop reason gets its series with
  its first drop;
* rows are buffered per entity and sent with ``send_columns``
  (:class:`viz.columns.ColumnBuffer`): one chunk per entity per flush instead
  of one per ``rr.log`` call. Without a live sink the buffer is flushed when it
  holds ``max_buffered_rows`` rows and at :meth:`FleetLogger.flush` (a paper
  run is then about one chunk per entity); with a live sink every
  ``flush_period_s`` of wall time, so a viewer sees the run with at most that
  delay and receives a bounded number of chunks per second;
* styles (colours, radii, draw order, labels, series names) are logged once,
  statically.

A live viewer gets its own, lighter stream (``detail=False, packed=True``;
:class:`usvfleet.output.runviz.RunViz` sets it up): the detail plots are left out, the map's line layers
and labels, the trigger rows and the network totals are packed into one entity
each, and ``max_messages_per_s`` spaces the flushes so that a slow viewer
receives a bounded number of chunks per second (each chunk is one message,
and a software-rendered web viewer takes in only a few per frame).

The map has fixed bounds (the whole run, from :meth:`FleetLogger.log_setup`),
a grid with a scale, the simulation time, a legend, vessels above slots and
links, links once per undirected pair, short-lived rings at a vessel that
just triggered and crosses on a link that just dropped a message. A new map
layer (e.g. an ocean-current arrow) is one call per map frame to
:meth:`FleetLogger.log_layer`.

All public methods are thread-safe.
"""

from __future__ import annotations

import functools
import math
import re
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun as rr

from usvfleet.viz import entities as E
from usvfleet.viz import palette as P
from usvfleet.viz.blueprint import fleet_blueprint, live_blueprint
from usvfleet.viz.columns import ColumnBuffer, Style
from usvfleet.viz.linkstats import COLUMN as LINK_COLUMN
from usvfleet.viz.linkstats import COUNTER_COLUMNS, LinkSnapshot, parse_link_key

_EPS = 1e-9
_LEVELS = {
    "WARNING": "WARN",
    "WARN": "WARN",
    "ERR": "ERROR",
    "ERROR": "ERROR",
    "CRITICAL": "CRITICAL",
    "FATAL": "CRITICAL",
    "INFO": "INFO",
    "DEBUG": "DEBUG",
    "TRACE": "TRACE",
}
ERROR_BOUND_M = 0.5
"""The formation-error reference line (m): the paper's steady-state band."""
HEADING_ARROW_M = 2.0
"""Length of a heading arrow on the map (m)."""
SLOT_RING_M = 0.8
"""Radius of a slot ring on the map (m)."""
LEADER_DIAMOND_M = 1.1
"""Half-diagonal of the leader's diamond (m)."""
PING_LIFETIME_S = 1.0
"""How long a trigger ring stays on the map (simulation s)."""
PING_RADIUS_M = (0.8, 2.6)
"""Radius of a trigger ring when it appears and when it vanishes (m): it expands like a radio wave."""
DROP_LIFETIME_S = 1.0
"""How long a drop cross stays on its link (simulation s)."""
DROP_CROSS_M = 0.6
"""Half-size of a drop cross (m)."""
LEADER_LINK_BULGE = 0.12
"""Leader links are arcs bulging by this fraction of their length, so they never hide a neighbour link."""
VESSEL_POINT_UI = 6.0
"""Radius of a vessel point in UI points (constant on screen, any zoom)."""
MAX_BUFFERED_ROWS = 50_000
#: Map frames kept before they are drawn (they are drawn together at a flush, or when this many wait).
_MAP_FRAMES_HELD = 256
"""Without a live sink, rows buffered before a flush (a 40 s paper run is about 12 000)."""

# Packed layout (live stream): what each packed layer looks like, in the order it is drawn
# (one entity has one draw order: the layers are stacked by their order in the batch)
_PACKED_LINE_RADII_UI: dict[str, float] = {
    E.SLOTS: 1.0, E.LEADER_LINKS: 1.0, E.LINKS: 1.5, E.DROPS: 2.0, E.PINGS: 1.5, E.LEADER: 1.5,
}
_PACKED_LINE_ORDER = sorted(_PACKED_LINE_RADII_UI, key=lambda path: E.DRAW_ORDER[path])
# points: later instances draw on top (checked in the web viewer), labels last; an empty label draws nothing
_PACKED_POINT_ORDER = (E.VESSEL_OUTLINES, E.VESSELS, E.LEADER_LABEL, E.VESSEL_LABELS, E.TIME_LABEL)

_CIRCLE = np.stack([np.cos(np.linspace(0, 2 * np.pi, 25)), np.sin(np.linspace(0, 2 * np.pi, 25))], axis=1)
_DIAMOND = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])


@dataclass
class LoggerStats:
    """What a :class:`FleetLogger` logged and skipped.

    Attributes
    ----------
    states_in : int
        ``log_state`` calls received.
    map_frames : int
        Map frames logged.
    scalar_frames : int
        Scalar (errors, distances) frames logged.
    triggers : int
        Trigger events logged (every call is logged).
    link_frames : int
        Link-statistics frames logged.
    link_in : int
        ``log_link_stats`` calls received.
    events : int
        Text events logged.
    drops : int
        Dropped messages marked on the map.
    flushes : int
        Buffer flushes (each sends one chunk per entity with rows).
    chunks : int
        Chunks (messages) sent by those flushes.
    """

    states_in: int = 0
    map_frames: int = 0
    scalar_frames: int = 0
    triggers: int = 0
    link_frames: int = 0
    link_in: int = 0
    events: int = 0
    drops: int = 0
    flushes: int = 0
    chunks: int = 0


def _pair_key(i: int, j: int) -> str:
    a, b = (i, j) if i <= j else (j, i)
    return f"{a}-{b}"


def _desired_lookup(desired: Mapping[str, float]) -> dict[str, float]:
    """Normalise keys ``"i-j"``, ``"i->j"`` or ``"(i, j)"`` to ``"min-max"``."""
    out: dict[str, float] = {}
    for key, value in desired.items():
        nums = [int(n) for n in re.findall(r"\d+", str(key))]
        if len(nums) == 2:
            out[_pair_key(nums[0], nums[1])] = float(value)
    return out


def _nice_step(span: float) -> float:
    """A 1-2-5 grid spacing giving about 6-12 lines over ``span`` metres."""
    raw = max(span, 1e-6) / 8.0
    mag = 10 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * mag:
            return m * mag
    return 10.0 * mag


def _rgba(rgb: Sequence[int], alpha: int = 255) -> tuple[int, int, int, int]:
    return (int(rgb[0]), int(rgb[1]), int(rgb[2]), int(alpha))


@functools.lru_cache(maxsize=8)
def _bezier_weights(n: int) -> np.ndarray:
    """Weights (n, 3) of the end points and the control point of a quadratic Bézier curve at n points."""
    s = np.linspace(0.0, 1.0, n)
    return np.stack([(1 - s) ** 2, 2 * (1 - s) * s, s**2], axis=1)


def _arcs(a: np.ndarray, b: np.ndarray, bulge: float, n: int = 9) -> np.ndarray:
    """Quadratic arcs (M, n, 2) from each ``a`` to each ``b`` (M, 2), bulging to the left by ``bulge`` × length."""
    d = b - a
    ctrl = (a + b) / 2 + bulge * np.stack([-d[:, 1], d[:, 0]], axis=1)
    return np.einsum("kj,mjx->mkx", _bezier_weights(n), np.stack([a, ctrl, b], axis=1))


def _arc(a: np.ndarray, b: np.ndarray, bulge: float, n: int = 9) -> np.ndarray:
    """One of :func:`_arcs`: (n, 2) from ``a`` to ``b``."""
    return _arcs(np.asarray(a, dtype=float)[None], np.asarray(b, dtype=float)[None], bulge, n)[0]


class FleetLogger:
    """Log a fleet run to a Rerun recording stream: decimated, in columns.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Destination, typically from :func:`viz.recording.open_recording`.
    map_period_s : float
        Simulation time between two map frames (default 0.2 s: 5 Hz).
    scalar_period_s : float
        Simulation time between two frames of the error and distance plots and
        of the link statistics (default 0.05 s: 20 Hz).
    send_blueprint : bool
        Send :func:`viz.blueprint.fleet_blueprint` from :meth:`log_setup`.
    flush_period_s : float or None
        Wall time between two flushes to the sinks; set it when a viewer
        watches live (default None: flush by size and at the end only, which
        gives the fewest chunks).
    max_buffered_rows : int
        Flush when this many rows are buffered.
    detail : bool
        Log the detail plots (log10 and body-frame errors, inter-event times,
        indices, per-sender and per-link network series). False keeps the map,
        ‖e‖, distances, triggers, network totals and events (a live stream).
    packed : bool
        Pack the map's line layers (:data:`viz.entities.MAP_LINES`), its labels
        and points (:data:`viz.entities.MAP_POINTS`: vessels, their outlines and
        the labels), the triggers
        (:data:`viz.entities.TRIGGERS_ALL`) and the network totals
        (:data:`viz.entities.NET_TOTAL_ALL`) into one entity each, and the
        0.5 m bound and the desired distances into the last series of
        ``errors/norm`` and ``distances/actual``: fewer chunks per flush, the
        same picture.
    max_messages_per_s : float or None
        With ``flush_period_s``: wait longer between flushes when needed so that
        the sinks get at most this many chunks per second on average (None: no
        limit).
    plot_window_s : float
        With ``detail=False``: the plots of the live layout
        (:func:`viz.blueprint.live_blueprint`) show this many seconds of
        simulation time.

    Attributes
    ----------
    enabled : bool
        False when ``rec`` is disabled (no sink): every method then returns at
        once.
    stats : LoggerStats
        Counts of what was logged and skipped.

    Notes
    -----
    Call :meth:`log_setup` first; ``log_state`` arrays are ordered like its
    ``vessel_ids``. Rows without an explicit ``step`` carry the step of the
    latest :meth:`log_state` call. Call :meth:`flush` at the end (or
    :func:`viz.recording.close_recording` after it): buffered rows reach the
    sinks only then.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        map_period_s: float = 0.2,
        scalar_period_s: float = 0.05,
        send_blueprint: bool = True,
        flush_period_s: float | None = None,
        max_buffered_rows: int = MAX_BUFFERED_ROWS,
        detail: bool = True,
        packed: bool = False,
        max_messages_per_s: float | None = None,
        plot_window_s: float = 30.0,
    ) -> None:
        if map_period_s < 0 or scalar_period_s < 0:
            raise ValueError("map_period_s and scalar_period_s must be >= 0")
        if flush_period_s is not None and flush_period_s <= 0:
            raise ValueError("flush_period_s must be > 0 or None")
        if max_messages_per_s is not None and max_messages_per_s <= 0:
            raise ValueError("max_messages_per_s must be > 0 or None")
        self.detail = bool(detail)
        self.packed = bool(packed)
        self.max_messages_per_s = max_messages_per_s
        self.plot_window_s = float(plot_window_s)
        self._frame_lines: dict[str, tuple[list[np.ndarray], list[Any], list[float]]] = {}
        self._map_pending: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray, tuple[list, list]]] = []
        self._frame_points: dict[str, tuple[np.ndarray, list[Any], list[float], list[str]]] = {}
        self._trigger_ids: list[int] = []
        self.rec = rec
        self.map_period_s = float(map_period_s)
        self.scalar_period_s = float(scalar_period_s)
        self.send_blueprint = send_blueprint
        self.flush_period_s = flush_period_s
        self.max_buffered_rows = int(max_buffered_rows)
        self.stats = LoggerStats()
        self.enabled = bool(rec.is_enabled())
        self.buffer = ColumnBuffer(rec)
        self._last_flush_wall = time.monotonic()
        hooks = getattr(rec, "flush_hooks", None)
        if isinstance(hooks, list):
            hooks.append(self._flush_locked)  # close_recording sends what is still buffered
        self._lock = threading.RLock()
        self._ids: list[int] = []
        self._index: dict[int, int] = {}
        self._offsets = np.zeros((0, 2))
        self._edges: list[tuple[int, int]] = []
        self._leader_links: list[int] = []
        self._desired: dict[str, float] = {}
        self._edge_desired = np.zeros(0)
        self._desired_unique = np.zeros(0)
        self._edge_rows = np.zeros((0, 2), dtype=np.int64)
        self._styled: set[int] = set()
        self._bounds: tuple[float, float, float, float] | None = None
        self._step = 0
        self._next_map_t = -math.inf
        self._next_scalar_t = -math.inf
        self._next_link_t = -math.inf
        self._last_t = -math.inf
        self._pings: list[tuple[float, int]] = []
        self._drops: list[tuple[float, int, int]] = []
        self._anchors_of: np.ndarray | None = None  # the frame whose node positions _anchors holds
        self._anchors: dict[int, np.ndarray] = {}
        self._link_colors_of: Any = None  # the link-state snapshot whose colours _link_colors holds
        self._link_colors: tuple[list[Any], list[Any]] = ([], [])
        self._trail_piece = 0
        self._trail: list[list[tuple[float, float]]] = []
        self._trail_styled: set[int] = set()
        self._layers: set[str] = set()
        self._label_offset = np.zeros(2)
        self._legend_arrows: list[tuple[str, tuple[int, ...]]] = []
        # link statistics
        self._link_order: list[str] = []  # "i->j", in order of appearance: the series of the per-link plots
        self._link_pos: dict[str, int] = {}  # its inverse
        self._senders: list[int] = []
        self._sender_matrix = np.zeros((0, 0))  # (links, senders): 1 where the link is the sender's
        self._drop_reasons: list[str] = []
        self._drops_seen: set[str] = set()  # reasons with a drop so far: the ones with a series
        self._rows_of: tuple[Any, ...] = (None, None, None, None, False)  # _link_rows' answer for the last link set
        self._prev_drop_sum = np.zeros(0)  # each link's drops (all reasons) at the last snapshot
        self._prev_values = np.zeros((0, len(COUNTER_COLUMNS)))  # its counters then (NaN: unknown)
        self._prev_total: dict[str, float] = {}
        self._prev_link_t: float | None = None
        self._prev_link_step = 0

    # ------------------------------------------------------------------ time

    def _set_time(self, t_s: float, step: int | None) -> None:
        self.rec.set_time(E.SIM_TIME, duration=float(t_s))
        self.rec.set_time(E.STEP, sequence=int(self._step if step is None else step))

    def _row(self, path: str, kind: str, t_s: float, step: int | None, data: Any, extra: Any = None) -> None:
        self.buffer.add(path, kind, t_s, self._step if step is None else step, data, extra)

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        due = False
        if self.flush_period_s is not None:
            wait_s = self.flush_period_s
            if self.max_messages_per_s is not None:
                # every entity with rows is one chunk: space the flushes so that the chunk rate holds
                wait_s = max(wait_s, self.buffer.entities_pending / self.max_messages_per_s)
            due = now - self._last_flush_wall >= wait_s
        if due or self.buffer.rows >= self.max_buffered_rows:
            self._flush_buffer(now)

    def _flush_buffer(self, now: float | None = None) -> None:
        self._draw_pending_map()
        if self.buffer.rows:
            before = self.buffer.chunks_sent
            self.buffer.flush()
            self.stats.flushes += 1
            self.stats.chunks += self.buffer.chunks_sent - before
        self._last_flush_wall = time.monotonic() if now is None else now

    # ----------------------------------------------------------------- setup

    def log_setup(
        self,
        vessel_ids: list[int],
        offsets_m: dict[int, tuple[float, float]],
        edges: list[tuple[int, int]],
        leader_links: list[int],
        leader_path_xy: np.ndarray,
        desired_distance_m: dict[str, float],
        scenario_name: str,
        *,
        map_bounds: tuple[float, float, float, float] | None = None,
        legend_arrows: Sequence[tuple[str, Sequence[int]]] = (),
    ) -> None:
        """Log what does not change during the run, and the blueprint.

        Parameters
        ----------
        vessel_ids : list[int]
            Vessel ids, in the row order of later ``log_state`` arrays.
        offsets_m : dict[int, tuple[float, float]]
            Formation offset eta_id of each vessel from the leader (m).
        edges : list[tuple[int, int]]
            Undirected neighbour pairs among vessels (their order fixes the
            edge colours, :func:`viz.palette.edge_color`).
        leader_links : list[int]
            Vessels that see the leader.
        leader_path_xy : numpy.ndarray, shape (K, 2)
            Planned leader path, drawn as a static line.
        desired_distance_m : dict[str, float]
            Desired neighbour distance by pair ``"i-j"`` (``"i->j"`` accepted);
            pairs missing here use ``‖eta_id − eta_jd‖``.
        scenario_name : str
            Shown as the recording name and in the event log.
        map_bounds : tuple of float, optional
            ``(x_min, x_max, y_min, y_max)`` of the map (m), fixed for the whole
            run; default: the leader path and the slots along it, plus a margin.
        legend_arrows : sequence of (str, RGB)
            Extra legend rows drawn as an arrow, one per arrow layer the run
            will log with :meth:`log_layer` (text, colour).
        """
        if not self.enabled:
            return
        with self._lock:
            self._legend_arrows = [(str(text), tuple(int(c) for c in col)) for text, col in legend_arrows]
            self._ids = [int(i) for i in vessel_ids]
            self._index = {v: k for k, v in enumerate(self._ids)}
            self._offsets = np.array(
                [offsets_m.get(v, (0.0, 0.0)) for v in self._ids], dtype=float
            ).reshape(-1, 2)
            self._edges = [(int(a), int(b)) for a, b in edges]
            self._leader_links = [int(v) for v in leader_links]
            self._link_colors_of = self._anchors_of = None  # new nodes and links: nothing cached holds
            # rows of each neighbour pair's two vessels in a frame (-1: a vessel not in the fleet)
            self._edge_rows = np.array([[self._index.get(a, -1), self._index.get(b, -1)] for a, b in self._edges],
                                       dtype=np.int64).reshape(-1, 2)
            self._desired = _desired_lookup(desired_distance_m)
            desired = []
            for a, b in self._edges:
                d = self._desired.get(_pair_key(a, b))
                if d is None:
                    oa = np.asarray(offsets_m.get(a, (0.0, 0.0)), dtype=float)
                    ob = np.asarray(offsets_m.get(b, (0.0, 0.0)), dtype=float)
                    d = float(np.linalg.norm(oa - ob))
                desired.append(d)
            self._edge_desired = np.asarray(desired, dtype=float)
            self._trail = [[] for _ in self._ids]
            self._trail_piece = 0
            self._trail_styled.clear()
            path = np.asarray(leader_path_xy, dtype=float).reshape(-1, 2)
            path = path[np.isfinite(path).all(axis=1)]
            if map_bounds is None:
                map_bounds = self._default_bounds(path)
            self._bounds = tuple(float(v) for v in map_bounds)  # type: ignore[assignment]
            rec = self.rec
            if scenario_name:
                rec.send_recording_name(scenario_name)
            rec.log(E.EARTH, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
            if len(path) >= 2:
                rec.log(
                    E.LEADER_PATH,
                    rr.LineStrips2D([path], colors=[_rgba(P.LEADER_PATH, 150)], radii=[-1.0],
                                    draw_order=E.DRAW_ORDER[E.LEADER_PATH]),
                    static=True,
                )
            self._log_static_map()
            self._log_static_series()
            if self.packed:
                self._style_packed()
            else:
                for v in self._ids:
                    self._style_vessel(v)
            if self.send_blueprint:
                if self.detail:
                    rec.send_blueprint(fleet_blueprint(self._ids, map_bounds=self._bounds))
                else:
                    rec.send_blueprint(live_blueprint(self._ids, map_bounds=self._bounds, window_s=self.plot_window_s))
            self._row(
                E.EVENTS, "text", 0.0, 0,
                f"setup: scenario {scenario_name!r}, {len(self._ids)} vessels, "
                f"{len(self._edges)} edges, leader links {self._leader_links}",
                "INFO",
            )
            self.stats.events += 1

    def _default_bounds(self, path: np.ndarray) -> tuple[float, float, float, float]:
        pts = [np.zeros((1, 2))]
        if len(path):
            pts.append((path[:, None, :] + self._offsets[None, :, :]).reshape(-1, 2) if len(self._offsets) else path)
            pts.append(path)
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        margin = 0.08 * float(max(hi - lo)) + 4.0
        return (float(lo[0] - margin), float(hi[0] + margin), float(lo[1] - margin), float(hi[1] + margin))

    def _log_static_map(self) -> None:
        """Grid with axis labels, a scale bar, the legend, and the styles of the map layers."""
        rec = self.rec
        x0, x1, y0, y1 = self._bounds  # type: ignore[misc]
        step = _nice_step(max(x1 - x0, y1 - y0))
        xs = np.arange(math.ceil(x0 / step) * step, x1 + _EPS, step)
        ys = np.arange(math.ceil(y0 / step) * step, y1 + _EPS, step)
        lines = [np.array([[x, y0], [x, y1]]) for x in xs] + [np.array([[x0, y], [x1, y]]) for y in ys]
        rec.log(E.GRID, rr.LineStrips2D(lines, colors=[P.GRID], radii=[-0.5], draw_order=E.DRAW_ORDER[E.GRID]),
                static=True)
        # axis labels along the bottom and left edges, and a scale bar bottom-right
        pad = 0.02 * (y1 - y0)
        lab_pos = [[x, y0 + pad] for x in xs] + [[x0 + pad, y] for y in ys]
        labels = [f"{x:g} m" for x in xs] + [f"{y:g} m" for y in ys]
        bar_y = y0 + 0.06 * (y1 - y0)
        bar = np.array([[x1 - 0.05 * (x1 - x0) - step, bar_y], [x1 - 0.05 * (x1 - x0), bar_y]])
        rec.log(f"{E.GRID}/labels", rr.Points2D(lab_pos, labels=labels, radii=[-0.5], colors=[P.REFERENCE],
                                               show_labels=True, draw_order=E.DRAW_ORDER[E.GRID]), static=True)
        rec.log(f"{E.GRID}/scale", rr.LineStrips2D([bar], colors=[P.REFERENCE], radii=[-2.0],
                                                  labels=[f"scale {step:g} m"], show_labels=True,
                                                  draw_order=E.DRAW_ORDER[E.LEGEND]), static=True)
        self._label_offset = np.array([0.02 * (x1 - x0), 0.035 * (y1 - y0)])
        # legend, top-left, right of the y-axis labels: one sample of each link state and mark, labelled
        lx, ly = x0 + 0.075 * (x1 - x0), y1 - 0.05 * (y1 - y0)
        dy = 0.04 * (y1 - y0)
        seg = 0.05 * (x1 - x0)
        items: list[tuple[str, tuple[int, int, int, int]]] = [
            (f"link {s}", _rgba(P.link_state_color(s))) for s in P.LINK_STATE_ORDER
        ]
        items += [("leader link (arc)", _rgba(P.link_state_color("delivering"))),
                  ("trigger: sampled + broadcast (ring)", _rgba(P.REFERENCE)),
                  ("message dropped (cross)", _rgba(P.DROP_MARK)),
                  ("slot (ring in vessel colour)", _rgba(P.REFERENCE))]
        n_marks = len(items)
        items += [(text, _rgba(col)) for text, col in self._legend_arrows]
        strips, colors, label_pos, label_txt = [], [], [], []
        for k, (text, col) in enumerate(items):
            y = ly - k * dy
            if text.startswith("trigger") or text.startswith("slot"):
                strips.append(np.array([lx + seg / 2, y]) + 0.35 * dy * _CIRCLE)
            elif text.startswith("message"):
                c = np.array([lx + seg / 2, y])
                h = 0.3 * dy
                strips += [np.array([c + [-h, -h], c + [h, h]]), np.array([c + [-h, h], c + [h, -h]])]
                colors.append(col)
            elif text.startswith("leader"):
                strips.append(_arc(np.array([lx, y]), np.array([lx + seg, y]), 0.25))
            elif k >= n_marks:  # an arrow layer (e.g. the ocean current)
                c = np.array([lx + seg, y])
                strips += [np.array([[lx, y], c]), np.array([c + [-0.3 * seg, 0.2 * dy], c, c + [-0.3 * seg, -0.2 * dy]])]
                colors.append(col)
            else:
                strips.append(np.array([[lx, y], [lx + seg, y]]))
            colors.append(col)
            # Rerun centres a label on its point horizontally and draws it about 15 px below: shift it
            # by half an estimated text width (about 0.008 of the map width per character in the
            # default layout) and up by half a row (15 px is 0.6 row in the default layout and 0.4
            # with the map maximised)
            label_pos.append([lx + seg * 1.3 + 0.5 * len(text) * 0.008 * (x1 - x0), y + 0.5 * dy])
            label_txt.append(text)
        rec.log(E.LEGEND, rr.LineStrips2D(strips, colors=colors, radii=[-2.0], draw_order=E.DRAW_ORDER[E.LEGEND]),
                static=True)
        rec.log(f"{E.LEGEND}/labels", rr.Points2D(label_pos, labels=label_txt, radii=[-0.5], colors=[P.REFERENCE],
                                                  show_labels=True, draw_order=E.DRAW_ORDER[E.LEGEND]), static=True)
        # styles of the layers logged every map frame
        n = len(self._ids)
        vcol = [P.vessel_color(v) for v in self._ids]
        rec.log(E.VESSELS, rr.Points2D.from_fields(colors=vcol, radii=[-VESSEL_POINT_UI],
                                                  draw_order=E.DRAW_ORDER[E.VESSELS]), static=True)
        # labels on points of their own, up and to the right of each vessel: a label centred
        # under its vessel hid under the leader's diamond (vessel 1 sits on the leader)
        rec.log(E.VESSEL_LABELS, rr.Points2D.from_fields(colors=vcol, radii=[-0.5], labels=[str(v) for v in self._ids],
                                                        show_labels=True, draw_order=E.DRAW_ORDER[E.VESSEL_LABELS]),
                static=True)
        rec.log(E.VESSEL_OUTLINES, rr.Points2D.from_fields(colors=[(15, 15, 15)], radii=[-(VESSEL_POINT_UI + 2.0)],
                                                          draw_order=E.DRAW_ORDER[E.VESSEL_OUTLINES]), static=True)
        rec.log(E.HEADINGS, rr.Arrows2D.from_fields(colors=vcol, radii=[-1.5], draw_order=E.DRAW_ORDER[E.HEADINGS]),
                static=True)
        rec.log(E.SLOTS, rr.LineStrips2D.from_fields(colors=[_rgba(c, 200) for c in vcol] if n else None,
                                                     radii=[-1.0], draw_order=E.DRAW_ORDER[E.SLOTS]), static=True)
        rec.log(E.LEADER, rr.LineStrips2D.from_fields(colors=[P.LEADER_OUTLINE, P.LEADER_FILL], radii=[-3.0, -1.5],
                                                      draw_order=E.DRAW_ORDER[E.LEADER]), static=True)
        rec.log(E.LEADER_LABEL, rr.Points2D.from_fields(colors=[P.LEADER_PATH], radii=[-0.5], labels=["leader"],
                                                        show_labels=True, draw_order=E.DRAW_ORDER[E.LEADER_LABEL]),
                static=True)
        rec.log(E.LINKS, rr.LineStrips2D.from_fields(radii=[-1.5], draw_order=E.DRAW_ORDER[E.LINKS]), static=True)
        rec.log(E.LEADER_LINKS, rr.LineStrips2D.from_fields(radii=[-1.0], draw_order=E.DRAW_ORDER[E.LEADER_LINKS]),
                static=True)
        rec.log(E.PINGS, rr.LineStrips2D.from_fields(radii=[-1.5], draw_order=E.DRAW_ORDER[E.PINGS]), static=True)
        rec.log(E.DROPS, rr.LineStrips2D.from_fields(colors=[P.DROP_MARK], radii=[-2.0],
                                                     draw_order=E.DRAW_ORDER[E.DROPS]), static=True)
        rec.log(E.TIME_LABEL, rr.Points2D.from_fields(colors=[P.REFERENCE], radii=[-0.5], show_labels=True,
                                                      draw_order=E.DRAW_ORDER[E.TIME_LABEL]), static=True)

    def _log_static_series(self) -> None:
        rec = self.rec
        colors = [P.vessel_color(v) for v in self._ids]
        names = [f"vessel {v}" for v in self._ids]
        rec.log(E.ERROR_NORM, rr.SeriesLines(colors=colors, names=names), static=True)
        rec.log(E.ERROR_LOG, rr.SeriesLines(colors=colors, names=names), static=True)
        rec.log(E.ERROR_REFERENCE, rr.SeriesLines(colors=[P.REFERENCE], names=[f"{ERROR_BOUND_M:g} m bound"],
                                                  widths=[1.5]), static=True)
        rec.log(E.ERROR_SURGE, rr.SeriesLines(colors=colors, names=[f"{v} surge" for v in self._ids]), static=True)
        rec.log(E.ERROR_SWAY, rr.SeriesLines(colors=colors, names=[f"{v} sway" for v in self._ids], widths=[1.0]),
                static=True)
        if self._edges:
            rec.log(
                E.DISTANCE_ACTUAL,
                rr.SeriesLines(colors=[P.edge_color(k) for k in range(len(self._edges))],
                               names=[f"{a}-{b}" for a, b in self._edges]),
                static=True,
            )
            uniq = sorted(set(np.round(self._edge_desired, 6).tolist()))
            rec.log(
                E.DISTANCE_DESIRED,
                rr.SeriesLines(colors=[P.REFERENCE] * len(uniq), names=[f"desired {d:.2f} m" for d in uniq],
                               widths=[1.5] * len(uniq)),
                static=True,
            )
            self._desired_unique = np.asarray(uniq, dtype=float)
        else:
            self._desired_unique = np.zeros(0)

    def _style_packed(self) -> None:
        """Static styles of the packed entities (their per-instance colours come with every row)."""
        rec = self.rec
        rec.log(E.MAP_LINES, rr.LineStrips2D.from_fields(draw_order=E.DRAW_ORDER[E.MAP_LINES]), static=True)
        rec.log(E.MAP_POINTS, rr.Points2D.from_fields(show_labels=True, draw_order=E.DRAW_ORDER[E.MAP_POINTS]),
                static=True)
        # the vessels only: a leader broadcast keeps its own entity (triggers/0), below the raster's range
        self._trigger_ids = [v for v in self._ids if v > 0]
        colors = [P.vessel_color(v) for v in self._trigger_ids]
        rec.log(E.TRIGGERS_ALL, rr.SeriesPoints(colors=colors, names=[f"vessel {v}" for v in self._trigger_ids],
                                                markers=["circle"] * len(colors), marker_sizes=[3.0] * len(colors)),
                static=True)
        # the reference lines ride along as the last series of their plot's entity
        n = len(self._ids)
        rec.log(E.ERROR_NORM, rr.SeriesLines(colors=[P.vessel_color(v) for v in self._ids] + [P.REFERENCE],
                                             names=[f"vessel {v}" for v in self._ids] + [f"{ERROR_BOUND_M:g} m bound"],
                                             widths=[1.0] * n + [1.5]), static=True)
        if self._edges:
            m = len(self._desired_unique)
            rec.log(E.DISTANCE_ACTUAL,
                    rr.SeriesLines(colors=[P.edge_color(k) for k in range(len(self._edges))] + [P.REFERENCE] * m,
                                   names=[f"{a}-{b}" for a, b in self._edges]
                                   + [f"desired {d:.2f} m" for d in self._desired_unique],
                                   widths=[1.0] * len(self._edges) + [1.5] * m), static=True)
        rec.log(E.NET_TOTAL_ALL, rr.SeriesLines(names=["sent/s", "delivered/s", "dropped (cumulative)"],
                                                colors=[P.TOTAL_SENT, P.TOTAL_DELIVERED, P.TOTAL_DROPPED],
                                                widths=[2.0, 2.0, 2.0]), static=True)

    def _lines(self, path: str, t: float, strips: list[np.ndarray], colors: list[Any] | None = None) -> None:
        """One map frame's rows of a line layer: its own entity, or its part of the packed one."""
        if not self.packed:
            self._row(path, "strips", t, None, strips, colors)
            return
        n = len(strips)
        if colors is None:
            if path == E.LEADER:
                colors = [_rgba(P.LEADER_OUTLINE), _rgba(P.LEADER_FILL)][:n]
            elif path == E.SLOTS:
                colors = [_rgba(P.vessel_color(v), 200) for v in self._ids][:n]
            else:
                colors = [_rgba(P.DROP_MARK)] * n
        radii = [-_PACKED_LINE_RADII_UI[path]] * n
        if path == E.LEADER and n == 2:
            radii = [-3.0, -1.5]  # a dark outline under the light fill: visible on both themes
        self._frame_lines[path] = (list(strips), list(colors), radii)

    def _points(self, path: str, t: float, positions: np.ndarray, labels: list[str] | None = None) -> None:
        """One map frame's points of a layer (vessels, outlines, labels): its own entity, or its part of the packed one."""
        pos = np.asarray(positions, dtype=float).reshape(-1, 2)
        if not self.packed:
            self._row(path, "points", t, None, pos, labels)
            return
        n = len(pos)
        radii = [-0.5] * n
        if path == E.VESSELS:
            colors, radii, labels = [_rgba(P.vessel_color(v)) for v in self._ids], [-VESSEL_POINT_UI] * n, [""] * n
        elif path == E.VESSEL_OUTLINES:
            colors, radii, labels = [_rgba((15, 15, 15))] * n, [-(VESSEL_POINT_UI + 2.0)] * n, [""] * n
        elif path == E.VESSEL_LABELS:
            colors, labels = [_rgba(P.vessel_color(v)) for v in self._ids], [str(v) for v in self._ids]
        elif path == E.LEADER_LABEL:
            colors, labels = [_rgba(P.LEADER_PATH)], ["leader"]
        else:
            colors = [_rgba(P.REFERENCE)] * n
        self._frame_points[path] = (pos, colors[:n], radii, list(labels or [])[:n])

    def _flush_packed_frame(self, t: float) -> None:
        strips: list[np.ndarray] = []
        colors: list[Any] = []
        radii: list[float] = []
        for path in _PACKED_LINE_ORDER:
            if path in self._frame_lines:
                s_, c_, r_ = self._frame_lines[path]
                strips += s_
                colors += c_
                radii += r_
        self._row(E.MAP_LINES, "strips", t, None, strips, Style(np.asarray(colors, np.uint8).reshape(-1, 4), radii))
        pos, pcol, prad, text = [], [], [], []
        for path in _PACKED_POINT_ORDER:
            if path in self._frame_points:
                p_, c_, r_, l_ = self._frame_points[path]
                pos.append(p_)
                pcol += c_
                prad += r_
                text += l_
        pts = np.concatenate(pos) if pos else np.zeros((0, 2))
        self._row(E.MAP_POINTS, "points", t, None, pts, Style(np.asarray(pcol, np.uint8).reshape(-1, 4), prad, text))
        self._frame_lines.clear()
        self._frame_points.clear()

    def _style_vessel(self, v: int) -> None:
        if (self.packed and v > 0) or v in self._styled:
            return
        self._styled.add(v)
        c = P.vessel_color(v) if v > 0 else P.LEADER_PATH
        name = f"vessel {v}" if v > 0 else "leader"
        self.rec.log(
            E.trigger_path(v),
            rr.SeriesPoints(colors=[c], names=[name], markers=["circle"], marker_sizes=[3.0]),
            static=True,
        )
        self.rec.log(
            E.inter_event_path(v),
            rr.SeriesPoints(colors=[c], names=[name], markers=["diamond"], marker_sizes=[3.0]),
            static=True,
        )
        self.rec.log(
            E.indices_path(v),
            rr.SeriesPoints(
                colors=[c, tuple(int(0.6 * x) for x in c)],
                names=[f"{v} s_x", f"{v} s_y"],
                markers=["up", "down"],
                marker_sizes=[3.0, 3.0],
            ),
            static=True,
        )

    # ----------------------------------------------------------------- state

    def map_due_frames(self, t_s: np.ndarray) -> list[int]:
        """Which of F frames :meth:`log_states` would draw on the map (their places in ``t_s``), without
        logging anything.

        Parameters
        ----------
        t_s : numpy.ndarray, shape (F,)
            Simulation times (s) of the frames, in the order they would be logged.

        Returns
        -------
        list of int
        """
        next_t, last_t, due = self._next_map_t, self._last_t, []
        for f, t in enumerate(np.asarray(t_s, dtype=float).reshape(-1).tolist()):
            if t < last_t - _EPS:
                next_t = -math.inf  # a new run on the same logger
            last_t = t
            if t >= next_t - _EPS:
                due.append(f)
                next_t = t + self.map_period_s
        return due

    def state_due(self, t_s: float) -> bool:
        """Whether :meth:`log_state` at ``t_s`` would log anything (a caller can skip building the frame).

        Parameters
        ----------
        t_s : float
            Simulation time (s).

        Returns
        -------
        bool
            True when a map or a scalar frame is due (or time went backwards).
        """
        return (
            t_s >= min(self._next_map_t, self._next_scalar_t) - _EPS or t_s < self._last_t - _EPS
        )

    def log_state(
        self,
        t_s: float,
        step: int,
        positions_m: np.ndarray,
        headings_rad: np.ndarray,
        leader_m: tuple[float, float],
        errors_m: np.ndarray,
        body_errors_m: np.ndarray | None,
        link_state: dict[str, str] | None,
    ) -> None:
        """Log ground truth at one plant step (decimated).

        Parameters
        ----------
        t_s : float
            Simulation time (s).
        step : int
            Plant step number.
        positions_m : numpy.ndarray, shape (N, 2)
            Vessel positions eta_i in the earth frame (rows as ``vessel_ids``);
            rows with NaN (a lost vessel) are not drawn.
        headings_rad : numpy.ndarray, shape (N,)
            Headings psi_i (rad, from the x axis).
        leader_m : tuple[float, float]
            Leader position eta_0.
        errors_m : numpy.ndarray, shape (N, 2)
            Earth-frame formation errors eta_i − eta_id − eta_0.
        body_errors_m : numpy.ndarray, shape (N, 2), or None
            The same errors in each vessel's body frame (surge, sway).
        link_state : dict[str, str] or None
            State of each directed radio link ``"i->j"`` (``"delivering"``,
            ``"lossy"``, ``"down"`` or ``"partitioned"``; ``0`` is the leader).
            None draws the topology as delivering.

        Notes
        -----
        The map is logged when at least ``map_period_s`` of simulation time has
        passed since the last map frame, the errors and distances when
        ``scalar_period_s`` has; other calls return after a comparison.
        """
        self.log_states(np.array([float(t_s)]), np.array([int(step)]), np.asarray(positions_m, dtype=float)[None],
                        np.asarray(headings_rad, dtype=float)[None], np.asarray(leader_m, dtype=float)[None],
                        np.asarray(errors_m, dtype=float)[None],
                        None if body_errors_m is None else np.asarray(body_errors_m, dtype=float)[None], link_state)

    def log_states(
        self,
        t_s: np.ndarray,
        steps: np.ndarray,
        positions_m: np.ndarray,
        headings_rad: np.ndarray,
        leader_m: np.ndarray,
        errors_m: np.ndarray,
        body_errors_m: np.ndarray | None,
        link_state: dict[str, str] | None,
    ) -> None:
        """Log ground truth at several plant steps (decimated): :meth:`log_state` for F frames at once.

        The plots of all the frames due are computed and buffered in a few
        array operations; the map frames due are kept and drawn together at
        the next flush (:meth:`_draw_map`; the live stream's packed map at
        once, frame by frame).

        Parameters
        ----------
        t_s : numpy.ndarray, shape (F,)
            Simulation times (s), in the order of the steps.
        steps : numpy.ndarray, shape (F,)
            Plant steps.
        positions_m : numpy.ndarray, shape (F, N, 2)
            Vessel positions (see :meth:`log_state`).
        headings_rad : numpy.ndarray, shape (F, N)
            Headings.
        leader_m : numpy.ndarray, shape (F, 2)
            Leader positions.
        errors_m : numpy.ndarray, shape (F, N, 2)
            Earth-frame formation errors.
        body_errors_m : numpy.ndarray, shape (F, N, 2), or None
            The errors in each vessel's body frame.
        link_state : dict[str, str] or None
            State of each directed radio link during these frames.
        """
        if not self.enabled:
            return
        ts = np.asarray(t_s, dtype=float).reshape(-1)
        if len(ts) > 1 and (ts[0] < self._last_t - _EPS or (np.diff(ts) < -_EPS).any()):
            # time goes backwards in the batch (a new run on the same logger): frame by frame
            for f in range(len(ts)):
                self.log_states(ts[f:f + 1], steps[f:f + 1], positions_m[f:f + 1], headings_rad[f:f + 1],
                                leader_m[f:f + 1], errors_m[f:f + 1],
                                None if body_errors_m is None else body_errors_m[f:f + 1], link_state)
            return
        with self._lock:
            self.stats.states_in += len(ts)
            map_frames: list[int] = []
            scalar_frames: list[int] = []
            for f, t in enumerate(ts.tolist()):
                if t < self._last_t - _EPS:
                    # time went backwards: a new run on the same logger (the old one's frames drawn first)
                    self._draw_pending_map()
                    self._next_map_t = self._next_scalar_t = self._next_link_t = -math.inf
                    self._trail_piece += 1
                    self._trail = [[] for _ in self._trail]
                    self._pings.clear()
                    self._drops.clear()
                self._last_t = t
                if t >= self._next_map_t - _EPS:
                    self._next_map_t = t + self.map_period_s
                    map_frames.append(f)
                if t >= self._next_scalar_t - _EPS:
                    self._next_scalar_t = t + self.scalar_period_s
                    scalar_frames.append(f)
            if not (map_frames or scalar_frames):
                return
            pos = np.asarray(positions_m, dtype=float).reshape(len(ts), -1, 2)
            leader = np.asarray(leader_m, dtype=float).reshape(len(ts), 2)
            if map_frames:
                colors = self._colors_of_links(link_state)
                frames = [(float(ts[f]), int(steps[f]), pos[f], np.asarray(headings_rad[f], dtype=float).reshape(-1),
                           leader[f], colors) for f in map_frames]
                self.stats.map_frames += len(frames)
                if self.packed:
                    self._draw_map(frames)  # the live stream: one packed row per frame
                else:
                    # drawn together at the next flush (rows reach the sinks only then anyway)
                    self._map_pending += frames
                    if len(self._map_pending) >= _MAP_FRAMES_HELD:
                        self._draw_pending_map()
            if scalar_frames:
                rows = np.array(scalar_frames)
                self._log_scalars(ts[rows], np.asarray(steps)[rows], pos[rows], np.asarray(errors_m, dtype=float)[rows],
                                  None if body_errors_m is None else np.asarray(body_errors_m, dtype=float)[rows])
                self.stats.scalar_frames += len(scalar_frames)
            last = max(map_frames[-1] if map_frames else 0, scalar_frames[-1] if scalar_frames else 0)
            self._step = int(steps[last])
            self._maybe_flush()

    def _where(self, v: int, pos: np.ndarray, leader: np.ndarray) -> np.ndarray | None:
        """Position of node ``v`` (0: the leader) in this map frame, None if it is not drawn."""
        if pos is not self._anchors_of:  # once per frame: every layer asks for the same nodes
            fin = np.isfinite(pos).all(axis=1).tolist()
            self._anchors = {v_: pos[k] for v_, k in self._index.items() if k < len(pos) and fin[k]}
            if np.isfinite(leader).all():
                self._anchors[0] = leader
            self._anchors_of = pos
        return self._anchors.get(v)

    def _draw_pending_map(self) -> None:
        if self._map_pending:
            frames, self._map_pending = self._map_pending, []
            self._draw_map(frames)

    def _draw_map(self, frames: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray, tuple[list, list]]]) -> None:
        """Draw map frames ``(t, step, positions (N, 2), headings (N,), leader (2,), link colours)``.

        The layers that depend on a frame alone are computed for all the frames
        together; the marks (pings, drops) and the trails, which carry state
        from one frame to the next, frame by frame.
        """
        try:
            pos = np.stack([f[2] for f in frames])
        except ValueError:  # the fleet changed size between these frames: one at a time
            for frame in frames:
                self._draw_map([frame])
            return
        t = np.array([f[0] for f in frames])
        steps = np.array([f[1] for f in frames], dtype=np.int64)
        leader = np.stack([f[4] for f in frames])
        n_frames, n = pos.shape[:2]
        psi = np.stack([f[3] for f in frames]) if all(len(f[3]) == n for f in frames) else None
        ok = np.isfinite(pos).all(axis=2)
        layers = self._map_layers(pos, ok, psi, leader, [f[5] for f in frames])
        x0, x1, y0, y1 = self._bounds if self._bounds is not None else (0.0, 1.0, 0.0, 1.0)
        time_xy = np.array([[x0 + 0.5 * (x1 - x0), y1 - 0.03 * (y1 - y0)]])
        time_text = [[f"t = {tt:.1f} s"] for tt in t.tolist()]
        step_before = self._step
        if not self.packed:
            for path, kind, which, data, extra in layers:
                self.buffer.add_rows(path, kind, t[which], steps[which], data, extra)
            self.buffer.add_rows(E.TIME_LABEL, "points", t, steps, [time_xy] * n_frames, time_text)
        for f in range(n_frames):
            tf = float(t[f])
            self._step = int(steps[f])
            if self.packed:
                for path, kind, which, data, extra in layers:
                    k = np.searchsorted(which, f)
                    if k < len(which) and which[k] == f:
                        if kind == "points":
                            self._points(path, tf, data[k], None if extra is None else extra[k])
                        elif kind == "strips":
                            self._lines(path, tf, data[k], None if extra is None else extra[k])
                        else:
                            self._row(path, kind, tf, None, data[k])
            self._log_marks(tf, pos[f], leader[f])
            self._log_trails(tf, pos[f], ok[f])
            if self.packed:
                self._points(E.TIME_LABEL, tf, time_xy, time_text[f])
                self._flush_packed_frame(tf)
        self._step = step_before

    def _map_layers(self, pos: np.ndarray, ok: np.ndarray, psi: np.ndarray | None, leader: np.ndarray,
                    colors: list[tuple[list, list]]) -> list[tuple[str, str, np.ndarray, list, list | None]]:
        """The map layers of F frames that depend on each frame alone: ``(path, kind, frames, rows, extra)``,
        a row (and its colours) for each frame in ``frames``.

        Parameters are the frames' positions (F, N, 2), which of them are drawn
        (F, N), headings (F, N) or None, leader positions (F, 2) and link colours.
        """
        n_frames, n = pos.shape[:2]
        every = np.arange(n_frames)
        shown = np.where(ok[:, :, None], pos, np.nan)
        layers: list[tuple[str, str, np.ndarray, list, list | None]] = [
            (E.VESSELS, "points", every, list(shown), None),
            (E.VESSEL_OUTLINES, "points", every, list(shown), None),
            (E.VESSEL_LABELS, "points", every, list(shown + self._label_offset), None),
        ]
        if psi is not None:
            vec = HEADING_ARROW_M * np.stack([np.cos(psi), np.sin(psi)], axis=2)
            vec[~(ok & np.isfinite(psi))] = 0.0
            layers.append((E.HEADINGS, "arrows", every, list(zip(np.nan_to_num(pos), vec)), None))
        seen = np.isfinite(leader).all(axis=1)
        lf = np.flatnonzero(seen)
        if len(lf):
            at = leader[lf][:, None, :]
            outer, inner = at + (LEADER_DIAMOND_M + 0.15) * _DIAMOND, at + LEADER_DIAMOND_M * _DIAMOND
            layers.append((E.LEADER, "strips", lf, [[o, i] for o, i in zip(outer, inner)], None))
            # up and to the left: the vessel labels sit up and to the right (vessel 1 is on the leader)
            label = at + np.array([-2.5 * LEADER_DIAMOND_M, LEADER_DIAMOND_M + 1.4])
            layers.append((E.LEADER_LABEL, "points", lf, list(label), None))
            if len(self._offsets) == n:
                rings = (at[:, :, None, :] + self._offsets[None, :, None, :]) + SLOT_RING_M * _CIRCLE  # (F, N, K, 2)
                layers.append((E.SLOTS, "strips", lf, [list(r) for r in rings], None))
        # neighbour links: both ends drawn
        ia, ib, known = self._pairs_in(pos[0])
        a, b = pos[:, np.where(known, ia, 0)], pos[:, np.where(known, ib, 0)]
        drawn = (known[None, :] & np.isfinite(a).all(axis=2) & np.isfinite(b).all(axis=2)).tolist()
        ends = np.stack([a, b], axis=2)  # (F, links, 2 ends, xy)
        rows = [[e for e, d in zip(ends[f], drawn[f]) if d] for f in range(n_frames)]
        extra = [[c for c, d in zip(colors[f][0], drawn[f]) if d] for f in range(n_frames)]
        layers.append((E.LINKS, "strips", every, rows, extra))
        # leader links: an arc from the leader to each vessel that sees it
        k = np.array([self._index.get(v, -1) for v in self._leader_links], dtype=np.intp)
        there = (k >= 0) & (k < n)
        rows, extra = [[] for _ in every], [[] for _ in every]
        if there.any():
            to = pos[:, np.where(there, k, 0)]
            start = np.broadcast_to(leader[:, None, :], to.shape)
            gap = to - start
            with np.errstate(invalid="ignore"):
                valid = (there[None, :] & seen[:, None] & np.isfinite(to).all(axis=2)
                         & ~(np.hypot(gap[..., 0], gap[..., 1]) < 1e-6)).tolist()
                arcs = _arcs(start.reshape(-1, 2), to.reshape(-1, 2), LEADER_LINK_BULGE).reshape(n_frames, len(k), -1, 2)
            rows = [[arc for arc, v in zip(arcs[f], valid[f]) if v] for f in range(n_frames)]
            extra = [[c for c, v in zip(colors[f][1], valid[f]) if v] for f in range(n_frames)]
        layers.append((E.LEADER_LINKS, "strips", every, rows, extra))
        return layers

    def _colors_of_links(self, link_state: Mapping[str, str] | None) -> tuple[list[Any], list[Any]]:
        """RGBA of each neighbour pair (``_edges``) and leader link (``_leader_links``) in a link-state snapshot.

        The snapshot comes with the link statistics (a few per second) while map
        frames reuse it, so the colours are kept until another one is passed.
        """
        if link_state is self._link_colors_of and self._link_colors_of is not None:
            return self._link_colors
        states: dict[tuple[int, int], str] = {}
        for key, state in (link_state or {}).items():
            pair = parse_link_key(key)
            if pair is not None:
                states[pair] = state
        if link_state:
            pairs = [P.worse_state(states.get((a, b)), states.get((b, a))) for a, b in self._edges]
            leader = [states.get((0, v), "delivering") for v in self._leader_links]
        else:
            pairs, leader = ["delivering"] * len(self._edges), ["delivering"] * len(self._leader_links)
        self._link_colors = ([_rgba(P.link_state_color(st)) for st in pairs],
                             [_rgba(P.link_state_color(st), 200) for st in leader])
        self._link_colors_of = link_state
        return self._link_colors

    def _pairs_in(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows in ``pos`` of each neighbour pair's two vessels, and whether both are in it (a fresh mask)."""
        ia, ib = self._edge_rows[:, 0], self._edge_rows[:, 1]
        return ia, ib, (ia >= 0) & (ib >= 0) & (ia < len(pos)) & (ib < len(pos))

    def _log_marks(self, t: float, pos: np.ndarray, leader: np.ndarray) -> None:
        # one ring per vessel, from its latest trigger: a vessel that samples every step at the
        # start would otherwise draw dozens of concentric rings that read as a filled disk. Triggers
        # later than this frame wait for theirs (the fleet's viz process gets a trigger as it happens,
        # the frames before it in batches)
        latest: dict[int, float] = {}
        later = []
        for tp, v in self._pings:
            if tp > t + _EPS:
                later.append((tp, v))
            elif t - tp < PING_LIFETIME_S:
                latest[v] = max(tp, latest.get(v, -math.inf))
        drawn = [(tp, v) for v, tp in latest.items()]
        self._pings = drawn + later
        rings, colors = [], []
        r0, r1 = PING_RADIUS_M
        for tp, v in drawn:
            c = self._where(v, pos, leader)
            if c is None:
                continue
            age = max(0.0, t - tp) / PING_LIFETIME_S
            rings.append(c + (r0 + (r1 - r0) * age) * _CIRCLE)
            base = P.vessel_color(v) if v > 0 else P.REFERENCE  # mid grey: shows on both themes
            colors.append(_rgba(base, int(255 * (1.0 - 0.7 * age))))
        self._lines(E.PINGS, t, rings, colors)
        self._drops = [(td, s, d) for td, s, d in self._drops if t - td < DROP_LIFETIME_S]
        crosses = []
        for td, s, d in self._drops:
            if td > t + _EPS:
                continue  # a later snapshot's drops (see the triggers above)
            a, b = self._where(s, pos, leader), self._where(d, pos, leader)
            if a is None or b is None:
                continue
            c = a + 0.35 * (b - a)  # on the sender's side: which direction lost it
            h = DROP_CROSS_M
            crosses += [np.array([c + [-h, -h], c + [h, h]]), np.array([c + [-h, h], c + [h, -h]])]
        self._lines(E.DROPS, t, crosses)

    def _log_trails(self, t: float, pos: np.ndarray, ok: np.ndarray) -> None:
        if len(self._trail) != len(pos):
            self._trail = [[] for _ in range(len(pos))]
        full = False
        for k in range(len(pos)):
            if ok[k]:
                self._trail[k].append((float(pos[k, 0]), float(pos[k, 1])))
            full = full or len(self._trail[k]) >= E.TRAIL_PIECE_POINTS
        path = E.trail_path(self._trail_piece)
        if self._trail_piece not in self._trail_styled:
            self._trail_styled.add(self._trail_piece)
            ids = self._ids if len(self._ids) == len(pos) else list(range(1, len(pos) + 1))
            self.rec.log(path, rr.LineStrips2D.from_fields(colors=[_rgba(P.vessel_color(v), 170) for v in ids],
                                                          radii=[-1.2], draw_order=E.DRAW_ORDER[E.TRAILS]), static=True)
        self._row(path, "strips", t, None, [np.asarray(p) if p else np.zeros((0, 2)) for p in self._trail])
        if full:
            # freeze this piece (it keeps its last value) and start the next one
            self._trail_piece += 1
            self._trail = [pts[-1:] for pts in self._trail]

    def _log_scalars(self, t: np.ndarray, steps: np.ndarray, pos: np.ndarray, errors_m: np.ndarray,
                     body_errors_m: np.ndarray | None) -> None:
        """The plots of S frames: times and steps (S,), positions and errors (S, N, 2)."""
        add = self.buffer.add_rows
        err = errors_m.reshape(len(t), -1, 2)
        norm = np.hypot(err[:, :, 0], err[:, :, 1])
        bound = np.full((len(t), 1), ERROR_BOUND_M)
        if self.packed:
            add(E.ERROR_NORM, "scalars", t, steps, np.concatenate([norm, bound], axis=1))
        else:
            add(E.ERROR_NORM, "scalars", t, steps, norm)
            add(E.ERROR_REFERENCE, "scalars", t, steps, bound)
        if self.detail:
            with np.errstate(divide="ignore"):
                add(E.ERROR_LOG, "scalars", t, steps, np.log10(np.maximum(norm, 1e-6)))
        if body_errors_m is not None and self.detail:
            body = body_errors_m.reshape(len(t), -1, 2)
            add(E.ERROR_SURGE, "scalars", t, steps, body[:, :, 0].copy())
            add(E.ERROR_SWAY, "scalars", t, steps, body[:, :, 1].copy())
        if self._edges:
            ia, ib, known = self._pairs_in(pos[0])
            dist = np.full((len(t), len(ia)), math.nan)
            d = pos[:, ia[known]] - pos[:, ib[known]]
            dist[:, known] = np.hypot(d[:, :, 0], d[:, :, 1])
            desired = np.broadcast_to(self._desired_unique, (len(t), len(self._desired_unique)))
            if self.packed:
                add(E.DISTANCE_ACTUAL, "scalars", t, steps, np.concatenate([dist, desired], axis=1))
            else:
                add(E.DISTANCE_ACTUAL, "scalars", t, steps, dist)
                add(E.DISTANCE_DESIRED, "scalars", t, steps, desired)

    # ----------------------------------------------------------------- layers

    def log_layer(self, name: str, t_s: float, *, origins_m: np.ndarray, vectors_m: np.ndarray,
                  color: Sequence[int] = P.CURRENT, step: int | None = None) -> None:
        """Add arrows to an extra map layer ``map/earth/layers/<name>`` (e.g. an ocean current).

        Parameters
        ----------
        name : str
            Layer name (a path segment).
        t_s : float
            Simulation time (s); call it at the map rate (see :meth:`state_due`).
        origins_m, vectors_m : numpy.ndarray, shape (M, 2)
            Arrow tails and vectors in the earth frame (m).
        color : sequence of int
            RGB colour of the layer (pick one outside :mod:`viz.palette`'s families;
            default :data:`viz.palette.CURRENT`); drawn translucent.
        step : int, optional
            Plant step; default: step of the latest state.
        """
        if not self.enabled:
            return
        with self._lock:
            path = f"{E.LAYERS}/{name}"
            if path not in self._layers:
                self._layers.add(path)
                self.rec.log(path, rr.Arrows2D.from_fields(colors=[_rgba(color, 190)], radii=[-1.5],
                                                          draw_order=E.DRAW_ORDER[E.LAYERS]), static=True)
            self._row(path, "arrows", t_s, step, (np.asarray(origins_m, float), np.asarray(vectors_m, float)))
            self._maybe_flush()

    # -------------------------------------------------------------- triggers

    def log_trigger(
        self,
        t_s: float,
        vessel_id: int,
        inter_event_s: float | None,
        index_xy: tuple[int, int] | None,
        *,
        step: int | None = None,
    ) -> None:
        """Log one trigger of one vessel (never decimated).

        Parameters
        ----------
        t_s : float
            Simulation time of the trigger (s).
        vessel_id : int
            Vessel that triggered. ``0`` logs a leader broadcast; the reader
            counts those apart from the vessels' triggers.
        inter_event_s : float or None
            Time since that vessel's previous trigger; None for the first one.
        index_xy : tuple[int, int] or None
            Quantizer indices (s_x, s_y) it transmitted, if known.
        step : int, optional
            Plant step of the trigger; default: step of the latest state.

        Notes
        -----
        Exactly one row is added to ``triggers/<vessel_id>`` per call, so the
        number of triggers can be counted back from the recording
        (:func:`viz.reader.read_recording`); the map shows a ring at the vessel
        for :data:`PING_LIFETIME_S`.
        """
        if not self.enabled:
            return
        with self._lock:
            v = int(vessel_id)
            self._style_vessel(v)
            t = float(t_s)
            if self.packed and v in self._trigger_ids:
                # one series per vessel in one entity: NaN for the vessels that did not trigger
                row = np.full(len(self._trigger_ids), np.nan)
                row[self._trigger_ids.index(v)] = float(v)
                self._row(E.TRIGGERS_ALL, "scalars", t, step, row)
            else:
                self._row(E.trigger_path(v), "scalars", t, step, [float(v)])
            if inter_event_s is not None and self.detail:
                self._row(E.inter_event_path(v), "scalars", t, step, [float(inter_event_s)])
            if index_xy is not None and self.detail:
                self._row(E.indices_path(v), "scalars", t, step, [float(index_xy[0]), float(index_xy[1])])
            self._pings.append((t, v))
            self.stats.triggers += 1
            self._maybe_flush()

    def log_drops(self, t_s: float, dropped: Mapping[str, int]) -> None:
        """Mark messages dropped on links since the previous call (a cross on each link for a while).

        Parameters
        ----------
        t_s : float
            Simulation time (s).
        dropped : Mapping[str, int]
            New drops per directed link ``"i->j"``.
        """
        if not self.enabled:
            return
        with self._lock:
            for key, n in dropped.items():
                pair = parse_link_key(key)
                if pair is not None and n > 0:
                    self._drops.append((float(t_s), pair[0], pair[1]))
                    self.stats.drops += int(n)
    # ---------------------------------------------------------- link stats

    def log_link_stats(self, t_s: float, counters: Mapping[str, Any] | LinkSnapshot, *,
                       step: int | None = None) -> None:
        """Log network statistics (at most every ``scalar_period_s``) and mark new drops on the map.

        Parameters
        ----------
        t_s : float
            Simulation time of the counters (s); a :class:`~usvfleet.viz.linkstats.LinkSnapshot` carries its own.
        counters : dict or LinkSnapshot
            Cumulative counters, as the link emulator's ``counters()``
            (``{"links": {"i->j": {"sent": int, "delivered": int, "dropped":
            {reason: int}, "bits_offered": int, "bits_delivered": int,
            "latency_mean_s": float, "queue_max": int}}, "total": {...same
            keys...}}``; missing keys are skipped) or a
            :class:`~usvfleet.viz.linkstats.LinkSnapshot` of them (the fleet's
            wire form).
        step : int, optional
            Plant step; default: step of the latest state.

        Notes
        -----
        Rates (messages/s, bits/s) are differences between this snapshot and
        the previous logged one over the elapsed simulation time (from zero at
        t = 0 for the first snapshot). Messages per second are summed per
        sending node (``"1 sent"``, ``"1 delivered"``: the sender's colour),
        drops are cumulative per reason over all links, queue depth and mean
        latency per directed link (coloured by the sender).
        """
        if not self.enabled:
            return
        snap = counters if isinstance(counters, LinkSnapshot) else LinkSnapshot.from_counters(t_s, counters)
        self.log_link_snapshots([snap], [step])

    def log_link_snapshots(self, snapshots: Sequence[LinkSnapshot], steps: Sequence[int | None]) -> None:
        """Log several snapshots of the link counters, in time order (:meth:`log_link_stats` for each, the rows
        of all of them in a few array operations).

        Parameters
        ----------
        snapshots : sequence of LinkSnapshot
            Cumulative counters, oldest first.
        steps : sequence of int or None
            The plant step of each (None: the step of the latest state).
        """
        if not self.enabled:
            return
        with self._lock:
            taken: list[tuple[LinkSnapshot, int]] = []
            for snap, step in zip(snapshots, steps):
                self.stats.link_in += 1
                if snap.t_s < self._next_link_t - _EPS:
                    continue
                self._next_link_t = snap.t_s + self.scalar_period_s
                if taken and snap.names is not taken[0][0].names:  # another set of links: its own block
                    self._log_link_block(taken)
                    taken = []
                taken.append((snap, self._step if step is None else int(step)))
            if taken:
                self._log_link_block(taken)
            self._maybe_flush()

    def _log_link_block(self, taken: list[tuple[LinkSnapshot, int]]) -> None:
        """The rows of S snapshots of one set of links (see :meth:`log_link_stats`)."""
        snaps = [snap for snap, _ in taken]
        rows, reason_cols, in_order = self._link_rows(snaps[0])
        n_snaps, n_links, order = len(snaps), len(self._link_order), self._link_order
        t = np.array([snap.t_s for snap in snaps])
        steps = np.array([step for _, step in taken], dtype=np.int64)
        if in_order:  # the usual case: every link, in this logger's order
            values = np.stack([snap.values for snap in snaps])
            dropped = np.stack([snap.dropped for snap in snaps])
            drop_sum = dropped.sum(axis=2)
        else:  # in this logger's order of links and reasons (links they lack: unknown, no drops)
            values = np.full((n_snaps, n_links, len(COUNTER_COLUMNS)), math.nan)
            values[:, rows] = np.stack([snap.values for snap in snaps])
            dropped = np.zeros((n_snaps, n_links, len(self._drop_reasons)))
            dropped[:, rows[:, None], np.asarray(reason_cols, dtype=np.intp)[None, :]] = np.stack(
                [s.dropped for s in snaps])
            present = np.zeros(n_links, dtype=bool)
            present[rows] = True
            drop_sum = np.where(present, dropped.sum(axis=2), 0.0)
        prev_drop_sum = np.zeros((n_snaps, n_links))
        prev_drop_sum[0, :len(self._prev_drop_sum)] = self._prev_drop_sum
        prev_drop_sum[1:] = drop_sum[:-1]
        new_drops = drop_sum - prev_drop_sum  # since the previous snapshot, for the map
        if (new_drops > 0).any():
            for k in np.flatnonzero((new_drops > 0).any(axis=1)).tolist():
                self.log_drops(float(t[k]), {order[j]: int(new_drops[k, j])
                                             for j in np.flatnonzero(new_drops[k] > 0).tolist()})
        dt = np.diff(t, prepend=0.0 if self._prev_link_t is None else self._prev_link_t)
        rated = dt > 0  # rates need time between two snapshots
        if n_links and self.detail:
            if rated.any():
                cur = values[:, :, _RATE_COLUMNS]  # (S, links, fields)
                before = np.zeros_like(cur)
                prev = self._prev_values
                before[0, :len(prev)] = np.nan_to_num(prev[:, _RATE_COLUMNS], nan=0.0)  # a new link starts at 0
                before[1:] = np.nan_to_num(cur[:-1], nan=0.0)
                with np.errstate(divide="ignore", invalid="ignore"):
                    rate = np.where(np.isnan(cur), 0.0, (cur - before) / dt[:, None, None])
                # summed per sender: (S, fields, senders)
                per_sender = np.einsum("skf,kn->sfn", rate[rated], self._sender_matrix)
                for f, path in enumerate(_SENDER_RATE_FIELDS):
                    self.buffer.add_rows(path, "scalars", t[rated], steps[rated], per_sender[:, f])
            self.buffer.add_rows(E.NET_QUEUE, "scalars", t, steps, values[:, :, LINK_COLUMN["queue_max"]])
            self.buffer.add_rows(E.NET_LATENCY, "scalars", t, steps, 1000.0 * values[:, :, LINK_COLUMN["latency_mean_s"]])
            # a series per reason that has happened (nine flat zeros would bury the ones that matter), from
            # zero at the snapshot before its first drop
            per_reason = dropped.sum(axis=1)
            for k, r in enumerate(self._drop_reasons):
                if r not in self._drops_seen:
                    first = np.flatnonzero(per_reason[:, k] > 0)
                    if not len(first):
                        continue
                    self._drops_seen.add(r)
                    self.rec.log(E.drops_path(r), rr.SeriesLines(names=[r]), static=True)
                    f = int(first[0])
                    t0, step0 = (t[f - 1], steps[f - 1]) if f > 0 else (self._prev_link_t, self._prev_link_step)
                    if t0 is not None:
                        self.buffer.add(E.drops_path(r), "scalars", float(t0), int(step0), [0.0])
                    self.buffer.add_rows(E.drops_path(r), "scalars", t[f:], steps[f:], per_reason[f:, k:k + 1])
                    continue
                self.buffer.add_rows(E.drops_path(r), "scalars", t, steps, per_reason[:, k:k + 1])
        totals = [snap.totals for snap in snaps]
        for k, (total, (snap, step)) in enumerate(zip(totals, taken)):
            if total and self.packed:
                self._log_totals_packed(snap.t_s, step, total, float(dt[k]))
        if not self.packed:
            self._log_totals(t, steps, dt, totals)
        last = totals[-1]
        self._prev_drop_sum = drop_sum[-1]
        self._prev_values = values[-1]
        self._prev_total = {f: float(v) for f, v in last.items() if isinstance(v, (int, float))}
        self._prev_link_t = float(t[-1])
        self._prev_link_step = int(steps[-1])
        self.stats.link_frames += n_snaps

    def _log_totals(self, t: np.ndarray, steps: np.ndarray, dt: np.ndarray, totals: list[Mapping[str, Any]]) -> None:
        """The network totals of S snapshots: messages and bits per second, the cumulative drops."""
        if not all(totals):
            keep = [k for k, total in enumerate(totals) if total]  # snapshots without totals: no rows
            if not keep:
                return
            t, steps, dt, totals = t[keep], steps[keep], dt[keep], [totals[k] for k in keep]
        rated = dt > 0
        for field, name in _TOTAL_FIELDS.items():
            if all(field in total for total in totals) and rated.any():
                cur = np.array([float(total[field]) for total in totals])
                before = np.concatenate(([float(self._prev_total.get(field, 0.0))], cur[:-1]))
                rates = (cur - before)[rated] / dt[rated]
                self.buffer.add_rows(f"{E.NET_TOTAL}/{name}", "scalars", t[rated], steps[rated], rates[:, None])
        dropped = [total.get("dropped") for total in totals]
        if all(d is not None for d in dropped):
            n = np.array([float(sum(d.values())) if isinstance(d, Mapping) else float(d) for d in dropped])
            self.buffer.add_rows(f"{E.NET_TOTAL}/dropped", "scalars", t, steps, n[:, None])

    def _link_rows(self, snap: LinkSnapshot) -> tuple[np.ndarray, list[int], bool]:
        """Where the snapshot's links and drop reasons go in this logger's order (and whether that is their own
        order); new ones are appended (and the network plots styled again). Kept per link set: a run's snapshots
        share one."""
        names = snap.names
        if names is self._rows_of[0] and snap.reasons == self._rows_of[1]:
            return self._rows_of[2], self._rows_of[3], self._rows_of[4]
        new_links = [(k, int(s)) for k, s in zip(names, snap.src.tolist()) if k not in self._link_pos]
        new_reasons = [r for r in snap.reasons if r not in self._drop_reasons]
        for k, sender in new_links:
            self._link_pos[k] = len(self._link_order)
            self._link_order.append(k)
            if sender not in self._senders:
                self._senders.append(sender)
        self._senders.sort()
        self._drop_reasons.extend(new_reasons)
        if new_links or new_reasons:
            senders = {s: k for k, s in enumerate(self._senders)}
            self._sender_matrix = np.zeros((len(self._link_order), len(self._senders)))
            for k, key in enumerate(self._link_order):  # link k's sender: a 1 in its column
                self._sender_matrix[k, senders[parse_link_key(key)[0]]] = 1.0
            self._style_links()
        rows = np.array([self._link_pos[k] for k in names], dtype=np.intp)
        reason_cols = [self._drop_reasons.index(r) for r in snap.reasons]
        in_order = (len(rows) == len(self._link_order) and (rows == np.arange(len(rows))).all()
                    and reason_cols == list(range(len(self._drop_reasons))))
        self._rows_of = (names, snap.reasons, rows, reason_cols, in_order)
        return rows, reason_cols, in_order

    def _log_totals_packed(self, t: float, step: int | None, total: Mapping[str, Any], dt: float) -> None:
        """Messages sent and delivered per second and the cumulative drops, as one entity (live stream)."""
        if dt <= 0:
            return
        rates = [(float(total[f]) - float(self._prev_total.get(f, 0.0))) / dt if f in total else math.nan
                 for f in ("sent", "delivered")]
        dropped = total.get("dropped")
        n_dropped = float(sum(dropped.values())) if isinstance(dropped, Mapping) else (
            math.nan if dropped is None else float(dropped))
        self._row(E.NET_TOTAL_ALL, "scalars", t, step, rates + [n_dropped])

    def _style_links(self) -> None:
        if not self.detail:
            return  # the live stream has the totals only (styled once in _style_packed)
        rec = self.rec
        colors = [P.vessel_color(s) if s > 0 else P.LEADER_PATH for s in self._senders]
        who = [str(s) if s > 0 else "leader" for s in self._senders]
        rec.log(E.NET_SENT, rr.SeriesLines(names=[f"{w} sent" for w in who], colors=colors, widths=[2.0]), static=True)
        rec.log(E.NET_DELIVERED, rr.SeriesLines(names=[f"{w} delivered" for w in who], colors=colors, widths=[1.0]),
                static=True)
        rec.log(E.NET_BITS_OFFERED, rr.SeriesLines(names=[f"{w} offered" for w in who], colors=colors, widths=[2.0]),
                static=True)
        rec.log(E.NET_BITS_DELIVERED,
                rr.SeriesLines(names=[f"{w} delivered" for w in who], colors=colors, widths=[1.0]), static=True)
        link_colors = []
        for k in self._link_order:
            pair = parse_link_key(k)
            link_colors.append(P.vessel_color(pair[0]) if pair and pair[0] > 0 else P.LEADER_PATH)
        for path in (E.NET_QUEUE, E.NET_LATENCY):
            rec.log(path, rr.SeriesLines(names=list(self._link_order), colors=link_colors), static=True)
        for r in self._drops_seen:
            rec.log(E.drops_path(r), rr.SeriesLines(names=[r]), static=True)
        for name, color in (("sent_per_s", P.TOTAL_SENT), ("delivered_per_s", P.TOTAL_DELIVERED),
                            ("bits_offered_per_s", P.TOTAL_SENT), ("bits_delivered_per_s", P.TOTAL_DELIVERED),
                            ("dropped", P.TOTAL_DROPPED)):
            label = name.replace("_per_s", "/s").replace("_", " ")
            if name == "dropped":
                label = "dropped (cumulative)"
            rec.log(f"{E.NET_TOTAL}/{name}", rr.SeriesLines(names=[label], colors=[color], widths=[2.0]), static=True)

    # ---------------------------------------------------------------- events

    def log_event(self, t_s: float, text: str, level: str = "INFO", *, step: int | None = None) -> None:
        """Add a line to the event log (start, partitions, faults, a vessel lost).

        Parameters
        ----------
        t_s : float
            Simulation time of the event (s).
        text : str
            Message.
        level : str
            ``"TRACE"``, ``"DEBUG"``, ``"INFO"``, ``"WARN"`` (or ``"WARNING"``),
            ``"ERROR"`` or ``"CRITICAL"``; other values are passed through.
        step : int, optional
            Plant step; default: step of the latest state.
        """
        if not self.enabled:
            return
        with self._lock:
            lvl = _LEVELS.get(level.upper(), level)
            self._row(E.EVENTS, "text", t_s, step, str(text), lvl)
            self.stats.events += 1
            self._maybe_flush()

    def _flush_locked(self) -> None:
        with self._lock:
            self._flush_buffer()

    def flush(self, timeout_s: float = 10.0) -> None:
        """Send the buffered rows and wait (at most ``timeout_s``) until they reached the sinks."""
        if self.enabled:
            with self._lock:
                self._flush_buffer()
            self.rec.flush(timeout_sec=timeout_s)


_SENDER_RATE_FIELDS: dict[str, str] = {
    E.NET_SENT: "sent",
    E.NET_DELIVERED: "delivered",
    E.NET_BITS_OFFERED: "bits_offered",
    E.NET_BITS_DELIVERED: "bits_delivered",
}
_RATE_COLUMNS = np.array([LINK_COLUMN[name] for name in _SENDER_RATE_FIELDS.values()])
_TOTAL_FIELDS: dict[str, str] = {
    "sent": "sent_per_s",
    "delivered": "delivered_per_s",
    "bits_offered": "bits_offered_per_s",
    "bits_delivered": "bits_delivered_per_s",
}
