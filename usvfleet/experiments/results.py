"""``results.csv`` of a sweep: its columns, and writing and reading it (one row per run)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from usvfleet.experiments.metrics import METRIC_COLUMNS

ID_COLUMNS = ("run_id", "block", "status", "error", "runtime", "seed", "params")
EFFECTIVE_COLUMNS = (
    "strategy", "coding", "period_s", "levels", "n_vessels", "formation", "delta_min", "delta_max", "duration_s", "dt_s",
    "profile", "loss_model", "loss", "burst_length", "delay_s", "jitter_s", "rate_bps", "overhead_bits",
    "queue_policy", "queue_limit", "range_m", "link_overrides", "partition",
)
RESULT_COLUMNS: tuple[str, ...] = ID_COLUMNS + EFFECTIVE_COLUMNS + METRIC_COLUMNS + ("wall_s",)
"""Columns of ``results.csv`` in order (see the module docstring and :mod:`usvfleet.experiments.metrics`)."""


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    return str(value)


def write_results(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``results.csv`` (columns :data:`RESULT_COLUMNS`, one row per run), atomically."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for row in rows:
            w.writerow([_csv_value(row.get(c)) for c in RESULT_COLUMNS])
    tmp.replace(path)


def read_results(path: Path) -> list[dict[str, Any]]:
    """Read ``results.csv`` back; numeric columns become floats (``inf``/``nan`` included)."""
    numeric = set(METRIC_COLUMNS) | {"seed", "period_s", "levels", "n_vessels", "delta_min", "delta_max",
                                     "duration_s", "dt_s", "loss", "burst_length", "delay_s", "jitter_s", "rate_bps",
                                     "overhead_bits", "queue_limit", "range_m", "link_overrides", "wall_s"}
    out = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if k in numeric and v != "":
                    row[k] = float(v)
                else:
                    row[k] = v
            out.append(row)
    return out


