"""Access control: credentials, the generated ACL, and real sessions against a router that enforces it.

The rule tests open a real router (in this process) with a run's generated access
folder and real client sessions on 127.0.0.1. The fleet test attacks and fuzzes a
running lockstep fleet from sessions the ACL does not admit to the keys they
target, and checks that the run equals the unattacked (in-process) run bit for bit.
"""

from __future__ import annotations

import json
import os
import random
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from conftest import children_of, kill_tree

from usvfleet.config import scenario as S
from usvfleet.fleet.access import (
    ENV_CREDENTIALS,
    AccessError,
    Credentials,
    acl_config,
    generate_access,
    participant_credentials,
    read_credentials,
    router_auth,
)
from usvfleet.fleet.router import open_router
from usvfleet.fleet.transport import Keys, client_config, data_config, free_loopback_port
from usvfleet.inproc import simulate

N = 5
RUN = "acl-test"


# --------------------------------------------------------------------------- the table


def test_vessel_permissions_are_its_own_keys_only():
    k = Keys(RUN)
    p = k.permissions("vessel-2", N)
    assert p["subscribe"] == [k.step(2)]
    assert p["query"] == [k.sense(2)]
    assert set(p["publish"]) == {k.radio_tx(2), k.cmd(2), k.stats("final/vessel-2")}
    for cap in ("subscribe", "query"):
        for key in (k.truth(), k.truth("tick"), k.step(3), k.step(0), k.sense(3), k.radio_tx_all, k.cmd_all,
                    k.all, k.stats()):
            assert not k.allowed("vessel-2", N, cap, key), (cap, key)
    for key in (k.radio_tx(3), k.cmd(3), k.cmd(0), k.truth("tick"), k.step(2), k.step(3),
                k.stats("final/vessel-3"), k.stats("triggers")):  # its trigger events ride on its commands
        assert not k.allowed("vessel-2", N, "publish", key), key
    # only the plant publishes truth, only the link emulator delivers
    for name in Keys.participants(N):
        assert k.allowed(name, N, "publish", k.truth("tick")) == (name == "plant"), name
        assert k.allowed(name, N, "publish", k.step(1)) == (name == "link"), name
    assert k.agent_allowed(k.step(2), 2) and not k.agent_allowed(k.truth(), 2)
    with pytest.raises(ValueError):
        k.permissions("vessel-6", N)
    with pytest.raises(ValueError):
        k.permissions("intruder", N)


def test_acl_is_default_deny_and_names_every_participant():
    acl = acl_config(Keys(RUN), N)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    users = {u for s in acl["subjects"] for u in s["usernames"]}
    assert users == set(Keys.participants(N))
    assert all(r["permission"] == "allow" for r in acl["rules"])
    rule_ids = {r["id"] for r in acl["rules"]}
    assert all(set(p["rules"]) <= rule_ids for p in acl["policies"])


def test_access_folder_is_owner_only_and_fresh_each_time(tmp_path):
    a = generate_access(tmp_path / "acc", RUN, N)
    folder = tmp_path / "acc"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    for f in folder.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    c = read_credentials(folder / "vessel-1.json")
    assert c == a["vessel-1"] and "hidden" in repr(c) and c.password not in repr(c)
    b = generate_access(folder, RUN, N)
    assert b["vessel-1"].password != a["vessel-1"].password
    os.chmod(folder / "vessel-1.json", 0o644)
    with pytest.raises(AccessError, match="readable by other users"):
        read_credentials(folder / "vessel-1.json")


# --------------------------------------------------------------------------- real sessions


@pytest.fixture
def guarded_router(tmp_path):
    """A router enforcing a fresh access folder for run RUN; yields (endpoint, folder)."""
    folder = tmp_path / "access"
    generate_access(folder, RUN, N)
    session, endpoint = open_router("tcp/127.0.0.1:0", access=router_auth(folder))
    try:
        yield endpoint, folder
    finally:
        session.close()


