"""Benchmark: cost of FleetLogger calls in microseconds, and of a paper run's recording.

Run with ``CI=true .venv/bin/python bench/bench_viz.py [--vessels 5 50] [--rrd DIR]``.
It logs a synthetic run (plant step 10 ms, default throttles) to an ``.rrd``
file in a temporary folder and prints, per fleet size, the mean cost per
plant step of ``log_state`` and the cost of each kind of call.

With ``--paper [--flush-every 5 20] [--reps 3]`` it instead replays what the
viz process gets in a run of the paper scenario (its truth frames, link
statistics, triggers and events on the wire, captured from the in-process
runtime) into the viz process's own intake, a wake-up's samples together
every 0.5 s of simulation time, flushing the file every so many
seconds of simulation time as the fleet's checkpoints do (5 s of simulation:
0.5 s of wall time at 10x real time; 20 s: 2 s), and prints the CPU time of
the whole recording and of each kind of call, in ms per run (the least of
``--reps`` replays).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from usvfleet.viz.cli import ViewerOptions
from usvfleet.viz.logger import FleetLogger
from usvfleet.viz.recording import close_recording, open_recording, recording_id_for


def _fleet(n: int) -> tuple[list[int], dict[int, tuple[float, float]], list[tuple[int, int]]]:
    ids = list(range(1, n + 1))
    offsets = {i: (5.0 * ((i // 2) * (-1) ** i), 5.0 * (-(i // 2) * (-1) ** i)) for i in ids}
    edges = [(i, i + 1) for i in ids[:-1]]
    return ids, offsets, edges


def bench(n: int, steps: int, dt: float, out_dir: Path) -> dict[str, float]:
    """Log ``steps`` plant steps of an ``n``-vessel fleet; return timings in µs.

    Parameters
    ----------
    n : int
        Number of vessels.
    steps : int
        Plant steps to log.
    dt : float
        Plant step (s).
    out_dir : pathlib.Path
        Folder for the recording.

    Returns
    -------
    dict[str, float]
        Mean costs in microseconds: per step, per map frame, per scalar-only
        frame, per throttled (skipped) call, per trigger, per link snapshot.
    """
    ids, offsets, edges = _fleet(n)
    rec = open_recording("usvfleet-bench", recording_id_for(f"bench-{n}"), ViewerOptions(rrd=out_dir / f"bench_{n}.rrd"))
    lg = FleetLogger(rec)
    tt = np.linspace(0.0, steps * dt, 200)
    lg.log_setup(ids, offsets, edges, ids, np.c_[tt, 5 * np.sin(0.1 * tt)], {}, "bench")
    off = np.array([offsets[i] for i in ids])
    rng = np.random.default_rng(0)
    links = {f"{a}->{b}": "delivering" for a, b in edges} | {f"{b}->{a}": "lossy" for a, b in edges}
    # pre-compute inputs so that only logging is timed
    ts = np.arange(steps) * dt
    leaders = np.c_[ts, 5 * np.sin(0.1 * ts)]
    jitter = rng.normal(0, 0.3, (steps, n, 2))
    per_kind: dict[str, list[float]] = {"map": [], "scalar": [], "skip": []}
    total = 0.0
    for k in range(steps):
        pos = leaders[k] + off + jitter[k]
        err = jitter[k]
        before = (lg.stats.map_frames, lg.stats.scalar_frames)
        t0 = time.perf_counter()
        lg.log_state(float(ts[k]), k, pos, np.full(n, 0.1), (leaders[k, 0], leaders[k, 1]), err, err, links)
        el = time.perf_counter() - t0
        total += el
        if lg.stats.map_frames != before[0]:
            per_kind["map"].append(el)
        elif lg.stats.scalar_frames != before[1]:
            per_kind["scalar"].append(el)
        else:
            per_kind["skip"].append(el)
    t0 = time.perf_counter()
    n_trig = 1000
    for j in range(n_trig):
        lg.log_trigger(j * 0.01, 1 + j % n, 0.5, (j % 31 - 15, 2))
    trig = (time.perf_counter() - t0) / n_trig
    counters = {
        "links": {
            key: {"sent": 0, "delivered": 0, "dropped": {"loss": 0, "queue": 0}, "bits_offered": 0,
                  "bits_delivered": 0, "latency_mean_s": 0.01, "queue_max": 1}
            for key in links
        },
        "total": {"sent": 0, "delivered": 0},
    }
    link_times = []
    for j in range(200):
        for st in counters["links"].values():
            st["sent"] += 5
            st["delivered"] += 4
            st["bits_offered"] += 50
            st["bits_delivered"] += 40
        t0 = time.perf_counter()
        lg.log_link_stats(steps * dt + j * 0.1, counters)
        link_times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    close_recording(rec)
    close_s = time.perf_counter() - t0
    us = 1e6
    return {
        "vessels": n,
        "steps": steps,
        "per_step_us": total / steps * us,
        "map_frame_us": float(np.mean(per_kind["map"])) * us,
        "scalar_frame_us": float(np.mean(per_kind["scalar"])) * us,
        "throttled_call_us": float(np.mean(per_kind["skip"])) * us,
        "trigger_us": trig * us,
        "link_snapshot_us": float(np.mean(link_times)) * us,
        "close_ms": close_s * 1e3,
        "rrd_kib": (out_dir / f"bench_{n}.rrd").stat().st_size / 1024,
    }


def paper_inputs() -> list[tuple[float, tuple]]:
    """What a viz process gets in a paper run, in order, as ``(t_s, sample)`` with ``sample`` the
    ``(kind, key, payload, attachment)`` of its inbox: ``truth/frame`` messages of ``viz.frames_per_message``
    ticks at the plant's rule, ``stats/link`` every ``viz.link_stats_period_s``, the plant's ``stats/triggers`` (just before each
    frame message) and ``events``; captured from the in-process runtime and put in the fleet's wire form."""
    from usvfleet.config import defaults as D
    from usvfleet.config import scenario as S
    from usvfleet.fleet.transport import Keys
    from usvfleet.fleet.wire import pack_link_stats, pack_tick, pack_triggers
    from usvfleet.inproc import simulate

    keys = Keys("bench-paper")
    items: list[tuple[float, tuple]] = []
    link_period_s = float(D.get("viz.link_stats_period_s"))
    frame_period_s = float(D.get("viz.scalar_period_s"))
    per_message = int(D.get("viz.frames_per_message"))
    next_t = {"link": 0.0, "frame": 0.0}
    frames: list[bytes] = []
    triggers: list[tuple[int, float, int, int, int]] = []

    def flush_frames(t: float) -> None:
        items.extend((t, ("trigger", keys.stats("triggers"), m, None)) for m in pack_triggers(triggers))
        triggers.clear()
        if frames:
            items.append((t, ("tick", keys.truth("frame"), b"".join(frames), None)))
            frames.clear()

    def on_step(k, t, plant, links) -> None:
        if t >= next_t["frame"] - 1e-9:  # the plant's rule (usvfleet.fleet.nodes.plant)
            next_t["frame"] = t + frame_period_s
            xy = plant.positions()
            zeros = np.zeros(len(xy))
            frames.append(pack_tick(k, t, 0, tuple(plant.leader_position()), xy[:, 0], xy[:, 1], plant.psi, zeros,
                                    zeros, zeros))
            if len(frames) >= per_message:
                flush_frames(t)
        if t + 1e-9 >= next_t["link"]:
            next_t["link"] = t + link_period_s
            payload = pack_link_stats(k, t, links.counter_rows(), list(links.link_state().values()))
            items.append((t, ("link", keys.stats("link"), payload, None)))

    def on_trigger(k, t, vid, index) -> None:
        ix, iy = (0, 0) if index is None else index
        triggers.append((k, t, vid, ix, iy))  # the plant passes them on with its next frame message

    def on_event(t, text) -> None:
        items.append((t, ("event", keys.events, json.dumps({"t_s": t, "text": text, "level": "WARN"}).encode(), None)))

    simulate(S.load("paper"), on_step=on_step, on_trigger=on_trigger, on_event=on_event)
    if frames or triggers:
        flush_frames(items[-1][0])
    return items


