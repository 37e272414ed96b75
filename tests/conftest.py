"""Shared helpers of the test suite."""

from __future__ import annotations

import os
import sys
import textwrap
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from usvfleet.router import wait_ready_file, wait_router
from usvfleet.supervisor import ProcessGroup, pid_alive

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
    """A router process on a free loopback port; yields its endpoint."""
    with ProcessGroup(tmp_path / "router-logs", grace_s=2.0) as group:
        ready = tmp_path / "router-ready.json"
        group.spawn(
            "router",
            [sys.executable, "-m", "usvfleet.router", "--listen", "tcp/127.0.0.1:0", "--ready-file", str(ready)],
        )
        endpoint = str(wait_ready_file(ready, timeout_s=15.0)["endpoint"])
        wait_router(endpoint, timeout_s=10.0)
        yield endpoint
    assert_gone(group.pids())