def _open(endpoint: str, creds: Credentials | None, timeout_s: float = 10.0) -> zenoh.Session:
    return zenoh.open(client_config(endpoint, credentials=creds, connect_timeout_s=timeout_s))


def _recorder():
    """(samples seen, their lock, rec): ``rec(tag)`` is a callback noting (tag, key) of every sample."""
    got: list[tuple[str, str]] = []
    lock = threading.Lock()

    def rec(tag):
        def cb(s):
            with lock:
                got.append((tag, str(s.key_expr)))
        return cb

    return got, lock, rec


def test_router_enforces_each_rule(guarded_router):
    endpoint, folder = guarded_router
    k = Keys(RUN)
    got, lock, rec = _recorder()
    sessions = {n: _open(endpoint, participant_credentials(folder, n)) for n in ("plant", "link", "vessel-1",
                                                                                   "vessel-3")}
    # a second session of vessel 1 reads: a session hears its own puts locally, without the router
    sessions["vessel-1-reader"] = _open(endpoint, participant_credentials(folder, "vessel-1"))
    plant, link, v1, v3 = sessions["plant"], sessions["link"], sessions["vessel-1"], sessions["vessel-3"]
    v1r = sessions["vessel-1-reader"]
    try:
        subs = [
            link.declare_subscriber(k.radio_tx_all, rec("link")),
            plant.declare_subscriber(k.cmd_all, rec("plant")),
            v3.declare_subscriber(k.step(3), rec("v3")),
            # vessel 1 tries to read truth and another vessel's data: refused by the router
            v1r.declare_subscriber(k.truth(), rec("v1-truth")),
            v1r.declare_subscriber(k.step(3), rec("v1-other")),
        ]
        served = plant.declare_queryable(k._k("sense", "*"), lambda q: q.reply(q.key_expr, b"m"), complete=True)
        time.sleep(0.5)
        plant.put(k.truth("tick"), b"truth")
        link.put(k.step(3), b"step message of 3")
        v1.put(k.radio_tx(1), b"own")  # allowed
        v1.put(k.cmd(1), b"own")  # allowed
        v1.put(k.radio_tx(3), b"as vessel 3")  # sending as another vessel: refused
        v1.put(k.cmd(3), b"command for 3")  # a command for another vessel: refused
        v1.put(k.step(3), b"bypass the link")  # delivering itself: refused
        v1.put(k.truth("tick"), b"fake truth")  # refused
        time.sleep(0.5)
        own = [r.ok.payload.to_bytes() for r in v1.get(k.sense(1), timeout=3.0) if r.ok is not None]
        other = [r.ok for r in v1.get(k.sense(3), timeout=1.0) if r.ok is not None]
        with lock:
            seen = sorted(got)
        assert ("link", k.radio_tx(1)) in seen and ("plant", k.cmd(1)) in seen
        assert seen.count(("v3", k.step(3))) == 1  # the link's, not vessel 1's
        assert not [g for g in seen if g[0].startswith("v1")], seen  # no truth, nothing of vessel 3
        assert ("link", k.radio_tx(3)) not in seen and ("plant", k.cmd(3)) not in seen
        assert own == [b"m"] and other == []
        for s in subs:
            s.undeclare()
        served.undeclare()
    finally:
        for s in sessions.values():
            s.close()


def test_unauthenticated_or_wrong_password_cannot_connect(guarded_router):
    endpoint, folder = guarded_router
    good = participant_credentials(folder, "vessel-1")
    for creds in (None, Credentials(RUN, "vessel-1", "wrong"), Credentials(RUN, "intruder", good.password)):
        with pytest.raises(zenoh.ZError):
            _open(endpoint, creds, timeout_s=1.0).close()
    _open(endpoint, good).close()  # the right credentials still connect


