"""One run's live view and recording, shared by ``simulate`` and the fleet's viz process.

:class:`RunViz` turns what a runtime knows at each step (ground truth, trigger
events, link counters, text events) into :class:`viz.logger.FleetLogger` calls.
It derives the formation errors and their body-frame components itself, so
that both runtimes log the very same entities.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from usvfleet.config import defaults
from usvfleet.config.builder import environment_params, leader_path
from usvfleet.config.scenario import FleetParams, Scenario, resolve
from usvfleet.viz.cli import ViewerOptions
from usvfleet.viz.linkstats import LinkSnapshot
from usvfleet.viz import palette
from usvfleet.viz.logger import FleetLogger
from usvfleet.viz.reader import optimize_recording
from usvfleet.viz.recording import close_recording, open_recording, recording_id_for

APP_ID = "usvfleet"
CURRENT_LAYER = "current"
"""Map layer of the ocean current (``map/earth/layers/current``)."""
LIVE_STREAMS = defaults.CHOICES["viz.live_stream"]
"""Values of ``viz.live_stream``: a live viewer's own lighter stream, or the recording file's stream."""


class RunViz:
    """Rerun logging of one run (see module docstring).

    With a live viewer and ``viz.live_stream = "decimated"`` (the default) the
    run is logged twice: in full to the recording file (``log``, ``rec``) and,
    decimated and packed, to the live sinks (``live_log``, ``live_rec``: the
    same application and recording id), so that a slow viewer keeps up.
    """

    def __init__(self, sc: Scenario, options: ViewerOptions, run_name: str, fp: FleetParams | None = None,
                 map_period_s: float | None = None) -> None:
        self.fp = fp or resolve(sc)
        rid = recording_id_for(run_name)
        mode = defaults.get("viz.live_stream")  # one of LIVE_STREAMS (checked when it was set)
        split = options.live and mode == "decimated"
        live_flush_s = float(defaults.get("viz.live_flush_s"))
        self.rec = open_recording(APP_ID, rid, options.file_part() if split else options)
        live = bool(getattr(self.rec, "live", False))
        self.log = FleetLogger(
            self.rec,
            map_period_s=defaults.get("viz.map_period_s") if map_period_s is None else map_period_s,
            scalar_period_s=defaults.get("viz.scalar_period_s"),
            flush_period_s=live_flush_s if live else None,
        )
        self.live_rec = None
        self.live_log: FleetLogger | None = None
        if split:
            self.live_rec = open_recording(APP_ID, rid, options.live_part(),
                                           serve_memory_limit=str(defaults.get("viz.live_server_memory")),
                                           serve_newest_first=bool(defaults.get("viz.live_newest_first")))
            self.live_log = FleetLogger(
                self.live_rec,
                map_period_s=float(defaults.get("viz.live_map_period_s")),
                scalar_period_s=float(defaults.get("viz.live_scalar_period_s")),
                flush_period_s=live_flush_s,
                detail=False,
                packed=True,
                max_messages_per_s=float(defaults.get("viz.live_max_messages_per_s")),
                plot_window_s=float(defaults.get("viz.live_window_s")),
            )
        self.loggers = [lg for lg in (self.log, self.live_log) if lg is not None and lg.enabled]
        # state() keeps the frames due (at the plant's rule: every viz.scalar_period_s of simulation time,
        # or the shortest period of the loggers if less) and logs them viz.frames_per_message at a time
        periods = [min(lg.map_period_s, lg.scalar_period_s) for lg in self.loggers]
        self.frame_period_s = min([float(defaults.get("viz.scalar_period_s")), *periods])
        self.frames_per_batch = max(1, int(defaults.get("viz.frames_per_message")))
        self._next_frame_t = -math.inf
        self._last_frame_t = -math.inf
        self._pending: list[tuple[int, float, np.ndarray, np.ndarray, np.ndarray]] = []
        self._pending_link_state: dict[str, str] | None = None
        self._pending_links: list[tuple[LinkSnapshot, int | None]] = []  # link_stats() kept likewise
        self.link_stats_period_s = float(defaults.get("viz.link_stats_period_s"))
        self.offsets = np.array([vp.offset_m for vp in self.fp.vessels])
        self.last_trigger: dict[int, float] = {}
        self.next_link_t = 0.0
        self.current = environment_params(sc)[0]
        self.current_arrow_s = float(defaults.get("viz.current_arrow_s"))
        path = leader_path(sc.leader)
        ts = np.linspace(0.0, sc.duration_s, 400)
        path_xy = np.array([path.position(t) for t in ts])
        desired: dict[str, float] = {}
        edges = []
        for vp in self.fp.vessels:
            for j, oj in zip(vp.neighbours, vp.neighbour_offsets_m):
                if vp.id < j:
                    edges.append((vp.id, j))
                    desired[f"{vp.id}-{j}"] = math.dist(vp.offset_m, oj)
        bounds = run_bounds(path_xy, self.offsets, np.array([v.position_m for v in sc.vessels]))
        self.current_origins = current_lattice(bounds, int(defaults.get("viz.current_arrows")))
        legend = []
        if self.current.active:
            c = sc.environment.current
            text = f"ocean current ({c.speed_mps:g} m/s"
            text += f" ± {c.variation_mps:g})" if c.variation_mps else ")"
            legend.append((text, palette.CURRENT))
        for lg in self.loggers:
            lg.log_setup(
                vessel_ids=[vp.id for vp in self.fp.vessels],
                offsets_m={vp.id: vp.offset_m for vp in self.fp.vessels},
                edges=edges,
                leader_links=[vp.id for vp in self.fp.vessels if vp.sees_leader],
                leader_path_xy=path_xy,
                desired_distance_m=desired,
                scenario_name=sc.name,
                map_bounds=bounds,
                legend_arrows=legend,
            )
        self.event(0.0, f"run {run_name} started: {self.fp.n} vessels, scenario {sc.name!r}", step=0)

    @property
    def rrd_path(self) -> Path | None:
        return getattr(self.rec, "rrd_path", None)

    @property
    def served_url(self) -> str | None:
        """The live stream's gRPC URL (``--serve``), else None."""
        for rec in (self.live_rec, self.rec):
            if rec is not None and getattr(rec, "served_url", None):
                return rec.served_url
        return None

    def state_due(self, t_s: float) -> bool:
        """Whether :meth:`state` takes a frame at ``t_s`` (the caller can skip building it otherwise)."""
        return bool(self.loggers) and (t_s >= self._next_frame_t - 1e-9 or t_s < self._last_frame_t - 1e-9)

    def flush(self) -> None:
        """Send what the recording file's logger buffered (a checkpoint; the live stream keeps its own pace)."""
        self._log_pending()
        self.log.flush()

    def state(self, k: int, t_s: float, positions_m: np.ndarray, headings_rad: np.ndarray,
              leader_xy: tuple[float, float], link_state: dict[str, str] | None = None) -> None:
        """Ground truth at step ``k``, if due (:meth:`state_due`); logged with the next few frames (at most
        ``viz.frames_per_message`` together, of one link state), or at :meth:`flush` and :meth:`close`."""
        t = float(t_s)
        if not self.state_due(t):
            return
        if self._pending and (t < self._last_frame_t - 1e-9 or link_state != self._pending_link_state):
            self._log_pending()
        self._next_frame_t, self._last_frame_t = t + self.frame_period_s, t
        # copies: a caller's arrays (the plant's own) change at its next step
        self._pending.append((int(k), t, np.array(positions_m, dtype=float), np.array(headings_rad, dtype=float),
                              np.array(leader_xy, dtype=float)))
        self._pending_link_state = link_state
        if len(self._pending) >= self.frames_per_batch:
            self._log_pending()

    def _log_pending(self) -> None:
        if self._pending_links:
            snapshots, steps = zip(*self._pending_links)
            self._pending_links = []
            self.link_snapshots(list(snapshots), list(steps))
        if self._pending:
            ks, ts, xy, psi, leader = zip(*self._pending)
            self._pending = []
            self.states(np.array(ks), np.array(ts), np.stack(xy), np.stack(psi), np.stack(leader),
                        self._pending_link_state)

    def states(self, ks: np.ndarray, ts: np.ndarray, positions_m: np.ndarray, headings_rad: np.ndarray,
               leader_xy: np.ndarray, link_state: dict[str, str] | None = None) -> None:
        """Ground truth at F steps in time order, at once: ``ks``, ``ts`` (F,), ``positions_m`` (F, N, 2),
        ``headings_rad`` (F, N), ``leader_xy`` (F, 2) (throttled by the logger)."""
        err = positions_m - self.offsets[None, :, :] - leader_xy[:, None, :]
        c, s = np.cos(headings_rad), np.sin(headings_rad)
        body = np.stack([c * err[:, :, 0] + s * err[:, :, 1], -s * err[:, :, 0] + c * err[:, :, 1]], axis=2)
        for lg in self.loggers:
            if self.current.active:
                for f in lg.map_due_frames(ts):
                    # uniform in space: the same arrow on a lattice over the map, as long as the drift in
                    # viz.current_arrow_s (the plant's current at this time, as the vessels feel it)
                    vec = self.current_arrow_s * np.asarray(self.current.velocity(float(ts[f])), dtype=float)
                    lg.log_layer(CURRENT_LAYER, float(ts[f]), origins_m=self.current_origins,
                                 vectors_m=np.repeat(vec[None, :], len(self.current_origins), axis=0),
                                 step=int(ks[f]))
            lg.log_states(ts, ks, positions_m, headings_rad, leader_xy, err, body, link_state)

    def trigger(self, t_s: float, vessel_id: int, index_xy: tuple[int, int] | None, step: int | None = None) -> None:
        prev = self.last_trigger.get(vessel_id)
        self.last_trigger[vessel_id] = t_s
        for lg in self.loggers:
            lg.log_trigger(t_s, vessel_id, None if prev is None else t_s - prev, index_xy, step=step)

    def link_stats_due(self, t_s: float) -> bool:
        """Whether a link-counter snapshot is wanted at ``t_s`` (they cost a little to build)."""
        if t_s + 1e-9 >= self.next_link_t:
            self.next_link_t = t_s + self.link_stats_period_s
            return True
        return False

    def link_stats(self, t_s: float, counters: dict[str, Any] | LinkSnapshot, step: int | None = None) -> None:
        """The link emulator's cumulative counters at ``t_s`` (its ``counters()``, or a :class:`LinkSnapshot`,
        which carries its own time)."""
        if not isinstance(counters, LinkSnapshot):  # once for every logger
            counters = LinkSnapshot.from_counters(t_s, counters)
        # logged with the frames kept by state() (a few together, like the fleet's viz process does)
        self._pending_links.append((counters, step))
        if len(self._pending_links) >= self.frames_per_batch:
            self._log_pending()

    def link_snapshots(self, snapshots: list[LinkSnapshot], steps: list[int | None]) -> None:
        """Several snapshots of the link counters at once, oldest first (the fleet's viz process)."""
        for lg in self.loggers:
            lg.log_link_snapshots(snapshots, steps)

    def event(self, t_s: float, text: str, level: str = "INFO", step: int | None = None) -> None:
        for lg in self.loggers:
            lg.log_event(t_s, text, level, step=step)

    def layer(self, name: str, t_s: float, origins_m: np.ndarray, vectors_m: np.ndarray, **style: Any) -> None:
        """Arrows on an extra map layer (see :meth:`viz.logger.FleetLogger.log_layer`)."""
        for lg in self.loggers:
            lg.log_layer(name, t_s, origins_m=origins_m, vectors_m=vectors_m, **style)

    def close(self) -> None:
        """Send what is buffered, close the sinks, and compact the file if it was flushed in pieces.

        A file flushed periodically (the fleet's checkpoints, a live viewer) has
        one chunk per entity per flush; ``rerun rrd optimize`` brings it back
        to about one per entity (a paper fleet run: 2,497 -> 185 chunks in
        about 1 s), so that it loads fast. A failed compaction keeps the file.
        """
        self._log_pending()
        if self.live_log is not None and self.live_rec is not None:
            self.live_log.flush()
            close_recording(self.live_rec)
        self.log.flush()
        close_recording(self.rec)
        path = self.rrd_path
        if path is not None and self.log.stats.flushes > 1 and Path(path).exists():
            optimize_recording(path, timeout_s=float(defaults.get("viz.optimize_timeout_s")))


