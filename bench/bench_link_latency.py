"""Benchmark: latency the link-emulator process adds to a step (paced mode, zero configured delay).

Run: ``.venv/bin/python bench/bench_link_latency.py [--messages 500]``.

A router, the real link-emulator process (paced clock, ideal links) and this
harness, all on 127.0.0.1. The harness plays vessel 1 (an index message on
``radio/tx/1`` for step k-1), the plant (the tick of step k, 10 ms apart) and
vessel 2 (listening on ``step/2``, which carries vessel 2's on-board data and
the delivery). It prints the one-way latency tick -> step message through the
link process (checking that the delivery rides in it), and a baseline: the
same harness publishing from one of its sessions to another through the
router (no link process). The difference is what the link process adds to
each step. Target: median < 1 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("CI", "true")

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from usvfleet.agents.quantizer import IndexCodec  # noqa: E402
from usvfleet.config import scenario as S  # noqa: E402
from usvfleet.fleet.router import wait_ready_file  # noqa: E402
from usvfleet.fleet.supervisor import ProcessGroup  # noqa: E402
from usvfleet.fleet.transport import Keys, LivenessWatcher, client_config, publisher  # noqa: E402
from usvfleet.fleet.wire import STEP, pack_tick, unpack_step  # noqa: E402


def percentile(xs: list[float], q: float) -> float:
    return float(np.percentile(np.array(xs), q))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--messages", type=int, default=500)
    args = ap.parse_args()
    sc = S.load("paper").with_overrides(duration_s=600.0)
    keys = Keys("latency-bench")
    codec = IndexCodec(31)
    with tempfile.TemporaryDirectory() as d, ProcessGroup(Path(d) / "logs", grace_s=2.0) as group:
        run = Path(d)
        (run / "scenario.toml").write_text(sc.to_toml())
        group.spawn("router", [sys.executable, "-m", "usvfleet.fleet.router", "--listen", "tcp/127.0.0.1:0",
                               "--ready-file", str(run / "ready.json"), "--no-access-control"])
        ep = str(wait_ready_file(run / "ready.json", 30)["endpoint"])
        group.spawn("link", [sys.executable, "-m", "usvfleet.fleet.nodes.link", "--run-dir", str(run), "--router", ep,
                             "--run-id", "latency-bench", "--clock", "paced"])
        with zenoh.open(client_config(ep)) as s, zenoh.open(client_config(ep)) as s2:
            with LivenessWatcher(s, keys.alive_prefix) as w:
                if w.wait_for({"link"}, 60):
                    raise SystemExit("link process did not start")
            arrivals: dict[bytes, float] = {}
            lock = threading.Lock()

            def on_rx(sample: zenoh.Sample) -> None:
                now = time.perf_counter()
                with lock:
                    arrivals.setdefault(sample.payload.to_bytes(), now)

            def on_step(sample: zenoh.Sample) -> None:
                now = time.perf_counter()
                k, _t, _u, _v, _r, _psi, deliveries, _sensed = unpack_step(sample.payload.to_bytes())
                with lock:
                    arrivals.setdefault(k.to_bytes(8, "big"), now)
                    if deliveries:
                        delivered.append(k)

            delivered: list[int] = []
            sub_rx = s.declare_subscriber(keys.step(2), on_step)
            # a second session: same process, but the samples go through the router like the link's
            sub_self = s2.declare_subscriber(keys.stats("latency-baseline"), on_rx)
            tick = publisher(s, keys.truth("tick"))
            tx = publisher(s, keys.radio_tx(1))
            base = publisher(s, keys.stats("latency-baseline"))
            zeros = np.zeros(5)
            link_lat, base_lat = [], []
            payloads = [codec.encode(sx, sy) for sx in range(-15, 16) for sy in range(-15, 16)]
            for k in range(args.messages):
                tx.put(payloads[k % len(payloads)], attachment=STEP.pack(k))  # sent at step k, delivered at k+1
                time.sleep(0.002)
                for pub, out, tag in ((tick, link_lat, b""), (base, base_lat, b"b")):
                    p = tag + (k + 1).to_bytes(8, "big")
                    t0 = time.perf_counter()
                    if tag:
                        pub.put(p)
                    else:
                        pub.put(pack_tick(k + 1, (k + 1) * 0.01, 0, (0.0, 0.0), zeros, zeros, zeros, zeros, zeros,
                                          zeros))
                        p = (k + 1).to_bytes(8, "big")
                    deadline = t0 + 1.0
                    while time.perf_counter() < deadline:
                        with lock:
                            t1 = arrivals.pop(p, None)
                        if t1 is not None:
                            out.append(t1 - t0)
                            break
                        time.sleep(0.00005)
                time.sleep(0.008)
            sub_rx.undeclare()
            sub_self.undeclare()
    ms = 1e3
    print(f"steps: {args.messages} (step messages through link: {len(link_lat)}, with the delivery: "
          f"{len(delivered)}, baseline: {len(base_lat)})")
    print(f"through the link process : median {statistics.median(link_lat) * ms:6.3f} ms, p99 {percentile(link_lat, 99) * ms:6.3f} ms")
    print(f"baseline (router only)   : median {statistics.median(base_lat) * ms:6.3f} ms, p99 {percentile(base_lat, 99) * ms:6.3f} ms")
    print(f"added by the link process: median {(statistics.median(link_lat) - statistics.median(base_lat)) * ms:6.3f} ms")


if __name__ == "__main__":
    main()