def test_direct_data_path_listeners_enforce_each_rule(tmp_path):
    """The plant's and the link emulator's data sessions (``fleet.data_path = "direct"``) enforce the ACL.

    Real peer sessions on 127.0.0.1, configured as the fleet configures them: the listening side
    authenticates every connecting vessel and applies the run's default-deny ACL itself.
    """
    folder = tmp_path / "access"
    generate_access(folder, RUN, N)
    k = Keys(RUN)
    plant_ep, link_ep = (f"tcp/127.0.0.1:{free_loopback_port()}" for _ in range(2))
    got, lock, rec = _recorder()
    opened: list[zenoh.Session] = []

    def peer(**kw) -> zenoh.Session:
        opened.append(zenoh.open(data_config(**kw)))
        return opened[-1]

    try:
        plant = peer(listen=plant_ep, credentials=participant_credentials(folder, "plant"), access=router_auth(folder))
        link = peer(listen=link_ep, credentials=participant_credentials(folder, "link"), access=router_auth(folder))
        subs = [plant.declare_subscriber(k.cmd_all, rec("plant")), link.declare_subscriber(k.radio_tx_all, rec("link"))]
        served = plant.declare_queryable(k._k("sense", "*"), lambda q: q.reply(q.key_expr, b"m"), complete=True)
        steps = {i: link.declare_publisher(k.step(i)) for i in (1, 3)}
        v1 = peer(connect=[plant_ep, link_ep], credentials=participant_credentials(folder, "vessel-1"))
        v3 = peer(connect=[plant_ep, link_ep], credentials=participant_credentials(folder, "vessel-3"))
        # a second session of vessel 1 reads (a session hears its own puts locally, without any listener)
        v1r = peer(connect=[plant_ep, link_ep], credentials=participant_credentials(folder, "vessel-1"))
        subs += [v3.declare_subscriber(k.step(3), rec("v3")),
                 v1r.declare_subscriber(k.step(3), rec("v1-other")),  # another vessel's step: refused
                 v1r.declare_subscriber(k.truth(), rec("v1-truth"))]
        # no credentials, and a wrong password: the listener never admits them
        outsiders = [peer(connect=[plant_ep, link_ep]),
                     peer(connect=[plant_ep, link_ep], credentials=Credentials(RUN, "vessel-1", "wrong"))]
        own = [v1.declare_publisher(key) for key in (k.cmd(1), k.radio_tx(1))]
        deadline = time.monotonic() + 10
        while not (all(p.matching_status.matching for p in own) and steps[3].matching_status.matching):
            assert time.monotonic() < deadline, "the vessels did not reach the listeners"
            time.sleep(0.02)
        time.sleep(0.3)
        assert not steps[1].matching_status.matching  # vessel 1's subscription to step 3 is not step 1's
        for p in own:
            p.put(b"own")  # allowed
        v1.put(k.cmd(3), b"command for 3")  # refused
        v1.put(k.radio_tx(3), b"as vessel 3")  # refused
        v1.put(k.step(3), b"bypass the link")  # refused (and a listener never forwards between its peers)
        plant.put(k.truth("tick"), b"truth")
        steps[3].put(b"step message of 3")
        for o in outsiders:
            o.put(k.cmd(1), b"intruder")
            o.put(k.radio_tx(1), b"intruder")
        time.sleep(0.5)
        own_sense = [r.ok.payload.to_bytes() for r in v1.get(k.sense(1), timeout=3.0) if r.ok is not None]
        other_sense = [r.ok for r in v1.get(k.sense(3), timeout=1.0) if r.ok is not None]
        with lock:
            seen = sorted(got)
        assert seen == sorted([("plant", k.cmd(1)), ("link", k.radio_tx(1)), ("v3", k.step(3))]), seen
        assert own_sense == [b"m"] and other_sense == []
        assert all(not list(o.info.peers_zid()) for o in outsiders)
        for sub in subs:
            sub.undeclare()
        served.undeclare()
    finally:
        for session in reversed(opened):
            session.close()


# --------------------------------------------------------------------------- a running fleet, attacked


