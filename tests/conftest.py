"""Shared helpers of the test suite."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from usvfleet.fleet.router import wait_ready_file, wait_router
from usvfleet.fleet.supervisor import ProcessGroup, pid_alive

# CI draws the same examples every run (reproducible); locally hypothesis explores anew
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def assert_gone(pids: Iterable[int], timeout_s: float = 5.0) -> None:
    """Assert that no process of ``pids`` is alive (zombies count as gone)."""
    pids = list(pids)
    deadline = time.monotonic() + timeout_s
    while True:
        alive = [pid for pid in pids if pid_alive(pid)]
        if not alive:
            return
        if time.monotonic() >= deadline:
            raise AssertionError(f"processes still alive: {alive}")
        time.sleep(0.02)


def write_script(directory: Path, name: str, code: str) -> list[str]:
    """Write a Python child script and return the argv that runs it."""
    path = Path(directory) / f"{name}.py"
    path.write_text(textwrap.dedent(code))
    return [sys.executable, str(path)]


def wait_log(path: Path, text: str, timeout_s: float = 10.0) -> str:
    """Wait until a log file contains ``text``; return the whole log."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            content = Path(path).read_text(errors="replace")
        except FileNotFoundError:
            content = ""
        if text in content:
            return content
        if time.monotonic() >= deadline:
            raise AssertionError(f"{text!r} not in {path} after {timeout_s} s; log:\n{content}")
        time.sleep(0.02)


@pytest.fixture
def fleet_router(tmp_path: Path) -> Iterator[str]:
    """An open router process (no access control: transport tests) on a free loopback port; yields its endpoint."""
    with ProcessGroup(tmp_path / "router-logs", grace_s=2.0) as group:
        ready = tmp_path / "router-ready.json"
        group.spawn(
            "router",
            [sys.executable, "-m", "usvfleet.fleet.router", "--no-access-control", "--listen", "tcp/127.0.0.1:0",
             "--ready-file", str(ready)],
        )
        endpoint = str(wait_ready_file(ready, timeout_s=15.0)["endpoint"])
        wait_router(endpoint, timeout_s=10.0)
        yield endpoint
    assert_gone(group.pids())


def children_of(launcher_pid: int) -> list[int]:
    """PIDs of live processes started by the launcher ``launcher_pid``."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
        except OSError:
            continue
        if f"USVFLEET_PARENT_PID={launcher_pid}".encode() in env.split(b"\0") and pid_alive(int(d.name)):
            found.append(int(d.name))
    return found


def kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL a launcher and every process it started (they live in their own groups)."""
    for pid in children_of(proc.pid):
        try:
            os.killpg(os.getpgid(pid), signal.SIGKILL)
        except OSError:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        pass


RUN_TIMEOUT_S = 240  # bound of one fleet run of a test (s)


def start_run(out: Path, *extra: str, duration: float = 10.0, scenario: str = "paper",
              defaults: dict | None = None) -> subprocess.Popen:
    """``usvfleet run`` of ``scenario`` into ``out`` as its own process group (CI set: no telemetry).

    ``defaults`` are registry overrides for the run (``USVFLEET_DEFAULTS``).
    """
    argv = [sys.executable, "-m", "usvfleet.cli", "run", "--scenario", scenario, "--duration", str(duration),
            "--out", str(out), "--no-figures", "--quiet", *extra]
    env = {**os.environ, "CI": "true"}
    if defaults:
        env["USVFLEET_DEFAULTS"] = json.dumps(defaults)
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, env=env)


def finish(proc: subprocess.Popen, timeout_s: float = RUN_TIMEOUT_S) -> tuple[int, str, str]:
    """Wait for a run (killed and failed after ``timeout_s``); its exit code, stdout and stderr."""
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        kill_tree(proc)
        out, err = proc.communicate()
        raise AssertionError(f"run did not finish in {timeout_s} s:\n{err.decode()[-3000:]}") from None
    return proc.returncode, out.decode(), err.decode()


def assert_no_leftovers(launcher_pid: int, timeout_s: float = 10.0) -> None:
    """Fail (after ending them) if processes of the run started by ``launcher_pid`` are still there."""
    deadline = time.monotonic() + timeout_s
    while children_of(launcher_pid):
        if time.monotonic() > deadline:
            left = children_of(launcher_pid)
            for pid in left:  # clean up what the test started, then fail
                try:
                    os.killpg(os.getpgid(pid), signal.SIGKILL)
                except OSError:
                    pass
            raise AssertionError(f"processes left behind: {left}")
        time.sleep(0.05)