def current_lattice(bounds: tuple[float, float, float, float], count: int) -> np.ndarray:
    """Tails of the ocean-current arrows: about ``count`` points on a lattice over the map.

    Parameters
    ----------
    bounds : tuple of float
        ``(x_min, x_max, y_min, y_max)`` of the map (m).
    count : int
        About how many arrows (>= 1).

    Returns
    -------
    numpy.ndarray, shape (M, 2)
        Arrow tails (m), inset from the edges, in the lower 45 % of the
        map (the legend and the time label are at the top).
    """
    x0, x1, y0, y1 = bounds
    y1 = y0 + 0.45 * (y1 - y0)
    aspect = (x1 - x0) / max(y1 - y0, 1e-9)
    ny = max(1, round(math.sqrt(max(count, 1) / aspect)))
    nx = max(1, round(max(count, 1) / ny))
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def run_bounds(leader_xy: np.ndarray, offsets_m: np.ndarray, initial_xy_m: np.ndarray,
               margin_frac: float = 0.08, margin_m: float = 4.0) -> tuple[float, float, float, float]:
    """Fixed map bounds for a whole run: the leader path, every slot along it and the start positions.

    Parameters
    ----------
    leader_xy : numpy.ndarray, shape (K, 2)
        Leader path samples over the run (m).
    offsets_m : numpy.ndarray, shape (N, 2)
        Formation offsets (m).
    initial_xy_m : numpy.ndarray, shape (N, 2)
        Initial vessel positions (m).
    margin_frac, margin_m : float
        Margin added on every side: this fraction of the larger extent plus
        this many metres (room for the legend and the labels).

    Returns
    -------
    tuple of float
        ``(x_min, x_max, y_min, y_max)`` in metres.
    """
    pts = [np.asarray(leader_xy, float).reshape(-1, 2), np.asarray(initial_xy_m, float).reshape(-1, 2)]
    off = np.asarray(offsets_m, float).reshape(-1, 2)
    if len(off):
        pts.append((pts[0][:, None, :] + off[None, :, :]).reshape(-1, 2))
    allp = np.concatenate(pts)
    allp = allp[np.isfinite(allp).all(axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    margin = margin_frac * float(max(hi - lo)) + margin_m
    # room at the top for the legend and the time label
    return (float(lo[0] - margin), float(hi[0] + margin), float(lo[1] - margin), float(hi[1] + 3.2 * margin))