def _fuzz_keys(k: Keys) -> list[str]:
    """Every key of a run that carries data (radio, commands, clock, on-board, truth, statistics)."""
    out = [k.truth("tick"), k.stats("progress"), k.stats("link"), k.stats("link/total"), k.stats("clock"),
           k.stats("triggers"), k.events,
           k.control_net,
           k.radio_tx(0), k.cmd(0), k.step(0)]
    for i in range(1, N + 1):
        out += [k.radio_tx(i), k.cmd(i), k.step(i), k.sense(i), k.stats(f"final/vessel-{i}")]
    out += [k.stats(f"final/{n}") for n in ("link", "leader", "viz")]
    return out


def _attack_data_path(out: Path, run: dict, keys: Keys, fuzz_keys: list[str], sent: list[int],
                      truth_seen: list[str]) -> None:
    """Forge and fuzz on the plant's and the link emulator's data endpoints (run in a thread)."""
    eps = [run["data_endpoints"]["plant"], run["data_endpoints"]["link"]]
    rng = random.Random(15)
    # both listeners are up once the plant's clock runs (the plant listens before it waits for the link's
    # token, the link before it declares it): connecting earlier only races the listeners' start-up
    log = out / "logs" / "plant.log"
    deadline = time.monotonic() + 90
    while not (log.exists() and "clock started" in log.read_text()):
        assert time.monotonic() < deadline, "the clock did not start"
        time.sleep(0.01)
    with zenoh.open(data_config(connect=eps)) as outsider, \
            zenoh.open(data_config(connect=eps, credentials=participant_credentials(out / "access", "net"))) as fuzzer, \
            zenoh.open(data_config(connect=eps, credentials=participant_credentials(out / "access", "vessel-2"))) as v2:
        deadline = time.monotonic() + 10
        while len(list(fuzzer.info.peers_zid())) < 2 or len(list(v2.info.peers_zid())) < 2:
            assert time.monotonic() < deadline, "the data endpoints did not admit valid credentials"
            time.sleep(0.02)
        sub = v2.declare_subscriber(keys.truth(), lambda s: truth_seen.append(str(s.key_expr)))
        for _ in range(200):  # vessel 2 forges another vessel's radio, command and step message
            v2.put(keys.radio_tx(3), bytes([0x12, 0x34]), attachment=(0).to_bytes(8, "little"))
            v2.put(keys.cmd(3), bytes(28))
            v2.put(keys.step(4), b"\xff" * 48)
        n = 0
        for i in range(20_000):
            payload = rng.randbytes(rng.randint(0, 64))
            (fuzzer if i % 2 else outsider).put(fuzz_keys[i % len(fuzz_keys)], payload)
            n += 1
        sub.undeclare()
        assert not list(outsider.info.peers_zid())  # never admitted
    sent.append(n)


