"""What every fleet process shares (usvfleet.fleet.node): its CPU priority.

``os.nice`` cannot be undone without privilege, so each case runs in a child
interpreter of its own (bounded in time; it ends by itself).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

CHILD_TIMEOUT_S = 30.0


def _in_child(code: str, new_session: bool) -> dict:
    """Run ``code`` (which prints one JSON line) in a fresh interpreter, as a session leader or not."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=CHILD_TIMEOUT_S,
                         start_new_session=new_session, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


PROBE = """
import json, os
from pathlib import Path
from usvfleet.fleet.node import lower_cpu_priority
group = Path({group!r})
effective = lower_cpu_priority({increment}, autogroup=group)
print(json.dumps({{"effective": effective, "nice": os.nice(0), "group": group.read_text() if group.exists() else None}}))
"""


@pytest.mark.parametrize("increment", [3, 10])
def test_a_session_leader_lowers_its_session_group_too(tmp_path: Path, increment: int) -> None:
    group = tmp_path / "autogroup"
    group.write_text("/autogroup-1 nice 0\n")
    got = _in_child(PROBE.format(group=str(group), increment=increment), new_session=True)
    assert got["effective"] == got["nice"] == increment
    assert got["group"].strip() == str(increment)  # what the kernel takes: the group's new nice value


def test_a_process_in_a_shared_session_leaves_the_group_alone(tmp_path: Path) -> None:
    # the group is the whole session's (e.g. the shell that started it): lowering it would lower them all
    group = tmp_path / "autogroup"
    group.write_text("/autogroup-1 nice 0\n")
    got = _in_child(PROBE.format(group=str(group), increment=4), new_session=False)
    assert got["effective"] == got["nice"] == 4
    assert got["group"] == "/autogroup-1 nice 0\n"


def test_no_group_file_means_the_process_nice_only(tmp_path: Path) -> None:
    got = _in_child(PROBE.format(group=str(tmp_path / "absent"), increment=2), new_session=True)
    assert got["effective"] == got["nice"] == 2 and got["group"] is None


def test_the_kernel_takes_the_groups_new_nice_value() -> None:
    # this machine's own /proc/self/autogroup, where the kernel has autogroups (no privilege needed to raise it)
    code = PROBE.format(group="/proc/self/autogroup", increment=5)
    got = _in_child(code, new_session=True)
    assert got["effective"] == got["nice"] == 5
    if Path("/proc/self/autogroup").exists():
        assert got["group"].split()[-2:] == ["nice", "5"]
    else:
        assert got["group"] is None
