"""Index code against change code on the paper fleet (in-process, 40 s): ideal links and loss.

Ideal links: steady-state RMS error and information bit/s per vessel of self-triggered,
self-triggered-lt and periodic-index at several periods, with ``[communication] coding`` =
``"index"`` and ``"change"`` (the resynchronisation's full pairs counted), and for the
self-triggered family the ratio against the cheapest periodic-index setting (either coding)
with no larger error. Loss: Bernoulli 40 % and Gilbert-Elliott 40 % with mean burst 5 (seeds
0-9): how many seeds stay within 0.5 m after convergence (the largest ``max_error_after_20s_m``
of the vessels), how many settle (every vessel within 0.5 m over the final quarter), bit/s.

Usage: ``.venv/bin/python scripts/coding_experiment.py [--jobs 2] [--seeds 10] [--only ideal|loss]``
"""

from __future__ import annotations

import argparse
from multiprocessing import Pool

from usvfleet.config import scenario as S
from usvfleet.experiments.metrics import run_metrics_from_recorder
from usvfleet.inproc import simulate

CODINGS = ("index", "change")
IDEAL = [("self-triggered", 0.1), ("self-triggered-lt", 0.1)] + [("periodic-index", p) for p in (0.3, 0.4, 0.5, 0.75, 1.0)]
LOSSY = [("self-triggered", 0.1), ("self-triggered-lt", 0.1), ("periodic-index", 0.4)]
LOSSES = {"ideal": {}, "Bernoulli 40 %": {"loss_model": "bernoulli", "loss": 0.4},
          "Gilbert-Elliott 40 %, burst 5": {"loss_model": "gilbert", "loss": 0.4, "burst_length": 5.0}}
SELF_TRIGGERED = ("self-triggered", "self-triggered-lt")


def run(job: tuple[str, float, str, str, int]) -> dict:
    strategy, period_s, coding, loss, seed = job
    base = S.load("paper")
    net = base.network.model_dump()
    net["default"].update(LOSSES[loss])
    sc = base.with_overrides(seed=seed, network=net, communication={
        **base.communication.model_dump(), "strategy": strategy, "period_s": period_s, "coding": coding})
    result = simulate(sc)
    m = run_metrics_from_recorder(result.recorder, result.summary)
    ids = result.summary["vessel_ids"]
    return {"job": job, "rms": m["rms_error_ss_m"], "bits": m["info_bits_per_vessel_s"],
            "max_after": max(result.summary[str(i)]["max_error_after_20s_m"] for i in ids),
            "settled": m["converged"] == 1.0,
            "full_share": (sum(result.summary[str(i)].get("change_full_sent", 0) for i in ids)
                           / max(1, sum(result.summary[str(i)]["messages_sent"] for i in ids)))}


def label(strategy: str, period_s: float) -> str:
    return strategy if strategy in SELF_TRIGGERED else f"{strategy} {period_s:g} s"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--only", choices=("ideal", "loss"))
    args = ap.parse_args()
    jobs = []
    if args.only != "loss":
        jobs += [(s, p, c, "ideal", 0) for s, p in IDEAL for c in CODINGS]
    if args.only != "ideal":
        jobs += [(s, p, c, loss, seed) for loss in list(LOSSES)[1:] for s, p in LOSSY for c in CODINGS
                 for seed in range(args.seeds)]
    with Pool(args.jobs) as pool:
        rows = pool.map(run, jobs)
    ideal = {r["job"][:3]: r for r in rows if r["job"][3] == "ideal"}
    if ideal:
        print("ideal links: setting | coding | RMS (m) | bit/s per vessel | full pairs | x fewer bits than the "
              "cheapest periodic-index (either coding) with no larger error")
        pi = [r for k, r in ideal.items() if k[0] == "periodic-index"]
        for (s, p, c), r in ideal.items():
            text = f"{label(s, p):24s} {c:6s} {r['rms']:.3f} {r['bits']:6.2f}  {100 * r['full_share']:4.0f} %"
            if s in SELF_TRIGGERED:
                as_good = [o for o in pi if o["rms"] <= r["rms"]]
                if as_good:
                    best = min(as_good, key=lambda o: o["bits"])
                    text += (f"  {best['bits'] / r['bits']:.2f}x ({label(*best['job'][:2])}, {best['job'][2]}, "
                             f"{best['bits']:.1f} bit/s, {best['rms']:.3f} m)")
            print(text)
    for loss in list(LOSSES)[1:]:
        cells: dict[tuple, list[dict]] = {}
        for r in rows:
            if r["job"][3] == loss:
                cells.setdefault(r["job"][:3], []).append(r)
        if not cells:
            continue
        print(f"\n{loss}, seeds 0-{args.seeds - 1}: setting | coding | within 0.5 m | max error after 20 s (m) | "
              "settle | bit/s per vessel (mean)")
        for (s, p, c), cell in cells.items():
            worst = [r["max_after"] for r in cell]
            print(f"{label(s, p):24s} {c:6s} {sum(w <= 0.5 for w in worst):2d}/{len(cell)}  "
                  f"{min(worst):.2f}-{max(worst):.2f}  {sum(r['settled'] for r in cell):2d}/{len(cell)}  "
                  f"{sum(r['bits'] for r in cell) / len(cell):5.1f}")


if __name__ == "__main__":
    main()
