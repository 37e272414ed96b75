"""``usvfleet sweep --cluster``: a real Dask scheduler and two workers on 127.0.0.1, one killed mid-sweep.

The scheduler and the workers are ``dask scheduler`` / ``dask worker``
processes (each in its own process group, no dashboard, bound to loopback);
the test kills one worker's whole group (nanny and worker) with SIGKILL while
it runs a task and checks that the sweep still yields every row exactly once,
equal to the process pool's rows.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import assert_gone

from usvfleet.experiments import grid as G
from usvfleet.experiments import sweep as W
from usvfleet.experiments.cluster import parse_cluster
from usvfleet.experiments.grid import GridError

distributed = pytest.importorskip("distributed")

GRID = """
name = "cluster"
base = "paper"
seeds = [0, 1]
[set]
duration_s = 4.0
[axes]
"communication.strategy" = ["self-triggered", "periodic-index"]
"""

VOLATILE = {"wall_s"}


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    ids = [r["run_id"] for r in rows]
    assert len(ids) == len(set(ids)), f"duplicated rows: {ids}"
    return {r["run_id"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}


def _spawn(argv: list[str], log: Path) -> subprocess.Popen:
    fh = open(log, "wb")  # noqa: SIM115 - closed with the process below
    proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                            env={**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"})
    proc._log = fh  # type: ignore[attr-defined]
    return proc


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=10)
    proc._log.close()  # type: ignore[attr-defined]


def _group_members(pgid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.parametrize("value, needle", [("local:0", "N >= 1"), ("udp://x:1", "tcp://HOST:PORT"),
                                           ("tcp://127.0.0.1:99999", "1..65535"), ("local:x", "N >= 1")])
def test_bad_cluster_value_exits_2_before_any_run(tmp_path: Path, capsys, value: str, needle: str) -> None:
    with pytest.raises(GridError, match="--cluster"):
        parse_cluster(value)
    grid = tmp_path / "g.toml"
    grid.write_text(GRID)
    import argparse

    args = argparse.Namespace(grid=grid, builtin=None, runtime="inproc", jobs=2, out=tmp_path / "o", resume=False,
                              cluster=value)
    assert W.cmd_sweep(args) == 2
    err = capsys.readouterr().err
    assert "--cluster" in err and needle in err
    assert not (tmp_path / "o" / "runs").exists() or not any((tmp_path / "o" / "runs").iterdir())


def test_sweep_on_dask_survives_a_killed_worker(tmp_path: Path) -> None:
    grid_path = tmp_path / "grid.toml"
    grid_path.write_text(GRID)
    grid = G.load_grid(grid_path)
    n_runs = len(G.expand(grid, "inproc"))
    dask = [sys.executable, "-m", "dask"]
    sched_file = tmp_path / "scheduler.json"
    procs: dict[str, subprocess.Popen] = {}
    try:
        procs["scheduler"] = _spawn([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                     "--scheduler-file", str(sched_file)], tmp_path / "scheduler.log")
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
            assert procs["scheduler"].poll() is None, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written in one go, but give the writer its close
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for name in ("worker-a", "worker-b"):
            procs[name] = _spawn([*dask, "worker", address, "--host", "127.0.0.1", "--no-dashboard", "--nthreads", "1",
                                  "--nworkers", "1", "--death-timeout", "60", "--name", name,
                                  "--local-directory", str(tmp_path / name)], tmp_path / f"{name}.log")
        with distributed.Client(address, timeout=60) as watcher:
            watcher.wait_for_workers(2, timeout=90)
            workers = {info["name"]: addr for addr, info in watcher.scheduler_info()["workers"].items()}
            assert set(workers) == {"worker-a", "worker-b"}
            assert all(a.startswith("tcp://127.0.0.1:") for a in workers.values())

            result: dict = {}

            def sweep() -> None:
                try:
                    result["value"] = W.run_sweep(grid, tmp_path / "dask", cluster=address, progress=False,
                                                  report=False)
                except BaseException as err:  # noqa: BLE001 - re-raised in the test thread
                    result["error"] = err

            thread = threading.Thread(target=sweep, daemon=True)
            thread.start()
            # kill worker-a while it holds a task
            deadline = time.monotonic() + 120
            victim_tasks: list[str] = []
            while not victim_tasks:
                assert time.monotonic() < deadline, "worker-a never got a task"
                assert thread.is_alive(), result
                victim_tasks = [str(k) for k in watcher.processing().get(workers["worker-a"], ())]
                time.sleep(0.05)
            time.sleep(0.3)  # inside the run, not at its very start
            members = _group_members(procs["worker-a"].pid)
            _kill_group(procs["worker-a"])
            assert_gone(members)
            thread.join(timeout=240)
            assert not thread.is_alive(), "sweep did not finish after the worker was killed"
            if "error" in result:
                raise result["error"]
            assert result["value"]["ran"] == n_runs and result["value"]["failed"] == []
            # the scheduler saw worker-a leave (it may have taken its runs back before it dropped the worker)
            deadline = time.monotonic() + 30
            while True:
                names = {w["name"] for w in watcher.scheduler_info()["workers"].values()}
                if names == {"worker-b"} or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            assert names == {"worker-b"}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                members = _group_members(proc.pid)
                _kill_group(proc)
                assert_gone(members)
    dask_rows = _rows(tmp_path / "dask" / "results.csv")
    assert len(dask_rows) == n_runs
    assert all(r["status"] == "ok" for r in dask_rows.values()), [r["error"] for r in dask_rows.values()]
    victims = {t.removeprefix("usvfleet-run-").rsplit("-", 1)[0] for t in victim_tasks}
    assert victims <= set(dask_rows)  # the runs of the killed worker were run again
    for run_id in dask_rows:
        run = tmp_path / "dask" / "runs" / run_id
        assert (run / "summary.json").is_file() and json.loads((run / "row.json").read_text())["status"] == "ok"
    # the same rows as the process pool
    W.run_sweep(grid, tmp_path / "pool", jobs=2, progress=False, report=False)
    assert _rows(tmp_path / "pool" / "results.csv") == dask_rows
    # resume on the cluster output: nothing runs again (local cluster never started)
    again = W.run_sweep(grid, tmp_path / "dask", cluster="local:1", resume=True, progress=False, report=False)
    assert (again["ran"], again["skipped"]) == (0, n_runs)
