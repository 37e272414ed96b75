"""Supervisor tests with real child processes; every PID must be gone at the end."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from conftest import assert_gone, wait_log, write_script

from usvfleet.fleet.supervisor import ChildFailure, ProcessGroup, live_process_groups, pid_alive

IGNORE_TERM = """
import signal, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("READY", flush=True)
while True:
    time.sleep(0.05)
"""

COOPERATIVE = """
import signal, sys, time
def stop(signum, frame):
    print("stopping on", signum, flush=True)
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
print("READY", flush=True)
while True:
    time.sleep(0.05)
"""

WITH_GRANDCHILD = """
import subprocess, sys, time
# The grandchild ignores SIGTERM and stays in this process group.
grandchild = subprocess.Popen([sys.executable, "-c",
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('GRANDCHILD', flush=True); time.sleep(120)"])
print("GRANDCHILD_PID", grandchild.pid, flush=True)
while True:
    time.sleep(0.05)  # default SIGTERM action: this process dies, the grandchild does not
"""

CRASHER = """
import sys
print("loading scenario", flush=True)
print("boom: vessel 3 diverged", file=sys.stderr, flush=True)
sys.exit(3)
"""

ENV_DUMP = """
import json
import os
print("X_TEST_VAR=" + os.environ.get("X_TEST_VAR", "<unset>"))
print("PYTHONUNBUFFERED=" + os.environ.get("PYTHONUNBUFFERED", "<unset>"))
print("NAME=" + os.environ.get("USVFLEET_CHILD_NAME", "<unset>"))
print("PATH_SET=" + str("PATH" in os.environ))
"""


def _grandchild_pid(log_path: Path) -> int:
    text = wait_log(log_path, "GRANDCHILD_PID", timeout_s=15.0)
    wait_log(log_path, "GRANDCHILD\n", timeout_s=15.0)
    line = next(line for line in text.splitlines() if line.startswith("GRANDCHILD_PID"))
    return int(line.split()[1])


def test_child_ignoring_sigterm_is_killed_after_grace(tmp_path: Path) -> None:
    grace_s = 0.5
    with ProcessGroup(tmp_path / "logs", grace_s=grace_s) as group:
        child = group.spawn("stubborn", write_script(tmp_path, "stubborn", IGNORE_TERM))
        wait_log(child.log_path, "READY")
        assert group.running() == ["stubborn"]
        t0 = time.monotonic()
        codes = group.shutdown()
        elapsed_s = time.monotonic() - t0
    assert codes == {"stubborn": -signal.SIGKILL}
    assert child.terminated and child.killed
    assert elapsed_s >= grace_s  # SIGTERM was given its grace before SIGKILL
    assert elapsed_s < 10.0
    failure = group.first_failure()
    assert failure is not None and failure.name == "stubborn" and "SIGKILL" in failure.describe()
    assert_gone(group.pids())


def test_cooperative_child_stops_on_sigterm_without_kill(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=10.0) as group:
        child = group.spawn("polite", write_script(tmp_path, "polite", COOPERATIVE))
        wait_log(child.log_path, "READY")
        assert group.shutdown() == {"polite": 0}
    assert child.terminated and not child.killed
    assert f"stopping on {int(signal.SIGTERM)}" in child.log_tail()
    assert group.first_failure() is None
    assert_gone(group.pids())


def test_group_kill_takes_the_grandchild(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=0.5) as group:
        child = group.spawn("parent", write_script(tmp_path, "parent", WITH_GRANDCHILD))
        grandchild = _grandchild_pid(child.log_path)
        assert pid_alive(grandchild)
        assert os.getpgid(grandchild) == child.pgid  # same process group as the child
        assert os.getsid(child.pid) == child.pid != os.getsid(0)  # its own session
        codes = group.shutdown()
    assert codes == {"parent": -signal.SIGTERM}  # the leader obeyed SIGTERM
    assert child.killed  # ... but its group lived on: the grandchild needed SIGKILL
    groups = live_process_groups()
    assert groups is None or child.pgid not in groups
    assert_gone([*group.pids(), grandchild])


def test_crashing_child_is_reported_by_name(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=1.0) as group:
        steady = group.spawn("steady", write_script(tmp_path, "steady", COOPERATIVE))
        # its SIGTERM handler must be in place before the shutdown at the end (a loaded CI machine
        # once reached the shutdown first: the child died of the signal, -15)
        wait_log(steady.log_path, "READY")
        crasher = group.spawn("agent-3", write_script(tmp_path, "crasher", CRASHER))
        exited: list[tuple[str, int]] = []
        deadline = time.monotonic() + 15.0
        while not exited and time.monotonic() < deadline:
            exited = group.wait(timeout_s=1.0)
        assert exited == [("agent-3", 3)]
        assert group.poll() == []  # reported once
        failure = group.first_failure()
        assert isinstance(failure, ChildFailure)
        assert (failure.name, failure.returncode) == ("agent-3", 3)
        assert failure.log_path == crasher.log_path == tmp_path / "logs" / "agent-3.log"
        assert "boom: vessel 3 diverged" in failure.log_tail
        report = str(failure)
        assert "agent-3" in report and "code 3" in report and "boom: vessel 3 diverged" in report
        assert group.running() == ["steady"]
    assert group.returncodes() == {"steady": 0, "agent-3": 3}
    assert group.first_failure() == failure  # the shutdown of "steady" is not a failure
    assert_gone(group.pids())


def test_shutdown_is_idempotent_and_context_manager_always_shuts_down(tmp_path: Path) -> None:
    group = ProcessGroup(tmp_path / "logs", grace_s=0.5)
    with pytest.raises(RuntimeError, match="boom"):
        with group:
            child = group.spawn("stubborn", write_script(tmp_path, "stubborn", IGNORE_TERM))
            wait_log(child.log_path, "READY")
            raise RuntimeError("boom")
    assert child.returncode == -signal.SIGKILL
    assert group.shutdown() == {"stubborn": -signal.SIGKILL}
    assert group.shutdown() == {"stubborn": -signal.SIGKILL}
    with pytest.raises(RuntimeError, match="shutting down"):
        group.spawn("late", [sys.executable, "-c", "pass"])
    assert_gone(group.pids())


def test_spawn_validates_names_and_programs(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=0.5) as group:
        ok = group.spawn("ok", [sys.executable, "-c", "pass"])
        with pytest.raises(ValueError):
            group.spawn("ok", [sys.executable, "-c", "pass"])
        for bad in ("", "a/b", ".hidden"):
            with pytest.raises(ValueError):
                group.spawn(bad, [sys.executable, "-c", "pass"])
        with pytest.raises(ValueError):
            group.spawn("empty", [])
        with pytest.raises(OSError):
            group.spawn("missing", [str(tmp_path / "no-such-program")])
        assert "missing" not in group.children
        assert ok.popen.wait(timeout=15) == 0
    assert group.returncodes() == {"ok": 0}
    assert_gone(group.pids())


def test_environment_passes_through(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("X_TEST_VAR", "inherited")
    with ProcessGroup(tmp_path / "logs", grace_s=0.5) as group:
        a = group.spawn("a", write_script(tmp_path, "env", ENV_DUMP))
        b = group.spawn("b", write_script(tmp_path, "env", ENV_DUMP), env={"X_TEST_VAR": "override"})
        assert a.popen.wait(timeout=15) == 0 and b.popen.wait(timeout=15) == 0
    text_a, text_b = a.log_path.read_text(), b.log_path.read_text()
    assert "X_TEST_VAR=inherited" in text_a and "X_TEST_VAR=override" in text_b
    assert "PYTHONUNBUFFERED=1" in text_a and "NAME=a" in text_a and "PATH_SET=True" in text_a
    assert_gone(group.pids())


LAUNCHER = """
import sys, time
from pathlib import Path
from usvfleet.fleet.supervisor import ProcessGroup

log_dir, mode = Path(sys.argv[1]), sys.argv[2]
code = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('READY', flush=True); time.sleep(120)"
with ProcessGroup(log_dir, grace_s=0.5) as group:
    group.install_signal_handlers(raise_interrupt=(mode == "raise"))
    worker = group.spawn("worker", [sys.executable, "-c", code])
    deadline = time.monotonic() + 15.0
    while "READY" not in worker.log_tail() and time.monotonic() < deadline:
        time.sleep(0.02)  # SIGTERM must reach the worker after it ignores it
    print(f"WORKER_PID {worker.pid}", flush=True)  # one write: the reader never sees half a line
    try:
        while not group.stop_requested:
            group.wait(timeout_s=0.5)
        print("stop requested by signal", group.stop_signal, flush=True)
    except KeyboardInterrupt:
        print("interrupted by signal", group.stop_signal, flush=True)
print("worker exit", group.returncodes()["worker"], flush=True)
"""


@pytest.mark.parametrize(("mode", "signum"), [("flag", signal.SIGTERM), ("raise", signal.SIGINT), ("flag", signal.SIGINT)])
def test_signal_handlers_turn_signals_into_clean_shutdown(tmp_path: Path, mode: str, signum: int) -> None:
    argv = write_script(tmp_path, "launcher", LAUNCHER) + [str(tmp_path / "inner-logs"), mode]
    with ProcessGroup(tmp_path / "logs", grace_s=10.0) as outer:
        launcher = outer.spawn("launcher", argv)
        text = wait_log(launcher.log_path, "WORKER_PID", timeout_s=15.0)
        worker = int(next(line for line in text.splitlines() if line.startswith("WORKER_PID")).split()[1])
        assert pid_alive(worker)
        launcher.popen.send_signal(signum)
        assert launcher.popen.wait(timeout=15) == 0, launcher.log_tail()
    log = launcher.log_tail()
    word = "interrupted" if mode == "raise" else "stop requested"
    assert f"{word} by signal {int(signum)}" in log
    assert f"worker exit {-int(signal.SIGKILL)}" in log
    assert not launcher.killed
    assert_gone([launcher.pid, worker])


def test_pid_alive_treats_reaped_and_zombie_processes_as_dead(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path / "logs", grace_s=0.5) as group:
        child = group.spawn("quick", [sys.executable, "-c", "pass"])
        deadline = time.monotonic() + 15.0
        while pid_alive(child.pid) and time.monotonic() < deadline:
            time.sleep(0.02)  # not reaped yet: a zombie, which is dead
        assert not pid_alive(child.pid)
        assert child.popen.wait(timeout=5) == 0
    assert not pid_alive(child.pid)
    assert pid_alive(os.getpid())


ORPHAN_LAUNCHER = """
import sys, time
from pathlib import Path
from usvfleet.fleet.supervisor import ProcessGroup

code = ("import time; from usvfleet.fleet.supervisor import exit_with_parent; "
        "assert exit_with_parent(); print('READY', flush=True); time.sleep(120)")
group = ProcessGroup(Path(sys.argv[1]), grace_s=0.5)
worker = group.spawn("worker", [sys.executable, "-c", code])
while "READY" not in worker.log_tail():
    time.sleep(0.02)
print(f"WORKER_PID {worker.pid}", flush=True)  # one write: the reader never sees half a line
time.sleep(120)  # SIGKILLed by the test: no shutdown runs here
"""


def test_exit_with_parent_stops_children_of_a_killed_supervisor(tmp_path: Path) -> None:
    argv = write_script(tmp_path, "orphaner", ORPHAN_LAUNCHER) + [str(tmp_path / "inner-logs")]
    worker = None
    try:
        with ProcessGroup(tmp_path / "logs", grace_s=0.5) as outer:
            launcher = outer.spawn("launcher", argv)
            text = wait_log(launcher.log_path, "WORKER_PID", timeout_s=15.0)
            worker = int(next(line for line in text.splitlines() if line.startswith("WORKER_PID")).split()[1])
            assert pid_alive(worker)
            launcher.popen.send_signal(signal.SIGKILL)
            assert launcher.popen.wait(timeout=10) == -signal.SIGKILL
            assert_gone([worker], timeout_s=10.0)
    finally:
        if worker is not None and pid_alive(worker):  # our own grandchild: never leave it behind
            os.killpg(worker, signal.SIGKILL)
    assert_gone([launcher.pid, worker])


def test_forked_children_are_supervised_like_spawned_ones(tmp_path: Path) -> None:
    """Children forked by the pre-imported spawner: own process group, logs, exit codes, clean shutdown."""
    group = ProcessGroup(tmp_path / "logs", grace_s=3.0)
    try:
        group.start_spawner(label=str(tmp_path))
        ok = group.spawn_forked("router", "usvfleet.fleet.router", ["--listen", "tcp/127.0.0.1:0", "--no-access-control"])
        bad = group.spawn_forked("bad", "usvfleet.fleet.router", ["--listen", "not-an-endpoint", "--no-access-control"])
        wait_log(ok.log_path, "READY", timeout_s=60.0)
        assert os.getpgid(ok.pid) == ok.pid  # a session and process group of its own
        assert str(tmp_path).encode() in Path(f"/proc/{ok.pid}/cmdline").read_bytes()
        deadline = time.monotonic() + 30.0
        while group.returncodes()["bad"] is None and time.monotonic() < deadline:
            group.wait(0.1)
        failure = group.first_failure()
        assert failure is not None and failure.name == "bad" and failure.returncode == 2
        assert "not-an-endpoint" in failure.log_tail
    finally:
        codes = group.shutdown()
    assert codes["router"] == 0 and codes["spawner"] == 0
    assert_gone(group.pids())


@pytest.mark.parametrize("freeze", [True, False])
def test_forked_children_start_with_the_spawners_imports_out_of_the_collectors_view(tmp_path: Path,
                                                                                   freeze: bool) -> None:
    """``fleet.gc_freeze``: the spawner freezes what it imported before it forks (no child's garbage
    collection walks those objects, nor writes to their pages)."""
    (tmp_path / "gcprobe.py").write_text(
        "import gc\n\ndef main(argv):\n    print('FROZEN', gc.get_freeze_count(), flush=True)\n    return 0\n")
    env = {"PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
           "USVFLEET_DEFAULTS": json.dumps({"fleet.gc_freeze": freeze})}
    group = ProcessGroup(tmp_path / "logs", grace_s=3.0)
    try:
        group.start_spawner(env=env)
        child = group.spawn_forked("probe", "gcprobe", [])
        wait_log(child.log_path, "FROZEN", timeout_s=60.0)
        frozen = int(child.log_path.read_text().split("FROZEN")[1].split()[0])
    finally:
        codes = group.shutdown()
    assert (frozen > 10_000) if freeze else (frozen == 0)  # numpy, scipy, zenoh, pydantic: far more objects
    assert codes["probe"] == 0 and codes["spawner"] == 0
    assert_gone(group.pids())
