"""The viz process of the fleet runtime: Rerun logging that never slows the plant.

``python -m usvfleet.fleet.nodes.viz --run-dir DIR --router EP --run-id ID [viewer flags]``

It subscribes to the plant's decimated copy of ground truth (``truth/frame``:
ticks at ``viz.scalar_period_s`` of simulation time, ``viz.frames_per_message``
per message), trigger events
(``stats/triggers``, from the plant), link statistics (``stats/link``) and run events
(``events``). The plant waits for its liveliness before the clock starts (it
announces itself once its recording is open, so that the recording begins at
t = 0) but never for its work: Zenoh's network thread only queues samples. The
main loop logs every frame and every trigger and event, in order, a batch per
wake-up (at least ``viz.batch_s`` of wall time between two); a backlog is
caught up after the run ends (the launcher waits for it). The frames of a
message are decoded and logged together, the plots of all of them in a few
array operations (the logger decimates: ``viz.map_period_s``: 5 Hz map,
``viz.scalar_period_s``: 20 Hz plots, in simulation time); link statistics
come in binary (:func:`usvfleet.fleet.wire.unpack_link_stats`); rows go to
Rerun in columns (:mod:`usvfleet.viz.columns`).
The process runs at a lower CPU priority (``viz.nice``) so that it never takes
a core from the clock.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import struct
from pathlib import Path

import numpy as np

from usvfleet.config import defaults
from usvfleet.fleet.node import FleetProcess, add_process_args, lower_cpu_priority, run_main
from usvfleet.fleet.wire import Frames, WireError, unpack_frames, unpack_link_stats, unpack_triggers
from usvfleet.output.checkpoint import Periodic
from usvfleet.viz.cli import ViewerOptions, add_viewer_args
from usvfleet.viz.linkstats import LinkSnapshot


def viz_argv(viewer_args: argparse.Namespace | None, out: Path) -> list[str] | None:
    """Flags for the viz process from the launcher's viewer flags, or None if nothing is wanted."""
    options = ViewerOptions.from_args(viewer_args or argparse.Namespace(), default_rrd=Path(out) / "recording.rrd")
    return options.to_argv() if options.enabled else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="usvfleet.fleet.nodes.viz")
    add_process_args(ap)
    add_viewer_args(ap)
    args = ap.parse_args(argv)
    # lower priority first: everything after this competes with the clock's processes
    lower_cpu_priority(int(defaults.get("viz.nice")))
    # truth frames are the inbox's one subscription (a FIFO channel it waits on); triggers, link statistics
    # and events are polled each time it wakes: no Python on Zenoh's network thread, no GIL contention
    fp = FleetProcess("viz", args, subscriptions=1)
    viz = None
    try:
        options = ViewerOptions.from_args(args, default_rrd=fp.run_dir / "recording.rrd")
        from usvfleet.output.runviz import RunViz

        # the recording (file, served port) is open before the clock starts: a viz process killed
        # mid-run leaves what it had, and a viewer can join from the first step
        viz = RunViz(fp.scenario, options, run_name=fp.run_dir.name, fp=fp.params)
        fp.subscribe(fp.keys.truth("frame"), "tick")
        fp.subscribe(fp.keys.stats("triggers"), "trigger", polled=True)
        fp.subscribe(fp.keys.stats("link"), "link", polled=True)
        fp.subscribe(fp.keys.events, "event", polled=True)
        fp.announce()
        intake = _Intake(viz, fp)
        # the recording reaches the file at least every viz.checkpoint_s. Every flush is one chunk per
        # entity (about 0.1 ms each, most of it in Rerun's native call): with a live viewer, whose stream
        # costs its own share, the file is flushed no more often than the live period (viz.live_flush_s).
        # When the viewer shares the file's stream (viz.live_stream = "full") this also spaces the
        # messages it gets.
        live = viz.live_log is not None or bool(getattr(viz.rec, "live", False))
        batch_s = float(defaults.get("viz.batch_s"))
        checkpoint = Periodic(max(float(defaults.get("viz.checkpoint_s")),
                                  float(defaults.get("viz.live_flush_s")) if live else 0.0))
        while not intake.done and not fp.stop.is_set():
            if checkpoint.due():
                viz.flush()
            frames = [fp.inbox.get()]
            fp.mark_clock("start")  # first sample: the clock runs (only the first call counts)
            if batch_s > 0:  # let the batch gather (see viz.batch_s); a stop cuts the wait short
                fp.stop.wait(batch_s)
            while True:  # drain what is queued
                try:
                    frames.append(fp.inbox.get_nowait())
                except queue.Empty:
                    break
            # what came on the other subscriptions since the last wake-up, then the frames
            intake.take(fp.inbox.poll() + frames)
        intake.take(fp.inbox.poll())  # triggers, statistics and events that came with the last frame
        fp.mark_clock("stop")
        st = viz.log.stats
        print(f"viz: {st.states_in} truth frames in, {st.map_frames} map and {st.scalar_frames} scalar frames logged, "
              f"{st.triggers} triggers", flush=True)
        if viz.live_log is not None:
            lv = viz.live_log.stats
            print(f"viz: live stream {lv.map_frames} map and {lv.scalar_frames} scalar frames, {lv.triggers} triggers, "
                  f"{lv.chunks} chunks in {lv.flushes} flushes", flush=True)
        fp.publish_final({"name": "viz", "malformed": fp.counters.malformed,
                          "rrd": str(viz.rrd_path) if viz.rrd_path else None, "declared_keys": fp.declared_keys})
        return 0
    finally:
        if viz is not None:
            viz.close()
        fp.close()


