"""In-process runtime on the paper scenario: Section IV as fixed in algorithm.md, and the ablations."""

import json

import numpy as np
import pytest

from usvfleet.config import scenario as S
from usvfleet.inproc import simulate
from usvfleet.output.record import RunRecorder

IDS = range(1, 6)


def run(duration=40.0, dt=0.01, out=None, **switches):
    sc = S.load("paper").with_overrides(duration_s=duration, dt_s=dt)
    if switches:
        sc = sc.with_overrides(switches=sc.switches.model_copy(update=switches))
    return simulate(sc, out)


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return run(out=out), out


def test_paper_regression(paper):
    res, _ = paper
    s = res.summary
    for i in IDS:
        v = s[str(i)]
        assert v["max_error_after_20s_m"] < 0.5, (i, v["max_error_after_20s_m"])
        tt = np.array(v["trigger_times_s"])
        assert np.diff(tt).min() >= v["tau_min_s"] - 1e-12  # no inter-event time below tau_min (no Zeno)
        assert v["min_inter_event_s"] >= v["tau_min_s"]
        early = (tt < 5.0).sum() / 5.0
        late = (tt >= 10.0).sum() / 30.0
        assert early > late, (i, early, late)  # dense while converging, sparse afterwards
        assert v["bits_sent"] == 10 * v["messages_sent"] == 10 * v["triggers"]
    lo, hi = s["neighbor_distance_band_after_20s_m"]
    assert 6.8 <= lo and hi <= 7.35
    assert set(s["neighbor_distance_final_m"]) == {"1-2", "1-3", "2-4", "3-5"}


def test_summary_schema_and_files(paper):
    res, out = paper
    s = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "runtime", "duration_s", "dt_s", "seed", "wall_s", "neighbor_distance_final_m",
                "neighbor_distance_band_after_20s_m", "network"):
        assert key in s
    assert s["runtime"] == "inproc" and s["duration_s"] == pytest.approx(40.0)
    for i in IDS:
        for key in ("triggers", "trigger_times_s", "min_inter_event_s", "final_error_m", "max_error_after_20s_m",
                    "messages_sent", "bits_sent"):
            assert key in s[str(i)]
    z = np.load(out / "timeseries.npz")
    assert z["positions"].shape == (4001, 5, 2)
    assert np.allclose(z["errors"], z["positions"] - z["offsets"][None] - z["leader"][:, None, :])
    assert len(z["trigger_times_1"]) == s["1"]["triggers"]
    rec = RunRecorder.load(out / "timeseries.npz")
    assert rec.summary()["1"]["final_error_m"] == pytest.approx(s["1"]["final_error_m"])
    lines = (out / "radio.csv").read_text().splitlines()
    assert len(lines) - 1 == s["network"]["total"]["sent"]


def test_deterministic(paper):
    again = run(duration=40.0)
    for i in IDS:
        assert again.summary[str(i)]["trigger_times_s"] == paper[0].summary[str(i)]["trigger_times_s"]
    assert np.array_equal(again.recorder.positions, paper[0].recorder.positions)


def test_one_millisecond_step_same_picture():
    s = run(duration=40.0, dt=0.001).summary
    for i in IDS:
        assert s[str(i)]["max_error_after_20s_m"] < 0.5
    lo, hi = s["neighbor_distance_band_after_20s_m"]
    assert 6.8 <= lo and hi <= 7.35


def worst_error(s):
    return max(s[str(i)]["max_error_after_20s_m"] for i in IDS)


def total_triggers(s):
    return sum(s[str(i)]["triggers"] for i in IDS)


def test_ablation_literal_hold_is_worse(paper):
    fixed = paper[0].summary
    hold = run(hold="hold").summary
    assert worst_error(hold) > 1.5 * worst_error(fixed)  # blind to the neighbours between samples
    assert total_triggers(hold) > 3 * total_triggers(fixed)


def test_ablation_literal_rotation_diverges(paper):
    lit = run(rotation="paper").summary
    assert worst_error(lit) > 10.0  # r on both sides of (23): the formation is lost
    assert worst_error(lit) > 20 * worst_error(paper[0].summary)


