"""The link-emulator process: every inter-vessel message of the fleet runtime passes here.

``python -m usvfleet.fleet.nodes.link --run-dir DIR --router EP --run-id ID [--clock lockstep|paced]``

It subscribes to ``radio/tx/*`` (what vessels and the leader transmit) and
``truth/tick`` (the plant's step message: ground truth for position-coupled
links, every vessel's on-board data, and how many transmissions the previous
step made). For step k it

1. hands the transmissions of step k-1 to the link model (sorted by sender, so
   that the fate of every message is the same as in the in-process runtime),
   with the true positions of step k-1 (the send time);
2. applies the schedule and publishes to every vessel i one message
   ``step/<i>``: its own on-board data of step k and, if the plant took one
   for it, its relative measurement of step k (both relayed unchanged, never a
   position) and every radio message the model delivers to it at step k
   (payload unchanged or corrupted by the model); and, at the leader's
   broadcast steps only, ``step/0`` (the clock) to the leader, whose answer
   names its next broadcast step.

In lockstep it serves step k once the tick of step k is in and exactly the
announced number of transmissions of step k-1 have arrived (carried by
reliable Zenoh with BLOCK congestion control, published by each sender before
its command): no message can be lost or late below the emulator.
Transport-level anomalies are counted apart (``transport`` in the final
statistics). In paced mode it serves each tick as it comes, with the
transmissions that have arrived by then; a later one goes to the model at its
own send time and out with the next step.

At the end it writes ``DIR/radio.csv`` (the per-message fate log) and publishes
its counters on ``stats/final/link``; during the run it publishes them on
``stats/link`` every ``viz.link_stats_period_s`` of simulation time while a
viewer is in the run (the in-process runtime's rate, so the viewer's drop marks
and network plots are as timely in both runtimes; it watches the viewer's
liveliness token), and their totals on ``stats/link/total`` every 0.5 s of wall
time (the launcher's progress line).
"""

from __future__ import annotations

import argparse
import json
import threading
import time

from usvfleet.agents.quantizer import CodecError
from usvfleet.config import defaults
from usvfleet.config.builder import build_agent, build_link_model, radio_links
from usvfleet.fleet.node import FleetProcess, add_process_args, run_main
from usvfleet.fleet.transport import wait_matching
from usvfleet.fleet.wire import (
    LEADER_STEP,
    LEADER_TX,
    STEP,
    STOP_STEP,
    TICK_HEAD,
    WireError,
    pack_link_stats,
    pack_step,
    sender_of,
    tick_step,
    unpack_tick,
)
from usvfleet.output.checkpoint import Periodic
from usvfleet.output.fatelog import FateLogWriter

#: Longest wait (s) at the first tick for every participant's step subscription (direct data path).
_FIRST_STEP_WAIT_S = 2.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="usvfleet.fleet.nodes.link")
    add_process_args(ap)
    args = ap.parse_args(argv)
    # the tick is the inbox's one subscription (a FIFO channel the main thread waits on); the
    # transmissions are polled each time it wakes
    fp = FleetProcess("link", args, subscriptions=1)
    try:
        return LinkProcess(fp).run()
    finally:
        fp.close()


