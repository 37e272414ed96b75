"""The benchmark scripts still run (their figures are read by people, never asserted).

Each is started as a real subprocess on a tiny workload; the test checks that
it exits 0 and prints its figures, so that a change elsewhere (a router that
now needs an access choice, run ids that now hash the runtime) cannot silently
break a bench.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "bench"


def _run(*argv: str, timeout_s: float = 240.0) -> str:
    proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=timeout_s,
                          start_new_session=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc.stdout


def test_transport_bench_prints_cpu_per_message():
    out = _run(str(BENCH / "bench_transport.py"), "--round-trips", "60")
    m = re.search(r"defaults\s+CPU per message\s+([0-9.]+) ms", out)
    assert m and float(m.group(1)) > 0, out


@pytest.mark.parametrize("runtime", ["fleet"])  # the runtime whose sample once matched nothing
def test_sweep_bench_runs_its_sample(tmp_path, runtime):
    out = _run(str(BENCH / "bench_sweep.py"), "--runtime", runtime, "--sample", "1", "--jobs", "1",
               "--out", str(tmp_path / runtime))
    assert re.search(r"^1 runs \(0 failed\)", out, re.M), out
    assert "whole paper-stress grid" in out
