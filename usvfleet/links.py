"""Glue between a scenario and the link emulator of :mod:`netem` (both runtimes use it)."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

from .scenario import Scenario

FATE_FIELDS = ["send_s", "src", "dst", "seq", "bits", "fate", "reason", "deliver_s", "queue_delay_s"]


def make_link_model(sc: Scenario, links: Sequence[tuple[int, int]], validate: Callable[[bytes], bool] | None = None):
    """The link emulator for a scenario's ``[network]`` section, seeded by the run's seed."""
    from netem import LinkEmulator

    return LinkEmulator(sc.network, list(links), seed=sc.seed, dt_s=sc.dt_s, validate=validate)


def write_fate_log(path: Path, rows: Sequence[dict]) -> None:
    """Per-message fate log as CSV (one row per message copy)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FATE_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
