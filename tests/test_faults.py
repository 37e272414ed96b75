"""Faults of the fleet runtime: a killed launcher leaves no orphan, a killed process leaves readable data,
an existing run folder is never overwritten by accident.

Real OS processes and real Zenoh sessions on 127.0.0.1; every run is bounded in
time and checked for leftovers.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_no_leftovers, children_of, kill_tree

from usvfleet.output.record import RunRecorder
from usvfleet.output.rundir import RunDirError, prepare_run_dir

pytestmark = pytest.mark.fleet


def _start(out: Path, *extra: str, duration: float = 600.0) -> subprocess.Popen:
    argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", "paper", "--duration", str(duration),
            "--out", str(out), "--no-figures", "--quiet", *extra]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            env={**os.environ, "CI": "true"})


def _wait_clock(proc: subprocess.Popen, out: Path, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    log = out / "logs" / "plant.log"
    while not (log.exists() and "clock started" in log.read_text()):
        if time.monotonic() > deadline or proc.poll() is not None:
            kill_tree(proc)
            raise AssertionError(f"clock did not start: {proc.poll()}")
        time.sleep(0.05)


def _pid_of(launcher_pid: int, out: Path, name: str) -> int:
    """PID of the launcher's child ``name`` from ``logs/pids.json`` (forked children share one command line)."""
    pids = json.loads((out / "logs" / "pids.json").read_text())
    pid = int(pids[name])
    assert pid in children_of(launcher_pid), f"{name} (pid {pid}) is not a live child of the launcher"
    return pid


def _kill_9_mid_run(out: Path, name: str, after_s: float, timeout_s: float, *extra: str,
                    signum: int = signal.SIGKILL, **start: float) -> tuple[subprocess.Popen, str]:
    """Start a run, SIGKILL (or ``signum``) its child ``name`` ``after_s`` into the clock, wait for the launcher's end."""
    proc = _start(out, *extra, **start)
    try:
        _wait_clock(proc, out)
        time.sleep(after_s)
        os.kill(_pid_of(proc.pid, out, name), signum)
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    return proc, err.decode()


@pytest.mark.parametrize("clock", ["lockstep", "paced"])
def test_kill_9_of_the_launcher_leaves_no_child_after_2_s(tmp_path, clock):
    out = tmp_path / clock
    proc = _start(out, "--clock", clock, "--no-rrd")
    try:
        _wait_clock(proc, out)
        children = children_of(proc.pid)
        assert len(children) >= 8  # router, plant, link, leader, 5 vessels (viz off)
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        proc.wait(10)
        while children_of(proc.pid) and time.monotonic() - killed_at < 10.0:
            time.sleep(0.02)
        gone_after_s = time.monotonic() - killed_at
        left = children_of(proc.pid)
    finally:
        for pid in children_of(proc.pid):  # clean up whatever the test started, then judge
            try:
                os.killpg(os.getpgid(pid), signal.SIGKILL)
            except OSError:
                pass
    assert not left, f"orphans after {gone_after_s:.1f} s: {left}"
    # the children aim at 1 s (fleet.orphan_exit_s); on a machine loaded far beyond its cores the
    # scheduler alone can stretch that, so the bound is widened there (and the figure printed)
    load = os.getloadavg()[0]
    limit_s = 2.0 if load <= 2 * (os.cpu_count() or 1) else 5.0
    print(f"children gone {gone_after_s:.2f} s after kill -9 of the launcher ({clock}, load {load:.1f})")
    assert gone_after_s <= limit_s, f"children took {gone_after_s:.2f} s to go (load {load:.1f})"
    # what the plant had recorded is on disk and readable
    rec = RunRecorder.load(out / "timeseries.npz")
    assert rec.rows > 1


