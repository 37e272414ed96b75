"""Benchmark: how far the fleet runtime is from the limit of its transport, in one run.

Run: ``.venv/bin/python bench/bench_limit.py [--duration 40] [--round-trips 3000] [--pairs 2] [--paced
[--paced-cases 20:0.01,...] [--baseline JSON [--baseline-pairs 2]]]``.

Prints, measured in this one run on this machine:

1. the transport's own cost per delivered message: a ping-pong between two
   processes through a router, and peer to peer as on the fleet's direct data
   path (``fleet.data_path``), with the fleet's Zenoh settings and receive
   path (``bench/bench_transport.py``);
2. the in-process runtime on the paper scenario: real-time factor and compute
   per step, without and with the recording the fleet's viz process writes;
3. the fleet runtime on the paper scenario in lockstep, with the viz process
   and a recording, then without the viz process: real-time factor of the
   clock phase, CPU per step of every process together (router and launcher
   included, clock phase only, from ``summary.json``), deliveries per step,
   start-up + shutdown wall time;
4. the ratio CPU per step / (deliveries per step x ping-pong cost per message
   of their path + in-process compute per step) (target <= 1.3; for the runs with
   viz also against the in-process compute with the same recording; and against a
   ping-pong measured again right after each pair, since the VM's speed drifts) and the real-time factor
   with viz over without (target >= 0.9), per pair of runs (``--pairs``, in
   the order AB, BA, ...: the speed of a shared VM drifts) and their
   geometric mean;
5. with ``--paced``: late commands of 20 vessels at dt 10 ms, 50 vessels at
   dt 20 ms and 50 vessels at dt 10 ms, paced at speed 1, and for each where a
   step's time goes (``fleet.trace_steps``: the delay after the plant's tick
   until the link has it, has sent every step message, the first and the last
   vessel have theirs, the last command is sent and is at the plant); with
   ``--baseline``, each paced case also in pairs against those defaults (e.g.
   the router data path without batch scheduling: what the current defaults
   gain, measured in the same minutes).

The machine is shared: quote ratios from one run, and the load average
printed at the start.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("CI", "true")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_transport import measure  # noqa: E402

from usvfleet.config import defaults as D  # noqa: E402
from usvfleet.config import scenario as S  # noqa: E402
from usvfleet.config.formations import generate  # noqa: E402
from usvfleet.fleet.launcher import launch  # noqa: E402
from usvfleet.fleet.trace import STAGES, chain_latency, vessel_step_latency  # noqa: E402
from usvfleet.inproc import simulate  # noqa: E402
from usvfleet.output.inproc_viz import InprocViz  # noqa: E402
from usvfleet.output.runviz import RunViz  # noqa: E402
from usvfleet.viz.cli import ViewerOptions  # noqa: E402


class NoViewer:
    no_rrd = True


def fleet(sc: S.Scenario, viz: bool, clock: str = "lockstep", speed: float = 1.0, trace: bool = False,
          overrides: dict | None = None) -> dict:
    """Summary of one fleet run; with ``trace``, its ``chain`` (usvfleet.fleet.trace.chain_latency) too.

    ``overrides`` are defaults-registry changes for this run only (``{"fleet.data_path": "router"}``).
    """
    D.set_defaults(fleet__trace_steps=trace, **{k.replace(".", "__"): v for k, v in (overrides or {}).items()})
    try:
        with tempfile.TemporaryDirectory() as d:
            res = launch(sc, Path(d) / "run", clock=clock, speed=speed, viewer_args=None if viz else NoViewer())
            s = res["summary"]
            if res["code"] != 0 or s is None:
                # keep the failed run's folder (logs, pids, summary so far): the temporary one goes with it
                kept = Path(tempfile.gettempdir()) / f"bench_limit-failed-{time.strftime('%Y%m%dT%H%M%S')}"
                shutil.copytree(Path(d) / "run", kept, dirs_exist_ok=True)
                raise SystemExit(f"fleet run failed (its folder kept in {kept}): {res['error'][-1500:]}")
            if trace:
                s["chain"] = chain_latency(Path(d) / "run", S.resolve(sc).n)
                s["vessel_step"] = vessel_step_latency(Path(d) / "run")
    finally:
        D.reset_defaults()
    return s


def describe(name: str, s: dict) -> str:
    f = s["processes"]["fleet"]
    startup = s["wall_s"] - (s.get("plant_wall_s") or 0.0)
    top = sorted(((p["cpu_clock_s"] or 0.0, n) for n, p in s["processes"].items() if n != "fleet"), reverse=True)[:4]
    heavy = ", ".join(f"{n} {1e3 * c / f['steps']:.2f}" for c, n in top)
    viz = s["processes"].get("viz")
    if viz is not None:  # the process the viz ratio is about, wherever it ranks
        heavy += f"; viz process {1e3 * (viz['cpu_clock_s'] or 0.0) / f['steps']:.3f}"
    return (f"  {name:<26} {s['realtime_factor']:6.2f}x real time  CPU/step {f['cpu_clock_per_step_ms']:5.2f} ms  "
            f"deliveries/step {f['deliveries_per_step']:5.2f}  start-up+shutdown {startup:4.1f} s\n"
            f"  {'':<26} heaviest (ms/step): {heavy}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds of the paper runs")
    ap.add_argument("--round-trips", type=int, default=3000)
    ap.add_argument("--paced", action="store_true", help="also the paced runs of 20 and 50 vessels")
    ap.add_argument("--pairs", type=int, default=2,
                    help="pairs of paper runs with and without viz (AB, BA, ...; 0: none, the paced part only)")
    ap.add_argument("--baseline", default=None, metavar="JSON",
                    help='paced runs also with these defaults, in pairs with the current ones (e.g. '
                         '\'{"fleet.data_path": "router", "fleet.vessels_batch_sched": false}\')')
    ap.add_argument("--baseline-pairs", type=int, default=2, help="pairs (AB, BA, ...) per paced case with --baseline")
    ap.add_argument("--paced-duration", type=float, default=20.0, help="simulated seconds of each paced run")
    ap.add_argument("--paced-cases", default="5:0.01,20:0.01,20:0.02,50:0.02,50:0.01",
                    help="paced cases as VESSELS:DT_S, comma-separated")
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores)")

    pp = measure(args.round_trips)
    per_msg_ms = pp["cpu_per_msg_s"] * 1e3
    print(f"transport ping-pong      CPU per message {per_msg_ms:.3f} ms through the router "
          f"(router {pp['router_share']:.0%}), round trip median {pp['rtt_median_s'] * 1e6:.0f} us")
    direct = D.get("fleet.data_path") == "direct"
    if direct:
        pd = measure(args.round_trips, peer=True)
        per_msg_direct_ms = pd["cpu_per_msg_s"] * 1e3
        print(f"                         CPU per message {per_msg_direct_ms:.3f} ms peer to peer (the direct data "
              f"path), round trip median {pd['rtt_median_s'] * 1e6:.0f} us")
    else:
        per_msg_direct_ms = per_msg_ms

    paper = S.load("paper").with_overrides(duration_s=args.duration)
    steps = round(args.duration / paper.dt_s)
    inproc_wall, compute_ms = inproc(paper, steps, record=False)
    print(f"in-process paper         {args.duration / inproc_wall:6.1f}x real time, compute {compute_ms:.3f} ms/step "
          f"of CPU")
    rec_wall, compute_rec_ms = inproc(paper, steps, record=True)
    print(f"in-process paper + rrd   {args.duration / rec_wall:6.1f}x real time, compute {compute_rec_ms:.3f} ms/step "
          f"of CPU (the same recording as the fleet's viz process)")

    # pairs in the order AB, BA, AB, ...: the machine's speed drifts (a shared VM), and a drift then
    # favours neither side of the with / without viz ratio
    runs: dict[bool, list[dict]] = {True: [], False: []}
    pair_ratios = []
    # the ping-pong again right after each pair (a third of the round trips): this VM's speed changes
    # within a minute, and a pair is then compared with the transport's cost in the same minute too
    for i in range(args.pairs):
        pair = {}
        for viz in ((True, False) if i % 2 == 0 else (False, True)):
            pair[viz] = fleet(paper, viz=viz)
            runs[viz].append(pair[viz])
            print(describe("fleet paper, viz + rrd" if viz else "fleet paper, no viz", pair[viz]))
        pair_ratios.append(pair[True]["realtime_factor"] / pair[False]["realtime_factor"])
        near_router = measure(max(1, args.round_trips // 3))["cpu_per_msg_s"] * 1e3
        near_peer = measure(max(1, args.round_trips // 3), peer=True)["cpu_per_msg_s"] * 1e3 if direct else near_router
        print(f"  ping-pong after this pair: {near_peer:.3f} ms per message peer to peer, {near_router:.3f} ms "
              "through the router")
        for s in pair.values():
            s["ping_pong_after_ms"] = (near_peer, near_router)  # this bench's own field of the summary

    for name, viz in (("with viz", True), ("without viz", False)):
        for s in runs[viz]:
            f = s["processes"]["fleet"]
            on_path, routed = split_deliveries(s, direct)
            transport_ms = on_path * per_msg_direct_ms + routed * per_msg_ms
            limit = transport_ms + compute_ms
            near_peer, near_router = s["ping_pong_after_ms"]
            near_limit = on_path * near_peer + routed * near_router + compute_ms
            print(f"  ratio {name:<12} CPU/step / (deliveries x ping-pong + compute) = "
                  f"{f['cpu_clock_per_step_ms']:.2f} / ({on_path:.1f} x {per_msg_direct_ms:.3f} + {routed:.1f} x "
                  f"{per_msg_ms:.3f} + {compute_ms:.3f}) = {f['cpu_clock_per_step_ms'] / limit:.2f}  (target <= 1.3); "
                  f"with the ping-pong after its pair {f['cpu_clock_per_step_ms'] / near_limit:.2f}")
            if viz:  # against the in-process compute of the same job: simulation and recording
                print(f"  {'':<18} with the recording's compute in-process: {f['cpu_clock_per_step_ms']:.2f} / "
                      f"({transport_ms:.2f} + {compute_rec_ms:.3f}) = "
                      f"{f['cpu_clock_per_step_ms'] / (transport_ms + compute_rec_ms):.2f}")
    if pair_ratios:  # --pairs 0: the paced part only
        geo = math.exp(sum(math.log(r) for r in pair_ratios) / len(pair_ratios))
        best_without = max(s["realtime_factor"] for s in runs[False])
        print(f"  real-time factor with viz / without, per pair: {', '.join(f'{r:.2f}' for r in pair_ratios)}; "
              f"geometric mean {geo:.2f}, median {statistics.median(pair_ratios):.2f}  (target >= 0.9);  fleet / in-process = "
              f"{best_without * inproc_wall / args.duration:.3f}")

    if args.paced:
        for dt in (0.01, 0.02):
            print(f"  plain sleep loop at {dt * 1e3:.0f} ms (this machine's floor): "
                  f"{100 * sleep_loop_late_fraction(dt, 20.0):.1f} % of the ticks late")
        for n, dt in parse_cases(args.paced_cases):
            sc = generate("line", n, duration_s=args.paced_duration, dt_s=dt)
            s = fleet(sc, viz=False, clock="paced", trace=True)
            f = s["processes"]["fleet"]
            print(f"  paced {n} vessels dt {dt * 1e3:.0f} ms: late steps {s['late_steps']}/{s['steps']} "
                  f"({late_percent(s):.1f} %), late commands "
                  f"{100 * (s.get('late_commands') or 0) / max(s['steps'] * n, 1):.2f} %, achieved "
                  f"{s['realtime_factor']:.2f}x, CPU/step {f['cpu_clock_per_step_ms']:.2f} ms "
                  f"({f['cpu_clock_per_step_ms'] / (2e3 * dt):.0%} of the 2 cores), command delay ms "
                  f"{s.get('command_delay_ms')}")
            chain = s["chain"]
            print(f"    where a step's time goes (ms after the plant's tick, p50 / p90 / p99, {chain['steps']['count']} steps):")
            for label, *_ in STAGES:
                if label in chain:
                    c = chain[label]
                    print(f"      {label:<34} {c['p50']:6.2f} / {c['p90']:6.2f} / {c['p99']:6.2f}")
            # a sensing query holds a vessel's step for a round trip to the plant (fleet.sense_in_step avoids most)
            steps = ", ".join(f"{label} {c['p50']:.2f} / {c['p90']:.2f} ms ({c['count']} steps)"
                              for label, c in s["vessel_step"].items())
            print(f"    a vessel's own step (step message in to command out), median / p90: {steps}")
            if args.baseline:
                paired_baseline(sc, json.loads(args.baseline), args.baseline_pairs)
    return 0


def inproc(sc: S.Scenario, steps: int, record: bool) -> tuple[float, float]:
    """Wall time (s) and compute per step (ms of CPU) of an in-process run of ``sc``.

    With ``record``, it writes the recording the fleet's viz process writes (its logger, to a file in a
    temporary folder): the compute a run with viz + rrd has in any runtime. CPU, not wall, is the
    compute: on a loaded machine the wall time is mostly waiting.
    """
    with tempfile.TemporaryDirectory() as d:
        recorder = InprocViz(RunViz(sc, ViewerOptions(rrd=Path(d) / "recording.rrd"), run_name="bench")) if record else None
        hooks = {"on_step": recorder.on_step, "on_trigger": recorder.on_trigger,
                 "on_event": recorder.on_event} if recorder is not None else {}
        t0, c0 = time.perf_counter(), time.process_time()
        simulate(sc, **hooks)
        if recorder is not None:
            recorder.close()
        wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return wall_s, 1e3 * cpu_s / steps


def late_percent(s: dict) -> float:
    """Share of a paced run's steps with a late command (%)."""
    return 100.0 * (s.get("late_steps") or 0) / max(s["steps"], 1)