class LinkProcess:
    def __init__(self, fp: FleetProcess) -> None:
        self.fp = fp
        sc, params = fp.scenario, fp.params
        self.n = params.n
        self.dt = sc.dt_s
        self.links = radio_links(params)
        self.dsts: dict[int, list[int]] = {}
        for s, d in self.links:
            self.dsts.setdefault(s, []).append(d)
        receiver = build_agent(sc, 1, params)  # every vessel has the same codec and request rules
        self.codec = receiver.codec
        self.model = build_link_model(sc, self.links, validate=receiver.accepts)
        self.pub_step = [fp.publisher(fp.keys.step(i)) for i in range(self.n + 1)]  # 0: the leader
        self.pub_stats = fp.publisher(fp.keys.stats("link"))
        self.pub_total = fp.publisher(fp.keys.stats("link/total"))
        self.transport = {"tx_malformed": 0, "tx_unknown_sender": 0, "tx_late": 0, "tx_received": 0,
                          "rx_published": 0, "tx_unframed": 0}
        self.events: list[dict] = []
        self.fate_log = FateLogWriter(fp.run_dir / "radio.csv")  # appended as fates are decided
        self.checkpoint = Periodic()
        self.controls: list[dict] = []  # run-time control requests, applied at the next step
        fp.subscribe(fp.keys.radio_tx_all, "tx", polled=True)
        fp.subscribe(fp.keys.truth("tick"), "tick")
        self._queryable = fp.session.declare_queryable(fp.keys.control_net, self._on_control, complete=True)
        # the statistics at the viewer's rate (viz.link_stats_period_s of simulation time) while a viewer is
        # in the run (the counters its plots take, in binary: see wire.pack_link_stats); only the totals
        # every 0.5 s of wall time, for the launcher's progress line
        self.viewer = threading.Event()
        fp.watch("viz", lambda alive: self.viewer.set() if alive else self.viewer.clear())

    def run(self) -> int:
        fp = self.fp
        self.pending: dict[int, list[tuple[int, bytes]]] = {}  # send step -> [(src, payload)]
        self.positions: dict[int, dict[int, tuple[float, float]]] = {}  # step -> true positions
        self.ticks: dict[int, object] = {}  # lockstep: ticks waiting for their previous step's transmissions
        self.next_k = 0  # next step to serve
        self.last_stats = 0.0
        self.stats_period_s = float(defaults.get("viz.link_stats_period_s"))
        self.next_stats_t = 0.0
        self.stop_tick: tuple[int, float, int] | None = None  # the plant's stop tick, once it came
        # the leader is woken (step/0) only at its broadcast steps: the next one (None while its answer to a
        # wake-up is awaited), and (lockstep) the step of the wake-up whose answer the next step waits for
        self.leader_due: int | None = 0
        self.leader_woken: int | None = None
        poll_s = float(defaults.get("fleet.fifo_poll_s"))
        fp.announce()
        status = "stopped"
        while not fp.stop.is_set():
            if self._waiting_for_transmissions():
                # lockstep: the step (or the end) waits for transmissions still on their way (they travel on
                # their own connections, the tick on the plant's): look again shortly
                fp.stop.wait(poll_s)
                item = None
            else:
                item = fp.inbox.get()  # the next tick (or a signal)
            for _kind, key, payload, att in fp.inbox.poll():  # every transmission that came before it
                self._take_transmission(key, payload, att)
            if item is not None and item[0] == "tick":
                self._take_tick(item[2])
            if self.stop_tick is not None:
                if self._stop_ready(self.stop_tick):
                    status = "completed"
                    break
                continue
            self._serve_ready()
        fp.mark_clock("stop")
        counters = self.model.counters()
        self.fate_log.append(self.model.fate_rows())
        self.fate_log.close()
        fp.publish_final({"name": "link", "status": status, "steps": self.next_k, "network": counters,
                          "transport": {**self.transport, "malformed": fp.counters.malformed},
                          "events": self.events, "declared_keys": fp.declared_keys})
        return 0

    def _take_transmission(self, key: str, payload: bytes, att: bytes | None) -> None:
        src = sender_of(key)
        if src == 0:  # the leader: the step of sending and its next broadcast step
            if att is None or len(att) != LEADER_TX.size:
                self.transport["tx_malformed"] += 1
                return
            k, self.leader_due = LEADER_TX.unpack(att)
            if self.leader_woken == k:
                self.leader_woken = None
            if not payload or src not in self.dsts:  # woken with nothing to send (paced, late), or nobody hears it
                return
        elif src is None or src not in self.dsts:
            self.transport["tx_unknown_sender"] += 1
            return
        else:
            k = None if att is None or len(att) != STEP.size else STEP.unpack(att)[0]
            if k is None:
                self.transport["tx_malformed"] += 1
                return
        self.transport["tx_received"] += 1
        if k < self.next_k - 1:
            # paced mode: its step was already served; to the model at its own send time now
            self.transport["tx_late"] += 1
            self._send_to_model(k, [(src, payload)])
            return
        self.pending.setdefault(k, []).append((src, payload))

    def _take_tick(self, payload: bytes) -> None:
        fp = self.fp
        try:
            if tick_step(payload) == STOP_STEP:
                # the last step's transmissions still go to the model (counted as sent, as in-process)
                self.stop_tick = TICK_HEAD.unpack_from(payload)
                return
            tick = unpack_tick(payload, self.n)
        except WireError:
            fp.counters.malformed += 1
            return
        if self.stop_tick is not None:
            return
        if not self.positions:
            fp.mark_clock("start")
            # direct data path: a vessel announces itself once it reaches this process, but its
            # subscription to its step message may still be in flight on its own connection (a
            # step message sent before it is in would be lost): wait for it, briefly
            if fp.direct and not wait_matching(self.pub_step, _FIRST_STEP_WAIT_S, fp.stop):
                print("link: a participant's step subscription had not arrived at the first tick", flush=True)
        pos = {0: tick.leader_xy}
        for i in range(self.n):
            pos[i + 1] = (float(tick.xy[i, 0]), float(tick.xy[i, 1]))
        self.positions[tick.k] = pos
        self.ticks[tick.k] = tick
        fp.trace.mark("rx", tick.k)

    def _waiting_for_transmissions(self) -> bool:
        """Lockstep: whether the next step (or the end) is held up by transmissions not in yet."""
        if not self.fp.lockstep:
            return False
        if self.stop_tick is not None:
            return not self._step_complete(self.next_k - 1, self.stop_tick[2])
        tick = self.ticks.get(self.next_k)
        return tick is not None and tick.k > 0 and not self._step_complete(tick.k - 1, tick.tx_prev)

    def _step_complete(self, k: int, vessel_tx: int) -> bool:
        """Lockstep: whether step ``k``'s transmissions are all in (the vessels' ``vessel_tx``, announced by
        the plant, and the leader's answer if it was woken)."""
        if self.leader_woken is not None:
            return False
        return sum(1 for src, _ in self.pending.get(k, ()) if src) >= vessel_tx

    def _on_control(self, query) -> None:
        """Run-time control (``usvfleet net ...``): validate now, apply at the next step."""
        from usvfleet.netem.config import ScheduleEvent

        try:
            raw = json.loads(query.payload.to_bytes() if query.payload is not None else b"{}")
            ScheduleEvent.model_validate({"at_s": 0.0, **raw})
        except Exception as err:  # noqa: BLE001 - any invalid request is answered, never raised
            from pydantic import ValidationError

            from usvfleet.config.scenario import format_validation_error

            text = format_validation_error(err) if isinstance(err, ValidationError) else str(err)  # one line each
            query.reply(self.fp.keys.control_net, json.dumps({"ok": False, "error": text}).encode())
            return
        self.controls.append(raw)  # applied by the main thread at the next step (list.append is atomic)
        query.reply(self.fp.keys.control_net, json.dumps({"ok": True, "effective_step": self.next_k}).encode())

    def _apply_controls(self, t: float) -> None:
        while self.controls:
            raw = self.controls.pop(0)
            try:
                text = self.model.apply_event(raw)
                level = "WARN"
            except (ValueError, KeyError) as err:
                text, level = f"control request {raw} rejected: {err}", "ERROR"
            self.events.append({"t_s": t, "text": f"control: {text}"})
            self.fp.session.put(self.fp.keys.events, json.dumps({"t_s": t, "text": f"control: {text}", "level": level}).encode())

    def _serve_ready(self) -> None:
        """Serve every step whose tick is in (lockstep: and whose previous step's transmissions too)."""
        while self.ticks:
            if self.fp.lockstep:
                tick = self.ticks.get(self.next_k)
                if tick is None:
                    return
                if tick.k > 0 and not self._step_complete(tick.k - 1, tick.tx_prev):
                    return  # transmissions of step k-1 still in flight below the emulator
            else:  # paced: the newest tick; ticks that arrived together are served as one
                tick = self.ticks[max(self.ticks)]
            self.ticks = {k: v for k, v in self.ticks.items() if k > tick.k}
            self._serve(tick)

    def _stop_ready(self, stop: tuple[int, float, int]) -> bool:
        """Whether the run can end: (lockstep) the last step's transmissions are in; then stop everyone."""
        _, t, tx_last = stop
        if self.fp.lockstep and not self._step_complete(self.next_k - 1, tx_last):
            return False
        for ks in sorted(self.pending):
            self._send_to_model(ks, self.pending.pop(ks))
        self.publish_stop(t)
        return True

    def _send_to_model(self, ks: int, sends: list[tuple[int, bytes]]) -> None:
        t_send = ks * self.dt
        pos = self.positions.get(ks) or self.positions[max(self.positions)]
        for src, data in sorted(sends, key=lambda e: e[0]):
            try:  # the information bits of this message (1, 3 or 10 under the change code)
                bits = self.codec.info_bits_of(data)
            except CodecError:
                self.transport["tx_unframed"] += 1  # not a message of the run's codec: never on the air
                continue
            for dst in self.dsts[src]:
                self.model.send(t_send, src, dst, data, bits, pos)

    def _serve(self, tick) -> None:
        """Hand the transmissions of the steps before ``tick.k`` to the model, then publish step ``tick.k``."""
        k = tick.k
        t = tick.t_s
        for ks in sorted(s for s in self.pending if s < k):
            self._send_to_model(ks, self.pending.pop(ks))
        for old in [s for s in self.positions if s < k - 1]:
            del self.positions[old]
        self._apply_controls(t)
        for text in self.model.advance(t):
            self.events.append({"t_s": t, "text": text})
            self.fp.session.put(self.fp.keys.events, json.dumps({"t_s": t, "text": text, "level": "WARN"}).encode())
        inbox: list[list[tuple[int, bytes]]] = [[] for _ in range(self.n + 1)]
        for d in self.model.deliver_due(t):
            inbox[d.dst].append((d.src, d.payload))
            self.transport["rx_published"] += 1
        if self.leader_due is not None and k >= self.leader_due:  # the leader's broadcast step (or later: paced)
            self.pub_step[0].put(LEADER_STEP.pack(k, t))
            self.leader_due, self.leader_woken = None, k
        # Python floats once per step, not numpy scalars one by one (a third of the fan-out's own time)
        onboard, psi = tick.onboard.tolist(), tick.psi.tolist()
        sensed = tick.sensed  # relayed unchanged: the plant measured for the vessels that sense at step k
        for i in range(1, self.n + 1):
            u, v, r = onboard[i - 1]
            self.pub_step[i].put(pack_step(k, t, u, v, r, psi[i - 1], inbox[i], sensed.get(i)))
        self.fp.trace.mark("out", k)
        self.next_k = k + 1
        if self.checkpoint.due():
            self.fate_log.append(self.model.fate_rows())
        if self.viewer.is_set() and t + 1e-9 >= self.next_stats_t:
            self.next_stats_t = t + self.stats_period_s
            self.pub_stats.put(pack_link_stats(k, t, self.model.counter_rows(), list(self.model.link_state().values())))
        now = time.perf_counter()
        if now - self.last_stats > 0.5:
            self.last_stats = now
            self.pub_total.put(json.dumps({"t_s": t, "total": self.model.counters()["total"]}).encode())

    def publish_stop(self, t: float) -> None:
        """Tell the vessels and the leader that the run is over."""
        self.pub_step[0].put(LEADER_STEP.pack(STOP_STEP, t))
        for i in range(1, self.n + 1):
            self.pub_step[i].put(pack_step(STOP_STEP, t, 0.0, 0.0, 0.0, 0.0, []))


if __name__ == "__main__":
    run_main(main)
