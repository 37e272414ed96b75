"""Per-step timing of the fleet's chain plant -> link -> vessel -> plant (``fleet.trace_steps``).

With ``fleet.trace_steps`` on, every fleet process notes the wall time
(``time.perf_counter``: one monotonic clock for every process of the host) of
its part of each step and writes ``DIR/logs/trace-<name>.json`` at the end:

========== ================================================================
process    marks (step k)
========== ================================================================
plant      ``tick``: just before it publishes the tick of step k;
           ``cmd``: each vessel's command of step k as it arrives
link       ``rx``: the tick of step k is in; ``out``: every step message
           of step k is published (the fan-out)
vessel-i   ``rx``: its step message of step k is in its main thread;
           ``query``: it asked the plant for its measurement (``sense/<i>``);
           ``cmd``: its command of step k is published
========== ================================================================

:func:`chain_latency` reads them back as delays after each step's tick: it
shows where a paced step's time goes (``bench/bench_limit.py --paced`` prints
it); :func:`vessel_step_latency` how long a vessel's own step takes, with and
without a sensing query. Off by default: a run pays one test of a bool per mark.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from usvfleet.config import defaults as D

#: The chain's stages, in order: (label, process kind, mark, reduction over the vessels of a step).
STAGES = (
    ("link has the tick", "link", "rx", None),
    ("link has sent every step message", "link", "out", None),
    ("first vessel has its step", "vessel", "rx", "min"),
    ("last vessel has its step", "vessel", "rx", "max"),
    ("last vessel has sent its command", "vessel", "cmd", "max"),
    ("plant has the last command", "plant", "cmd", "max"),
)


class StepTrace:
    """Wall-clock marks of one process's steps (a no-op unless ``fleet.trace_steps`` is on)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.on = bool(D.get("fleet.trace_steps"))
        self.marks: dict[str, list[tuple[int, float]]] = {}

    def mark(self, what: str, k: int) -> None:
        """Note that ``what`` happened for step ``k`` now."""
        if self.on:
            self.marks.setdefault(what, []).append((k, time.perf_counter()))

    def write(self, run_dir: Path) -> None:
        """Write ``run_dir/logs/trace-<name>.json`` (nothing when off)."""
        if self.on:
            path = Path(run_dir) / "logs" / f"trace-{self.name}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(self.marks))


def _read(run_dir: Path) -> dict[str, dict[str, dict[int, list[float]]]]:
    """Marks by process kind ("plant", "link", "vessel"), mark, step: every time noted (s)."""
    out: dict[str, dict[str, dict[int, list[float]]]] = {}
    for path in sorted((Path(run_dir) / "logs").glob("trace-*.json")):
        name = path.stem.removeprefix("trace-")
        kind = "vessel" if name.startswith("vessel-") else name
        for what, marks in json.loads(path.read_text()).items():
            steps = out.setdefault(kind, {}).setdefault(what, {})
            for k, t in marks:
                steps.setdefault(int(k), []).append(float(t))
    return out


def chain_latency(run_dir: Path, n_vessels: int) -> dict[str, dict[str, float]]:
    """Delay (ms) of every stage of :data:`STAGES` after its step's tick: median, 90th and 99th percentile.

    Only steps at which every stage has its marks from every vessel count
    (the first step, and steps a vessel skipped in paced mode, are left out);
    ``"steps"`` says how many.
    """
    marks = _read(run_dir)
    ticks = {k: ts[0] for k, ts in marks.get("plant", {}).get("tick", {}).items()}
    rows = []
    for k, t0 in sorted(ticks.items()):
        row = []
        for _label, kind, what, reduce in STAGES:
            ts = marks.get(kind, {}).get(what, {}).get(k)
            if ts is None or (kind != "link" and len(ts) < n_vessels):
                break
            row.append((min(ts) if reduce == "min" else max(ts)) - t0)
        else:
            if k > 0:
                rows.append(row)
    if not rows:
        return {"steps": {"count": 0}}
    delays_ms = np.asarray(rows) * 1e3
    figures: dict[str, dict[str, float]] = {"steps": {"count": len(rows)}}
    for i, (label, *_rest) in enumerate(STAGES):
        p50, p90, p99 = np.percentile(delays_ms[:, i], [50, 90, 99])
        figures[label] = {"p50": round(float(p50), 3), "p90": round(float(p90), 3), "p99": round(float(p99), 3)}
    return figures


def vessel_step_latency(run_dir: Path) -> dict[str, dict[str, float]]:
    """How long a vessel's step takes (ms, its step message in to its command out), over every vessel's steps:
    median, 90th percentile and count, for the steps ``"with a query"`` (it asked the plant for its
    measurement and waited for the answer) and ``"without"`` (none needed, or it came with the step message).
    """
    out: dict[str, list[float]] = {"with a query": [], "without": []}
    for path in sorted((Path(run_dir) / "logs").glob("trace-vessel-*.json")):  # each vessel's own marks
        own = json.loads(path.read_text())
        rx = {int(k): t for k, t in own.get("rx", [])}
        queried = {int(k) for k, _ in own.get("query", [])}
        for k, t in own.get("cmd", []):
            if int(k) in rx:
                out["with a query" if int(k) in queried else "without"].append(1e3 * (t - rx[int(k)]))
    figures: dict[str, dict[str, float]] = {}
    for label, values in out.items():
        if values:
            p50, p90 = np.percentile(values, [50, 90])
            figures[label] = {"p50": round(float(p50), 3), "p90": round(float(p90), 3), "count": len(values)}
    return figures


__all__ = ["STAGES", "StepTrace", "chain_latency", "vessel_step_latency"]
