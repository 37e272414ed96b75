"""Estimate what coding index changes instead of indices would cost on an ideal link.

Runs the paper scenario (in-process, 40 s) for the self-triggered strategies and periodic-index at
several periods, records every vessel's transmitted index pairs, and prices each message with a
change code that is never longer than the index pair (10 bits for P = 31) and is self-delimiting by
the message's length: 1 bit for an unchanged pair, 3 bits for a change of at most one quantizer level
per axis (8 cases), 10 bits (the full pair) otherwise and for a vessel's first message. Prints the
steady-state RMS error and the information bit/s per vessel with the index code and with the change
code. Nothing is changed in the run: the code is priced, not transmitted.

Usage: ``.venv/bin/python scripts/change_code_estimate.py``
"""

from __future__ import annotations

import collections

from usvfleet.config import scenario as S
from usvfleet.experiments.metrics import run_metrics_from_recorder
from usvfleet.inproc import simulate

RUNS = (("self-triggered", 0.1), ("self-triggered-lt", 0.1), ("periodic-index", 0.3), ("periodic-index", 0.4),
        ("periodic-index", 0.75), ("periodic-index", 1.0))


def change_code_bits(previous: tuple[int, int] | None, current: tuple[int, int]) -> int:
    """Bits of one message of the change code (module docstring)."""
    if previous is None:
        return 10
    dx, dy = current[0] - previous[0], current[1] - previous[1]
    if dx == 0 and dy == 0:
        return 1
    if abs(dx) <= 1 and abs(dy) <= 1:
        return 3
    return 10


def main() -> None:
    base = S.load("paper")
    for strategy, period_s in RUNS:
        sc = base.with_overrides(communication={**base.communication.model_dump(), "strategy": strategy,
                                                "period_s": period_s})
        sent: dict[int, list[tuple[int, int]]] = collections.defaultdict(list)
        result = simulate(sc, on_trigger=lambda _k, _t, vid, index: sent[vid].append(index))
        metrics = run_metrics_from_recorder(result.recorder, result.summary)
        messages = sum(len(v) for v in sent.values())
        bits = 0
        for seq in sent.values():
            previous = None
            for index in seq:
                bits += change_code_bits(previous, index)
                previous = index
        per_vessel_s = sc.duration_s * len(sent)
        label = strategy if strategy.startswith("self") else f"{strategy} {period_s:g} s"
        print(f"{label:24s} RMS {metrics['rms_error_ss_m']:.3f} m   "
              f"index code {10 * messages / per_vessel_s:5.1f} bit/s"
              f"   change code {bits / per_vessel_s:5.1f} bit/s per vessel")


if __name__ == "__main__":
    main()
