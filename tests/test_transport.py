"""Transport tests: real router and client processes over Zenoh on 127.0.0.1."""

from __future__ import annotations

import json
import math
import queue
import signal
import socket
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from conftest import assert_gone, wait_log, write_script

from usvfleet.fleet.router import read_ready_file, wait_ready_file, wait_router
from usvfleet.fleet.supervisor import ProcessGroup
from usvfleet.fleet.transport import (
    EndpointError,
    Inbox,
    Keys,
    LivenessWatcher,
    MalformedMessage,
    client_config,
    endpoint_host_port,
    free_listen_port,
    free_loopback_port,
    is_loopback_endpoint,
    open_session,
    pack_f64,
    publisher,
    router_config,
    unpack_f64,
    validate_endpoint,
)

pytestmark = pytest.mark.fleet

ROUTER_ARGV = [sys.executable, "-m", "usvfleet.fleet.router", "--no-access-control"]


def _json(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


# --------------------------------------------------------------------------- configs


def test_client_config_scouting_off_and_loopback_only() -> None:
    ep = "tcp/127.0.0.1:7447"
    c = client_config(ep)
    assert _json(c, "mode") == "client"
    assert _json(c, "connect/endpoints") == [ep]
    assert _json(c, "listen/endpoints") == []
    assert _json(c, "scouting/multicast/enabled") is False
    assert _json(c, "scouting/gossip/enabled") is False
    assert _json(c, "scouting/delay") == 0
    assert _json(c, "transport/link/tx/lease") == 1000
    assert _json(c, "connect/timeout_ms") > 0
    assert _json(c, "connect/retry")["period_init_ms"] > 0
    for endpoint in _json(c, "connect/endpoints") + _json(c, "listen/endpoints"):
        assert is_loopback_endpoint(endpoint)


def test_router_config_listens_on_one_loopback_endpoint() -> None:
    ep = "tcp/127.0.0.1:7448"
    c = router_config(ep, lease_ms=500)
    assert _json(c, "mode") == "router"
    assert _json(c, "listen/endpoints") == [ep]
    assert _json(c, "connect/endpoints") == []
    assert _json(c, "scouting/multicast/enabled") is False
    assert _json(c, "scouting/gossip/enabled") is False
    assert _json(c, "scouting/delay") == 0
    assert _json(c, "transport/link/tx/lease") == 500


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.3.4.5:1", True),
        ("tcp/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("udp/127.0.0.1:7447", True),
        ("tcp/127.0.0.1:7447#iface=lo", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.168.1.10:7447", False),
        ("tcp/10.0.0.1:7447", False),
        ("tcp/example.com:7447", False),
        ("tcp/128.0.0.1:7447", False),
        ("127.0.0.1:7447", False),
        ("tcp/127.0.0.1", False),
        ("tcp/127.0.0.1:99999", False),
        ("", False),
    ],
)
def test_is_loopback_endpoint(endpoint: str, loopback: bool) -> None:
    assert is_loopback_endpoint(endpoint) is loopback


def test_remote_endpoint_rejected_unless_allowed() -> None:
    remote = "tcp/192.168.1.10:7447"
    for build in (client_config, router_config):
        with pytest.raises(EndpointError, match="allow_remote"):
            build(remote)
        with pytest.raises(EndpointError):
            build("tcp/0.0.0.0:7447")
    assert _json(client_config(remote, allow_remote=True), "connect/endpoints") == [remote]
    assert _json(router_config("tcp/0.0.0.0:7447", allow_remote=True), "listen/endpoints") == ["tcp/0.0.0.0:7447"]
    with pytest.raises(EndpointError):
        validate_endpoint("no-protocol:1", allow_remote=True)
    with pytest.raises(EndpointError):
        wait_router(remote, timeout_s=1.0)
    assert endpoint_host_port("tcp/[::1]:12") == ("tcp", "::1", 12)


def test_router_cli_refuses_remote_listen(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=1.0) as group:
        child = group.spawn("router", [*ROUTER_ARGV, "--listen", "tcp/192.168.1.10:7447"])
        assert child.popen.wait(timeout=15) == 2
        assert "allow_remote" in child.log_tail()
    assert_gone(group.pids())


def test_free_loopback_port_is_bindable() -> None:
    port = free_loopback_port()
    assert 0 < port < 65536


def test_free_listen_port_is_bindable_below_the_ephemeral_range() -> None:
    """The data path's listen ports: never a port the kernel could give a retrying client as its source."""
    first_ephemeral = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    a = free_listen_port()
    b = free_listen_port(exclude={a})
    assert a != b and all(10000 <= p < first_ephemeral for p in (a, b))
    for p in (a, b):
        with socket.socket() as s:
            s.bind(("127.0.0.1", p))


# --------------------------------------------------------------------------- router


def test_router_starts_answers_and_stops_cleanly(tmp_path: Path) -> None:
    ready = tmp_path / "ready.json"
    with ProcessGroup(tmp_path / "logs", grace_s=5.0) as group:
        child = group.spawn("router", [*ROUTER_ARGV, "--listen", "tcp/127.0.0.1:0", "--ready-file", str(ready)])
        info = wait_ready_file(ready, timeout_s=15.0)
        endpoint = str(info["endpoint"])
        assert info["pid"] == child.pid
        proto, host, port = endpoint_host_port(endpoint)
        assert (proto, host) == ("tcp", "127.0.0.1") and port > 0
        assert wait_router(endpoint, timeout_s=10.0) == info["zid"]
        with open_session(client_config(endpoint)) as session:
            assert [str(z) for z in session.info.routers_zid()] == [info["zid"]]
        assert f"READY {endpoint}" in wait_log(child.log_path, "READY")
        codes = group.shutdown()
    assert codes == {"router": 0}
    assert not child.killed
    assert "router: stopped" in child.log_tail()
    assert_gone(group.pids())


def test_router_on_taken_port_fails(tmp_path: Path) -> None:
    port = free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with ProcessGroup(tmp_path / "logs", grace_s=2.0) as group:
        first = group.spawn("r1", [*ROUTER_ARGV, "--listen", endpoint, "--ready-file", str(tmp_path / "r1.json")])
        wait_ready_file(tmp_path / "r1.json", timeout_s=15.0)
        second = group.spawn("r2", [*ROUTER_ARGV, "--listen", endpoint, "--ready-file", str(tmp_path / "r2.json")])
        assert second.popen.wait(timeout=15) == 1
        assert read_ready_file(tmp_path / "r2.json") is None
        assert "cannot listen" in second.log_tail()
        assert first.popen.poll() is None
        failure = group.first_failure()
        assert failure is not None and failure.name == "r2" and failure.returncode == 1
    assert_gone(group.pids())


def test_wait_router_times_out_without_router() -> None:
    with pytest.raises(TimeoutError):
        wait_router(f"tcp/127.0.0.1:{free_loopback_port()}", timeout_s=0.5)


def test_client_may_start_before_router(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    result: dict[str, object] = {}

    def client() -> None:
        try:
            with open_session(client_config(endpoint, connect_timeout_s=15.0)) as session:
                result["routers"] = [str(z) for z in session.info.routers_zid()]
        except Exception as exc:  # reported below
            result["error"] = exc

    thread = threading.Thread(target=client)
    thread.start()
    with ProcessGroup(tmp_path / "logs", grace_s=2.0) as group:
        time.sleep(0.3)  # the client is already retrying
        group.spawn("router", [*ROUTER_ARGV, "--listen", endpoint, "--ready-file", str(tmp_path / "ready.json")])
        info = wait_ready_file(tmp_path / "ready.json", timeout_s=15.0)
        thread.join(timeout=18.0)
        assert not thread.is_alive()
    assert "error" not in result, result
    assert result["routers"] == [info["zid"]]
    assert_gone(group.pids())


# --------------------------------------------------------------------------- pub/sub between processes

SUBSCRIBER = """
import sys, threading
from usvfleet.fleet.transport import Keys, client_config, open_session, unpack_f64, MalformedMessage

endpoint, run_id, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
keys = Keys(run_id)
got, bad = [], []
done = threading.Event()

def on_sample(sample):
    try:
        seq, half = unpack_f64(sample.payload, 2)
    except MalformedMessage:
        bad.append(1)
        return
    got.append((str(sample.key_expr), int(seq), half))
    if len(got) >= n:
        done.set()

with open_session(client_config(endpoint)) as session:
    session.declare_subscriber(keys.radio_tx_all, on_sample)
    token = session.liveliness().declare_token(keys.alive("sub"))
    print("READY", flush=True)
    ok = done.wait(15.0)  # reports what it got before the test's own bound (18 s) ends it
print("received", len(got), "malformed", len(bad), flush=True)
seqs = [s for _, s, _ in got]
assert ok and seqs == list(range(n)), seqs[:20]
assert all(h == s * 0.5 for _, s, h in got)
assert all(k == keys.radio_tx(2 + s % 2) for k, s, _ in got)
print("ORDER OK", flush=True)
"""

PUBLISHER = """
import sys
from usvfleet.fleet.transport import Keys, LivenessWatcher, client_config, open_session, pack_f64, publisher, wait_matching

endpoint, run_id, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
keys = Keys(run_id)
with open_session(client_config(endpoint)) as session:
    with LivenessWatcher(session, keys.alive_prefix) as watcher:
        missing = watcher.wait_for({"sub"}, timeout_s=15.0)
        assert not missing, missing
    pubs = [publisher(session, keys.radio_tx(2)), publisher(session, keys.radio_tx(3))]
    # the subscriber's token says it is up; its subscription reaching this session is another message
    assert wait_matching(pubs, 15.0)
    session.put(keys.radio_tx(9), b"bad")  # malformed: must be counted, not crash
    for seq in range(n):
        pubs[seq % 2].put(pack_f64(float(seq), seq * 0.5))
print("SENT", n, flush=True)
"""


def test_pubsub_block_reliable_in_order_between_processes(fleet_router: str, tmp_path: Path) -> None:
    n_messages = 4000
    run_id = "pubsub"
    sub_argv = write_script(tmp_path, "sub", SUBSCRIBER) + [fleet_router, run_id, str(n_messages)]
    pub_argv = write_script(tmp_path, "pub", PUBLISHER) + [fleet_router, run_id, str(n_messages)]
    with ProcessGroup(tmp_path / "logs", grace_s=1.0) as group:
        sub = group.spawn("sub", sub_argv)
        wait_log(sub.log_path, "READY", timeout_s=15.0)
        pub = group.spawn("pub", pub_argv)
        assert pub.popen.wait(timeout=18) == 0, pub.log_tail()
        assert sub.popen.wait(timeout=18) == 0, sub.log_tail()
        assert group.first_failure() is None
    assert f"received {n_messages} malformed 1" in sub.log_tail()
    assert "ORDER OK" in sub.log_tail()
    assert_gone(group.pids())


# --------------------------------------------------------------------------- liveliness

TOKEN_HOLDER = """
import sys, time
from usvfleet.fleet.transport import Keys, client_config, open_session

endpoint, run_id, name = sys.argv[1:4]
with open_session(client_config(endpoint)) as session:
    token = session.liveliness().declare_token(Keys(run_id).alive(name))
    print("READY", flush=True)
    while True:
        time.sleep(0.1)
"""


def test_liveness_watcher_sees_child_appear_and_vanish_on_sigkill(fleet_router: str, tmp_path: Path) -> None:
    keys = Keys("live")
    argv = write_script(tmp_path, "holder", TOKEN_HOLDER)
    vanished: list[str] = []
    appeared: list[str] = []
    with ProcessGroup(tmp_path / "logs", grace_s=1.0) as group, open_session(client_config(fleet_router)) as session:
        with LivenessWatcher(session, keys.alive_prefix, on_appear=appeared.append, on_disappear=vanished.append) as w:
            assert w.wait_for({"agent-1"}, timeout_s=0.2) == {"agent-1"}
            child = group.spawn("holder", [*argv, fleet_router, keys.run_id, "agent-1"])
            other = group.spawn("other-run", [*argv, fleet_router, "another-run", "agent-1"])
            assert w.wait_for({"agent-1"}, timeout_s=15.0) == set()
            wait_log(other.log_path, "READY", timeout_s=15.0)
            assert w.alive() == {"agent-1"}  # the other run's token is not ours
            child.popen.send_signal(signal.SIGKILL)
            assert w.wait_gone({"agent-1"}, timeout_s=10.0) == set()
            assert child.popen.wait(timeout=10) == -signal.SIGKILL
            deadline = time.monotonic() + 5.0
            while not vanished and time.monotonic() < deadline:
                time.sleep(0.02)
            assert appeared == ["agent-1"]
            assert vanished == ["agent-1"]
            assert w.disappeared() == ["agent-1"]
            assert w.alive() == set()
    assert_gone(group.pids())


def test_liveness_history_sees_tokens_declared_before_watcher(fleet_router: str, tmp_path: Path) -> None:
    keys = Keys("hist")
    argv = write_script(tmp_path, "holder", TOKEN_HOLDER)
    with ProcessGroup(tmp_path / "logs", grace_s=1.0) as group, open_session(client_config(fleet_router)) as session:
        a = group.spawn("a", [*argv, fleet_router, keys.run_id, "plant"])
        b = group.spawn("b", [*argv, fleet_router, keys.run_id, "netem"])
        wait_log(a.log_path, "READY", timeout_s=15.0)
        wait_log(b.log_path, "READY", timeout_s=15.0)
        with LivenessWatcher(session, keys.alive_prefix) as watcher:
            assert watcher.wait_for({"plant", "netem"}, timeout_s=10.0) == set()
            assert watcher.wait_for({"plant", "leader"}, timeout_s=0.3) == {"leader"}
    assert_gone(group.pids())


# --------------------------------------------------------------------------- clean exit

CALLBACK_SUBSCRIBER = """
import sys, time
from usvfleet.fleet.supervisor import sigterm_as_interrupt
from usvfleet.fleet.transport import Keys, client_config, open_session

endpoint, run_id = sys.argv[1:3]
keys = Keys(run_id)
sigterm_as_interrupt()
count = []
try:
    with open_session(client_config(endpoint)) as session:
        session.declare_subscriber(keys.step(1), lambda sample: count.append(1))
        session.liveliness().declare_subscriber(keys.alive_prefix + "/**", lambda s: None, history=True)
        session.declare_queryable(keys.sense(0), lambda query: None)
        print("READY", flush=True)
        while True:
            time.sleep(0.05)
except KeyboardInterrupt:
    print("interrupted, session closed", flush=True)
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_callback_subscriber_child_exits_cleanly_on_signal(fleet_router: str, tmp_path: Path, signum: int) -> None:
    argv = write_script(tmp_path, "cbsub", CALLBACK_SUBSCRIBER) + [fleet_router, "exit"]
    with ProcessGroup(tmp_path / "logs", grace_s=10.0) as group:
        child = group.spawn("cbsub", argv)
        wait_log(child.log_path, "READY", timeout_s=15.0)
        child.popen.send_signal(signum)
        assert child.popen.wait(timeout=15) == 0, child.log_tail()
        assert "interrupted, session closed" in child.log_tail()
    assert not child.killed
    assert_gone(group.pids())


# --------------------------------------------------------------------------- query


def test_query_reply_through_router(fleet_router: str) -> None:
    keys = Keys("query")

    def on_query(query: zenoh.Query) -> None:
        (step,) = unpack_f64(query.payload, 1)
        query.reply(query.key_expr, pack_f64(step, 1.5, -2.5))

    with open_session(client_config(fleet_router)) as plant, open_session(client_config(fleet_router)) as agent:
        plant.declare_queryable(keys.sense(3), on_query)
        replies: list[tuple[float, ...]] = []
        deadline = time.monotonic() + 10.0
        while not replies and time.monotonic() < deadline:  # the declaration travels through the router
            for reply in agent.get(keys.sense(3), payload=pack_f64(7.0), timeout=5.0):
                replies.append(unpack_f64(reply.ok.payload, 3))
        assert replies == [(7.0, 1.5, -2.5)]
        assert list(agent.get(keys.sense(4), timeout=5.0)) == []


def test_inbox_waits_on_one_subscription_and_polls_the_others(fleet_router: str) -> None:
    """The link emulator's pattern: get() gives the waited subscription's samples only, poll() every sample of
    the polled ones that came (in order, with attachments), and both count as deliveries."""
    keys = Keys("polled")
    with open_session(client_config(fleet_router)) as rx, open_session(client_config(fleet_router)) as tx:
        inbox = Inbox(rx, "fifo", expected_subscriptions=1)
        inbox.subscribe(keys.truth("tick"), "tick")
        inbox.subscribe_polled(keys.radio_tx_all, "tx")
        pub_tick, pub_tx = publisher(tx, keys.truth("tick")), publisher(tx, keys.radio_tx(2))
        deadline = time.monotonic() + 10.0
        while not (pub_tick.matching_status.matching and pub_tx.matching_status.matching):
            assert time.monotonic() < deadline, "subscriptions never matched"
            time.sleep(0.01)
        for i in range(5):
            pub_tx.put(bytes([i]), attachment=struct.pack("<Q", i))
        pub_tick.put(b"tick-1")
        kind, key, payload, _ = inbox.get()  # the tick went out after the transmissions, on the same link
        assert (kind, key, payload) == ("tick", keys.truth("tick"), b"tick-1")
        got = inbox.poll()
        assert [(k, key, p, a) for k, key, p, a in got] == [
            ("tx", keys.radio_tx(2), bytes([i]), struct.pack("<Q", i)) for i in range(5)]
        assert inbox.poll() == [] and inbox.received == 6
        with pytest.raises(queue.Empty):  # the waited subscription has nothing: the transmissions are not in it
            inbox.get(timeout=0.05)


# --------------------------------------------------------------------------- keys and payloads


def test_keys_layout_and_per_run_namespaces() -> None:
    a, b = Keys("run-a"), Keys("run-b")
    assert a.step(2) == "usvfleet/run-a/step/2"
    assert a.sense(2) == "usvfleet/run-a/sense/2"
    assert a.cmd(2) == "usvfleet/run-a/cmd/2"
    assert a.cmd_all == "usvfleet/run-a/cmd/*"
    assert a.radio_tx(1) == "usvfleet/run-a/radio/tx/1"
    assert a.truth() == "usvfleet/run-a/truth/**"
    assert a.stats("link/1/2") == "usvfleet/run-a/stats/link/1/2"
    assert a.events == "usvfleet/run-a/events"
    assert a.alive("agent-1") == "usvfleet/run-a/alive/agent-1"
    assert a.control_net == "usvfleet/run-a/control/net"
    every_a = [a.step(1), a.sense(1), a.cmd(1), a.radio_tx(1), a.truth(), a.stats(), a.events, a.alive("x"),
               a.control_net]
    every_b = [k.replace("run-a", "run-b") for k in every_a]
    assert not set(every_a) & set(every_b)
    all_b = zenoh.KeyExpr(b.all)
    assert not any(all_b.intersects(zenoh.KeyExpr(k)) for k in every_a)
    assert all(zenoh.KeyExpr(a.all).intersects(zenoh.KeyExpr(k)) for k in every_a)
    for bad in ("", "a/b", "*", "**", "x y", "a$b"):
        with pytest.raises(ValueError):
            Keys(bad)
    with pytest.raises(ValueError):
        a.step(-1)
    with pytest.raises(ValueError):
        a.alive("a/b")


def test_agent_allowed_refuses_truth_and_other_vessels() -> None:
    k = Keys("r")
    for key in (k.step(1), k.sense(1)):
        assert k.agent_allowed(key, 1), key
    # a vessel holds its own liveliness token but does not watch the others' (the ACL grants no more)
    for key in (k.alive("plant"), k.truth(), k.truth("tick"), "usvfleet/r/truth/pose/1", k.stats(), k.step(2), k.step(0), k.sense(2),
                k.radio_tx(2), "usvfleet/r/radio/tx/*", k.control_net, k.cmd(2), k.cmd_all, k.events,
                "usvfleet/r/**", "usvfleet/r/*/1", "usvfleet/r/step/*", "usvfleet/**", "**", Keys("other").step(1),
                "not a//key"):
        assert not k.agent_allowed(key, 1), key


def test_pack_unpack_f64_bit_exact() -> None:
    values = (0.0, -0.0, 1.0 / 3.0, math.pi, -1e-308, 5e-324, 1.7976931348623157e308, math.inf, -math.inf)
    buf = pack_f64(*values)
    assert len(buf) == 8 * len(values)
    out = unpack_f64(buf, len(values))
    assert struct.pack(f"<{len(values)}d", *out) == buf
    assert math.copysign(1.0, out[1]) == -1.0
    nan = unpack_f64(pack_f64(math.nan), 1)[0]
    assert math.isnan(nan)
    assert unpack_f64(zenoh.ZBytes(buf), len(values)) == out
    assert unpack_f64(bytearray(buf), len(values)) == out
    assert unpack_f64(b"", 0) == ()
    for bad, n in ((buf[:-1], len(values)), (buf + b"\0", len(values)), (b"", 1), (pack_f64(1.0), 2)):
        with pytest.raises(MalformedMessage):
            unpack_f64(bad, n)
    assert issubclass(MalformedMessage, ValueError)


def test_measurements_travel_in_the_tick_and_the_step_message_unchanged() -> None:
    """A measurement taken in advance: the tick's section, relayed into step/<i> bit for bit; bad layouts refused."""
    import numpy as np

    from usvfleet.fleet.wire import (
        SENSED_ENTRY,
        WireError,
        pack_sensed,
        pack_step,
        pack_tick,
        tick_size,
        unpack_step,
        unpack_tick,
    )

    n = 3
    base = pack_tick(7, 0.07, 1, (1.0, -2.0), *(np.arange(n) + j for j in range(6)))
    m2 = struct.pack("<4d", 0.1, -0.2, 1e-300, float("-0.0"))
    m3 = b""  # a vessel with nothing to measure still gets its (empty) measurement
    tick = unpack_tick(base + pack_sensed({3: m3, 2: m2}), n)
    assert tick.k == 7 and tick.sensed == {2: m2, 3: m3}
    assert tick.xy[:, 0].tolist() == [0.0, 1.0, 2.0]
    assert unpack_tick(base, n).sensed == {} and pack_sensed({}) == b""
    deliveries = [(1, b"\x12\x34"), (0, b"\x05")]
    *head, got, sensed = unpack_step(pack_step(7, 0.07, 1.0, 2.0, 3.0, 4.0, deliveries, tick.sensed[2]))
    assert head == [7, 0.07, 1.0, 2.0, 3.0, 4.0] and got == deliveries and sensed == m2
    assert unpack_step(pack_step(7, 0.07, 1.0, 2.0, 3.0, 4.0, deliveries, m3))[7] == b""
    assert unpack_step(pack_step(7, 0.07, 1.0, 2.0, 3.0, 4.0, deliveries))[7] is None  # none attached
    section = pack_sensed({2: m2})
    bad_sections = (
        section[:-1],  # truncated measurement
        section + b"\0",  # trailing byte
        pack_sensed({4: m2}),  # no such vessel
        pack_sensed({2: m2}).replace(SENSED_ENTRY.pack(2, len(m2)), SENSED_ENTRY.pack(2, 0xFFFF)),
        struct.pack("<H", 2) + SENSED_ENTRY.pack(2, 0) + SENSED_ENTRY.pack(2, 0),  # the same vessel twice
        b"\1",  # not even a count
    )
    for bad in bad_sections:
        with pytest.raises(WireError):
            unpack_tick(base + bad, n)
    with pytest.raises(WireError):
        unpack_tick(base[: tick_size(n) - 1], n)
    step = pack_step(7, 0.07, 1.0, 2.0, 3.0, 4.0, [], m2)
    with pytest.raises(WireError):
        unpack_step(step[:-1])  # the measurement runs beyond the end


def test_frame_messages_decode_into_their_ticks() -> None:
    """``truth/frame`` carries several ticks (``viz.frames_per_message``), decoded together to the arrays each
    would give alone, or the stop tick; anything else is refused."""
    import numpy as np

    from usvfleet.fleet.wire import STOP_STEP, WireError, pack_stop_tick, pack_tick, tick_size, unpack_frames, unpack_tick

    n = 3
    ticks = [pack_tick(k, 0.01 * k, k % 2, (1.0 * k, -2.0), *(np.arange(n) + k + j for j in range(6)))
             for k in range(1, 5)]
    frames = unpack_frames(b"".join(ticks), n)
    assert frames.k.tolist() == [1, 2, 3, 4] and frames.xy[2, :, 0].tolist() == [3.0, 4.0, 5.0]
    for f, payload in enumerate(ticks):
        one = unpack_tick(payload, n)
        assert frames.k[f] == one.k and frames.t_s[f] == one.t_s and tuple(frames.leader_xy[f]) == one.leader_xy
        assert np.array_equal(frames.xy[f], one.xy) and np.array_equal(frames.psi[f], one.psi)
    stop = pack_stop_tick(0.05, 2)
    assert unpack_frames(stop, n) is None and struct.unpack_from("<Q", stop)[0] == STOP_STEP
    nan_tick = pack_tick(1, float("nan"), 0, (0.0, 0.0), *np.zeros((6, n)))
    for bad in (b"", ticks[0][:-1], b"".join(ticks) + b"\0", ticks[0] + stop, b"\0" * len(stop), ticks[0] + nan_tick,
                b"".join(ticks)[:tick_size(n) + 1]):
        with pytest.raises(WireError):
            unpack_frames(bad, n)
    with pytest.raises(WireError):  # a tick of another fleet size
        unpack_frames(ticks[0], n + 1)


def test_link_statistics_travel_as_the_emulators_counters_and_other_shapes_are_refused_whole() -> None:
    """``stats/link`` carries the emulator's counter rows and link states unchanged; a message of another
    shape raises WireError (its receiver counts it and drops it), never a stray error."""
    import numpy as np

    from usvfleet.config import scenario as S
    from usvfleet.fleet.wire import LINK_STATS_HEAD, WireError, pack_link_stats, unpack_link_stats
    from usvfleet.netem import LinkEmulator, NetworkConfig
    from usvfleet.netem.delivery import COUNTER_COLUMNS, DROP_REASONS
    from usvfleet.viz.linkstats import COLUMN, LinkSnapshot

    fp = S.resolve(S.load("paper"))
    links = sorted({(0, 1), *((vp.id, j) for vp in fp.vessels for j in vp.neighbours)})
    model = LinkEmulator(NetworkConfig(profile="lossy"), links, seed=7, dt_s=0.01)
    positions = {v: (3.0 * v, 0.0) for v in range(fp.n + 1)}
    for k in range(300):  # traffic with losses, so that the counters are not all zero
        t = 0.01 * k
        model.advance(t)
        for src, dst in links[:5]:
            model.send(t, src, dst, bytes([k % 256, 1]), 16, positions)
        model.deliver_due(t)
    rows, states = model.counter_rows(), list(model.link_state().values())
    k, snap = unpack_link_stats(pack_link_stats(300, 3.0, rows, states), fp.n)
    assert k == 300 and snap.t_s == 3.0 and snap.states == tuple(states) and snap.reasons == DROP_REASONS
    assert [(int(a), int(b)) for a, b in zip(snap.src, snap.dst)] == model.links
    c = len(COUNTER_COLUMNS)
    assert np.array_equal(snap.values, np.array([r[2:2 + c] for r in rows]), equal_nan=True)
    assert np.array_equal(snap.dropped, np.array([r[2 + c:] for r in rows]))
    # the same numbers as the emulator's own counters, which the in-process runtime logs
    counters = model.counters()
    ref = LinkSnapshot.from_counters(3.0, counters, model.link_state())
    assert ref.names == snap.names and snap.link_state == model.link_state()
    assert np.allclose(ref.values, snap.values, equal_nan=True, rtol=1e-12, atol=0)
    assert snap.values[:, COLUMN["sent"]].sum() == counters["total"]["sent"] > 0
    for field in ("sent", "delivered", "bits_offered", "bits_delivered"):
        assert snap.totals[field] == counters["total"][field]
    assert snap.totals["dropped"] == sum(counters["total"]["dropped"].values()) > 0
    # the in-process runtime's recording takes the same rows without the wire
    local = LinkSnapshot.from_rows(3.0, rows, states)
    assert local.names == snap.names and local.states == snap.states and local.totals == snap.totals
    assert np.array_equal(local.values, snap.values, equal_nan=True) and np.array_equal(local.dropped, snap.dropped)

    good = pack_link_stats(300, 3.0, rows, states)
    head = LINK_STATS_HEAD.size

    def patched(link: int, field: str, value: float) -> bytes:
        rec = np.frombuffer(good, dtype=_link_record_dtype(), offset=head).copy()
        if field in ("src", "dst", "state"):
            rec[field][link] = value
        else:
            rec["values"][link, COUNTER_COLUMNS.index(field)] = value
        return good[:head] + rec.tobytes()

    twice = np.frombuffer(good, dtype=_link_record_dtype(), offset=head).copy()
    twice[1] = twice[0]
    bad = [b"", good[:head - 1], good[:-1], good + b"\0",
           LINK_STATS_HEAD.pack(1, 1.0, 0, c + 1, len(DROP_REASONS)),  # another layout of counters
           LINK_STATS_HEAD.pack(1, float("nan"), 0, c, len(DROP_REASONS)),
           patched(0, "sent", float("inf")), patched(0, "sent", -1.0), patched(0, "queue_max", float("nan")),
           patched(0, "latency_mean_s", float("inf")), patched(0, "dst", 0), patched(0, "dst", fp.n + 1),
           patched(0, "src", fp.n + 1), patched(2, "src", int(snap.dst[2])), patched(0, "state", 9),
           good[:head] + twice.tobytes()]
    for payload in bad:
        with pytest.raises(WireError):
            unpack_link_stats(payload, fp.n)
    # NaN is the mean latency of a link without deliveries yet
    assert np.isnan(unpack_link_stats(patched(0, "latency_mean_s", float("nan")), fp.n)[1].values[0, COLUMN["latency_mean_s"]])


def _link_record_dtype() -> np.dtype:
    from usvfleet.fleet.wire import _LINK_RECORD

    return _LINK_RECORD


def test_link_totals_of_another_shape_are_refused_whole() -> None:
    """``stats/link/total`` (the launcher's progress line): the totals alone, checked like those of stats/link."""
    from usvfleet.fleet.wire import WireError, unpack_link_total

    total = {"sent": 4, "delivered": 3, "dropped": {"loss": 1}, "queue_max": 1, "latency_p99_s": None}
    assert unpack_link_total(json.dumps({"t_s": 2, "total": total}).encode()) == (2.0, total)
    bad = [b"not json", b"[]", b"{}", b'{"t_s": 1}', b'{"t_s": NaN, "total": {}}', b'{"t_s": "1", "total": {}}',
           b'{"t_s": 1, "total": []}', b'{"t_s": 1, "total": {"sent": "3"}}', b'{"t_s": 1, "total": {"sent": Infinity}}',
           b'{"t_s": 1, "total": {"dropped": {"loss": true}}}', b'{"t_s": 1, "total": {}, "links": {}}',
           b"[" * 100_000 + b"]" * 100_000]
    for payload in bad:
        with pytest.raises(WireError):
            unpack_link_total(payload)


def test_trigger_events_travel_in_batches_and_bad_batches_are_refused_whole() -> None:
    from usvfleet.fleet.wire import MAX_MESSAGE_BYTES, TRIGGER, WireError, pack_triggers, unpack_triggers

    assert pack_triggers([]) == []
    events = [(k, k * 0.01, 1 + k % 50, k % 16, -(k % 7)) for k in range(2000)]
    messages = pack_triggers(events)
    assert len(messages) == -(-2000 * TRIGGER.size // (MAX_MESSAGE_BYTES // TRIGGER.size * TRIGGER.size))
    assert all(0 < len(m) <= MAX_MESSAGE_BYTES for m in messages)
    assert [e for m in messages for e in unpack_triggers(m, 50)] == events  # in order, bit for bit
    good = messages[0][: 3 * TRIGGER.size]
    bad = [b"", good[:-1], good + b"\0", TRIGGER.pack(1, math.nan, 1, 0, 0), TRIGGER.pack(1, -0.01, 1, 0, 0),
           good + TRIGGER.pack(1, math.inf, 1, 0, 0), TRIGGER.pack(1, 0.0, 0, 0, 0), good + TRIGGER.pack(1, 0.0, 51, 0, 0)]
    for payload in bad:
        with pytest.raises(WireError):
            unpack_triggers(payload, 50)


def test_publisher_block_reliable_by_default(fleet_router: str) -> None:
    keys = Keys("pub")
    with open_session(client_config(fleet_router)) as session:
        strict = publisher(session, keys.cmd(0))
        assert strict.congestion_control == zenoh.CongestionControl.BLOCK
        assert strict.reliability == zenoh.Reliability.RELIABLE
        lossy = publisher(session, keys.stats("x"), reliable=False, block=False)
        assert lossy.congestion_control == zenoh.CongestionControl.DROP
        assert lossy.reliability == zenoh.Reliability.BEST_EFFORT
        assert str(strict.key_expr) == keys.cmd(0)
    assert session.is_closed()


def test_long_final_statistics_travel_in_parts_and_come_back_whole(fleet_router: str) -> None:
    """``stats/final/<name>`` longer than a message may be (Zenoh's low-latency transport does not fragment)
    goes in parts through a real router; the launcher's assembler gives the whole payload back, and refuses
    parts that do not belong together."""
    from usvfleet.fleet.wire import FINAL_PART, MAX_MESSAGE_BYTES, FinalParts, WireError, final_parts

    keys = Keys("parts")
    short, long_ = b'{"name": "leader"}', json.dumps({"name": "link", "x": "y" * (5 * MAX_MESSAGE_BYTES)}).encode()
    assert final_parts(short) == [(short, None)]
    parts = final_parts(long_)
    assert len(parts) == 6 and all(len(p) <= MAX_MESSAGE_BYTES for p, _ in parts)
    got: queue.Queue = queue.Queue()
    with open_session(client_config(fleet_router)) as sub_s, open_session(client_config(fleet_router)) as pub_s:
        sub = sub_s.declare_subscriber(keys.stats("final/*"), lambda s: got.put(
            (str(s.key_expr).rsplit("/", 1)[-1], s.payload.to_bytes(),
             None if s.attachment is None else s.attachment.to_bytes())))
        pub = pub_s.declare_publisher(keys.stats("final/link"))
        deadline = time.monotonic() + 10.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.02)
        for name, payload in (("link", long_), ("leader", short)):
            for piece, att in final_parts(payload):
                pub_s.put(keys.stats(f"final/{name}"), piece, attachment=att,
                          congestion_control=zenoh.CongestionControl.BLOCK)
        assembler, whole = FinalParts(), {}
        for _ in range(len(parts) + 1):
            name, payload, att = got.get(timeout=10.0)
            out = assembler.add(name, payload, att)
            if out is not None:
                whole[name] = out
        sub.undeclare()
        pub.undeclare()
    assert whole == {"link": long_, "leader": short}
    bad = FinalParts()
    assert bad.add("link", b"a", FINAL_PART.pack(0, 2)) is None
    for att in (FINAL_PART.pack(1, 3), FINAL_PART.pack(2, 2), FINAL_PART.pack(0, 0), b"\0"):
        with pytest.raises(WireError):
            bad.add("link", b"b", att)
