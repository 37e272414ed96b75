"""One run of a sweep, executed in a worker: scenario in, results row and run folder out.

Fault injection (tests): the environment variable ``USVFLEET_SWEEP_FAIL_RUNS``
(comma-separated substrings of run ids) makes the matching runs raise before
they start, so that the handling of failed runs can be exercised.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import time
import traceback
from pathlib import Path
from typing import Any

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.errors import RunError
from usvfleet.experiments.grid import RunSpec, effective_parameters

# =====================================================================
# Running one run (in a worker process)


FAIL_RUNS_ENV = "USVFLEET_SWEEP_FAIL_RUNS"  # comma-separated run-id substrings that fail on purpose (tests)


class InjectedFailure(RunError):
    """Raised for runs selected by ``USVFLEET_SWEEP_FAIL_RUNS`` (tests of failure handling)."""


def run_task(spec: RunSpec, runs_dir: Path, runtime: str, tolerance_m: float) -> dict[str, Any]:
    """The picklable task of one run for :func:`execute_run`."""
    return {"run_id": spec.run_id, "block": spec.block, "params": spec.params, "seed": spec.seed,
            "scenario": spec.scenario, "keep": sorted(spec.keep), "run_dir": str(runs_dir / spec.run_id),
            "runtime": runtime, "tolerance_m": tolerance_m,
            # the sweep's defaults-registry choices (e.g. fleet.topology) hold in every worker, local or remote
            "defaults": D.overrides()}


def base_row(task: dict[str, Any]) -> dict[str, Any]:
    """Identification and effective-parameter columns of a run's row."""
    sc: S.Scenario = task["scenario"]
    row: dict[str, Any] = {"run_id": task["run_id"], "block": task["block"], "status": "", "error": "",
                           "runtime": task["runtime"], "seed": task["seed"],
                           "params": json.dumps(task["params"], default=str)}
    row.update(effective_parameters(sc, task["params"]))
    return row


def failed_row(task: dict[str, Any], error: str) -> dict[str, Any]:
    """The row of a run that could not execute (its worker died, its task failed); written to ``row.json``."""
    row = base_row(task)
    row["status"] = "failed"
    row["error"] = error
    try:
        Path(task["run_dir"]).mkdir(parents=True, exist_ok=True)
        _write_json(Path(task["run_dir"]) / "row.json", row)
    except OSError:
        pass
    return row


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one task, write ``summary.json``, ``row.json`` (and ``error.txt``); return its row.

    Never raises for a failing run: the error goes into the row (``status`` =
    ``failed``, ``error`` = the exception's type and message).
    """
    run_dir = Path(task["run_dir"])
    row = base_row(task)
    wall0 = time.perf_counter()
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("row.json", "error.txt", "summary.json", "timeseries.npz", "radio.csv"):
            (run_dir / stale).unlink(missing_ok=True)
        sc: S.Scenario = task["scenario"]
        (run_dir / "scenario.toml").write_text(sc.to_toml())
        selectors = [s for s in os.environ.get(FAIL_RUNS_ENV, "").split(",") if s]
        if any(s in task["run_id"] for s in selectors):
            raise InjectedFailure(f"failure injected by {FAIL_RUNS_ENV}")
        keep = set(task["keep"])
        if task.get("defaults"):
            D.set_defaults(**{k.replace(".", "__"): v for k, v in task["defaults"].items()})
        if task["runtime"] == "fleet":
            metrics = _run_fleet(sc, run_dir, keep, task["tolerance_m"])
        else:
            metrics = _run_inproc(sc, run_dir, keep, task["tolerance_m"])
        row.update(metrics)
        row["status"] = "ok"
    except Exception as err:  # noqa: BLE001 - a failed run is a result, not a crash of the sweep
        row["status"] = "failed"
        message = " ".join(f"{type(err).__name__}: {err}".split())
        row["error"] = message[:500]
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "error.txt").write_text(traceback.format_exc())
        except OSError:
            pass
    row["wall_s"] = time.perf_counter() - wall0
    try:
        _write_json(run_dir / "row.json", row)
    except OSError:
        pass
    return row


def _run_inproc(sc: S.Scenario, run_dir: Path, keep: set[str], tolerance_m: float) -> dict[str, Any]:
    from usvfleet.experiments.metrics import run_metrics_from_recorder
    from usvfleet.inproc import simulate
    from usvfleet.output.record import write_summary

    if keep:
        result = simulate(sc, run_dir)  # writes summary.json, timeseries.npz and radio.csv
        if "timeseries" not in keep:
            (run_dir / "timeseries.npz").unlink(missing_ok=True)
        if "radio" not in keep:
            (run_dir / "radio.csv").unlink(missing_ok=True)
    else:
        result = simulate(sc)
        write_summary(run_dir / "summary.json", result.summary)
    return run_metrics_from_recorder(result.recorder, result.summary, tolerance_m)


def _run_fleet(sc: S.Scenario, run_dir: Path, keep: set[str], tolerance_m: float) -> dict[str, Any]:
    from usvfleet.experiments.metrics import run_metrics_from_recorder
    from usvfleet.fleet.launcher import launch
    from usvfleet.output.record import RunRecorder

    # the sweep owns its row folders: a row re-run after a crash starts from a cleared folder
    result = launch(sc, run_dir, clock="lockstep", progress=False, viewer_args=argparse.Namespace(no_rrd=True),
                    existing="clear")
    summary = result["summary"]
    if result["code"] != 0 or summary is None or summary.get("status") != "completed":
        status = summary.get("status") if summary else "no summary"
        raise RuntimeError(f"fleet run {status} (exit code {result['code']}): {result['error'] or 'no error message'}")
    rec = RunRecorder.load(run_dir / "timeseries.npz")
    metrics = run_metrics_from_recorder(rec, summary, tolerance_m)
    if "timeseries" not in keep:
        (run_dir / "timeseries.npz").unlink(missing_ok=True)
    if "radio" not in keep:
        (run_dir / "radio.csv").unlink(missing_ok=True)
    return metrics


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str) + "\n")
    tmp.replace(path)


def finished_row(run_dir: Path) -> dict[str, Any] | None:
    """The row of a finished run (``row.json`` with status ``ok`` and a ``summary.json``), else None."""
    try:
        row = json.loads((run_dir / "row.json").read_text())
    except (OSError, ValueError):
        return None
    if row.get("status") != "ok" or not (run_dir / "summary.json").is_file():
        return None
    return row


def _worker_init() -> None:
    # the parent handles Ctrl-C and SIGTERM; a worker finishes its run (fleet launchers install their own handlers)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)




def main(argv: list[str] | None = None) -> int:
    """``python -m usvfleet.experiments.runner --task-b64 BLOB``: run one pickled task (fleet runs on a cluster).

    The row goes to ``<run_dir>/row.json``; the process dies with its parent
    (the cluster worker), and the fleet it launches dies with it.
    """
    import base64
    import pickle

    from usvfleet.fleet.supervisor import exit_with_parent

    ap = argparse.ArgumentParser(prog="python -m usvfleet.experiments.runner")
    ap.add_argument("--task-b64", required=True, help="base64 of the pickled task (from the cluster backend)")
    args = ap.parse_args(argv)
    exit_with_parent(signal.SIGTERM)
    task = pickle.loads(base64.b64decode(args.task_b64))  # noqa: S301 - written by our own cluster backend
    row = execute_run(task)
    return 0 if row.get("status") == "ok" else 1


if __name__ == "__main__":
    raise SystemExit(main())
