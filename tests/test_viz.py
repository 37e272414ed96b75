"""Headless tests of the Rerun visualisation library (``viz``).

No viewer is ever started: ``--viewer`` is only tested for its refusal, and the
remote-viewer test uses the Rerun binary's windowless ``URL --save FILE`` mode.
Every child process runs in its own session, on loopback, and is stopped.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from usvfleet.viz import entities as E
from usvfleet.viz._env import display_available, rerun_env
from usvfleet.viz.blueprint import fleet_blueprint
from usvfleet.viz.cli import ViewerOptions, ViewerUnavailableError, add_viewer_args
from usvfleet.viz.logger import FleetLogger
from usvfleet.viz.reader import merge_recordings, read_recording, verify_recording
from usvfleet.viz.recording import close_recording, open_recording, recording_id_for
from usvfleet.viz.remote import RemoteCapture
from usvfleet.viz.view import view_run

PY = sys.executable
TESTS = Path(__file__).resolve().parent

IDS = [1, 2, 3, 4, 5]
OFFSETS = {1: (0.0, 0.0), 2: (-5.0, 5.0), 3: (5.0, -5.0), 4: (-10.0, 10.0), 5: (10.0, -10.0)}
EDGES = [(4, 2), (2, 1), (1, 3), (3, 5)]
DT = 0.01
DURATION = 20.0


@dataclass
class SyntheticRun:
    """What the synthetic run logged."""

    rrd: Path | None
    steps: int
    triggers: int
    triggers_per_vessel: dict[int, int]
    last_t: float
    stats: object


def _trigger_schedule(seed: int = 7) -> list[tuple[float, int, float | None, tuple[int, int]]]:
    """Known triggers: per vessel, inter-event times in [0.05, 3] s, up to DURATION."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, int, float | None, tuple[int, int]]] = []
    for v in IDS:
        t, prev = float(rng.uniform(0.0, 0.2)), None
        while t < DURATION:
            s = (int(rng.integers(-15, 16)), int(rng.integers(-15, 16)))
            out.append((t, v, None if prev is None else t - prev, s))
            prev = t
            t += float(rng.uniform(0.05, 3.0))
    out.sort(key=lambda e: e[0])
    return out


