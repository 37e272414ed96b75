"""Benchmark: the transport's own cost per message on this machine (ping-pong between two processes).

Run: ``.venv/bin/python bench/bench_transport.py [--round-trips 3000] [--all]``.

Two client processes and the run's router (``usvfleet.fleet.router``), all
opened through :mod:`usvfleet.fleet.transport` with the fleet's own settings,
bounce a 48-byte message back and forth; each side receives through
:class:`usvfleet.fleet.transport.Inbox` as the fleet processes do. Printed per
setting: CPU per delivered message (both ends and the router, over the
measured round trips only) and the median round trip. ``--all`` also measures
the alternatives of the defaults registry (receive mode, low-latency
transport, QoS, batching) and the direct data path (peer to peer, no router).

:func:`measure` is what ``bench/bench_limit.py`` calls to put the fleet's
figures next to the transport's in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PAYLOAD = b"x" * 48


def proc_cpu_s(pid: int) -> float:
    """User + system CPU of every thread of a process so far, from /proc (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _self_cpu_s() -> float:
    return time.process_time()


def role_main(role: str, router: str, n: int, warmup: int) -> None:
    """One end of the ping-pong (a child process)."""
    import zenoh

    from usvfleet.fleet.transport import Inbox, client_config, data_config, publisher

    if router.startswith("peer:"):  # the fleet's direct data path: pong listens, ping connects to it, no router
        endpoint = router[len("peer:"):]
        config = data_config(listen=endpoint) if role == "pong" else data_config(connect=[endpoint])
    else:
        config = client_config(router)
    with zenoh.open(config) as session:
        inbox = Inbox(session)
        mine, other = ("ping", "pong") if role == "ping" else ("pong", "ping")
        inbox.subscribe(f"bench/{mine}", "msg")
        pub = publisher(session, f"bench/{other}")
        if role == "pong":
            print("READY", flush=True)
            cpu0 = None
            for i in range(n + warmup):
                inbox.get()
                if i == warmup:
                    cpu0 = _self_cpu_s()
                pub.put(PAYLOAD)
            print(json.dumps({"cpu_s": _self_cpu_s() - cpu0}), flush=True)
        else:
            while not pub.matching_status.matching:  # pong's subscription is in (either path)
                time.sleep(0.05)
            time.sleep(0.2)
            rtts = []
            for i in range(n + warmup):
                if i == warmup:
                    print("START", flush=True)
                    cpu0 = _self_cpu_s()
                t0 = time.perf_counter()
                pub.put(PAYLOAD)
                inbox.get()
                rtts.append(time.perf_counter() - t0)
            cpu = _self_cpu_s() - cpu0
            print("END", flush=True)
            print(json.dumps({"cpu_s": cpu, "rtt_median_s": statistics.median(rtts[warmup:])}), flush=True)


def measure(round_trips: int = 3000, warmup: int = 300, overrides: dict | None = None,
            peer: bool = False) -> dict[str, float]:
    """One ping-pong: CPU per delivered message (s) and the median round trip (s).

    Parameters
    ----------
    round_trips : int
        Measured round trips (two deliveries each).
    warmup : int
        Round trips before measuring.
    overrides : dict, optional
        Defaults-registry overrides for every process (``{"fleet.receive": "thread"}``).
    peer : bool
        Peer to peer: the two ends are Zenoh peers connected directly, no router
        (the router is started but carries nothing; its share shows ~0).
    """
    from usvfleet.config import defaults as D
    from usvfleet.fleet.router import wait_ready_file

    env = {**os.environ, D.ENV_OVERRIDES: json.dumps({**D.overrides(), **(overrides or {})}),
           "ZENOH_RUNTIME": os.environ.get("ZENOH_RUNTIME", D.get("fleet.zenoh_runtime"))}
    with tempfile.TemporaryDirectory() as d:
        ready = Path(d) / "ready.json"
        router = subprocess.Popen([sys.executable, "-m", "usvfleet.fleet.router", "--listen", "tcp/127.0.0.1:0",
                                   "--ready-file", str(ready), "--no-access-control"], env=env, stdout=subprocess.DEVNULL)
        procs = []
        try:
            endpoint = str(wait_ready_file(ready, 30.0)["endpoint"])
            argv = [sys.executable, __file__, "--role"]
            target = f"peer:tcp/127.0.0.1:{_free_port()}" if peer else endpoint
            tail = ["--router", target, "--n", str(round_trips), "--warmup", str(warmup)]
            penv = env
            pong = subprocess.Popen([*argv, "pong", *tail], env=penv, stdout=subprocess.PIPE, text=True)
            procs.append(pong)
            assert pong.stdout.readline().strip() == "READY"
            ping = subprocess.Popen([*argv, "ping", *tail], env=penv, stdout=subprocess.PIPE, text=True)
            procs.append(ping)
            assert ping.stdout.readline().strip() == "START"
            r0 = proc_cpu_s(router.pid)
            assert ping.stdout.readline().strip() == "END"
            r1 = proc_cpu_s(router.pid)
            a = json.loads(ping.stdout.readline())
            b = json.loads(pong.stdout.readline())
            ping.wait(30)
            pong.wait(30)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
            router.terminate()
            router.wait(30)
    cpu = a["cpu_s"] + b["cpu_s"] + (r1 - r0)
    return {"cpu_per_msg_s": cpu / (2 * round_trips), "rtt_median_s": a["rtt_median_s"],
            "router_share": (r1 - r0) / cpu if cpu > 0 else 0.0}


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


VARIANTS = {
    "defaults": {},
    "zenoh defaults": {"fleet.zenoh_lowlatency": False, "fleet.zenoh_qos": True, "fleet.receive": "thread"},
    "receive=direct": {"fleet.receive": "direct"},
    "receive=thread": {"fleet.receive": "thread"},
    "low-latency off": {"fleet.zenoh_lowlatency": False},
    "low-latency off, qos on": {"fleet.zenoh_lowlatency": False, "fleet.zenoh_qos": True},
    "batching off": {"fleet.zenoh_batching": False},
}
#: the fleet's direct data path (``fleet.data_path = "direct"``, the default): two peers linked
#: straight to each other with the configuration of :func:`usvfleet.fleet.transport.data_config`
PEER = "peer to peer"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", choices=["ping", "pong"])
    ap.add_argument("--router")
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--round-trips", type=int, default=3000)
    ap.add_argument("--all", action="store_true", help="also the alternatives of the defaults registry")
    args = ap.parse_args(argv)
    if args.role:
        role_main(args.role, args.router, args.n, args.warmup)
        return 0
    names = [*VARIANTS, PEER] if args.all else ["defaults"]
    print(f"ping-pong of {len(PAYLOAD)}-byte messages, {args.round_trips} round trips, through the run's router")
    for name in names:
        r = measure(args.round_trips, overrides=VARIANTS.get(name, {}), peer=name == PEER)
        print(f"  {name:<18} CPU per message {r['cpu_per_msg_s'] * 1e3:6.3f} ms  (router {r['router_share']:4.0%})  "
              f"round trip median {r['rtt_median_s'] * 1e6:6.0f} us", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