def parse_cases(text: str) -> list[tuple[int, float]]:
    """``"20:0.01,50:0.02"`` -> [(20, 0.01), (50, 0.02)]: vessels and step (s) of each paced case."""
    try:
        cases = [(int(n), float(dt)) for n, dt in (c.split(":") for c in text.split(",") if c.strip())]
    except ValueError:
        raise SystemExit(f"--paced-cases: expected VESSELS:DT_S,... (e.g. 20:0.01), got {text!r}") from None
    if not cases or any(n < 1 or not dt > 0 for n, dt in cases):
        raise SystemExit(f"--paced-cases: at least one case, vessels >= 1 and a step > 0 s, got {text!r}")
    return cases


def paired_baseline(sc: S.Scenario, baseline: dict, pairs: int) -> None:
    """Late steps and CPU per step of paced runs with the current defaults and with ``baseline``, in pairs
    BA, AB, ..."""
    late: dict[str, list[float]] = {"current": [], "baseline": []}
    cpu: dict[str, list[float]] = {"current": [], "baseline": []}
    for i in range(pairs):
        for side in (("baseline", "current") if i % 2 == 0 else ("current", "baseline")):
            s = fleet(sc, viz=False, clock="paced", overrides=baseline if side == "baseline" else None)
            late[side].append(late_percent(s))
            cpu[side].append(s["processes"]["fleet"]["cpu_clock_per_step_ms"])
    for name, values, unit in (("late steps", late, "%"), ("CPU per step", cpu, "ms")):
        print(f"    {name}, current defaults: {', '.join(f'{x:.1f}' for x in values['current'])} {unit}; "
              f"baseline {json.dumps(baseline)}: {', '.join(f'{x:.1f}' for x in values['baseline'])} {unit}  "
              f"(medians {statistics.median(values['current']):.1f} / {statistics.median(values['baseline']):.1f} {unit})")


