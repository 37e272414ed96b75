"""A fleet across hosts: Linux network namespaces joined by veth pairs, the README's recipe.

Each "host" is a network namespace with one veth end on a private test subnet
(10.213.12.0/24, which exists only inside the namespaces made here); the other
ends sit on a bridge in a hub namespace. Nothing is added to the machine's own
network namespace. Every namespace is deleted at the end, also on failure.
Where namespaces cannot be made (no privileges, no ``ip``), the tests skip
with that reason.

* three hosts, one router: the router on host A, plant + link + leader and
  two vessels on host B, three vessels on host C, which fetches the scenario
  from the plant's launcher; the run equals the in-process run bit for bit.
* two routers peering (one per host) and a link drop: host B runs its router,
  the plant, the link emulator and the leader; host C runs a router that peers
  with B's, and all the vessels; C's veth goes down for 3 s in the middle of
  the lockstep run, which rides it out (the lease across hosts is longer than
  the outage) and still equals the in-process run bit for bit.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import children_of

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.inproc import simulate

pytestmark = pytest.mark.fleet

SUBNET = "10.213.12"
RUN_TIMEOUT_S = 180
DURATION_S = 4.0


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=False)


class Hosts:
    """Network namespaces ``<tag>-<name>`` on one bridge; ``exec_argv`` runs a command in one."""

    def __init__(self, tag: str) -> None:
        self.tag = tag
        self.hub = f"{tag}-hub"
        self.made: list[str] = []
        self.addr: dict[str, str] = {}
        self.procs: list[subprocess.Popen] = []

    def _must(self, *args: str) -> None:
        r = _ip(*args)
        if r.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip()}")

    def make_hub(self) -> None:
        self._must("netns", "add", self.hub)
        self.made.append(self.hub)
        self._must("-n", self.hub, "link", "set", "lo", "up")
        self._must("-n", self.hub, "link", "add", "br0", "type", "bridge")
        self._must("-n", self.hub, "link", "set", "br0", "up")

    def add(self, name: str, octet: int) -> str:
        ns = f"{self.tag}-{name}"
        self._must("netns", "add", ns)
        self.made.append(ns)
        self._must("-n", ns, "link", "set", "lo", "up")
        self._must("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"to-{name}", "netns", self.hub)
        self._must("-n", self.hub, "link", "set", f"to-{name}", "master", "br0", "up")
        self._must("-n", ns, "addr", "add", f"{SUBNET}.{octet}/24", "dev", "eth0")
        self._must("-n", ns, "link", "set", "eth0", "up")
        self.addr[name] = f"{SUBNET}.{octet}"
        return self.addr[name]

    def link(self, name: str, up: bool) -> None:
        self._must("-n", f"{self.tag}-{name}", "link", "set", "eth0", "up" if up else "down")

    def start(self, name: str, argv: list[str], log: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
        fh = open(log, "wb")  # noqa: SIM115 - closed in stop_all
        proc = subprocess.Popen(["ip", "netns", "exec", f"{self.tag}-{name}", *argv], stdout=fh,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                env={**os.environ, "CI": "true", **(env or {})})
        proc._log = fh  # type: ignore[attr-defined]
        self.procs.append(proc)
        return proc

    def stop_all(self) -> list[int]:
        """SIGTERM, then SIGKILL, every process group started here (and the launchers' children); return leftovers."""
        groups = set()
        for proc in self.procs:
            groups.add(proc.pid)
            for pid in children_of(proc.pid):
                try:
                    groups.add(os.getpgid(pid))
                except OSError:
                    pass
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for g in groups:
                try:
                    os.killpg(g, sig)
                except OSError:
                    pass
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and any(p.poll() is None for p in self.procs):
                time.sleep(0.05)
        for proc in self.procs:
            proc._log.close()  # type: ignore[attr-defined]
        return [pid for p in self.procs for pid in children_of(p.pid)]

    def remove(self) -> None:
        for ns in reversed(self.made):
            _ip("netns", "del", ns)
        self.made.clear()


@pytest.fixture
def hosts():
    if shutil.which("ip") is None:
        pytest.skip("network namespaces cannot be made here: no 'ip' command")
    tag = f"uf{os.getpid() % 100000}"
    h = Hosts(tag)
    try:
        h.make_hub()
    except RuntimeError as err:
        h.remove()
        pytest.skip(f"network namespaces cannot be made here: {err}")
    try:
        yield h
    finally:
        leftovers = h.stop_all()
        h.remove()
        left_ns = [ns for ns in _ip("netns", "list").stdout.split() if ns.startswith(tag + "-")]
        assert not left_ns, f"namespaces left behind: {left_ns}"
        assert not leftovers, f"processes left behind: {leftovers}"


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "usvfleet.cli", "run", "--no-figures", "--quiet", *args]