class _Intake:
    """What the viz process makes of its samples: it logs each, and gives every map frame the link states of
    its own time.

    Triggers, link statistics and events come as they happen, the frames in batches
    (``viz.frames_per_message``) and so behind them: a frame takes the latest link-state snapshot not later
    than itself, not simply the latest one received.
    """

    def __init__(self, viz, fp: FleetProcess) -> None:
        self.viz, self.fp = viz, fp
        self.done = False  # the plant's end of the run came
        self.link_states: list[tuple[float, dict[str, str] | None]] = []  # (t_s, states) still to be drawn, in order

    def take(self, items: list) -> None:
        """Log one wake-up's samples: triggers and events in order, then the link statistics together, then
        every frame together (the logger draws what happened by the time of each frame)."""
        frames: list[Frames] = []
        snapshots: list[tuple[int, LinkSnapshot]] = []
        for kind, key, payload, _ in items:
            try:
                if kind == "tick":
                    if not self.done:
                        batch = unpack_frames(payload, self.fp.params.n)  # several per message
                        self.done = batch is None
                        if batch is not None:
                            frames.append(batch)
                elif kind == "link":
                    k, snapshot = unpack_link_stats(payload, self.fp.params.n)
                    last_t = snapshots[-1][1].t_s if snapshots else self.link_states[-1][0] if self.link_states else None
                    if last_t is not None and snapshot.t_s < last_t:
                        raise ValueError(f"link statistics of t = {snapshot.t_s} s after those of {last_t} s")
                    snapshots.append((k, snapshot))
                else:
                    self._take(kind, key, payload)
            except (struct.error, ValueError, KeyError, TypeError, RecursionError, WireError) as err:
                self._malformed(kind, err)
        if snapshots:
            self.link_states.extend((snap.t_s, snap.link_state) for _, snap in snapshots)
            self.viz.link_snapshots([snap for _, snap in snapshots], [k for k, _ in snapshots])
        if frames:
            try:
                self._log_frames(frames)
            except (ValueError, WireError) as err:
                self._malformed("tick", err)

    def _take(self, kind: str, key: str, payload: bytes) -> None:
        viz = self.viz
        if kind == "trigger":  # the plant's batch of the events its commands carried, refused whole if malformed
            for k, t, vid, ix, iy in unpack_triggers(payload, self.fp.params.n):
                viz.trigger(t, vid, (ix, iy), step=k)
        elif kind == "event":
            d = json.loads(payload)
            t_s = float(d["t_s"])
            if not math.isfinite(t_s):
                raise ValueError(f"event at t = {t_s}")
            viz.event(t_s, str(d["text"]), str(d.get("level", "INFO")))

    def _log_frames(self, batches: list[Frames]) -> None:
        k = np.concatenate([b.k for b in batches])
        t = np.concatenate([b.t_s for b in batches])
        xy = np.concatenate([b.xy for b in batches])
        psi = np.concatenate([b.psi for b in batches])
        leader = np.concatenate([b.leader_xy for b in batches])
        # the snapshot of each frame (-1: before the first); frames of one snapshot are logged together
        which = np.searchsorted([ts for ts, _ in self.link_states], t + 1e-9, side="right") - 1
        starts = np.flatnonzero(np.r_[True, which[1:] != which[:-1]]).tolist() + [len(t)]
        for a, b in zip(starts[:-1], starts[1:]):
            states = self.link_states[which[a]][1] if which[a] >= 0 else None
            self.viz.states(k[a:b], t[a:b], xy[a:b], psi[a:b], leader[a:b], states)
        if which[-1] > 0:
            del self.link_states[:which[-1]]  # the frames to come are not earlier than these

    def _malformed(self, kind: str, err: Exception) -> None:
        self.fp.counters.malformed += 1
        if self.fp.counters.malformed <= 3:
            print(f"viz: dropped a malformed {kind} sample: {err!r}", flush=True)


if __name__ == "__main__":
    run_main(main)
