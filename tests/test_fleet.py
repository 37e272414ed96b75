"""Fleet runtime: real OS processes, real Zenoh sessions on 127.0.0.1.

Every test runs ``usvfleet run`` as a subprocess in its own process group,
bounds it in time, and checks afterwards that none of the processes it started
is left (children are found by the ``USVFLEET_PARENT_PID`` the launcher gives them).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from conftest import assert_no_leftovers, children_of, finish, kill_tree, start_run

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.fleet.access import participant_credentials
from usvfleet.fleet.router import wait_ready_file
from usvfleet.fleet.supervisor import ProcessGroup
from usvfleet.fleet.trace import STAGES, chain_latency
from usvfleet.fleet.transport import Keys, client_config, data_config
from usvfleet.fleet.wire import CMD
from usvfleet.inproc import simulate

pytestmark = pytest.mark.fleet

def clock_started(out: Path) -> bool:
    log = out / "logs" / "plant.log"
    return log.exists() and "clock started" in log.read_text()


def child_pid(out: Path, name: str) -> int | None:
    """PID of the run's process ``name`` as the launcher recorded it (forked children share a command line)."""
    try:
        return json.loads((out / "logs" / "pids.json").read_text()).get(name)
    except (OSError, ValueError):
        return None


def wait_for(pred, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def lockstep_runs(tmp_path_factory) -> tuple[Path, Path]:
    """Two lockstep fleet runs of the paper scenario with one seed (10 s simulated).

    The first takes the defaults: the direct data path, measurements known ahead with the step message. The
    second sends every message through the router (``fleet.data_path = "router"``) and queries every
    measurement (``fleet.sense_in_step = false``): the two must be identical.
    """
    outs = []
    for n, data_path in enumerate(("direct", "router")):
        out = tmp_path_factory.mktemp(f"fleet{n}")
        proc = start_run(out, defaults={"fleet.data_path": data_path, "fleet.sense_in_step": data_path == "direct"})
        code, _, err = finish(proc)
        assert code == 0, err[-3000:]
        assert_no_leftovers(proc.pid)
        outs.append(out)
    return outs[0], outs[1]


def test_fleet_equals_inprocess(lockstep_runs, tmp_path):
    fleet_dir, _ = lockstep_runs
    sc = S.load("paper").with_overrides(duration_s=10.0)
    ref = simulate(sc, tmp_path / "inproc")
    fleet = json.loads((fleet_dir / "summary.json").read_text())
    assert fleet["runtime"] == "fleet" and fleet["status"] == "completed"
    assert fleet["steps"] == 1000
    za = np.load(fleet_dir / "timeseries.npz")
    zb = np.load(tmp_path / "inproc" / "timeseries.npz")
    assert za["positions"].shape == zb["positions"].shape
    assert np.abs(za["positions"] - zb["positions"]).max() <= 1e-9
    assert np.abs(za["headings"] - zb["headings"]).max() <= 1e-9
    for i in range(1, 6):
        assert fleet[str(i)]["trigger_times_s"] == ref.summary[str(i)]["trigger_times_s"]
        assert fleet[str(i)]["triggers"] > 5
        assert fleet[str(i)]["messages_sent"] == ref.summary[str(i)]["messages_sent"]
        assert fleet[str(i)]["bits_sent"] == 10 * fleet[str(i)]["messages_sent"]
        # the paper's scheme knows every sensing a step ahead (step 0 included): no query, none in vain
        assert fleet[str(i)]["sensed_in_step"] == fleet[str(i)]["triggers"] and fleet[str(i)]["sense_queries"] == 0
        assert fleet[str(i)]["sensed_unused"] == 0
    assert fleet["network"]["total"]["sent"] == ref.summary["network"]["total"]["sent"]
    assert fleet["network"]["total"]["delivered"] == fleet["network"]["total"]["sent"]  # ideal links
    assert fleet["transport"]["tx_late"] == 0 and fleet["transport"]["tx_malformed"] == 0
    # nothing lost below the emulator: every delivery the link made reached its vessel
    assert sum(fleet[str(i)]["rx_received"] for i in range(1, 6)) == fleet["transport"]["rx_published"]
    assert fleet["transport"]["rx_published"] <= fleet["network"]["total"]["delivered"]


def test_two_lockstep_runs_identical(lockstep_runs):
    """Same scenario and seed, direct data path and through the router, measurements with the step message
    and by query: identical runs."""
    assert [json.loads((d / "run.json").read_text())["data_path"] for d in lockstep_runs] == ["direct", "router"]
    a, b = (json.loads((d / "summary.json").read_text()) for d in lockstep_runs)
    # the second run queried every measurement the first had with its step messages
    for i in a["vessel_ids"]:
        va, vb = a[str(i)], b[str(i)]
        assert (va["sensed_in_step"], va["sense_queries"]) == (va["triggers"], 0)
        assert (vb["sensed_in_step"], vb["sense_queries"]) == (0, va["triggers"])
        for v in (va, vb):
            del v["sensed_in_step"], v["sense_queries"]
    volatile = {"wall_s", "plant_wall_s", "realtime_factor", "processes", "timeline_s"}  # wall-clock figures
    assert {k: v for k, v in a.items() if k not in volatile} == {k: v for k, v in b.items() if k not in volatile}
    assert (lockstep_runs[0] / "radio.csv").read_text() == (lockstep_runs[1] / "radio.csv").read_text()


def test_processes_report_clock_phase_cpu_and_deliveries_per_step(lockstep_runs):
    summary = json.loads((lockstep_runs[0] / "summary.json").read_text())
    procs = summary["processes"]
    n = len(summary["vessel_ids"])
    names = ("router", "spawner", "launcher", "plant", "link", "leader", "viz",
             *(f"vessel-{i}" for i in range(1, n + 1)))
    for name in names:
        p = procs[name]
        assert p["cpu_clock_s"] is not None and p["cpu_clock_s"] >= 0.0, name
        assert p["cpu_s"] >= p["cpu_clock_s"] and p["cpu_startup_shutdown_s"] >= 0.0, name
    fleet = procs["fleet"]
    assert fleet["complete"] and fleet["steps"] == summary["steps"]
    # one tick to the link, one step message and one command per vessel: 2N + 1, plus the viewer's frame
    # every few steps, the leader's wake-ups at its broadcasts only, the radio messages, sensing queries and
    # statistics that exist
    assert 2 * n + 1 <= fleet["deliveries_per_step"] < 2 * n + 3
    # the leader is woken at its broadcast steps only, and at least every fleet.leader_lookahead_s
    horizon = round(D.get("fleet.leader_lookahead_s") / summary["dt_s"])
    sent = summary["leader"]["messages_sent"]
    assert sent <= summary["leader"]["wake_ups"] <= sent + summary["steps"] // horizon + 1 < summary["steps"] / 2
    for i in range(1, n + 1):  # a vessel gets one step message per step, plus its sensing replies
        got = procs[f"vessel-{i}"]["deliveries_clock"]
        assert summary["steps"] <= got <= summary["steps"] + 2 * summary[str(i)]["triggers"]
    assert set(summary["timeline_s"]) >= {"clock_start", "clock_stop", "shut_down"}


def test_agents_never_subscribe_to_truth(lockstep_runs):
    summary = json.loads((lockstep_runs[0] / "summary.json").read_text())
    run = json.loads((lockstep_runs[0] / "run.json").read_text())
    keys = Keys(run["run_id"])
    truth = zenoh.KeyExpr(keys.truth())
    for i in range(1, 6):
        declared = summary["processes"][f"vessel-{i}"]["declared_keys"]
        assert keys.step(i) in declared and keys.sense(i) in declared
        for key in declared:
            assert keys.agent_allowed(key, i), key
            assert not zenoh.KeyExpr(key).intersects(truth), key
            assert "truth" not in key
    # the link emulator, by contrast, reads truth (position-coupled links)
    assert keys.truth("tick") in summary["processes"]["link"]["declared_keys"]


def test_kill_one_agent_mid_run(tmp_path):
    out = tmp_path / "killed"
    proc = start_run(out, duration=600.0)
    try:
        wait_for(lambda: clock_started(out), 90, "clock start")
        launcher = proc.pid

        def vessel3() -> int | None:
            pid = child_pid(out, "vessel-3")
            return pid if pid in children_of(launcher) else None

        wait_for(lambda: vessel3() is not None, 60, "vessel-3")
        time.sleep(2.0)  # let the clock run
        os.kill(vessel3(), signal.SIGKILL)
        code, _, err = finish(proc, 120)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 1
    assert "vessel-3" in err and "SIGKILL" in err
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "vessel-3" in summary["error"]
    assert summary["steps"] > 0  # what was recorded so far is kept
    assert (out / "timeseries.npz").exists()
    assert summary["3"].get("lost") is True


def test_sigint_stops_cleanly_and_keeps_results(tmp_path):
    out = tmp_path / "interrupted"
    proc = start_run(out, duration=600.0)
    try:
        wait_for(lambda: clock_started(out), 90, "clock start")
        time.sleep(2.0)
        os.kill(proc.pid, signal.SIGINT)  # what Ctrl-C sends to the launcher
        code, _, err = finish(proc, 120)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 130, err[-2000:]
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert (out / "timeseries.npz").exists()


def test_invalid_scenario_exits_2_before_any_process(tmp_path):
    bad = tmp_path / "bad.toml"
    text = S.load("paper").to_toml().replace("levels = 31", "levels = 30")
    bad.write_text(text)
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--scenario", str(bad), "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "quantizer.levels" in proc.stderr and "odd" in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("data_path", ["router", "direct"])
def test_malformed_radio_payload_is_counted_and_dropped(tmp_path, data_path):
    """A faulty participant's garbage is counted and dropped, on either data path.

    Through the router a faulty link emulator's step messages reach the vessels; on the direct path
    a vessel hears only the real link emulator's session, so only the faulty vessel's commands (sent
    to the plant's data endpoint with that vessel's credentials) are tried there.
    """
    out = tmp_path / "malformed"
    # 40 s: the faulty participant's messages must come while the clock runs (20 s took about 1.5 s of
    # clock in a fast minute, about what the router variant needs)
    proc = start_run(out, duration=40.0, defaults={"fleet.data_path": data_path})
    try:
        wait_for(lambda: (out / "run.json").exists(), 60, "run.json")
        run = json.loads((out / "run.json").read_text())
        assert run["data_path"] == data_path
        keys = Keys(run["run_id"])
        wait_for(lambda: clock_started(out), 90, "clock start")
        # a faulty participant (it holds the credentials the ACL admits on those keys)
        access = out / "access"
        if data_path == "router":
            with zenoh.open(client_config(run["router"], credentials=participant_credentials(access, "link"))) as s:
                time.sleep(1.0)
                for _ in range(5):  # truncated step messages: rejected before decoding
                    s.put(keys.step(1), b"\xff\xff\xff")
                s.put(keys.step(2), b"short")  # malformed step message
                time.sleep(0.5)
        vessel3 = participant_credentials(access, "vessel-3")
        config = (client_config(run["router"], credentials=vessel3) if data_path == "router"
                  else data_config(connect=[run["data_endpoints"]["plant"]], credentials=vessel3))
        with zenoh.open(config) as s:
            pub = s.declare_publisher(keys.cmd(3))
            wait_for(lambda: pub.matching_status.matching, 10, "the plant's command subscription")
            # a faulty vessel's commands: not finite / announcing more than one transmission / unknown flags
            pub.put(CMD.pack(10**9, float("nan"), 0.0, 0, 0, 0, 0))
            pub.put(CMD.pack(10**9 + 1, 0.0, 0.0, 7, 0, 0, 0))
            pub.put(CMD.pack(10**9 + 2, 0.0, 0.0, 0, 0x80, 0, 0))
            time.sleep(0.5)
        code, _, err = finish(proc)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 0, err[-2000:]
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    if data_path == "router":
        assert summary["1"]["malformed_rx"] >= 5
        assert summary["2"]["malformed_rx"] >= 1
    assert json.loads((out / "plant.json").read_text())["malformed_rx"] == 3
    assert summary["status"] == "completed"


def test_progress_line_ends_with_the_runs_radio_totals(tmp_path):
    """Without --quiet the launcher prints progress from the link emulator's totals (stats/link/total, every
    0.5 s of wall time); its last line carries the run's own totals, not the last progress message's."""
    out = tmp_path / "progress"
    argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", "paper", "--duration", "8", "--out", str(out),
            "--no-figures"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            env={**os.environ, "CI": "true"})
    code, _, err = finish(proc)
    assert code == 0, err[-3000:]
    assert_no_leftovers(proc.pid)
    total = json.loads((out / "summary.json").read_text())["network"]["total"]
    lines = [line for line in err.replace("\r", "\n").splitlines() if "radio sent" in line]
    assert lines and lines[-1].startswith("t=   8.00/8 s")
    assert f"radio sent {total['sent']} ({total['bits_offered']} bit)" in lines[-1] and total["sent"] > 0


