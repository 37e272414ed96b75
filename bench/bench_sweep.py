"""Benchmark: runs per minute of the ``paper-stress`` grid, in-process, with 2 jobs.

By default a stratified subset is run (every k-th run of the expanded grid, so
every block and strategy is represented) and the time of the whole grid is
extrapolated; ``--full`` runs the whole grid. The target of issue 6 is the
whole built-in grid in under 15 minutes on a 2-core machine.

Usage::

    .venv/bin/python bench/bench_sweep.py [--sample 120] [--jobs 2] [--full] [--out DIR] [--runtime fleet]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from usvfleet.experiments import grid as G
from usvfleet.experiments import sweep as W


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=120, help="runs of the subset (default 120)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="run the whole grid")
    ap.add_argument("--runtime", choices=["inproc", "fleet"], default="inproc",
                    help="fleet: every run as a real fleet of processes (use a small --sample)")
    ap.add_argument("--out", type=Path, help="output folder (default: a temporary one)")
    args = ap.parse_args(argv)

    grid = G.load_grid("paper-stress")
    t0 = time.perf_counter()
    specs = G.expand(grid, args.runtime)  # run ids hash the runtime too
    expand_s = time.perf_counter() - t0
    total = len(specs)
    if args.full or args.sample >= total:
        chosen = specs
    else:
        step = total / args.sample
        chosen = [specs[int(k * step)] for k in range(args.sample)]
    keep_ids = {s.run_id for s in chosen}
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    print(f"paper-stress: {total} runs in {len(grid.blocks)} blocks, expanded and validated in {expand_s:.2f} s")
    print(f"running {len(chosen)} of them ({'all' if chosen is specs else 'every ~%.1f-th' % (total / len(chosen))}) "
          f"{args.runtime} with {args.jobs} jobs on {os.cpu_count()} CPUs into {out}")
    t1 = time.perf_counter()
    result = W.run_sweep(grid, out, runtime=args.runtime, jobs=args.jobs, progress=True, report=False,
                         only=lambda s: s.run_id in keep_ids)
    wall = time.perf_counter() - t1
    n = len(result["rows"])
    if n == 0:
        raise SystemExit("no run of the sample was executed")
    rate = n / wall * 60.0
    whole_s = total / rate * 60.0 + expand_s
    sim_s = sum(float(r.get("wall_s") or 0.0) for r in result["rows"])
    print(f"{n} runs ({len(result['failed'])} failed) in {wall:.1f} s wall: {rate:.0f} runs/min "
          f"(mean {sim_s / max(n, 1):.2f} s per run in a worker)")
    print(f"whole paper-stress grid ({total} runs): {whole_s / 60.0:.1f} min estimated "
          f"({'within' if whole_s < 900 else 'over'} the 15 min target)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
