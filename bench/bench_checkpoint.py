"""Benchmark: CPU of one checkpoint of the fleet plant's time series, rewritten whole or appended.

Run with ``.venv/bin/python bench/bench_checkpoint.py [--rows 500 2000] [--vessels 20 50]``.

For each fleet size and number of rows recorded so far, prints the CPU time
(ms) of one checkpoint written the old way (``RunRecorder.save_timeseries``
uncompressed: the whole time series so far, every ``fleet.checkpoint_s``) and
the way the plant writes it now (``RunRecorder.append_rows``: the rows since
the last checkpoint, here 50 steps, i.e. 0.5 s at dt 10 ms).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from usvfleet.output.record import ROWS_FILE, RunRecorder

ROWS_PER_CHECKPOINT = 50  # 0.5 s of wall time at dt 10 ms, paced at speed 1


def _filled(n: int, rows: int) -> RunRecorder:
    rng = np.random.default_rng(0)
    rec = RunRecorder(n, rows, np.zeros((n, 2)), [(i, i + 1) for i in range(1, n)])
    for k in range(rows):
        rec.record(k, 0.01 * k, rng.normal(size=(n, 2)), rng.normal(size=n), (0.0, 0.0), rng.normal(size=(n, 2)))
    return rec


def _cpu_ms(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return 1e3 * best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[500, 2000], help="rows recorded so far")
    ap.add_argument("--vessels", type=int, nargs="+", default=[20, 50])
    ap.add_argument("--repeat", type=int, default=5, help="best of this many (ms of CPU)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        for n in args.vessels:
            for rows in args.rows:
                rec = _filled(n, rows)
                rewrite = _cpu_ms(lambda: rec.save_timeseries(out, compress=False), args.repeat)

                def append() -> None:
                    rec.rows_appended = rows - ROWS_PER_CHECKPOINT
                    rec.append_rows(out)

                (out / ROWS_FILE).unlink(missing_ok=True)
                rec.append_rows(out)  # the header once
                appended = _cpu_ms(append, args.repeat)
                print(f"{n:3d} vessels, {rows:5d} rows so far: rewrite {rewrite:6.2f} ms, "
                      f"append {ROWS_PER_CHECKPOINT} rows {appended:5.2f} ms of CPU per checkpoint")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