def log_synthetic_run(rec: rr.RecordingStream, *, link_stats: bool = True, batch: int = 1,
                      **logger_kwargs: object) -> SyntheticRun:
    """Log a 5-vessel, 20 s run at a 10 ms step with a known number of triggers.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Destination.
    link_stats : bool
        Also log link statistics every 0.1 s.
    batch : int
        Log the states this many at a time (:meth:`FleetLogger.log_states`), the triggers as they come
        (so before the frames of the batch that precede them), the link statistics after the frames
        before them.
    **logger_kwargs
        Passed to :class:`FleetLogger` (e.g. the live stream's ``detail=False, packed=True``).

    Returns
    -------
    SyntheticRun
        Counts of what was logged.
    """
    lg = FleetLogger(rec, **logger_kwargs)  # type: ignore[arg-type]
    tt = np.linspace(0.0, DURATION, 401)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.c_[tt, 5 * np.sin(0.1 * tt)], {"1-2": math.sqrt(50)}, "synthetic")
    lg.log_event(0.0, "start", "INFO")
    off = np.array([OFFSETS[v] for v in IDS])
    pending: list[tuple] = []
    init = np.array([[4.8, 5.8], [-1.1, 6.0], [5.0, 0.0], [-4.0, 6.0], [7.0, -6.0]])
    schedule = _trigger_schedule()
    k_trig = 0
    steps = int(round(DURATION / DT)) + 1
    links = [f"{a}->{b}" for a, b in EDGES] + [f"{b}->{a}" for a, b in EDGES]
    sent = dict.fromkeys(links, 0)
    t = 0.0
    for k in range(steps):
        t = k * DT
        leader = np.array([t, 5 * np.sin(0.1 * t)])
        slot = leader + off
        pos = slot + (init - off) * math.exp(-t / 3.0)
        err = pos - slot
        psi = np.full(len(IDS), 0.1 * t)
        c, s_ = math.cos(0.1 * t), math.sin(0.1 * t)
        body = np.c_[c * err[:, 0] + s_ * err[:, 1], -s_ * err[:, 0] + c * err[:, 1]]
        state = {key: ("down" if 8.0 < t < 9.0 and key == "1->3" else "delivering") for key in links}
        state["1->2"] = "lossy"
        while k_trig < len(schedule) and schedule[k_trig][0] <= t + 1e-12:
            tt_, v, ie, idx = schedule[k_trig]
            lg.log_trigger(tt_, v, ie, idx, step=k)
            for key in links:
                if key.startswith(f"{v}->"):
                    sent[key] += 1
            k_trig += 1
        if batch == 1:
            lg.log_state(t, k, pos, psi, (float(leader[0]), float(leader[1])), err, body, state)
        else:
            if pending and state != pending[-1][-1]:
                _log_batch(lg, pending)
            pending.append((t, k, pos, psi, leader.copy(), err, body, state))
            if len(pending) >= batch or (link_stats and k % 10 == 0):
                _log_batch(lg, pending)
        if link_stats and k % 10 == 0:
            lg.log_link_stats(
                t,
                {
                    "links": {
                        key: {
                            "sent": n,
                            "delivered": n - n // 10,
                            "dropped": {"loss": n // 10},
                            "bits_offered": 10 * n,
                            "bits_delivered": 10 * (n - n // 10),
                            "latency_mean_s": 0.004,
                            "queue_max": 1,
                        }
                        for key, n in sent.items()
                    },
                    "total": {"sent": sum(sent.values()), "delivered": sum(sent.values())},
                },
            )
        if k == 850:
            lg.log_event(t, "link 1->3 down", "WARNING")
    _log_batch(lg, pending)
    lg.log_event(t, "end", "INFO")
    per: dict[int, int] = {}
    for _, v, _, _ in schedule:
        per[v] = per.get(v, 0) + 1
    return SyntheticRun(
        rrd=getattr(rec, "rrd_path", None),
        steps=steps,
        triggers=len(schedule),
        triggers_per_vessel=per,
        last_t=t,
        stats=lg.stats,
    )


def _log_batch(lg: FleetLogger, frames: list[tuple]) -> None:
    """``lg.log_states`` of the buffered ``(t, k, pos, psi, leader, err, body, state)`` frames (then forgets them)."""
    if frames:
        t, k, pos, psi, leader, err, body, state = (list(col) for col in zip(*frames))
        lg.log_states(np.array(t), np.array(k), np.stack(pos), np.stack(psi), np.stack(leader), np.stack(err),
                      np.stack(body), state[-1])
        frames.clear()


@pytest.fixture(autouse=True)
def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", os.environ.get("CI", "true"))
    monkeypatch.delenv("FORCE_RERUN_ANALYTICS", raising=False)


@pytest.fixture(scope="module")
def run_rrd(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SyntheticRun]:
    out = tmp_path_factory.mktemp("viz") / "run" / "recording.rrd"
    rec = open_recording("usvfleet", recording_id_for("test-synthetic"), ViewerOptions(rrd=out))
    run = log_synthetic_run(rec)
    close_recording(rec)
    return out, run


# --------------------------------------------------------------------- file


def test_rrd_verify_accepts_the_recording(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    out = verify_recording(path, timeout_s=120)
    assert "verified without error" in out


def test_reader_entities_triggers_and_time(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, run = run_rrd
    s = read_recording(path)
    assert s.application_id == "usvfleet"
    assert s.recording_id == recording_id_for("test-synthetic")
    expected = {
        "/map/earth",
        "/map/earth/vessels",
        "/map/earth/headings",
        "/map/earth/slots",
        "/map/earth/leader",
        "/map/earth/leader_path",
        "/map/earth/links",
        "/map/earth/leader_links",
        "/map/earth/pings",
        "/map/earth/drops",
        "/map/earth/grid",
        "/map/earth/legend",
        "/map/earth/time",
        "/errors/norm_bound",
        "/map/earth/trails/0",
        "/errors/norm",
        "/errors/body/surge",
        "/errors/body/sway",
        "/distances/actual",
        "/distances/desired",
        "/events",
        "/network/messages_per_s/sent",
        "/network/bits_per_s/delivered",
        "/network/drops/loss",
        "/network/queue_max",
        "/network/latency_ms",
        *{f"/triggers/{v}" for v in IDS},
        *{f"/inter_event/{v}" for v in IDS},
        *{f"/indices/{v}" for v in IDS},
    }
    assert expected <= set(s.entity_paths), expected - set(s.entity_paths)
    assert s.trigger_events == run.triggers
    assert s.triggers_per_vessel == run.triggers_per_vessel
    # the first trigger of each vessel has no inter-event time
    assert s.rows_under("inter_event") == run.triggers - len(IDS)
    assert s.rows_under("indices") == run.triggers
    assert s.sim_time_min_s == pytest.approx(0.0)
    assert s.sim_time_max_s == pytest.approx(DURATION)
    assert s.step_min == 0 and s.step_max == run.steps - 1
    assert {E.SIM_TIME, E.STEP} <= set(s.timelines)
    assert s.num_blueprints == 1
    assert s.rows_per_entity["/events"] == 4  # setup, start, link down, end


def test_throttling_rows(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, run = run_rrd
    s = read_recording(path)
    n_map = int(round(DURATION / 0.2)) + 1  # the documented 5 Hz map rate
    n_scalar = int(round(DURATION / 0.05)) + 1
    assert run.stats.map_frames == n_map
    assert run.stats.scalar_frames == n_scalar
    assert s.rows_per_entity["/map/earth/vessels"] == n_map
    assert s.rows_per_entity["/errors/norm"] == n_scalar
    # trails come in bounded pieces that together hold every map frame
    pieces = [e for e in s.entity_paths if e.startswith("/map/earth/trails/")]
    per_piece = E.TRAIL_PIECE_POINTS - 1  # each later piece starts at the previous one's last point
    assert len(pieces) == 1 + math.ceil((n_map - E.TRAIL_PIECE_POINTS) / per_piece)
    assert s.rows_per_entity["/map/earth/trails/0"] == E.TRAIL_PIECE_POINTS
    assert sum(s.rows_per_entity[p] for p in pieces) == n_map


def test_every_temporal_row_has_both_timelines(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    for chunk in RrdReader(path).stream():
        if chunk.is_static or chunk.entity_path == "/__properties":
            continue
        assert E.SIM_TIME in chunk.timeline_names, chunk.entity_path
        assert E.STEP in chunk.timeline_names, chunk.entity_path


def _scalar_rows(path: Path, entity: str) -> tuple[np.ndarray, list[list[float]]]:
    times: list[float] = []
    values: list[list[float]] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        b = chunk.to_record_batch()
        col = next(n for n in b.schema.names if n.endswith("Scalars:scalars"))
        times += (b.column(E.SIM_TIME).cast("int64").to_numpy() / 1e9).tolist()
        values += b.column(col).to_pylist()
    order = np.argsort(times)
    return np.asarray(times)[order], [values[i] for i in order]


def test_values_round_trip(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    t, v = _scalar_rows(path, "/distances/desired")
    assert all(row == pytest.approx([math.sqrt(50)]) for row in v)
    t, v = _scalar_rows(path, "/distances/actual")
    assert len(v[0]) == len(EDGES)
    assert v[-1] == pytest.approx([math.sqrt(50)] * len(EDGES), abs=0.01)  # converged at 20 s
    t, v = _scalar_rows(path, "/triggers/3")
    assert all(row == [3.0] for row in v)
    # derived rates: delivered = 90 % of sent, bits = 10 per message
    t, sent = _scalar_rows(path, "/network/messages_per_s/sent")
    _, bits = _scalar_rows(path, "/network/bits_per_s/offered")
    senders = {a for a, b in EDGES} | {b for a, b in EDGES}
    assert len(sent) > 10 and len(sent[0]) == len(senders)  # one series per sending vessel
    assert np.allclose(np.asarray(bits), 10 * np.asarray(sent))
    assert np.all(np.asarray(sent) >= 0)


def _every_row(path: Path) -> dict[str, list[str]]:
    """Every temporal row of a recording per entity, as sorted JSON strings (Rerun's own reader)."""
    import json

    out: dict[str, list[str]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static or chunk.entity_path == "/__properties":
            continue
        b = chunk.to_record_batch()
        cols = {name: b.column(name) for name in b.schema.names if "rowid" not in name.lower().replace("_", "")}
        values = {name: (c.cast("int64") if str(c.type).startswith("duration") else c).to_pylist()
                  for name, c in cols.items()}
        rows = out.setdefault(chunk.entity_path, [])
        rows += [json.dumps({name: v[i] for name, v in sorted(values.items())}, default=str) for i in range(b.num_rows)]
    return {entity: sorted(rows) for entity, rows in out.items()}


def test_states_logged_in_batches_give_the_same_recording(tmp_path: Path, run_rrd: tuple[Path, SyntheticRun]) -> None:
    """log_states over batches of frames (the fleet's viz process) writes the rows log_state writes frame by frame,
    the ping rings of triggers logged before the frames that precede them included."""
    path, run = run_rrd
    out = tmp_path / "batched.rrd"
    rec = open_recording("usvfleet", recording_id_for("test-synthetic"), ViewerOptions(rrd=out))
    batched = log_synthetic_run(rec, batch=7)
    close_recording(rec)
    one, many = _every_row(path), _every_row(out)
    assert batched.stats.map_frames == run.stats.map_frames and batched.stats.scalar_frames == run.stats.scalar_frames
    assert set(one) == set(many) and len(one) > 20
    for entity in one:
        assert one[entity] == many[entity], entity


def test_marks_wait_for_the_frame_of_their_time(tmp_path: Path) -> None:
    """A trigger or a drop logged before the frames that precede it is drawn from its own time on, not before."""
    rec = open_recording("usvfleet", recording_id_for("test-marks"), ViewerOptions(rrd=tmp_path / "m.rrd"))
    lg = FleetLogger(rec, map_period_s=0.2)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.array([[0.0, 0.0], [10.0, 0.0]]), {"1-2": math.sqrt(50)}, "marks")
    pos = np.array([OFFSETS[v] for v in IDS], dtype=float)
    lg.log_trigger(0.5, 2, None, (1, 1))  # arrives before the frames at 0.2 and 0.4
    lg.log_link_stats(0.5, {"links": {"2->1": {"sent": 3, "delivered": 2, "dropped": {"loss": 1}}}})
    lg.log_drops(0.5, {"2->1": 1})
    ts = np.array([0.2, 0.4, 0.6])
    frames = len(ts)
    lg.log_states(ts, np.array([20, 40, 60]), np.repeat(pos[None], frames, axis=0), np.zeros((frames, len(IDS))),
                  np.zeros((frames, 2)), np.zeros((frames, len(IDS), 2)), None, None)
    lg.flush()
    close_recording(rec)
    rings = _rows_of(tmp_path / "m.rrd", "/map/earth/pings", "LineStrips2D:strips")
    crosses = _rows_of(tmp_path / "m.rrd", "/map/earth/drops", "LineStrips2D:strips")
    assert [len(r or []) for r in rings] == [0, 0, 1]
    assert [len(r or []) for r in crosses] == [0, 0, 4]  # two crosses (a line pair each) at 0.6 s


def _rows_of(path: Path, entity: str, column_suffix: str) -> list[list]:
    rows: list[tuple[float, list]] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        b = chunk.to_record_batch()
        col = next(n for n in b.schema.names if n.endswith(column_suffix))
        t = (b.column(E.SIM_TIME).cast("int64").to_numpy() / 1e9).tolist()
        rows += list(zip(t, b.column(col).to_pylist()))
    rows.sort(key=lambda r: r[0])
    return [r[1] for r in rows]


def test_recording_is_not_over_chunked(run_rrd: tuple[Path, SyntheticRun]) -> None:
    """Rows go in columns: one chunk per entity for a short run, and `rerun rrd stats` has no warning."""
    path, _ = run_rrd
    from usvfleet.viz._env import rerun_binary

    per_entity: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        if not chunk.is_static and chunk.entity_path != "/__properties":
            per_entity[chunk.entity_path] = per_entity.get(chunk.entity_path, 0) + 1
    assert per_entity and max(per_entity.values()) == 1, per_entity
    res = subprocess.run([str(rerun_binary()), "rrd", "stats", str(path)], env=rerun_env(), capture_output=True,
                         text=True, timeout=120, check=False)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "unoptimized" not in out and "(1.0×)" in out, out[-2000:]


def test_links_once_per_undirected_pair(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    rows = _rows_of(path, "/map/earth/links", "LineStrips2D:strips")
    assert rows and all(len(r) == len(EDGES) for r in rows)  # 4 pairs, although 8 directed links were reported
    colors = _rows_of(path, "/map/earth/links", "LineStrips2D:colors")
    lossy = E.link_color("lossy")
    # 1->2 is lossy and 2->1 delivering: the pair (2, 1) shows the worse state
    k = EDGES.index((2, 1))
    assert all(tuple((c >> 24 & 255, c >> 16 & 255, c >> 8 & 255)) == lossy for c in (r[k] for r in colors))
    leader = _rows_of(path, "/map/earth/leader_links", "LineStrips2D:strips")
    assert leader and max(len(r) for r in leader) <= len(IDS)


def test_map_bounds_are_fixed_and_cover_the_run(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    grid = [c for c in RrdReader(path).stream() if c.entity_path == "/map/earth/grid" and c.is_static]
    assert len(grid) == 1
    b = grid[0].to_record_batch()
    col = next(n for n in b.schema.names if n.endswith("LineStrips2D:strips"))
    pts = np.array([p for strip in b.column(col).to_pylist()[0] for p in strip])
    x0, x1, y0, y1 = pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()
    # every logged vessel position lies inside the grid (= the blueprint's visual bounds)
    for row in _rows_of(path, "/map/earth/vessels", "Points2D:positions"):
        for x, y in row:
            assert x0 <= x <= x1 and y0 <= y <= y1
    names: set[str] = set()
    for bp in RrdReader(path).blueprints():
        for chunk in RrdReader(path).stream(store=bp):
            names.update(chunk.to_record_batch().schema.names)
    assert any("VisualBounds2D" in n for n in names), sorted(names)[:20]


def test_triggers_and_drops_show_on_the_map(run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, run = run_rrd
    pings = _rows_of(path, "/map/earth/pings", "LineStrips2D:strips")
    assert sum(1 for r in pings if r) > 0 and any(len(r) == 0 for r in pings)  # marks come and go
    drops = _rows_of(path, "/map/earth/drops", "LineStrips2D:strips")
    assert run.stats.drops > 0 and any(drops) and any(len(r) == 0 for r in drops)


def test_live_logger_flushes_by_wall_time(tmp_path: Path) -> None:
    out = tmp_path / "live.rrd"
    rec = open_recording("usvfleet", "live", ViewerOptions(rrd=out))
    lg = FleetLogger(rec, flush_period_s=0.05)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.zeros((2, 2)), {}, "live")
    for k in range(3):
        lg.log_trigger(0.1 * k, 1, None, (1, 1))
        time.sleep(0.06)
    lg.log_event(1.0, "end")
    close_recording(rec)
    assert lg.stats.flushes >= 3
    assert read_recording(out).trigger_events == 3


def _temporal_entities(path: Path) -> dict[str, int]:
    """Chunks per entity with temporal rows (what each flush sends one message for)."""
    out: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        if not chunk.is_static and chunk.num_rows and chunk.entity_path != "/__properties":
            out[chunk.entity_path] = out.get(chunk.entity_path, 0) + 1
    return out


def test_live_stream_is_packed_and_decimated(tmp_path: Path, run_rrd: tuple[Path, SyntheticRun]) -> None:
    """The live stream: a third of the entities, the same triggers, every map layer in the packed rows."""
    full_path, full_run = run_rrd
    out = tmp_path / "live.rrd"
    rec = open_recording("usvfleet", "live-packed", ViewerOptions(rrd=out))
    run = log_synthetic_run(rec, map_period_s=0.5, scalar_period_s=0.25, detail=False, packed=True)
    close_recording(rec)
    verify_recording(out)
    live, full = read_recording(out), read_recording(full_path)
    assert live.trigger_events == full.trigger_events == run.triggers
    assert live.triggers_per_vessel == run.triggers_per_vessel
    live_entities, full_entities = _temporal_entities(out), _temporal_entities(full_path)
    assert len(live_entities) <= 9 and len(full_entities) >= 5 * len(live_entities), (live_entities, full_entities)
    for gone in ("/errors/log10", "/errors/body/surge", "/inter_event/1", "/indices/1", "/triggers/1",
                 "/network/messages_per_s/sent", "/network/queue_max", "/map/earth/links", "/map/earth/slots",
                 "/errors/norm_bound", "/distances/desired", "/map/earth/vessels", "/map/earth/vessel_outlines"):
        assert gone not in live_entities
    # the reference lines are the last series of their plot: 0.5 m after the 5 errors, 7.07 m after 4 distances
    norms = _rows_of(out, "/errors/norm", "Scalars:scalars")
    dists = _rows_of(out, "/distances/actual", "Scalars:scalars")
    assert all(len(r) == 6 and r[5] == 0.5 for r in norms)
    assert all(len(r) == 5 and r[4] == pytest.approx(math.sqrt(50)) for r in dists)
    assert run.stats.map_frames == int(DURATION / 0.5) + 1
    assert run.stats.scalar_frames == int(DURATION / 0.25) + 1
    # one packed map row holds every line layer: 5 slot rings, 4 links, 5 leader arcs and the diamond (2)
    strips = _rows_of(out, "/map/earth/lines", "LineStrips2D:strips")
    colors = _rows_of(out, "/map/earth/lines", "LineStrips2D:colors")
    radii = _rows_of(out, "/map/earth/lines", "LineStrips2D:radii")
    assert len(strips) == run.stats.map_frames
    assert all(len(s_) >= 16 for s_ in strips)
    assert all(len(s_) == len(c_) == len(r_) for s_, c_, r_ in zip(strips, colors, radii))
    # one packed row of points: 5 outlines and 5 vessels (no label), then the leader, vessel and time labels
    labels = _rows_of(out, "/map/earth/points", "Points2D:labels")
    point_radii = _rows_of(out, "/map/earth/points", "Points2D:radii")
    assert labels[-1][:10] == [""] * 10 and labels[-1][10] == "leader"
    assert labels[-1][11:16] == ["1", "2", "3", "4", "5"] and labels[-1][16] == f"t = {run.last_t:.1f} s"
    assert point_radii[-1][:10] == [-8.0] * 5 + [-6.0] * 5
    totals = _rows_of(out, "/network/total/all", "Scalars:scalars")
    assert totals and all(len(r) == 3 for r in totals)
    # the same picture: after the 5 slot rings and the 5 leader arcs (drawn first), the 4 links carry
    # the state colours of the full layout's links (1->2 lossy, 1-3 down from 8 to 9 s)
    full_links = _rows_of(full_path, "/map/earth/links", "LineStrips2D:colors")
    assert {c for r in colors for c in r[10:14]} == {c for r in full_links for c in r}


def test_live_flushes_keep_the_message_rate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With max_messages_per_s a flush waits until the chunks it sends fit the rate (a fake wall clock)."""
    import usvfleet.viz.logger as L

    now = [1000.0]
    monkeypatch.setattr(L.time, "monotonic", lambda: now[0])
    rec = open_recording("usvfleet", "live-rate", ViewerOptions(rrd=tmp_path / "rate.rrd"))
    lg = FleetLogger(rec, map_period_s=0.5, scalar_period_s=0.25, flush_period_s=1.0, detail=False, packed=True,
                     max_messages_per_s=2.0)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.zeros((2, 2)), {}, "rate")
    pos = np.array([OFFSETS[v] for v in IDS], dtype=float)
    for k in range(200):  # 100 s of wall time, a frame every 0.5 s
        now[0] += 0.5
        lg.log_state(0.5 * k, k, pos, np.zeros(5), (0.0, 0.0), np.zeros((5, 2)), None, None)
        lg.log_trigger(0.5 * k, 1 + k % 5, None, None)
    chunks_before_close = lg.stats.chunks
    close_recording(rec)
    assert lg.stats.flushes >= 10
    # a flush every 1 s would have sent about 100 x 10 chunks; the rate holds it to 2 per second
    assert chunks_before_close <= 2.0 * 100 + 20, (chunks_before_close, lg.stats.flushes)
    assert read_recording(tmp_path / "rate.rrd").trigger_events == 200


def test_run_viz_sends_a_live_viewer_its_own_stream(tmp_path: Path) -> None:
    """--serve with --rrd: the file gets the full layout, the server the packed one; "full" is one stream."""
    from usvfleet.config import defaults as D
    from usvfleet.config.scenario import load
    from usvfleet.output.runviz import RunViz

    sc = load("paper")
    opts = ViewerOptions(rrd=tmp_path / "file.rrd", serve=True)
    viz = RunViz(sc, opts, run_name="split")
    try:
        assert viz.live_log is not None and viz.live_log.packed and not viz.live_log.detail
        assert viz.served_url and viz.served_url.startswith("rerun+http://127.0.0.1:")
        assert not getattr(viz.rec, "live", True) and viz.log.flush_period_s is None
    finally:
        viz.close()
    assert "/errors/log10" in read_recording(tmp_path / "file.rrd").entity_paths
    D.set_defaults(viz__live_stream="full")
    try:
        viz = RunViz(sc, ViewerOptions(rrd=tmp_path / "one.rrd", serve=True), run_name="one")
        try:
            assert viz.live_log is None and viz.rec.live and viz.log.flush_period_s is not None
        finally:
            viz.close()
        with pytest.raises(ValueError, match="viz.live_stream: Input should be 'decimated' or 'full'"):
            D.set_defaults(viz__live_stream="half")
        assert D.get("viz.live_stream") == "full"  # an invalid value changes nothing
    finally:
        D.reset_defaults()


# ---------------------------------------------------------------- blueprint


def test_blueprint_builds_and_is_sent(tmp_path: Path) -> None:
    for ids in (IDS, list(range(1, 51))):
        bp = fleet_blueprint(ids, map_bounds=(-10.0, 50.0, -20.0, 20.0))
        assert isinstance(bp, rrb.Blueprint)
    out = tmp_path / "bp.rrd"
    rec = open_recording("usvfleet", "bp-test", ViewerOptions(rrd=out))
    rec.send_blueprint(fleet_blueprint(IDS))
    close_recording(rec)
    reader = RrdReader(out)
    assert len(reader.blueprints()) == 1
    verify_recording(out)


# ---------------------------------------------------------------------- cli


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="usvfleet-test")
    add_viewer_args(p)
    return p


def test_flags_and_options(tmp_path: Path) -> None:
    p = _parser()
    default = tmp_path / "recording.rrd"
    o = ViewerOptions.from_args(p.parse_args([]), default)
    assert o == ViewerOptions(rrd=default)
    assert ViewerOptions.from_args(p.parse_args(["--no-rrd"]), default).rrd is None
    assert ViewerOptions.from_args(p.parse_args(["--rrd", "x.rrd"]), default).rrd == Path("x.rrd")
    url = "rerun+http://127.0.0.1:9876/proxy"
    o = ViewerOptions.from_args(p.parse_args(["--connect", url, "--serve", "--serve-port", "9999"]), None)
    assert (o.connect, o.serve, o.serve_port, o.rrd) == (url, True, 9999, None)
    assert ViewerOptions.from_args(p.parse_args(o.to_argv()), None) == o
    assert not ViewerOptions().enabled
    for bad in (["--connect", "http://127.0.0.1:9876/proxy"], ["--connect", "rerun+http://h:1/x"],
                ["--rrd", "a", "--no-rrd"], ["--serve-port", "0"]):
        with pytest.raises(SystemExit):
            p.parse_args(bad)


def test_viewer_without_display_fails_fast() -> None:
    env = rerun_env()
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    code = textwrap.dedent(
        """
        import argparse
        from usvfleet.viz.cli import add_viewer_args
        p = argparse.ArgumentParser(prog="usvfleet run")
        add_viewer_args(p)
        p.parse_args(["--viewer"])
        print("NOT REFUSED")
        """
    )
    res = subprocess.run([PY, "-c", code], env=env, capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "NOT REFUSED" not in res.stdout
    assert "--viewer" in res.stderr and "no display" in res.stderr and "--serve" in res.stderr


def test_viewer_refused_in_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display_available():
        pytest.skip("this platform always has a display")
    import usvfleet.viz.recording as recording_module

    def no_viewer(*_a, **_k):  # refusing must not even try to start a viewer (that is what stalls)
        raise AssertionError("a viewer was started")

    monkeypatch.setattr(recording_module.subprocess, "Popen", no_viewer)
    monkeypatch.setattr(recording_module.rr, "spawn", no_viewer, raising=False)
    with pytest.raises(ViewerUnavailableError, match="no display"):
        ViewerOptions.from_args(argparse.Namespace(viewer=True), None)
    with pytest.raises(ViewerUnavailableError):
        open_recording("usvfleet", "x", ViewerOptions(viewer=True))


def test_disabled_recording_is_a_cheap_no_op() -> None:
    rec = open_recording("usvfleet", "nothing", ViewerOptions())
    assert not rec.is_enabled()
    lg = FleetLogger(rec)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.zeros((2, 2)), {}, "none")
    lg.log_trigger(0.0, 1, None, (1, 2))
    close_recording(rec)


# -------------------------------------------------------------------- view


def test_view_run_without_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert view_run(tmp_path / "missing") == 2
    assert "no recording" in capsys.readouterr().err


def test_view_run_without_display_prints_command(
    run_rrd: tuple[Path, SyntheticRun], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = run_rrd
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display_available():
        pytest.skip("this platform always has a display")

    def no_popen(*a: object, **k: object) -> None:
        raise AssertionError("a viewer must not be started without a display")

    monkeypatch.setattr(subprocess, "Popen", no_popen)
    assert view_run(path.parent) == 0
    out = capsys.readouterr().out
    assert str(path.resolve()) in out and "--bind 127.0.0.1" in out


# ------------------------------------------------------- several processes


_CHILD = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from pathlib import Path
    from usvfleet.viz.cli import ViewerOptions
    from usvfleet.viz.recording import open_recording, close_recording
    import test_viz
    opts = ViewerOptions(serve=True, rrd=Path({rrd!r}))
    rec = open_recording("usvfleet", {rid!r}, opts)
    run = test_viz.log_synthetic_run(rec, link_stats=False)
    rec.flush(timeout_sec=30)
    print("LOGGED", run.triggers, flush=True)
    sys.stdin.readline()          # wait until the test lets us close
    close_recording(rec)
    print("CLOSED", flush=True)
    """
)


def _kill_group(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, 9)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


class _Lines:
    """Read a child's stream on a thread so that every wait has a deadline."""

    def __init__(self, stream: object) -> None:
        import queue
        import threading

        self.q: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []

        def pump() -> None:
            for line in stream:  # type: ignore[attr-defined]
                self.q.put(line)
            self.q.put("")

        threading.Thread(target=pump, daemon=True).start()

    def wait_for(self, prefix: str, timeout_s: float) -> str | None:
        import queue

        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.q.get(timeout=left)
            except queue.Empty:
                return None
            if line == "":
                return None
            self.seen.append(line)
            if line.startswith(prefix):
                return line
        return None


def test_serve_joined_by_a_remote_viewer(tmp_path: Path) -> None:
    """A served run is joined from another process; it receives every trigger."""
    rid = recording_id_for("test-serve")
    code = _CHILD.format(tests=str(TESTS), rrd=str(tmp_path / "own.rrd"), rid=rid)
    server = subprocess.Popen(
        [PY, "-c", code],
        env=rerun_env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    got = tmp_path / "remote.rrd"
    try:
        assert server.stderr is not None and server.stdout is not None and server.stdin is not None
        err, out = _Lines(server.stderr), _Lines(server.stdout)
        line = err.wait_for("Rerun gRPC server: ", 60)
        assert line is not None, "no URL printed:\n" + "".join(err.seen)
        url = line.split(": ", 1)[1].strip()
        assert url.startswith("rerun+http://127.0.0.1:")
        line = out.wait_for("LOGGED", 120)
        assert line is not None, "".join(err.seen)
        n_triggers = int(line.split()[1])
        with RemoteCapture(url, got) as cap:
            assert cap.wait_connected(timeout_s=30), cap.log_text()
            server.stdin.write("\n")
            server.stdin.flush()
            assert out.wait_for("CLOSED", 60) is not None, "".join(err.seen)
            assert cap.wait_closed(timeout_s=30) is not None, "the remote viewer did not see the end"
        assert server.wait(timeout=30) == 0
    finally:
        _kill_group(server)
    s = read_recording(got)
    assert s.recording_id == rid
    assert s.trigger_events == n_triggers
    assert s.sim_time_max_s == pytest.approx(DURATION)
    own = read_recording(tmp_path / "own.rrd")
    assert own.trigger_events == n_triggers
    assert "/map/earth/vessels" in s.entity_paths


def test_processes_sharing_a_recording_id_merge(tmp_path: Path) -> None:
    rid = recording_id_for("test-merge")
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    rec_a = open_recording("usvfleet", rid, ViewerOptions(rrd=a))
    run = log_synthetic_run(rec_a, link_stats=False)
    close_recording(rec_a)
    rec_b = open_recording("usvfleet", rid, ViewerOptions(rrd=b))
    lg = FleetLogger(rec_b, send_blueprint=False)
    lg.log_link_stats(1.0, {"links": {"1->2": {"sent": 10, "delivered": 9, "dropped": {"queue": 1}}}})
    lg.log_link_stats(2.0, {"links": {"1->2": {"sent": 20, "delivered": 18, "dropped": {"queue": 2}}}})
    close_recording(rec_b)
    merged = merge_recordings([a, b], tmp_path / "merged.rrd")
    s = read_recording(merged)
    assert len(RrdReader(merged).recordings()) == 1
    assert s.trigger_events == run.triggers
    assert "/network/drops/queue" in s.entity_paths and "/map/earth/vessels" in s.entity_paths
    _, rates = _scalar_rows(merged, "/network/messages_per_s/sent")
    assert rates == [pytest.approx([10.0]), pytest.approx([10.0])]  # 10/1 s, then (20-10)/1 s


def test_leader_broadcasts_counted_apart(tmp_path: Path) -> None:
    out = tmp_path / "leader.rrd"
    rec = open_recording("usvfleet", "leader", ViewerOptions(rrd=out))
    lg = FleetLogger(rec)
    lg.log_setup(IDS, OFFSETS, EDGES, IDS, np.zeros((2, 2)), {}, "leader")
    lg.log_trigger(0.5, 0, None, (5, 0))
    lg.log_trigger(0.6, 2, None, (1, 1))
    lg.log_trigger(0.7, 2, 0.1, None)
    close_recording(rec)
    s = read_recording(out)
    assert (s.trigger_events, s.leader_broadcasts, s.triggers_per_vessel) == (2, 1, {2: 2})


# -------------------------------------------------------------- telemetry


def test_rerun_tools_write_no_analytics(tmp_path: Path, run_rrd: tuple[Path, SyntheticRun]) -> None:
    path, _ = run_rrd
    home = tmp_path / "home"
    home.mkdir()
    env = rerun_env({k: v for k, v in os.environ.items() if k not in ("CI", "XDG_CONFIG_HOME", "XDG_DATA_HOME")})
    env["HOME"] = str(home)
    assert env["CI"] and "FORCE_RERUN_ANALYTICS" not in env
    from usvfleet.viz._env import rerun_binary

    res = subprocess.run(
        [str(rerun_binary()), "rrd", "verify", str(path)], env=env, capture_output=True, text=True, timeout=120,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert list(home.rglob("*")) == [], "the rerun binary wrote analytics files"
    assert "anonymous usage data" not in res.stdout + res.stderr


# ------------------------------------------------- both runtimes: current layer, timely drop marks


def _lossy_current_scenario(tmp_path: Path, duration_s: float) -> Path:
    """The paper scenario with lossy links and a 0.3 m/s current towards +x, as a TOML file."""
    import tomllib

    from usvfleet.config import scenario as S

    data = tomllib.loads(S.load("paper").to_toml())
    data["name"] = "lossy-current"
    data["duration_s"] = duration_s
    data["network"]["profile"] = "lossy"
    data["environment"]["current"]["speed_mps"] = 0.3
    path = tmp_path / "lossy-current.toml"
    path.write_text(S.validate_data(data).to_toml())
    return path


def _drop_send_times(radio_csv: Path) -> np.ndarray:
    import csv

    with radio_csv.open() as fh:
        return np.array(sorted(float(r["send_s"]) for r in csv.DictReader(fh) if r["fate"] == "dropped"))


def _times_of(path: Path, entity: str, column_suffix: str) -> list[tuple[float, list]]:
    rows: list[tuple[float, list]] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        b = chunk.to_record_batch()
        col = next(n for n in b.schema.names if n.endswith(column_suffix))
        t = (b.column(E.SIM_TIME).cast("int64").to_numpy() / 1e9).tolist()
        rows += list(zip(t, b.column(col).to_pylist()))
    return sorted(rows, key=lambda r: r[0])


def _assert_current_and_drops(rrd: Path, radio_csv: Path, *, max_lag_s: float) -> None:
    from usvfleet.config import defaults

    arrow_s = defaults.get("viz.current_arrow_s")
    current = _times_of(rrd, "/map/earth/layers/current", "Arrows2D:vectors")
    assert len(current) >= 10, len(current)
    for _, vectors in current:
        assert vectors and all(v == pytest.approx([0.3 * arrow_s, 0.0]) for v in vectors)
    legend = _times_of_static(rrd, "/map/earth/legend/labels", "Points2D:labels")
    assert any(text.startswith("ocean current (0.3 m/s") for text in legend), legend
    drops = _drop_send_times(radio_csv)
    assert len(drops) >= 5, "the lossy profile dropped too few messages to test with"
    marked = np.array([t for t, crosses in _times_of(rrd, "/map/earth/drops", "LineStrips2D:strips") if crosses])
    assert len(marked), "no drop was marked on the map"
    # every drop shows within max_lag_s (a stats snapshot, then a map frame), and no mark without a drop
    lag = np.array([marked[marked >= t - 1e-9].min() - t for t in drops if (marked >= t - 1e-9).any()])
    last_frame = max(t for t, _ in _times_of(rrd, "/map/earth/drops", "LineStrips2D:strips"))
    assert len(lag) >= int((drops < last_frame - max_lag_s).sum()), "drops without a mark after them"
    assert lag.max() <= max_lag_s, f"a drop was marked {lag.max():.2f} s late"
    since = np.array([t - drops[drops <= t + 1e-9].max() for t in marked])
    assert since.max() <= max_lag_s + 1.0 + 1e-6  # a cross lives 1 s


def _times_of_static(path: Path, entity: str, column_suffix: str) -> list:
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and chunk.is_static:
            b = chunk.to_record_batch()
            col = next(n for n in b.schema.names if n.endswith(column_suffix))
            return [x for row in b.column(col).to_pylist() for x in (row or [])]
    return []


def test_current_and_drops_on_the_map_in_process(tmp_path: Path) -> None:
    """simulate: the current as arrows on the map and in the legend; drops marked within 0.4 s."""
    sc = _lossy_current_scenario(tmp_path, 4.0)
    out = tmp_path / "inproc"
    res = subprocess.run([PY, "-m", "usvfleet.cli", "simulate", "--scenario", str(sc), "--out", str(out),
                          "--no-figures"], env={**os.environ, "CI": "true"}, capture_output=True,
                         text=True, timeout=180, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    # a link-stats snapshot every 0.2 s, then the next map frame (0.2 s)
    _assert_current_and_drops(out / "recording.rrd", out / "radio.csv", max_lag_s=0.4 + 1e-6)


def test_current_and_drops_on_the_map_in_the_fleet(tmp_path: Path) -> None:
    """usvfleet run (lockstep, own processes): the same layer, and drop marks as timely as in-process."""
    sc = _lossy_current_scenario(tmp_path, 4.0)
    out = tmp_path / "fleet"
    proc = subprocess.Popen([PY, "-m", "usvfleet.cli", "run", "--scenario", str(sc), "--out", str(out),
                             "--no-figures", "--quiet"], env={**os.environ, "CI": "true"},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, err = proc.communicate(timeout=240)
    finally:
        _kill_group(proc)
    assert proc.returncode == 0, err[-2000:]
    # the viz process may skip a stale truth frame under load: one map period more than in-process
    _assert_current_and_drops(out / "recording.rrd", out / "radio.csv", max_lag_s=0.6 + 1e-6)
    # flushed every checkpoint (viz.checkpoint_s) during the run, compacted at its end
    per_entity: dict[str, int] = {}
    for chunk in RrdReader(out / "recording.rrd").stream():
        if not chunk.is_static and chunk.entity_path != "/__properties":
            per_entity[chunk.entity_path] = per_entity.get(chunk.entity_path, 0) + 1
    assert per_entity and max(per_entity.values()) <= 2, per_entity


def test_viz_process_counts_and_drops_malformed_samples(tmp_path: Path) -> None:
    """Non-finite times and malformed statistics are counted and dropped; the samples around them are logged."""
    import struct as _struct
    from types import SimpleNamespace

    from usvfleet.config import scenario as S
    from usvfleet.config.builder import build_link_model, radio_links
    from usvfleet.fleet.nodes.viz import _Intake
    from usvfleet.fleet.wire import TRIGGER, pack_link_stats, pack_tick, pack_triggers
    from usvfleet.output.runviz import RunViz
    from usvfleet.viz.cli import ViewerOptions

    sc = S.load("paper")
    fp = SimpleNamespace(counters=SimpleNamespace(malformed=0), params=S.resolve(sc))
    n = fp.params.n
    viz = RunViz(sc, ViewerOptions(rrd=tmp_path / "r.rrd"), run_name="malformed")
    try:
        def frame(t: float) -> bytes:
            return pack_tick(1, t, 0, (0.0, 0.0), *(np.zeros(n) for _ in range(6)))

        model = build_link_model(sc, radio_links(fp.params))

        def stats(k: int, t: float) -> bytes:
            return pack_link_stats(k, t, model.counter_rows(), list(model.link_state().values()))

        items = [
            # a batch with one bad event is refused whole (the good one with it is not logged)
            ("trigger", "usvfleet/r/stats/triggers", TRIGGER.pack(3, 0.03, 2, 1, 2) + TRIGGER.pack(3, math.inf, 2, 1, 2),
             None),
            ("trigger", "usvfleet/r/stats/triggers", pack_triggers([(3, 0.03, 2, 1, 2)])[0], None),
            ("trigger", "usvfleet/r/stats/triggers", TRIGGER.pack(3, 0.03, n + 1, 1, 2), None),  # no such vessel
            ("event", "usvfleet/r/events", b'{"t_s": "inf", "text": "x"}', None),
            ("event", "usvfleet/r/events", b'{"t_s": 0.5, "text": "fine"}', None),
            ("tick", "usvfleet/r/truth/frame", frame(math.nan), None),
            ("tick", "usvfleet/r/truth/frame", frame(0.0) + frame(0.05), None),
            ("tick", "usvfleet/r/truth/frame", frame(0.1)[:-1], None),
            ("link", "usvfleet/r/stats/link", b'{"t_s": 1, "counters": {"links": {"1->2": {"dropped": [1]}}}}', None),
            ("link", "usvfleet/r/stats/link", stats(10, 0.1), None),
            ("link", "usvfleet/r/stats/link", stats(10, 0.2)[:-1], None),  # truncated
            ("link", "usvfleet/r/stats/link", stats(5, 0.05), None),  # earlier than the last one
            ("trigger", "usvfleet/r/stats/triggers", _struct.pack("<Q", 1), None),
        ]
        intake = _Intake(viz, fp)
        intake.take(items)
        assert not intake.done
        assert fp.counters.malformed == 9
        assert viz.log.stats.triggers == 1 and viz.log.stats.states_in == 2 and viz.log.stats.link_in == 1
    finally:
        viz.close()


def test_viz_process_gives_each_frame_the_link_states_of_its_time() -> None:
    """The viz process's intake: link statistics come ahead of the frames before them (frames travel in
    batches); each frame is drawn with the latest link states not later than itself."""
    from types import SimpleNamespace

    from usvfleet.config import scenario as S
    from usvfleet.config.builder import build_link_model, radio_links
    from usvfleet.fleet.nodes.viz import _Intake
    from usvfleet.fleet.wire import pack_link_stats, pack_tick

    sc = S.load("paper")
    params = S.resolve(sc)
    n = params.n
    model = build_link_model(sc, radio_links(params))
    names = list(model.link_state())

    class Capture:  # what the intake hands to RunViz
        def __init__(self) -> None:
            self.frames: list[tuple[float, str | None]] = []
            self.snapshots = 0

        def states(self, ks, ts, xy, psi, leader, link_state) -> None:
            self.frames += [(float(t), None if link_state is None else link_state[names[0]]) for t in ts]

        def link_snapshots(self, snapshots, steps) -> None:
            self.snapshots += len(snapshots)

    def stats(t: float, state: str) -> tuple:
        rows = model.counter_rows()
        return ("link", "usvfleet/r/stats/link", pack_link_stats(int(t * 100), t, rows, [state] * len(rows)), None)

    def frames(*ts: float) -> tuple:
        payload = b"".join(pack_tick(int(t * 100), t, 0, (0.0, 0.0), *np.zeros((6, n))) for t in ts)
        return ("tick", "usvfleet/r/truth/frame", payload, None)

    viz = Capture()
    fp = SimpleNamespace(counters=SimpleNamespace(malformed=0), params=params)
    intake = _Intake(viz, fp)
    intake.take([stats(0.0, "delivering"), stats(0.2, "down"), frames(0.0, 0.05, 0.1, 0.15)])
    intake.take([stats(0.4, "lossy"), frames(0.2, 0.25, 0.3, 0.35)])
    intake.take([frames(0.4, 0.45)])
    assert fp.counters.malformed == 0 and viz.snapshots == 3
    assert viz.frames == [(0.0, "delivering"), (0.05, "delivering"), (0.1, "delivering"), (0.15, "delivering"),
                          (0.2, "down"), (0.25, "down"), (0.3, "down"), (0.35, "down"), (0.4, "lossy"), (0.45, "lossy")]


def test_drop_reasons_plotted_once_they_happen(tmp_path: Path) -> None:
    """A drop reason gets its series with its first drop, from zero at the snapshot before; reasons that never
    happen get none (a plot of flat zeros would bury the ones that matter)."""
    rec = open_recording("usvfleet", recording_id_for("test-drops"), ViewerOptions(rrd=tmp_path / "d.rrd"))
    lg = FleetLogger(rec, send_blueprint=False)
    for k, (t, queued) in enumerate([(0.2, 0), (0.4, 0), (0.6, 2), (0.8, 3)]):
        lg.log_link_stats(t, {"links": {"1->2": {"sent": 10 * k, "delivered": 10 * k - queued,
                                                   "dropped": {"loss": 0, "queue": queued}}}}, step=20 * (k + 1))
    close_recording(rec)
    s = read_recording(tmp_path / "d.rrd")
    assert "/network/drops/queue" in s.entity_paths and "/network/drops/loss" not in s.entity_paths
    t, v = _scalar_rows(tmp_path / "d.rrd", "/network/drops/queue")
    assert t.tolist() == pytest.approx([0.4, 0.6, 0.8]) and v == [[0.0], [2.0], [3.0]]
