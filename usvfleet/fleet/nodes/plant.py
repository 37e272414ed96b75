"""The plant process: ground truth, the clock and the sensors of the fleet runtime.

``python -m usvfleet.fleet.nodes.plant --run-dir DIR --router EP --run-id ID [--clock lockstep|paced] [--speed X]``

Per step k it publishes one message, ``truth/tick`` (truth and every vessel's
on-board data, for the link emulator, which hands each vessel its own part,
and for the viewer), with the body-frame relative measurements of the vessels
whose commands said they sense at step k for certain; it serves ``sense/<i>``
queries for any other sensing; it applies the commands ``cmd/<i>`` over ``[t_k, t_k + dt)``
and passes the trigger events they carry on to the launcher and the viewer (``stats/triggers``, with
the viewer's frames; the protocol is in :mod:`usvfleet.fleet.wire`).

* lockstep: step k+1 starts only when every vessel's command for step k has
  arrived (deterministic; as fast as the machine allows). The tick of step k+1
  tells the link emulator how many radio transmissions the vessels made at
  step k, so that it delivers step k+1 only once all of them are in (the
  leader, woken by the link emulator at its broadcast steps only, answers it
  directly).
* paced: steps start at ``k dt / speed`` of wall time; a vessel whose command
  for step k has not arrived keeps its previous command and the step counts as late.

During the run it appends the new steps to ``DIR/timeseries.rows`` every
``fleet.checkpoint_s`` of wall time (a kill -9 loses less than a second); at the end (or on SIGTERM)
it writes ``DIR/timeseries.npz`` with every step
done so far and ``DIR/plant.json`` (status, steps, late steps, wall time).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import struct
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from usvfleet.config import defaults as D
from usvfleet.config.builder import build_agent, build_plant, edge_names
from usvfleet.config.faults import FaultSchedule
from usvfleet.config.scenario import n_steps_of
from usvfleet.fleet.node import FleetProcess, add_process_args, peak_rss_mb, run_main
from usvfleet.fleet.transport import LivenessWatcher, pack_f64, wait_matching
from usvfleet.fleet.wire import (CMD, CMD_FLAGS, CMD_SENSE_NEXT, CMD_TRIGGERED, MAX_MESSAGE_BYTES, pack_sensed,
                                 pack_stop_tick, pack_tick, pack_triggers, sender_of, tick_size)
from usvfleet.output.checkpoint import Periodic
from usvfleet.output.record import ROWS_FILE, RunRecorder, write_summary


def participants(n: int) -> set[str]:
    """Names whose liveliness the plant waits for before the first tick."""
    return {"link", "leader"} | {f"vessel-{i}" for i in range(1, n + 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="usvfleet.fleet.nodes.plant")
    add_process_args(ap)
    ap.add_argument("--start-timeout", type=float, default=D.get("fleet.start_timeout_s"))
    ap.add_argument("--also-wait", action="append", default=[], help="extra process to wait for before the clock (e.g. viz)")
    args = ap.parse_args(argv)
    # one subscription (cmd/*), read from the inbox
    fp = FleetProcess("plant", args, subscriptions=1)
    try:
        return PlantProcess(fp, args.start_timeout, set(args.also_wait)).run()
    finally:
        fp.close()


class PlantProcess:
    def __init__(self, fp: FleetProcess, start_timeout_s: float, also_wait: set[str] | None = None) -> None:
        self.fp = fp
        self.wait_names = participants(fp.params.n) | (also_wait or set())
        sc, params = fp.scenario, fp.params
        self.n = params.n
        self.dt = sc.dt_s
        self.n_steps = n_steps_of(sc)
        self.plant = build_plant(sc, params)
        self.rec = RunRecorder(self.n, self.n_steps, np.array([vp.offset_m for vp in params.vessels]), edge_names(params))
        self.lock = threading.Lock()
        self.start_timeout_s = start_timeout_s
        self.late_steps = 0
        self.late_commands = 0
        self.cmd_delay_s: list[float] = []  # paced: arrival of each command after its step's start (s)
        self.tx_prev = 0  # vessels' radio transmissions of the previous step (informational in the tick)
        self.pending: dict[int, dict[int, tuple[float, float, int, int]]] = {}  # early commands by step
        self.latest_step = np.full(self.n, -1, dtype=np.int64)  # paced: step of each vessel's newest command
        # the step at which each vessel senses for certain, as its newest command said (-1: none): its
        # measurement goes out with that step's tick instead of being queried
        self.sense_step = np.full(self.n, -1, dtype=np.int64)
        if D.get("fleet.sense_in_step"):  # step 0 has no command before it: ask a fresh copy of each agent
            # (the vessel builds its own from the same scenario: the same answer)
            for vid in range(1, self.n + 1):
                if build_agent(sc, vid, params).senses_at(0.0):
                    self.sense_step[vid - 1] = 0
        self.status = "running"
        self.faults = FaultSchedule(sc.faults, sc.dt_s)  # vessels that send no command at a step
        self.checkpoint = Periodic()
        keys = fp.keys
        self.pub_tick = fp.publisher(keys.truth("tick"))
        # the viewer's copy of truth, only at the instants its plots sample (viz.scalar_period_s of
        # simulation time): one delivery every few steps instead of one per step. Published even
        # without a local viz process (it may run on another host: --only); that costs one put per
        # few steps
        self.pub_frame = fp.publisher(keys.truth("frame"))
        self.frame_period_s = float(D.get("viz.scalar_period_s"))
        self.next_frame_t = 0.0
        self.frames: list[bytes] = []  # due frames not published yet (viz.frames_per_message per message)
        # at most MAX_MESSAGE_BYTES a message (Zenoh's low-latency transport does not fragment): fewer frames
        # to a message in a large fleet
        self.frames_per_message = max(1, min(int(D.get("viz.frames_per_message")),
                                             MAX_MESSAGE_BYTES // tick_size(fp.params.n)))
        self.frames_held_s = float(D.get("viz.batch_s"))  # longest wait of a frame for its batch (wall)
        self.frames_since = 0.0  # monotonic time of the first frame waiting
        # the trigger events that came with the commands (k, t, vessel, ix, iy), for the launcher and the
        # viewer: passed on just before each frame message (the viewer draws a trigger with its frame)
        self.pub_triggers = fp.publisher(keys.stats("triggers"))
        self.triggers: list[tuple[int, float, int, int, int]] = []
        self.trigger_events = 0
        self.pub_clock_phase = fp.publisher(keys.stats("clock"))
        self.pub_progress = fp.publisher(keys.stats("progress"))
        self._queryables = [
            # answered on Zenoh's network thread (no Python thread per queryable: one wake-up less per query)
            fp.data.declare_queryable(keys.sense(i), zenoh.handlers.Callback(
                lambda q, i=i: self._serve_sense(q, i), indirect=False), complete=True)
            for i in range(1, self.n + 1)
        ]
        # the vessels' commands, read from the inbox (a FIFO channel: the
        # network thread hands each sample over without the GIL; the main thread reads them in a batch)
        fp.subscribe(keys.cmd_all, "cmd")
        # paced (fleet.paced_sense_behind): a vessel behind the clock gets its measurement with its step message
        self.sense_behind = not fp.lockstep and bool(D.get("fleet.paced_sense_behind"))
        if not fp.lockstep:
            self.paced_cmds = np.zeros((self.n, 2))
            self.wall0 = 0.0
            self.poll_s = float(D.get("fleet.paced_poll_s"))

    # ------------------------------------------------------------ sensing
    def _serve_sense(self, query: zenoh.Query, vid: int) -> None:
        with self.lock:
            self.fp.other_deliveries += 1
            raw = self._measurement(vid)
        query.reply(self.fp.keys.sense(vid), raw)

    def _measurement(self, vid: int) -> bytes:
        """Vessel ``vid``'s relative measurement now (the caller holds the lock): neighbour offsets, then the
        leader's, as f64."""
        m = self.plant.sense(vid)
        vals = [c for xy in m.neighbours for c in xy]
        if m.leader is not None:
            vals.extend(m.leader)
        return pack_f64(*vals)

    # ------------------------------------------------------------ publishing
    def _publish_step(self, k: int, t: float, tx_prev: int) -> None:
        p = self.plant
        tick = pack_tick(k, t, tx_prev, p.leader_position(), p.x, p.y, p.psi, p.u, p.v, p.r)
        sensing = np.flatnonzero(self.sense_step == k)
        if self.sense_behind and k > 0:
            # paced: a vessel whose command of step k-1 has not come yet may sense at k without the plant
            # knowing; its measurement goes with the step message all the same. A query would hold its step
            # for several ms (more under load) and make the next step late too: one late command became a
            # run of them (the noise draws' order is no concern in paced mode, which is not reproducible)
            sensing = np.union1d(sensing, np.flatnonzero(self.latest_step < k - 1))
        sensed = {}
        if len(sensing):
            with self.lock:  # the state of step k, which a query during the step would see
                sensed = {int(i) + 1: self._measurement(int(i) + 1) for i in sensing if self.faults.acts(int(i) + 1, k)}
        self.fp.trace.mark("tick", k)
        self.pub_tick.put(tick + pack_sensed(sensed) if sensed else tick)
        # same rule as the logger's own decimation (viz.logger.FleetLogger.state_due), so the
        # recording of a fleet run holds the frames an in-process run would log
        if t >= self.next_frame_t - 1e-9:
            self.next_frame_t = t + self.frame_period_s
            if not self.frames:
                self.frames_since = time.monotonic()
            self.frames.append(tick)
        # a batch is full, or its first frame has waited viz.batch_s of wall time (a paced run slower
        # than real time would otherwise hold a live view back by several frame periods)
        if self.frames and (len(self.frames) >= self.frames_per_message
                            or time.monotonic() - self.frames_since >= self.frames_held_s):
            self._publish_frames()

    def _publish_frames(self) -> None:
        for message in pack_triggers(self.triggers):  # before the frames they are drawn with
            self.pub_triggers.put(message)
        self.trigger_events += len(self.triggers)
        self.triggers = []
        if self.frames:
            self.pub_frame.put(b"".join(self.frames))
            self.frames = []

    def _publish_stop(self) -> None:
        stop = pack_stop_tick(self.plant.t_s, self.tx_prev)
        self.pub_tick.put(stop)
        self._publish_frames()  # the viewer's last frames, then the end
        self.pub_frame.put(stop)

    # ------------------------------------------------------------ run
    def run(self) -> int:
        fp = self.fp
        deadline = time.monotonic() + self.start_timeout_s
        watcher = LivenessWatcher(fp.session, fp.keys.alive_prefix)
        try:
            return self._run(watcher, deadline)
        finally:
            watcher.close()

    def _run(self, watcher: LivenessWatcher, deadline: float) -> int:
        fp = self.fp
        fp.announce()
        missing = self.wait_names
        while missing and not fp.stop.is_set() and time.monotonic() < deadline:
            missing = watcher.wait_for(self.wait_names, 0.1)
        # the link emulator's subscription to the tick may come on its own connection (the direct data
        # path), not behind its liveliness token: the first tick must not go out before it is in
        if not missing and not wait_matching([self.pub_tick], max(deadline - time.monotonic(), 0.0), fp.stop):
            missing = {"link"}
        if missing:
            why = "stopped" if fp.stop.is_set() else f"not alive after {self.start_timeout_s:g} s"
            print(f"plant: participants {why}: {sorted(missing)}", flush=True)
            self.status = "stopped" if fp.stop.is_set() else "start-timeout"
            self._finish(0.0)
            return 1
        print(f"plant: all {len(self.wait_names)} participants alive; clock started ({'lockstep' if fp.lockstep else 'paced'})",
              flush=True)
        wall0 = time.perf_counter()
        self.pub_clock_phase.put(json.dumps({"phase": "start"}).encode())
        fp.mark_clock("start")
        try:
            completed = self._run_clock(wall0)
            self.status = "completed" if completed else "stopped"
        finally:
            wall = time.perf_counter() - wall0
            fp.mark_clock("stop")
            self._publish_stop()
            self.pub_clock_phase.put(json.dumps({"phase": "stop", "steps": max(self.rec.rows - 1, 0)}).encode())
            self._finish(wall)
            # keep serving sensing queries until the vessels are gone: one in the middle of its last
            # step (paced mode) must get its answer (an event, not a fixed sleep; bounded)
            if not fp.stop.is_set():
                watcher.wait_gone({n for n in self.wait_names if n.startswith("vessel-")}, D.get("fleet.grace_s") / 2)
        return 0 if self.status == "completed" else 1

    def _progress(self, k: int, t: float, wall0: float, last: list[float]) -> None:
        now = time.perf_counter()
        if now - last[0] >= 0.25:
            last[0] = now
            self.pub_progress.put(json.dumps({"k": k, "t_s": t, "wall_s": now - wall0, "late_steps": self.late_steps}).encode())

    def _run_clock(self, wall0: float) -> bool:
        """Advance the plant step by step; False if stopped before the end."""
        cmds = np.zeros((self.n, 2))
        collect = self._collect_lockstep if self.fp.lockstep else self._collect_paced
        last = [0.0]
        for k in range(self.n_steps + 1):
            t = k * self.dt
            with self.lock:
                truth = self.plant.positions()
                lead = self.plant.leader_position()
            if k == self.n_steps:  # final state only
                self.rec.record(k, t, truth, self.plant.psi, lead, cmds)
                return True
            self._publish_step(k, t, self.tx_prev)
            # the rows since the last checkpoint appended to timeseries.rows (a kill -9 loses < 1 s), while
            # the vessels compute step k; a cost in proportion to the new rows only
            if self.checkpoint.due():
                self.rec.append_rows(self.fp.run_dir)
            if not collect(k, cmds, wall0):
                return False
            self.rec.record(k, t, truth, self.plant.psi, lead, cmds)
            with self.lock:
                self.plant.advance(cmds[:, 0], cmds[:, 1], self.dt)
            self._progress(k, t, wall0, last)
        return True

    def _next_cmd(self) -> tuple[int, int, float, float, int, int, int, int] | None:
        """Lockstep: the next command from the inbox (k, sender, u_r, r_r, tx count, flags, ix, iy), or None
        on noise.

        Waits until a sample or a signal arrives.
        """
        kind, key, payload, _ = self.fp.inbox.get()
        if kind != "cmd":
            return None
        return self._parse_cmd(key, payload)

    def _parse_cmd(self, key: str, payload: bytes) -> tuple[int, int, float, float, int, int, int, int] | None:
        """(k, sender, u_r, r_r, tx count, flags, index x, index y) of a command; None (counted as malformed)
        if it cannot be applied."""
        try:
            k, u, r, ntx, flags, ix, iy = CMD.unpack(payload)
        except struct.error:
            self.fp.counters.malformed += 1
            return None
        vid = sender_of(key)
        # a command the plant cannot apply (non-finite values; more radio transmissions in a step than a
        # vessel can make -- its index and one request per other vessel -- which the link emulator would
        # wait for in vain) is counted and dropped like garbage
        if (vid is None or not 1 <= vid <= self.n or not (math.isfinite(u) and math.isfinite(r)) or ntx > self.n
                or flags & ~CMD_FLAGS):
            self.fp.counters.malformed += 1
            return None
        return k, vid, u, r, ntx, flags, ix, iy

    def _collect_lockstep(self, k: int, cmds: np.ndarray, wall0: float) -> bool:
        """Wait until the command of step ``k`` of every vessel that acts at it has arrived.

        The wait blocks on the inbox (a signal ends it); a run whose clock
        stops is failed by the launcher's stall watch (``fleet.stall_s``).
        """
        got = self.pending.pop(k, {})
        expected = set(self._acting(k))
        while not expected <= set(got):
            if self.fp.stop.is_set():
                return False
            c = self._next_cmd()
            if c is None:
                continue
            ks, vid, u, r, ntx, flags, ix, iy = c
            self.fp.trace.mark("cmd", ks)
            (got if ks == k else self.pending.setdefault(ks, {}))[vid] = (u, r, ntx, flags, ix, iy)
        self.tx_prev = 0
        self.sense_step[:] = -1
        for vid, (u, r, ntx, flags, ix, iy) in sorted(got.items()):  # vessel order: a reproducible event order
            cmds[vid - 1, 0], cmds[vid - 1, 1] = u, r
            self.tx_prev += ntx
            if flags & CMD_SENSE_NEXT:
                self.sense_step[vid - 1] = k + 1
            if flags & CMD_TRIGGERED:
                self.triggers.append((k, k * self.dt, vid, ix, iy))
        self._apply_losses(k, cmds)
        return True

    def _acting(self, k: int) -> list[int]:
        """Ids of the vessels that act at step ``k`` ([faults]: not killed, not frozen): their commands are due."""
        return [i for i in range(1, self.n + 1) if self.faults.acts(i, k)]

    def _apply_losses(self, k: int, cmds: np.ndarray) -> None:
        """A killed vessel is stopped (thrusters off); a frozen one keeps its last command."""
        for vid in self.faults.kill_step:
            if self.faults.killed(vid, k):
                cmds[vid - 1] = 0.0

    def _take_paced_cmd(self, key: str, payload: bytes, now: float) -> None:
        """Paced mode: keep a vessel's newest command, and how long after its step's start it was taken."""
        c = self._parse_cmd(key, payload)
        if c is None:  # garbage
            return
        ks, vid, u, r, _, flags, ix, iy = c
        self.fp.trace.mark("cmd", ks)
        if flags & CMD_TRIGGERED:  # a late command's event too: it happened on board
            self.triggers.append((ks, ks * self.dt, vid, ix, iy))
        # the paced deadline of step ks is dt / speed of wall time after its start
        self.cmd_delay_s.append(now - (self.wall0 + ks * self.dt / self.fp.speed))
        if ks >= self.latest_step[vid - 1]:
            self.latest_step[vid - 1] = ks
            self.paced_cmds[vid - 1] = u, r
            self.sense_step[vid - 1] = ks + 1 if flags & CMD_SENSE_NEXT else -1

    def _drain_paced(self) -> None:
        """Take every command in the inbox now (a signal sets the stop flag and is skipped)."""
        inbox, now = self.fp.inbox, time.perf_counter()
        while True:
            try:
                kind, key, payload, _ = inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "cmd":
                self._take_paced_cmd(key, payload, now)

    def _collect_paced(self, k: int, cmds: np.ndarray, wall0: float) -> bool:
        """Wait until step ``k``'s wall-clock end, then take every vessel's newest command; one without a
        command for ``k`` is late (it keeps its previous one).

        Until every command of step ``k`` is in, the main thread looks into the inbox every
        ``fleet.paced_poll_s`` (a command's delay is measured to that resolution); then it sleeps
        to the step's end. One look costs a few microseconds; a callback per command on Zenoh's
        network thread cost tens (it contends for the GIL).
        """
        self.wall0 = wall0
        tick_end = wall0 + (k + 1) * self.dt / self.fp.speed
        acting = np.array(self._acting(k), dtype=np.intp) - 1  # rows of latest_step
        while True:
            self._drain_paced()
            remaining = tick_end - time.perf_counter()
            if remaining <= 0 or self.fp.stop.is_set():
                break
            if np.all(self.latest_step[acting] >= k):  # all in: sleep to the step's end
                if self.fp.stop.wait(remaining):
                    return False
                break
            if self.fp.stop.wait(min(self.poll_s, remaining)):
                return False
        if self.fp.stop.is_set():
            return False
        cmds[:] = self.paced_cmds
        late = int(np.count_nonzero(self.latest_step[acting] != k))
        self._apply_losses(k, cmds)
        if late:
            self.late_steps += 1
            self.late_commands += late
        return True

    def _finish(self, wall_s: float) -> None:
        run_dir: Path = self.fp.run_dir
        self.rec.save_timeseries(run_dir)
        (run_dir / ROWS_FILE).unlink(missing_ok=True)  # the checkpoint, now in timeseries.npz
        steps = max(self.rec.rows - 1, 0)
        write_summary(run_dir / "plant.json", {
            "status": self.status, "steps": steps, "n_steps": self.n_steps, "wall_s": wall_s,
            "clock": "lockstep" if self.fp.lockstep else "paced", "speed": self.fp.speed,
            "realtime_factor": steps * self.dt / wall_s if wall_s > 0 else None,
            "late_steps": self.late_steps, "late_commands": self.late_commands,
            "command_delay_ms": _percentiles_ms(self.cmd_delay_s),
            "malformed_rx": self.fp.counters.malformed, "trigger_events": self.trigger_events,
            **self.fp.clock_figures(), "max_rss_mb": peak_rss_mb(),
        })


def _percentiles_ms(delays_s: list[float]) -> dict[str, float] | None:
    """Median, 99th percentile and maximum of paced command delays, in ms (None in lockstep)."""
    if not delays_s:
        return None
    p50, p99, top = np.percentile(np.asarray(delays_s) * 1e3, [50, 99, 100])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3), "max": round(float(top), 3)}


if __name__ == "__main__":
    run_main(main)