def test_attacked_and_fuzzed_fleet_equals_the_unattacked_run(tmp_path):
    """>= 100,000 random payloads of 0-64 bytes on every key, plus forgeries, from sessions not admitted to them."""
    out = tmp_path / "attacked"
    # long enough that the data-path attack, which connects once the clock runs, is admitted before the
    # run ends: 12 s took under a second in a fast minute, and the data endpoints had closed by then
    duration = 40.0
    argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", "paper", "--duration", str(duration),
            "--out", str(out), "--no-figures", "--quiet", "--no-rrd"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            env={**os.environ, "CI": "true"})
    sent = 0
    data_sent: list[int] = []
    truth_seen: list[str] = []
    try:
        deadline = time.monotonic() + 90
        # start as soon as the run's credentials exist: the attack overlaps start-up and the clock
        while not ((out / "run.json").exists() and (out / "access" / "net.json").exists()):
            assert time.monotonic() < deadline and proc.poll() is None, "run did not start"
            time.sleep(0.02)
        run = json.loads((out / "run.json").read_text())
        keys = Keys(run["run_id"])
        # no password on any child's command line; each child is told where its own file is
        time.sleep(0.5)  # let the children start
        inspected = 0
        for pid in children_of(proc.pid):
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
                env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
            except (FileNotFoundError, ProcessLookupError):
                continue  # it exited since it was listed: nothing left to read
            inspected += 1
            for c in (participant_credentials(out / "access", n) for n in ("plant", "link", "vessel-1")):
                assert c.password.encode() not in cmdline
            # the router reads the access folder itself; the spawner has no session, and the children it
            # forks get their environment through its pipe (/proc/PID/environ shows the spawner's)
            if b"usvfleet.fleet.router" not in cmdline and b"usvfleet.fleet.forkserver" not in cmdline:
                assert any(e.startswith(ENV_CREDENTIALS.encode() + b"=") for e in env)
        assert inspected, "no child of the launcher to inspect"
        # an outsider without credentials is refused at the door
        with pytest.raises(zenoh.ZError):
            _open(run["router"], None, timeout_s=1.0).close()
        rng = random.Random(14)
        fuzz_keys = _fuzz_keys(keys)
        # the direct data path: the plant's and the link emulator's own listeners, attacked the same way
        data_attack = threading.Thread(target=_attack_data_path, args=(out, run, keys, fuzz_keys, data_sent,
                                                                      truth_seen), daemon=True)
        data_attack.start()
        # the "net" user is admitted to the router, but only to query the link control
        with _open(run["router"], participant_credentials(out / "access", "net")) as fuzzer, \
                _open(run["router"], participant_credentials(out / "access", "vessel-2")) as v2:
            sub = v2.declare_subscriber(keys.truth(), lambda s: truth_seen.append(str(s.key_expr)))
            for _ in range(200):  # vessel 2 forges another vessel's radio and command, and a stop marker
                v2.put(keys.radio_tx(3), bytes([0x12, 0x34]), attachment=(0).to_bytes(8, "little"))
                v2.put(keys.cmd(3), bytes(28))
                v2.put(keys.step(4), b"\xff" * 48)
            clock_started_before_fuzz_end = False
            for i in range(100_000):
                if i % 1000 == 0 and not clock_started_before_fuzz_end:
                    log = out / "logs" / "plant.log"
                    clock_started_before_fuzz_end = log.exists() and "clock started" in log.read_text()
                payload = rng.randbytes(rng.randint(0, 64))
                attachment = rng.randbytes(rng.choice((0, 8, 16))) if i % 2 else None
                fuzzer.put(fuzz_keys[i % len(fuzz_keys)], payload, attachment=attachment)
                sent += 1
            fuzz_done_during_run = proc.poll() is None and clock_started_before_fuzz_end
            sub.undeclare()
        data_attack.join(60)
        assert not data_attack.is_alive(), "the attack on the data path did not end"
        _, err = proc.communicate(timeout=240)
        code = proc.returncode
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    err = err.decode()
    assert sent >= 100_000
    assert data_sent and data_sent[0] >= 20_000, data_sent
    assert code == 0, err[-3000:]
    assert truth_seen == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    ref = simulate(S.load("paper").with_overrides(duration_s=duration)).summary
    for i in range(1, N + 1):
        assert summary[str(i)]["trigger_times_s"] == ref[str(i)]["trigger_times_s"], i
        assert summary[str(i)]["messages_sent"] == ref[str(i)]["messages_sent"]
        assert summary[str(i)]["malformed_rx"] == 0  # nothing of the attack reached a vessel
    assert summary["transport"]["tx_unknown_sender"] == 0 and summary["transport"]["tx_malformed"] == 0
    simulate(S.load("paper").with_overrides(duration_s=duration), tmp_path / "ref")
    za, zb = np.load(out / "timeseries.npz"), np.load(tmp_path / "ref" / "timeseries.npz")
    assert np.abs(za["positions"] - zb["positions"]).max() <= 1e-9
    assert za["positions"].shape == zb["positions"].shape
    print(f"fuzz: {sent} payloads on {len(fuzz_keys)} keys; finished while the clock ran: {fuzz_done_during_run}")