def split_deliveries(s: dict, direct: bool) -> tuple[float, float]:
    """Deliveries per step (clock phase) on the direct data path and through the router.

    On the direct path every delivery to a vessel, the leader, the plant and
    the link emulator (the tick too) travels peer to peer; the viewer and the
    launcher hear everything through the router. Without the direct path every
    delivery goes through the router.
    """
    procs, steps = s["processes"], max(s["steps"], 1)
    total = s["processes"]["fleet"]["deliveries_per_step"]
    if not direct:
        return 0.0, total
    on_path = sum((p.get("deliveries_clock") or 0) for n, p in procs.items()
                  if n in ("plant", "leader", "link") or n.startswith("vessel-")) / steps
    return on_path, max(total - on_path, 0.0)


def sleep_loop_late_fraction(period_s: float, duration_s: float) -> float:
    """Share of the ticks of a plain ``time.sleep`` loop that wake up after the next tick was due.

    The best a paced process can do on this machine (the VM pauses its virtual
    CPUs now and then); a paced fleet's late steps are read against it.
    """
    n = round(duration_s / period_s)
    t0 = time.perf_counter()
    late = 0
    for k in range(1, n + 1):
        due = t0 + k * period_s
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
        if time.perf_counter() > due + period_s:
            late += 1
    return late / n


if __name__ == "__main__":
    raise SystemExit(main())
