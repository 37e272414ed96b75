"""The loss-tolerance table of the README: the paper's scheme against ``self-triggered-lt`` under loss.

Runs the paper scenario in-process (40 s) for ``self-triggered``, ``self-triggered-lt`` with rules
1-4 only (``communication.lt_request`` off, ``communication.lt_blind_sample_s`` = 0, no drift cap),
``self-triggered-lt`` without rule 3's drift cap (``communication.lt_drift_cap`` off: the rules 1-6
of before) and ``self-triggered-lt`` with its defaults, on ideal links, under 40 % Bernoulli loss and
under 40 % Gilbert-Elliott loss with a mean burst of 5 messages, over seeds, and prints per cell how
many runs stay within 0.5 m over the second half ("within"), how many settle (every vessel within
0.5 m over the final quarter), the range of the largest error, the mean steady-state RMS error, the
information bit/s per vessel and the seeds that miss.

Usage: ``.venv/bin/python scripts/loss_tolerance.py [--jobs 2] [--burst-seeds 80] [--loss-seeds 40]
[--burst-first 0] [--loss-first 0] [--coding index|change] [--defaults '{"communication.lt_suspect_factor": 5}']``
(``--defaults``: registry overrides applied to every variant; ``--*-first``: the first seed of a cell, e.g.
the fresh seeds of the README: ``--burst-first 80 --burst-seeds 40 --loss-first 40 --loss-seeds 20``).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.experiments.metrics import run_metrics_from_recorder
from usvfleet.inproc import simulate

VARIANTS = (("paper", "self-triggered", {}),
            ("lt rules 1-4", "self-triggered-lt",
             {"communication__lt_request": False, "communication__lt_blind_sample_s": 0.0,
              "communication__lt_drift_cap": False}),
            ("lt no drift cap", "self-triggered-lt", {"communication__lt_drift_cap": False}),
            ("lt (default)", "self-triggered-lt", {}))


def run_one(task: tuple[str, dict, str, int, str]) -> tuple[float, float, float, float]:
    """(max error over the second half m, steady-state RMS m, settled 0/1, bit/s per vessel) of one run."""
    strategy, defaults, model, seed, coding = task
    D.reset_defaults()  # a pool worker runs several tasks
    D.set_defaults(**defaults)
    data = S.load("paper").model_dump(mode="python")
    data["seed"] = seed
    data["communication"]["strategy"] = strategy
    data["communication"]["coding"] = coding
    if model != "ideal":
        data["network"]["default"].update(loss_model=model, loss=0.4)
        if model == "gilbert":
            data["network"]["default"]["burst_length"] = 5.0
    result = simulate(S.validate_data(data))
    m = run_metrics_from_recorder(result.recorder, result.summary)
    return m["max_error_ss_m"], m["rms_error_ss_m"], m["converged"], m["info_bits_per_vessel_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--loss-seeds", type=int, default=40, help="number of seeds of the Bernoulli cell")
    ap.add_argument("--burst-seeds", type=int, default=80, help="number of seeds of the Gilbert-Elliott cell")
    ap.add_argument("--loss-first", type=int, default=0, help="first seed of the Bernoulli cell")
    ap.add_argument("--burst-first", type=int, default=0, help="first seed of the Gilbert-Elliott cell")
    ap.add_argument("--coding", choices=("index", "change"), default="index")
    ap.add_argument("--defaults", default="{}", help="JSON object of registry overrides for every variant")
    args = ap.parse_args()
    extra = {k.replace(".", "__"): v for k, v in json.loads(args.defaults).items()}
    cells = (("ideal", range(1)), ("bernoulli", range(args.loss_first, args.loss_first + args.loss_seeds)),
             ("gilbert", range(args.burst_first, args.burst_first + args.burst_seeds)))
    with ProcessPoolExecutor(args.jobs) as pool:
        for model, seeds in cells:
            n_seeds = len(seeds)
            for label, strategy, defaults in VARIANTS if n_seeds else ():
                tasks = [(strategy, {**defaults, **extra}, model, s, args.coding) for s in seeds]
                rows = list(pool.map(run_one, tasks))
                worst = [r[0] for r in rows]
                misses = [s for s, w in zip(seeds, worst) if w > 0.5]
                print(f"{model:9s} {label:15s} within {n_seeds - len(misses)}/{n_seeds} "
                      f"settle {sum(r[2] > 0 for r in rows)}/{n_seeds}  max {min(worst):.2f}-{max(worst):.2f} m  "
                      f"RMS {sum(r[1] for r in rows) / n_seeds:.3f} m  {sum(r[3] for r in rows) / n_seeds:.2f} bit/s"
                      + (f"  misses {misses if len(misses) <= 12 else str(len(misses)) + ' seeds'}" if misses else ""),
                      flush=True)


if __name__ == "__main__":
    main()