def test_final_statistics_of_a_large_fleet_reach_the_summary(tmp_path):
    """50 vessels that all see the leader: the link emulator's final statistics (the counters of 148 links,
    longer than one Zenoh low-latency message may be: they used to be lost) arrive in parts, so the summary
    has the run's radio counters and the launcher does not wait for them in vain."""
    from usvfleet.config.formations import generate
    from usvfleet.fleet.wire import MAX_MESSAGE_BYTES

    scenario = tmp_path / "line50.toml"
    sc = generate("line", 50, duration_s=1.0)
    scenario.write_text(sc.to_toml())
    out = tmp_path / "large"
    proc = start_run(out, "--no-rrd", scenario=str(scenario), duration=1.0)
    code, _, err = finish(proc)
    assert code == 0, err[-3000:]
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    links = summary["network"]["links"]
    assert len(links) == len(S.resolve(sc).vessels) + 2 * 49 and summary["network"]["total"]["sent"] > 0
    assert len(json.dumps(summary["network"])) > MAX_MESSAGE_BYTES  # it needed parts
    assert "link" in summary["processes"] and summary["malformed_stats"] == 0


def test_paced_mode_reports_realtime_factor(tmp_path, monkeypatch):
    out = tmp_path / "paced"
    monkeypatch.setenv("USVFLEET_DEFAULTS", json.dumps({"fleet.trace_steps": True}))
    proc = start_run(out, "--clock", "paced", "--speed", "2", duration=4.0)
    code, _, err = finish(proc)
    assert code == 0, err[-2000:]
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["clock"] == "paced" and summary["speed"] == 2.0
    assert summary["steps"] == 400
    assert summary["realtime_factor"] > 0.5  # paced at 2x: it cannot run much faster than asked
    assert summary["realtime_factor"] < 2.5
    assert summary["late_steps"] is not None and 0 <= summary["late_steps"] <= 400
    assert sum(summary[str(i)]["triggers"] for i in range(1, 6)) > 10
    # fleet.trace_steps: each stage of the chain plant -> link -> vessels -> plant comes after the one before
    chain = chain_latency(out, 5)
    assert chain["steps"]["count"] > 200
    p50 = {label: chain[label]["p50"] for label, *_ in STAGES}
    assert 0 <= p50["link has the tick"] <= p50["link has sent every step message"]
    assert p50["link has the tick"] <= p50["first vessel has its step"] <= p50["last vessel has its step"]
    assert p50["last vessel has its step"] <= p50["last vessel has sent its command"] <= p50["plant has the last command"]


