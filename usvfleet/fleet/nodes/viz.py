"""The viz process of the fleet runtime: Rerun logging that never slows the plant.

``python -m usvfleet.fleet.nodes.viz --run-dir DIR --router EP --run-id ID [viewer flags]``

It subscribes to the plant's decimated copy of ground truth (``truth/frame``:
ticks at ``viz.scalar_period_s`` of simulation time, ``viz.frames_per_message``
per message), trigger events
(``stats/trigger/*``), link statistics (``stats/link``) and run events
(``events``). The plant waits for its liveliness before the clock starts (it
announces itself once its recording is open, so that the recording begins at
t = 0) but never for its work: Zenoh's network thread only queues samples. The
main loop logs every frame and every trigger and event, in order, a batch per
wake-up (at least ``viz.batch_s`` of wall time between two); a backlog is
caught up after the run ends (the launcher waits for it). Of the frames, only
those the logger wants are decoded (``viz.map_period_s``: 5 Hz map,
``viz.scalar_period_s``: 20 Hz plots, in simulation time); rows go to Rerun in
columns (:mod:`usvfleet.viz.columns`).
The process runs at a lower CPU priority (``viz.nice``) so that it never takes
a core from the clock.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import struct
from pathlib import Path

from usvfleet.config import defaults
from usvfleet.fleet.node import FleetProcess, add_process_args, run_main
from usvfleet.fleet.wire import (STOP_STEP, TICK_HEAD, TRIGGER, WireError, sender_of, split_frames,
                                 unpack_link_stats, unpack_tick)
from usvfleet.output.checkpoint import Periodic
from usvfleet.viz.cli import ViewerOptions, add_viewer_args


def viz_argv(viewer_args: argparse.Namespace | None, out: Path) -> list[str] | None:
    """Flags for the viz process from the launcher's viewer flags, or None if nothing is wanted."""
    options = ViewerOptions.from_args(viewer_args or argparse.Namespace(), default_rrd=Path(out) / "recording.rrd")
    return options.to_argv() if options.enabled else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="usvfleet.fleet.nodes.viz")
    add_process_args(ap)
    add_viewer_args(ap)
    args = ap.parse_args(argv)
    try:  # lower priority first: everything after this competes with the clock's processes
        os.nice(int(defaults.get("viz.nice")))
    except OSError:
        pass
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
        fp.subscribe(fp.keys.stats("trigger/*"), "trigger", polled=True)
        fp.subscribe(fp.keys.stats("link"), "link", polled=True)
        fp.subscribe(fp.keys.events, "event", polled=True)
        fp.announce()
        done = False
        link_state: dict[str, str] | None = None
        # the recording reaches the file at least every viz.checkpoint_s. Every flush is one chunk per
        # entity (about 0.1 ms each, most of it in Rerun's native call): with a live viewer, whose stream
        # costs its own share, the file is flushed no more often than the live period (viz.live_flush_s).
        # When the viewer shares the file's stream (viz.live_stream = "full") this also spaces the
        # messages it gets.
        live = viz.live_log is not None or bool(getattr(viz.rec, "live", False))
        batch_s = float(defaults.get("viz.batch_s"))
        checkpoint = Periodic(max(float(defaults.get("viz.checkpoint_s")),
                                  float(defaults.get("viz.live_flush_s")) if live else 0.0))
        while not done and not fp.stop.is_set():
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
            for item in fp.inbox.poll() + frames:
                link_state, done = _take(viz, fp, item, link_state, done)
        for item in fp.inbox.poll():  # triggers, statistics and events that came with the last frame
            link_state, done = _take(viz, fp, item, link_state, done)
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


def _take(viz, fp: FleetProcess, item, link_state: dict[str, str] | None,
          done: bool) -> tuple[dict[str, str] | None, bool]:
    """Log one sample; returns the link states to draw on the next map frame and whether the run is over."""
    kind, key, payload, _ = item
    try:
        if kind == "trigger":
            k, t, ix, iy = TRIGGER.unpack(payload)
            if not math.isfinite(t):
                raise ValueError(f"trigger at t = {t}")
            vid = sender_of(key)
            if vid is not None:
                viz.trigger(t, vid, (ix, iy), step=k)
        elif kind == "link":
            t_s, counters, link_state = unpack_link_stats(payload)
            viz.link_stats(t_s, counters)
        elif kind == "event":
            d = json.loads(payload)
            t_s = float(d["t_s"])
            if not math.isfinite(t_s):
                raise ValueError(f"event at t = {t_s}")
            viz.event(t_s, str(d["text"]), str(d.get("level", "INFO")))
        elif kind == "tick" and not done:  # every frame: the plant already sends only the due ones
            for frame in split_frames(payload, fp.params.n):  # several per message (viz.frames_per_message)
                k, t, _tx = TICK_HEAD.unpack_from(frame)
                if k == STOP_STEP:
                    return link_state, True
                if not math.isfinite(t):
                    raise ValueError(f"frame at t = {t}")
                if viz.state_due(float(t)):  # decimated: otherwise not decoded at all
                    tick = unpack_tick(frame, fp.params.n)
                    viz.state(int(k), float(t), tick.xy.copy(), tick.psi.copy(), tick.leader_xy, link_state)
    except (struct.error, ValueError, KeyError, TypeError, RecursionError, WireError) as err:
        fp.counters.malformed += 1
        if fp.counters.malformed <= 3:
            print(f"viz: dropped a malformed {kind} sample: {err!r}", flush=True)
    return link_state, done


if __name__ == "__main__":
    run_main(main)