def replay_paper(items: list[tuple[float, tuple]], flush_every_s: float, out_dir: Path,
                 wake_s: float = 0.5) -> dict[str, float]:
    """CPU time (ms) of recording ``items`` (:func:`paper_inputs`) as the fleet's viz process does
    (:class:`usvfleet.fleet.nodes.viz._Intake`): a wake-up's samples together, every ``wake_s`` of simulation
    time (``viz.batch_s`` of wall time at 10x real time), the file flushed every ``flush_every_s``.

    Returns the total and its parts: ``frames`` (decoding the frames, the plots; the map is drawn at the
    flushes), ``link`` (logging the link statistics; their decoding is in ``other``), ``trigger`` (triggers and
    events), ``other`` (the rest of the wake-ups: decoding, dispatch) and ``flush`` (the checkpoints and the last
    flush, with the map frames drawn then).
    """
    from types import SimpleNamespace

    from usvfleet.config import scenario as S
    from usvfleet.fleet.nodes.viz import _Intake
    from usvfleet.output.runviz import RunViz

    sc = S.load("paper")
    viz = RunViz(sc, ViewerOptions(rrd=out_dir / "paper.rrd"), run_name="bench-paper")
    fp = SimpleNamespace(counters=SimpleNamespace(malformed=0), params=viz.fp)
    intake = _Intake(viz, fp)
    acc: dict[str, float] = {}

    def timed(name: str, fn):
        def call(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                acc[name] = acc.get(name, 0.0) + time.thread_time() - t0
        return call

    intake._log_frames = timed("frames", intake._log_frames)
    intake._take = timed("trigger", intake._take)
    viz.link_snapshots = timed("link", viz.link_snapshots)
    next_flush, next_wake, batch = flush_every_s, wake_s, []
    total = 0.0
    for k, (t, sample) in enumerate(items):
        batch.append(sample)
        if t >= next_wake - 1e-9 or k == len(items) - 1:
            next_wake = t + wake_s
            t0 = time.thread_time()
            intake.take(batch)
            total += time.thread_time() - t0
            batch = []
        if t >= next_flush:
            t0 = time.thread_time()
            viz.flush()
            acc["flush"] = acc.get("flush", 0.0) + time.thread_time() - t0
            next_flush += flush_every_s
    t0 = time.thread_time()
    viz.log.flush()
    acc["flush"] = acc.get("flush", 0.0) + time.thread_time() - t0
    viz.close()
    if fp.counters.malformed:
        raise SystemExit(f"{fp.counters.malformed} samples refused in the replay")
    acc["other"] = total - sum(v for key, v in acc.items() if key != "flush")
    acc["total"] = total + acc["flush"]
    return {key: 1e3 * v for key, v in acc.items()}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print one JSON line per fleet size (or per flush interval with ``--paper``)."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vessels", type=int, nargs="+", default=[5, 50])
    ap.add_argument("--steps", type=int, default=4000, help="plant steps (default 4000 = 40 s at 10 ms)")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--rrd", type=Path, default=None, help="keep the recordings in this folder")
    ap.add_argument("--paper", action="store_true", help="replay a paper run's viz inputs instead")
    ap.add_argument("--flush-every", type=float, nargs="+", default=[5.0, 20.0],
                    help="with --paper: simulated seconds between two flushes (one line each)")
    ap.add_argument("--reps", type=int, default=3, help="with --paper: replays per line (the least is printed)")
    args = ap.parse_args(argv)
    if args.paper:
        items = paper_inputs()
        for every in args.flush_every:
            runs = []
            for _ in range(max(1, args.reps)):
                with tempfile.TemporaryDirectory() as tmp:
                    runs.append(replay_paper(items, every, Path(tmp)))
            best = {key: min(r.get(key, 0.0) for r in runs) for key in runs[0]}
            print(json.dumps({"flush_every_sim_s": every, **{f"{k}_ms": round(v, 1) for k, v in sorted(best.items())}}))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.rrd or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for n in args.vessels:
            res = bench(n, args.steps, args.dt, out)
            print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