def test_two_launchers_share_one_router_like_two_hosts(tmp_path):
    """The multi-host recipe on loopback: one access folder, a router enforcing it, two launchers."""
    access = tmp_path / "access"
    base = [sys.executable, "-m", "usvfleet.cli"]
    r = subprocess.run([*base, "access", "init", "--scenario", "paper", "--run-id", "twohosts", "--out", str(access)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    with ProcessGroup(tmp_path / "router-logs", grace_s=2.0) as group:
        ready = tmp_path / "router-ready.json"
        group.spawn("router", [sys.executable, "-m", "usvfleet.fleet.router", "--listen", "tcp/127.0.0.1:0",
                               "--ready-file", str(ready), "--access", str(access)])
        router = str(wait_ready_file(ready, timeout_s=15.0)["endpoint"])
        common = ["--duration", "3", "--router", router, "--access", str(access), "--run-id", "twohosts",
                  "--no-figures", "--quiet"]
        vessels = subprocess.Popen([*base, "run", "--scenario", "paper", *common, "--only", "vessels",
                                    "--out", str(tmp_path / "b")],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        plant = subprocess.Popen([*base, "run", "--scenario", "paper", *common, "--only", "plant,link,leader",
                                  "--out", str(tmp_path / "a")],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        code_a, _, err_a = finish(plant)
        code_b, _, err_b = finish(vessels)
    assert code_a == 0, err_a[-2000:]
    assert code_b == 0, err_b[-2000:]
    assert_no_leftovers(plant.pid)
    assert_no_leftovers(vessels.pid)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    ref = simulate(S.load("paper").with_overrides(duration_s=3.0)).summary
    for i in range(1, 6):
        assert summary[str(i)]["trigger_times_s"] == ref[str(i)]["trigger_times_s"]


def test_router_without_access_folder_is_refused(tmp_path):
    r = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--router", "tcp/127.0.0.1:7447",
                        "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--access" in r.stderr
    assert not (tmp_path / "x").exists()


def test_only_without_router_is_refused(tmp_path):
    r = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--only", "vessels", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--router" in r.stderr


IMPAIRED = """
[network]
profile = "lossy"

[network.default]
delay_s = 0.03
jitter_s = 0.01
overhead_bits = 48
rate_bps = 2000.0
queue_limit = 4
queue_policy = "latest"

[[network.schedule]]
at_s = 2.0
action = "partition"
groups = [[0, 1, 2, 4], [3, 5]]

[[network.schedule]]
at_s = 4.0
action = "heal"
"""


def _impaired_paper(tmp_path) -> Path:
    """The paper scenario with the IMPAIRED network, written to ``tmp_path/impaired.toml``."""
    base = S.load("paper").to_toml()
    assert "[network]" in base
    f = tmp_path / "impaired.toml"
    f.write_text(base[: base.index("[network]")] + IMPAIRED)
    return f


def _lockstep_fleet(out: Path, scenario_file: Path, duration_s: float) -> dict:
    """``summary.json`` of a lockstep fleet run of ``scenario_file`` into ``out`` that ended cleanly."""
    proc = start_run(out, "--scenario", str(scenario_file), duration=duration_s)
    code, _, err = finish(proc)
    assert code == 0, err[-3000:]
    assert_no_leftovers(proc.pid)
    return json.loads((out / "summary.json").read_text())


def test_fleet_equals_inprocess_under_impairments(tmp_path):
    f = _impaired_paper(tmp_path)
    sc = S.load(f).with_overrides(duration_s=6.0)
    ref = simulate(sc, tmp_path / "inproc")
    out = tmp_path / "fleet"
    fleet = _lockstep_fleet(out, f, 6.0)
    tot = fleet["network"]["total"]
    assert tot["dropped"]["partition"] > 0 and sum(tot["dropped"].values()) > tot["dropped"]["partition"]
    # every delivery the link made reached its vessel; what the model marked delivered
    # but was still in flight at the last step is the only difference
    assert sum(fleet[str(i)]["rx_received"] for i in range(1, 6)) == fleet["transport"]["rx_published"]
    in_flight = tot["delivered"] + tot["duplicated"] - fleet["transport"]["rx_published"]
    assert 0 <= in_flight <= 20
    assert (out / "radio.csv").read_text() == (tmp_path / "inproc" / "radio.csv").read_text()  # message by message
    for i in range(1, 6):
        assert fleet[str(i)]["trigger_times_s"] == ref.summary[str(i)]["trigger_times_s"]
    za, zb = np.load(out / "timeseries.npz"), np.load(tmp_path / "inproc" / "timeseries.npz")
    assert np.abs(za["positions"] - zb["positions"]).max() <= 1e-9
    assert any("partition" in e["text"] for e in fleet["events"])


def test_fleet_equals_inprocess_with_the_change_code_and_requests(tmp_path):
    """coding = "change" (1/3/10-bit messages, per-message airtime) under loss, corruption and a partition,
    with self-triggered-lt's requests (several messages of a vessel in one step), and noisy sensing: the
    measurements taken in advance (fleet.sense_in_step) and the queries draw the noise in the same order."""
    f = _impaired_paper(tmp_path)
    sc = S.load(f)
    net = sc.network.model_dump(mode="json")
    net["default"].update(corrupt=0.05, rate_bps=300.0)  # airtime of 49, 51 or 58 bits: the queue sees the size
    sc = sc.with_overrides(duration_s=5.0, network=net, communication={
        **sc.communication.model_dump(), "strategy": "self-triggered-lt", "coding": "change"},
        sensing={**sc.sensing.model_dump(), "noise_std_m": 0.05})
    f.write_text(sc.to_toml())
    ref = simulate(sc, tmp_path / "inproc")
    assert sum(ref.summary[str(i)]["requests_sent"] for i in range(1, 6)) > 0
    out = tmp_path / "fleet"
    fleet = _lockstep_fleet(out, f, 5.0)
    assert fleet["transport"]["tx_unframed"] == 0
    radio = (out / "radio.csv").read_text()
    assert radio == (tmp_path / "inproc" / "radio.csv").read_text()  # message by message, bits included
    sizes = {int(line.split(",")[4]) - 48 for line in radio.splitlines()[1:]}
    assert {1, 3, 10} <= sizes <= {1, 3, 10}
    assert "corrupt-wrong-index" in radio
    for i in range(1, 6):
        for key in ("trigger_times_s", "bits_sent", "messages_sent", "requests_sent", "requests_received",
                    "change_full_sent", "change_desyncs_rx", "change_ignored_rx"):
            assert fleet[str(i)][key] == ref.summary[str(i)][key], (i, key)
    assert sum(fleet[str(i)]["change_desyncs_rx"] for i in range(1, 6)) > 0
    # both ways of sensing were taken, and nothing was measured in vain
    assert sum(fleet[str(i)]["sensed_in_step"] for i in range(1, 6)) > 0
    assert sum(fleet[str(i)]["sense_queries"] for i in range(1, 6)) > 0  # the rules of -lt, unforeseen
    assert all(fleet[str(i)]["sensed_unused"] == 0 for i in range(1, 6))
    za, zb = np.load(out / "timeseries.npz"), np.load(tmp_path / "inproc" / "timeseries.npz")
    assert np.abs(za["positions"] - zb["positions"]).max() <= 1e-9


@pytest.mark.parametrize("strategy", ["event-triggered-predict", "periodic-index"])
def test_fleet_equals_inprocess_when_every_sensing_is_known_ahead(strategy, tmp_path):
    """Strategies that sense every step (event-triggered) or at their period, with sensing noise: every
    measurement comes with the step message, none is queried, and the run is the in-process one."""
    base = S.load("paper")
    sc = base.with_overrides(duration_s=3.0, communication={**base.communication.model_dump(), "strategy": strategy},
                             sensing={**base.sensing.model_dump(), "noise_std_m": 0.05})
    f = tmp_path / "scenario.toml"
    f.write_text(sc.to_toml())
    ref = simulate(sc, tmp_path / "inproc")
    out = tmp_path / "fleet"
    fleet = _lockstep_fleet(out, f, 3.0)
    steps = fleet["steps"]
    for i in range(1, 6):
        v = fleet[str(i)]
        assert v["trigger_times_s"] == ref.summary[str(i)]["trigger_times_s"] and v["triggers"] >= 1
        assert v["sense_queries"] == 0 and v["sensed_unused"] == 0
        assert v["sensed_in_step"] == (steps if strategy.startswith("event") else v["triggers"])
    assert (out / "radio.csv").read_text() == (tmp_path / "inproc" / "radio.csv").read_text()
    za, zb = np.load(out / "timeseries.npz"), np.load(tmp_path / "inproc" / "timeseries.npz")
    assert np.abs(za["positions"] - zb["positions"]).max() <= 1e-9


def test_net_set_changes_links_of_a_running_fleet(tmp_path):
    out = tmp_path / "ctl"
    proc = start_run(out, duration=600.0)
    try:
        wait_for(lambda: clock_started(out), 90, "clock start")
        net = [sys.executable, "-m", "usvfleet.cli", "net"]
        bad = subprocess.run([*net, "set", "--run", str(out), "--link", "1-2", "loss=7"], capture_output=True,
                             text=True, timeout=60)
        assert bad.returncode == 2 and "loss" in bad.stderr
        ok = subprocess.run([*net, "down", "--run", str(out), "--link", "all"], capture_output=True, text=True, timeout=60)
        assert ok.returncode == 0, ok.stderr
        assert "effective at step" in ok.stdout
        time.sleep(3.0)
        os.kill(proc.pid, signal.SIGINT)
        code, _, err = finish(proc, 120)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 130
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["network"]["total"]["dropped"]["down"] > 0
    assert any(e["text"].startswith("control: link down") for e in summary["events"])


def test_fleet_run_records_a_rerun_recording(lockstep_runs):
    from usvfleet.viz.reader import read_recording, verify_recording

    out = lockstep_runs[0]
    rrd = out / "recording.rrd"
    assert rrd.exists()
    verify_recording(rrd)  # `rerun rrd verify` through the real binary
    rec = read_recording(rrd)
    summary = json.loads((out / "summary.json").read_text())
    assert rec.trigger_events == sum(summary[str(i)]["triggers"] for i in range(1, 6))
    assert rec.triggers_per_vessel == {i: summary[str(i)]["triggers"] for i in range(1, 6)}
    # the events rode on the commands and the plant passed every one on (that a vessel may publish no
    # statistics but its final is the ACL's: tests/test_access.py)
    assert json.loads((out / "plant.json").read_text())["trigger_events"] == rec.trigger_events
    assert rec.sim_time_min_s == 0.0 and rec.sim_time_max_s >= 9.5
    for entity in ("/map/earth/vessels", "/map/earth/leader", "/errors/norm", "/distances/actual", "/events"):
        assert entity in rec.entity_paths


def test_served_fleet_run_is_joined_by_a_remote_viewer(tmp_path):
    from usvfleet.fleet.transport import free_loopback_port
    from usvfleet.viz.reader import read_recording
    from usvfleet.viz.remote import RemoteCapture

    port = free_loopback_port()
    out = tmp_path / "served"
    # 20 s: the viewer joins once the clock runs, and the served endpoint closes with the run (8 s of
    # simulation took well under a second of clock in a fast minute)
    proc = start_run(out, "--serve", "--serve-port", str(port), duration=20.0)
    capture = RemoteCapture(f"rerun+http://127.0.0.1:{port}/proxy", tmp_path / "remote.rrd")
    try:
        wait_for(lambda: clock_started(out), 90, "clock start")
        with capture.start():
            assert capture.wait_connected(30), "remote viewer received nothing"
            code, _, err = finish(proc)
            capture.wait_closed(30)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 0, err[-2000:]
    assert_no_leftovers(proc.pid)
    summary = json.loads((out / "summary.json").read_text())
    remote = read_recording(tmp_path / "remote.rrd")
    assert remote.trigger_events == sum(summary[str(i)]["triggers"] for i in range(1, 6))
    assert remote.sim_time_max_s >= 7.5


def test_frozen_vessel_is_reported_lost(tmp_path):
    out = tmp_path / "frozen"
    proc = start_run(out, duration=600.0)
    frozen = None
    try:
        wait_for(lambda: clock_started(out), 90, "clock start")
        frozen = child_pid(out, "vessel-2")
        assert frozen is not None and frozen in children_of(proc.pid)
        os.kill(frozen, signal.SIGSTOP)  # alive as a process, silent on the network
        code, _, err = finish(proc, 120)
    finally:
        if frozen is not None:
            try:
                os.kill(frozen, signal.SIGCONT)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            kill_tree(proc)
    assert code == 1
    assert "vessel-2" in err and "lost" in err
    assert_no_leftovers(proc.pid)
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_vessels_run_under_batch_scheduling():
    """fleet.vessels_batch_sched: a vessel process lowers itself to SCHED_BATCH (no privilege needed)."""
    code = ("import os; from usvfleet.fleet.nodes.vessel import batch_scheduling; "
            "print(batch_scheduling(), os.sched_getscheduler(0) == os.SCHED_BATCH)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True"]