def test_ablation_quantize_after_triggers_more(paper):
    after = run(quantize="after").summary
    assert total_triggers(after) > 2 * total_triggers(paper[0].summary)


def test_simulate_cli_writes_recording_and_figures(tmp_path):
    import os
    import subprocess
    import sys

    from usvfleet.viz.reader import read_recording, verify_recording

    out = tmp_path / "sim"
    r = subprocess.run([sys.executable, "-m", "usvfleet.cli", "simulate", "--duration", "8", "--out", str(out)],
                       capture_output=True, text=True, timeout=120, env={**os.environ, "CI": "true"})
    assert r.returncode == 0, r.stderr
    for f in ("fig4_formation.png", "fig5_errors.png", "fig6_distances.png", "fig7_triggers.png", "radio.csv"):
        assert (out / f).stat().st_size > 1000
    verify_recording(out / "recording.rrd")
    rec = read_recording(out / "recording.rrd")
    s = json.loads((out / "summary.json").read_text())
    assert rec.trigger_events == sum(s[str(i)]["triggers"] for i in IDS)
    assert rec.sim_time_max_s == pytest.approx(8.0, abs=0.25)


@pytest.mark.parametrize("strategy", ["self-triggered-lt", "periodic-index"])
def test_change_code_on_an_ideal_link_runs_the_index_code_run_with_fewer_bits(strategy, tmp_path):
    from usvfleet.experiments.metrics import fate_log_totals

    from usvfleet.config import defaults as D

    base = S.load("paper").with_overrides(duration_s=10.0)
    runs = {}
    try:  # self-triggered-lt's suspicion factor depends on the code (lt_request_suspect_factor): the same in both
        D.set_defaults(communication__lt_suspect_factor=D.get("communication.lt_request_suspect_factor"))
        for coding in ("index", "change"):
            sc = base.with_overrides(communication={**base.communication.model_dump(), "strategy": strategy,
                                                    "period_s": 0.4, "coding": coding})
            runs[coding] = simulate(sc, tmp_path / coding)
    finally:
        D.reset_defaults()
    a, b = runs["index"], runs["change"]
    # every index reaches its receivers unchanged: the same run bit for bit, only the bits differ
    assert np.array_equal(a.recorder.positions, b.recorder.positions)
    totals = fate_log_totals(tmp_path / "change" / "radio.csv")
    for i in IDS:
        sa, sb = a.summary[str(i)], b.summary[str(i)]
        assert sa["trigger_times_s"] == sb["trigger_times_s"]
        assert sb["bits_sent"] < sa["bits_sent"] == 10 * sa["messages_sent"]
        assert sb["bits_sent"] == totals[i]["info_bits"]  # the link charged every message its own size
        assert sb["change_desyncs_rx"] == 0 and sb["change_ignored_rx"] == 0
        assert sb["change_full_sent"] >= 10.0 / 3.0  # the resynchronisation: a full pair at least every 3 s
    assert b.summary["leader"]["bits_sent"] == totals[0]["info_bits"] < a.summary["leader"]["bits_sent"]


def test_row_checkpoint_round_trips_and_ignores_a_torn_record(tmp_path):
    """timeseries.rows (the fleet plant's checkpoint): appended in pieces, read back exactly, a cut record dropped."""
    rng = np.random.default_rng(3)
    rec = RunRecorder(3, 20, rng.normal(size=(3, 2)), [(1, 2), (2, 3)])
    for k in range(12):
        rec.record(k, 0.01 * k, rng.normal(size=(3, 2)), rng.normal(size=3), tuple(rng.normal(size=2)),
                   rng.normal(size=(3, 2)))
        if k in (0, 4, 5, 11):
            rec.append_rows(tmp_path)
    path = tmp_path / "timeseries.rows"
    with open(path, "ab") as f:
        f.write(b"\x01" * 40)  # a record cut short by a kill
    back = RunRecorder.load_rows(path)
    assert back.rows == 12 and back.edges == [(1, 2), (2, 3)]
    for name in ("t", "positions", "headings", "leader", "commands"):
        assert np.array_equal(getattr(back, name)[:12], getattr(rec, name)[:12]), name
    assert np.array_equal(back.offsets, rec.offsets)
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError):
        RunRecorder.load_rows(path)