def _access(tmp_path: Path, run_id: str) -> Path:
    """The run's access folder (credentials + ACL), made once and shared by every host, as the README says."""
    folder = tmp_path / f"access-{run_id}"
    subprocess.run([sys.executable, "-m", "usvfleet.cli", "access", "init", "--scenario", "paper", "--run-id", run_id,
                    "--out", str(folder)], check=True, capture_output=True, timeout=60)
    return folder


def _router(listen: str, *connect: str, access: Path | None) -> list[str]:
    """A router enforcing the run's access folder, or (``access=None``) an open one: peering routers run open."""
    argv = [sys.executable, "-m", "usvfleet.fleet.router", "--listen", listen, "--allow-remote",
            *(["--access", str(access)] if access is not None else ["--no-access-control"])]
    for c in connect:
        argv += ["--connect", c]
    return argv


def _wait(proc: subprocess.Popen, log: Path) -> int:
    try:
        return proc.wait(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"launcher did not finish in {RUN_TIMEOUT_S} s:\n{log.read_text()[-3000:]}") from None


def _wait_text(path: Path, text: str, timeout_s: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not (path.exists() and text in path.read_text(errors="replace")):
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process exited ({proc.returncode}) before {text!r} in {path}")
        assert time.monotonic() < deadline, f"{text!r} not in {path} after {timeout_s} s"
        time.sleep(0.05)


def _assert_equals_inprocess(plant_out: Path, tmp_path: Path, duration_s: float = DURATION_S) -> dict:
    summary = json.loads((plant_out / "summary.json").read_text())
    assert summary["status"] == "completed", summary.get("error")
    sc = S.load("paper").with_overrides(duration_s=duration_s)
    ref = simulate(sc, tmp_path / "inproc")
    assert summary["steps"] == round(duration_s / sc.dt_s)
    fleet_ts = np.load(plant_out / "timeseries.npz")
    ref_ts = np.load(tmp_path / "inproc" / "timeseries.npz")
    assert np.array_equal(fleet_ts["positions"], ref_ts["positions"])  # bit for bit
    assert np.array_equal(fleet_ts["headings"], ref_ts["headings"])
    for i in summary["vessel_ids"]:
        assert summary[str(i)]["trigger_times_s"] == ref.summary[str(i)]["trigger_times_s"]
        assert summary[str(i)]["messages_sent"] == ref.summary[str(i)]["messages_sent"]
    assert summary["network"]["total"] == ref.summary["network"]["total"]
    assert summary["transport"]["tx_late"] == 0 and summary["transport"]["tx_malformed"] == 0
    return summary


def test_three_hosts_one_router(hosts: Hosts, tmp_path: Path) -> None:
    a = hosts.add("a", 1)
    hosts.add("b", 2)
    hosts.add("c", 3)
    router = f"tcp/{a}:7447"
    access = _access(tmp_path, "mh3")
    hosts.start("a", _router(router, access=access), tmp_path / "router.log")
    _wait_text(tmp_path / "router.log", "READY", 30)
    run = ["--router", router, "--allow-remote", "--run-id", "mh3", "--access", str(access)]
    plant = hosts.start("b", _cli("--scenario", "paper", "--duration", str(DURATION_S), *run,
                                  "--only", "plant,link,leader,vessel-1,vessel-2", "--out", str(tmp_path / "b")),
                        tmp_path / "b.log")
    vessels = hosts.start("c", _cli("--fetch-scenario", *run, "--only", "vessel-3,vessel-4,vessel-5",
                                    "--out", str(tmp_path / "c")), tmp_path / "c.log")
    assert _wait(plant, tmp_path / "b.log") == 0, (tmp_path / "b.log").read_text()[-3000:]
    assert _wait(vessels, tmp_path / "c.log") == 0, (tmp_path / "c.log").read_text()[-3000:]
    summary = _assert_equals_inprocess(tmp_path / "b", tmp_path)
    # host C ran exactly its vessels, from the scenario it fetched
    assert sorted(p.name for p in (tmp_path / "c" / "logs").glob("vessel-*.log")) == \
        ["vessel-3.log", "vessel-4.log", "vessel-5.log"]
    assert S.load(tmp_path / "c" / "scenario.toml") == S.load(tmp_path / "b" / "scenario.toml")
    assert set(summary["processes"]) >= {"link", "leader", "vessel-1", "vessel-5"}


def test_two_routers_peering_ride_out_a_link_drop(hosts: Hosts, tmp_path: Path) -> None:
    b = hosts.add("b", 2)
    c = hosts.add("c", 3)
    router_b, router_c = f"tcp/{b}:7447", f"tcp/{c}:7447"
    # access control does not span peering routers yet (a router has no user name on the link it opened
    # to its peer, so the peer's traffic matches no subject): the two routers run open, the launchers still
    # run without credentials (--no-access-control)
    hosts.start("b", _router(router_b, access=None), tmp_path / "router-b.log")
    hosts.start("c", _router(router_c, router_b, access=None), tmp_path / "router-c.log")
    _wait_text(tmp_path / "router-b.log", "READY", 30)
    _wait_text(tmp_path / "router-c.log", "READY", 30)
    # longer than the others: the outage must begin while the clock runs (4 s of simulation can take
    # less than a second of clock)
    duration_s = 20.0
    plant = hosts.start("b", _cli("--scenario", "paper", "--duration", str(duration_s), "--router", router_b,
                                  "--allow-remote", "--run-id", "mh2", "--no-access-control", "--only", "plant,link,leader",
                                  "--out", str(tmp_path / "b")), tmp_path / "b.log")
    vessels = hosts.start("c", _cli("--fetch-scenario", "--router", router_c, "--allow-remote", "--run-id", "mh2", "--no-access-control",
                                    "--only", "vessels", "--out", str(tmp_path / "c")), tmp_path / "c.log")
    _wait_text(tmp_path / "b" / "logs" / "plant.log", "clock started", 120, plant)
    outage_s = 3.0
    hosts.link("c", up=False)
    try:
        time.sleep(outage_s)
        finished_during_outage = (tmp_path / "b" / "summary.json").exists()
    finally:
        hosts.link("c", up=True)
    assert not finished_during_outage, "the run ended before the link came back: the outage was not mid-run"
    assert _wait(plant, tmp_path / "b.log") == 0, (tmp_path / "b.log").read_text()[-3000:]
    assert _wait(vessels, tmp_path / "c.log") == 0, (tmp_path / "c.log").read_text()[-3000:]
    _assert_equals_inprocess(tmp_path / "b", tmp_path, duration_s)
    plant_info = json.loads((tmp_path / "b" / "plant.json").read_text())
    assert plant_info["wall_s"] >= outage_s  # the clock phase waited through the outage


def test_cut_off_vessel_host_fails_by_name(hosts: Hosts, tmp_path: Path) -> None:
    """A link down for longer than the lease: both launchers fail with a named cause instead of hanging."""
    b = hosts.add("b", 2)
    hosts.add("c", 3)
    router_b = f"tcp/{b}:7447"
    # a short lease and grace keep the test short (the defaults are 15 s and 10 s)
    fast = {D.ENV_OVERRIDES: json.dumps({"fleet.remote_lease_ms": 2000, "fleet.lost_grace_s": 2.0})}
    access = _access(tmp_path, "mhcut")
    hosts.start("b", _router(router_b, access=access), tmp_path / "router-b.log", fast)
    _wait_text(tmp_path / "router-b.log", "READY", 30)
    plant = hosts.start("b", _cli("--scenario", "paper", "--duration", "60", "--router", router_b, "--allow-remote",
                                  "--access", str(access), "--run-id", "mhcut", "--only", "plant,link,leader", "--out", str(tmp_path / "b")),
                        tmp_path / "b.log", fast)
    vessels = hosts.start("c", _cli("--fetch-scenario", "--router", router_b, "--allow-remote", "--run-id", "mhcut", "--access", str(access),
                                    "--only", "vessels", "--out", str(tmp_path / "c")), tmp_path / "c.log", fast)
    _wait_text(tmp_path / "b" / "logs" / "plant.log", "clock started", 120, plant)
    hosts.link("c", up=False)  # and it stays down
    code_b = _wait(plant, tmp_path / "b.log")
    code_c = _wait(vessels, tmp_path / "c.log")
    assert code_b == 1 and code_c == 1
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["status"] == "failed" and "lost" in summary["error"]
    # host C names why: its session lost the router, or a vessel's sensing query found no plant
    c_log = (tmp_path / "c.log").read_text()
    assert "this host has been cut off from the router" in c_log or "no sensing reply from the plant" in c_log, c_log
