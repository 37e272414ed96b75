"""The link-emulator process: every inter-vessel message of the fleet runtime passes here.

``python -m netem.process --run-dir DIR --router EP --run-id ID [--clock lockstep|paced]``

It subscribes to ``radio/tx/*`` (what vessels and the leader transmit) and to
``truth/tick`` (the plant's clock and ground truth, for position-coupled
links). On the tick of step k it

1. hands the transmissions of step k-1 to the link model (sorted by sender, so
   that the fate of every message is the same as in the in-process runtime),
   with the positions of step k-1 (the send time);
2. applies the schedule and delivers every message due at step k on
   ``radio/rx/<dst>/<src>`` (payload unchanged or corrupted by the model),
   followed by ``radio/sync/<dst>`` with the count, for every vessel.

In lockstep it first waits until it has received exactly the number of step
k-1 transmissions announced by the tick, so no message is lost or late below
the emulator (reliable Zenoh with BLOCK congestion control). Transport-level
anomalies are counted apart (``transport`` in the final statistics).

At the end it writes ``DIR/radio.csv`` (the per-message fate log) and publishes
its counters on ``stats/final/link``; during the run it publishes them on
``stats/link`` about every 0.5 s of wall time.
"""

from __future__ import annotations

import argparse
import json
import struct
import time

import numpy as np

from usvfleet import defaults as D
from usvfleet.build import build_agent, radio_links
from usvfleet.links import make_link_model, write_fate_log
from usvfleet.proc import RX_ATT, STEP, STOP_STEP, SYNC, TICK_HEAD, FleetProcess, add_process_args, run_main, sender_of


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="netem.process")
    add_process_args(ap)
    args = ap.parse_args(argv)
    fp = FleetProcess("link", args)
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
        codec = build_agent(sc, 1, params).codec
        self.info_bits = codec.info_bits
        self.model = make_link_model(sc, self.links, validate=codec.is_valid)
        self.pub_rx = {(d, s): fp.publisher(fp.keys.radio_rx(d, s)) for s, d in self.links}
        self.pub_sync = {j: fp.publisher(fp.keys.radio_sync(j)) for j in range(1, self.n + 1)}
        self.pub_stats = fp.publisher(fp.keys.stats("link"))
        self.transport = {"tx_malformed": 0, "tx_unknown_sender": 0, "tx_late": 0, "tx_received": 0}
        self.events: list[dict] = []
        self.steps = 0
        fp.subscribe(fp.keys.radio_tx_all, "tx")
        fp.subscribe(fp.keys.truth("tick"), "tick")

    def run(self) -> int:
        fp = self.fp
        pending: dict[int, list[tuple[int, bytes]]] = {}  # send step -> [(src, payload)]
        positions: dict[int, tuple[float, float]] | None = None
        waiting_tick: tuple[int, float, int, dict] | None = None
        last_stats = 0.0
        fp.announce()
        status = "stopped"
        while not fp.stop.is_set():
            kind, key, payload, att = fp.inbox.get()
            if kind == "tx":
                src = sender_of(key)
                k = None if att is None or len(att) != STEP.size else STEP.unpack(att)[0]
                if src is None or src not in self.dsts:
                    self.transport["tx_unknown_sender"] += 1
                    continue
                if k is None:
                    self.transport["tx_malformed"] += 1
                    continue
                self.transport["tx_received"] += 1
                pending.setdefault(k, []).append((src, payload))
            elif kind == "tick":
                try:
                    k, t, tx_prev = TICK_HEAD.unpack_from(payload)
                except struct.error:
                    fp.counters.malformed += 1
                    continue
                if k == STOP_STEP:
                    status = "completed"
                    break
                body = np.frombuffer(payload, dtype="<f8", offset=TICK_HEAD.size)
                if body.size != 2 + 3 * self.n:
                    fp.counters.malformed += 1
                    continue
                new_pos = {0: (float(body[0]), float(body[1]))}
                for i in range(self.n):
                    new_pos[i + 1] = (float(body[2 + 3 * i]), float(body[3 + 3 * i]))
                waiting_tick = (k, t, tx_prev, new_pos)
            else:
                continue
            if waiting_tick is None:
                continue
            k, t, tx_prev, new_pos = waiting_tick
            if fp.lockstep and k > 0 and len(pending.get(k - 1, ())) < tx_prev:
                continue  # transmissions of step k-1 still in flight below the emulator
            waiting_tick = None
            # 1. transmissions of earlier steps, in a deterministic order
            for ks in sorted(s for s in pending if s < k):
                t_send = ks * self.dt
                for src, data in sorted(pending.pop(ks), key=lambda e: e[0]):
                    if positions is None:
                        positions = new_pos
                    for dst in self.dsts[src]:
                        self.model.send(t_send, src, dst, data, self.info_bits, positions)
            positions = new_pos
            # 2. schedule and deliveries of step k
            for text in self.model.advance(t):
                self.events.append({"t_s": t, "text": text})
            counts = dict.fromkeys(range(1, self.n + 1), 0)
            for order, d in enumerate(self.model.deliver_due(t)):
                self.pub_rx[(d.dst, d.src)].put(d.payload, attachment=RX_ATT.pack(k, order))
                counts[d.dst] += 1
            for j, c in counts.items():
                self.pub_sync[j].put(SYNC.pack(k, c))
            self.steps = k + 1
            now = time.perf_counter()
            if now - last_stats > 0.5:
                last_stats = now
                self.pub_stats.put(json.dumps({"t_s": t, "counters": self.model.counters(),
                                               "link_state": _link_state(self.model)}).encode())
        counters = self.model.counters()
        write_fate_log(fp.run_dir / "radio.csv", self.model.fate_rows())
        fp.publish_final({"name": "link", "status": status, "steps": self.steps, "network": counters,
                          "transport": {**self.transport, "malformed_ticks": fp.counters.malformed},
                          "events": self.events, "declared_keys": fp.declared_keys})
        time.sleep(0.05)
        return 0


def _link_state(model) -> dict[str, str]:
    fn = getattr(model, "link_state", None)
    return fn() if fn is not None else {}


if __name__ == "__main__":
    run_main(main)