def test_kill_9_of_the_plant_keeps_a_readable_time_series(tmp_path):
    out = tmp_path / "plant-killed"
    proc = _start(out, "--no-rrd")
    try:
        _wait_clock(proc, out)
        time.sleep(2.5)  # several checkpoints
        os.kill(_pid_of(proc.pid, out, "plant"), signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert proc.returncode == 1 and "plant" in err.decode()
    rec = RunRecorder.load(out / "timeseries.npz")
    assert rec.rows > 10 and np.isfinite(rec.positions[: rec.rows]).all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["steps"] == rec.rows - 1
    with open(out / "radio.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(r["fate"] for r in rows)


def test_kill_9_of_the_link_keeps_the_fate_log(tmp_path):
    out = tmp_path / "link-killed"
    proc, err = _kill_9_mid_run(out, "link", 2.5, 120, "--no-rrd")
    assert proc.returncode == 1 and "link" in err
    with open(out / "radio.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 10 and {r["fate"] for r in rows} <= {"delivered", "dropped", "duplicate"}
    assert RunRecorder.load(out / "timeseries.npz").rows > 10


def test_a_vessel_stopped_from_outside_fails_the_run_at_once_by_name(tmp_path):
    """SIGTERM to a vessel: it ends cleanly (code 0), and the run fails naming it, without waiting for a lease."""
    out = tmp_path / "vessel-stopped"
    proc, err = _kill_9_mid_run(out, "vessel-4", 1.0, 120, "--no-rrd", signum=signal.SIGTERM, duration=60.0)
    assert proc.returncode == 1, err[-2000:]
    assert "process 'vessel-4' exited with code 0 before the end of the run" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "vessel-4" in summary["error"]
    assert 10 < RunRecorder.load(out / "timeseries.npz").rows < 6000  # what ran is kept; the run did not go on
    assert_no_leftovers(proc.pid)


@pytest.mark.parametrize("name, cause", [
    ("plant", "process 'plant' lost"),
    ("router", "the router is not passing messages"),
])
def test_a_frozen_plant_or_router_is_named_as_the_cause(tmp_path, monkeypatch, name, cause):
    """SIGSTOP (a hung process): the run fails after the liveliness grace naming the frozen one, not a bystander."""
    monkeypatch.setenv("USVFLEET_DEFAULTS", json.dumps({"fleet.lost_grace_s": 2.0}))
    out = tmp_path / f"{name}-frozen"
    proc, err = _kill_9_mid_run(out, name, 1.0, 120, "--no-rrd", signum=signal.SIGSTOP, duration=60.0)
    assert proc.returncode == 1, err[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and cause in summary["error"], summary["error"]
    assert RunRecorder.load(out / "timeseries.npz").rows > 10
    assert_no_leftovers(proc.pid)


def test_kill_9_of_the_viz_is_reported_and_the_run_goes_on(tmp_path):
    from usvfleet.viz.reader import verify_recording

    out = tmp_path / "viz-killed"
    # 40 s: a 20-s run took 1.5 s of clock in a fast minute, the moment of the kill
    proc, err = _kill_9_mid_run(out, "viz", 1.0, 240, duration=40.0)
    assert proc.returncode == 0, err[-2000:]
    assert "viz process died" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["processes_lost"] == ["viz"]
    assert summary["steps"] == 4000
    verify_recording(out / "recording.rrd")  # raises if rerun rrd verify rejects it


def test_existing_run_folder_is_refused_unless_forced(tmp_path):
    out = tmp_path / "done"
    out.mkdir()
    (out / "summary.json").write_text('{"status": "completed"}')
    (out / "radio.csv").write_text("old\n")
    r = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--duration", "1", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--force" in r.stderr and r.stderr.count("\n") == 1
    assert (out / "radio.csv").read_text() == "old\n" and not (out / "logs").exists()
    with pytest.raises(RunDirError):
        prepare_run_dir(out)
    moved = prepare_run_dir(out, "move")
    assert moved is not None and (moved / "radio.csv").read_text() == "old\n"
    assert out.is_dir() and not any(out.iterdir())
    (out / "summary.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    assert prepare_run_dir(out, "clear") is None
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # only what a run writes is cleared


FAULTS = """
[faults]
on_vessel_loss = "fail"

[[faults.events]]
at_s = 2.0
vessel = 2
kind = "kill"

[[faults.events]]
at_s = 1.0
vessel = 4
kind = "freeze"
duration_s = 1.0

[[faults.events]]
at_s = 0.5
vessel = 1
kind = "radio-silence"
duration_s = 2.5
"""


def _faults_scenario(tmp_path: Path) -> Path:
    from usvfleet.config import scenario as S

    text = S.load("paper").to_toml()
    text = text[: text.index("[faults]")] + FAULTS
    path = tmp_path / "faults.toml"
    path.write_text(text)
    S.load(path)  # valid
    return path


def _run_to_the_end(argv: list[str], env: dict[str, str] | None = None) -> None:
    """Run a CLI command as its own process group (bounded); it must succeed and leave no process."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            env={**os.environ, "CI": "true", **(env or {})})
    try:
        _, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            kill_tree(proc)
    assert proc.returncode == 0, err.decode()[-2000:]
    assert not children_of(proc.pid)


def test_scheduled_vessel_faults_with_continue_are_deterministic(tmp_path):
    scenario = _faults_scenario(tmp_path)
    outs = []
    for n in range(2):
        out = tmp_path / f"faults{n}"
        argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", str(scenario), "--duration", "4",
                "--out", str(out), "--no-figures", "--quiet", "--no-rrd", "--on-vessel-loss", "continue"]
        _run_to_the_end(argv)
        outs.append(out)
    a, b = (json.loads((o / "summary.json").read_text()) for o in outs)
    assert a["status"] == "completed" and a["steps"] == 400 and a["on_vessel_loss"] == "continue"
    assert a["2"]["lost"] is True and a["2"]["lost_at_s"] == 2.0 and a["processes_lost"] == ["vessel-2"]
    # the killed vessel's trigger instants until its death come from the plant's trigger events (its commands)
    killed = a["2"]["trigger_times_s"]
    assert killed and killed == sorted(killed) and max(killed) < 2.0 and a["2"]["triggers"] == len(killed)
    volatile = {"wall_s", "plant_wall_s", "realtime_factor", "processes", "timeline_s"}  # wall-clock figures
    assert {k: v for k, v in a.items() if k not in volatile} == {k: v for k, v in b.items() if k not in volatile}
    assert (outs[0] / "radio.csv").read_text() == (outs[1] / "radio.csv").read_text()
    z = np.load(outs[0] / "timeseries.npz")
    t, cmds = z["t"], z["commands"]
    assert np.abs(cmds[t >= 2.0 - 1e-9, 1]).max() == 0.0  # the killed vessel is stopped
    assert np.abs(cmds[(t > 1.0) & (t < 2.0), 1]).max() > 0.0  # it was moving before
    frozen = (t >= 1.0 - 1e-9) & (t < 2.0 - 1e-9)
    assert np.ptp(cmds[frozen, 3], axis=0).max() == 0.0  # the frozen vessel keeps its last command
    with open(outs[0] / "radio.csv", newline="") as fh:
        sends_1 = [float(r["send_s"]) for r in csv.DictReader(fh) if r["src"] == "1"]
    assert sends_1 and not [s for s in sends_1 if 0.5 - 1e-9 <= s < 3.0 - 1e-9]  # silent radio
    assert a["1"]["radio_silenced"] > 0 and a["3"]["radio_silenced"] == 0


def test_simulate_refuses_scheduled_faults(tmp_path):
    r = subprocess.run([sys.executable, "-m", "usvfleet.cli", "simulate", "--scenario", str(_faults_scenario(tmp_path)),
                        "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "faults.events" in r.stderr and "Traceback" not in r.stderr


def test_a_participant_that_never_comes_fails_the_start_by_name(tmp_path):
    """The start-up watchdog: vessels that never join end the run after fleet.start_timeout_s, named."""
    from conftest import assert_gone, finish

    from usvfleet.fleet.router import wait_ready_file
    from usvfleet.fleet.supervisor import ProcessGroup

    access = tmp_path / "access"
    subprocess.run([sys.executable, "-m", "usvfleet.cli", "access", "init", "--scenario", "paper", "--run-id", "wd",
                    "--out", str(access)], check=True, capture_output=True, timeout=60)
    out = tmp_path / "run"
    with ProcessGroup(tmp_path / "router-logs", grace_s=2.0) as group:
        ready = tmp_path / "router-ready.json"
        group.spawn("router", [sys.executable, "-m", "usvfleet.fleet.router", "--listen", "tcp/127.0.0.1:0",
                               "--access", str(access), "--ready-file", str(ready)])
        endpoint = str(wait_ready_file(ready, timeout_s=15.0)["endpoint"])
        # only the plant, the link and the leader: the vessels never join
        proc = subprocess.Popen(
            [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", "paper", "--duration", "5", "--router", endpoint,
             "--access", str(access), "--run-id", "wd", "--only", "plant,link,leader", "--out", str(out),
             "--no-figures", "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
            env={**os.environ, "CI": "true", "USVFLEET_DEFAULTS": json.dumps({"fleet.start_timeout_s": 3.0})})
        code, _, err = finish(proc, timeout_s=120)
        assert code == 1, err
        missing = "['vessel-1', 'vessel-2', 'vessel-3', 'vessel-4', 'vessel-5']"
        assert "participants not alive after 3 s" in err and missing in err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "failed" and missing in summary["error"]
        assert json.loads((out / "plant.json").read_text())["status"] == "start-timeout"
        assert_no_leftovers(proc.pid)
    assert_gone(group.pids())


FREEZE = """
[faults]
on_vessel_loss = "fail"

[[faults.events]]
at_s = 1.0
vessel = 4
kind = "freeze"
duration_s = 2.0
"""


@pytest.mark.parametrize("sense_behind", [True, False])
def test_a_vessel_behind_the_paced_clock_gets_its_measurement_with_its_step(tmp_path, sense_behind):
    """``fleet.paced_sense_behind``: after a freeze (its commands missing for 2 s) the vessel is due to sense at
    once; the plant, which could not know, sends the measurement with the step message anyway, so the vessel
    does not query (without the option it does)."""
    from usvfleet.config import scenario as S

    text = S.load("paper").to_toml()
    scenario = tmp_path / "freeze.toml"
    scenario.write_text(text[: text.index("[faults]")] + FREEZE)
    out = tmp_path / "paced"
    argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", str(scenario), "--duration", "4",
            "--clock", "paced", "--speed", "2", "--out", str(out), "--no-figures", "--quiet", "--no-rrd"]
    _run_to_the_end(argv, {"USVFLEET_DEFAULTS": json.dumps({"fleet.paced_sense_behind": sense_behind})})
    frozen = json.loads((out / "summary.json").read_text())["4"]
    assert [t for t in frozen["trigger_times_s"] if t >= 3.0 - 1e-9]  # it went on after the freeze
    if sense_behind:
        assert frozen["sense_queries"] == 0 and frozen["sensed_in_step"] >= 1
    else:
        assert frozen["sense_queries"] >= 1
