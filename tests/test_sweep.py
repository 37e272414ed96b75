"""``usvfleet sweep``: grid format, validation, both runtimes end to end, resume, failures, bit accounting."""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import pytest

from usvfleet.agents.strategy import STRATEGY_NAMES
from usvfleet.config import scenario as S
from usvfleet.experiments import grid as G
from usvfleet.experiments import metrics as M
from usvfleet.experiments import results, runner
from usvfleet.experiments import sweep as W
from usvfleet.inproc import simulate

TINY = """
name = "tiny"
base = "paper"
seeds = [0]
[set]
duration_s = 3.0
[axes]
"communication.strategy" = ["self-triggered", "periodic-raw"]
[blocks.ideal]
keep = ["radio"]
[blocks.loss]
set = { "network.default.loss_model" = "bernoulli" }
axes = { "network.default.loss" = [0.3] }
"""


def _grid(tmp_path: Path, text: str, name: str = "grid.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _args(grid: Path | None = None, out: Path | None = None, **kw) -> argparse.Namespace:
    base = {"grid": grid, "builtin": None, "runtime": "inproc", "jobs": 2, "out": out, "resume": False}
    base.update(kw)
    return argparse.Namespace(**base)


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


# ------------------------------------------------------------------ format
def test_grid_expansion_zip_nested_keys_and_presets(tmp_path: Path) -> None:
    grid = G.parse_grid({
        "base": "paper", "seeds": [0, 1],
        "axes": {"communication": {"strategy": ["self-triggered", "periodic-index"]}},  # nested = dotted
        "blocks": {
            "delay": {"axes": {"network.default.delay_s": [0.0, 0.2], "network.default.jitter_s": [0.0, 0.04]},
                      "zip": [["network.default.delay_s", "network.default.jitter_s"]]},
            "misc": {"seeds": [3], "axes": {"partition": ["split-halves"], "delta": [0.05],
                                            "vessels.2.tau_max_s": [1.0], "communication.strategy": ["periodic-raw"]}},
            "size": {"seeds": [0], "axes": {"n_vessels": [7]}},
        }})
    specs = G.expand(grid)
    delay = [s for s in specs if s.block == "delay"]
    assert len(delay) == 2 * 2 * 2  # zip(2) x strategy(2) x seeds(2)
    assert {(s.scenario.network.default.delay_s, s.scenario.network.default.jitter_s) for s in delay} == {
        (0.0, 0.0), (0.2, 0.04)}
    (misc,) = [s for s in specs if s.block == "misc"]
    sc = misc.scenario
    assert sc.seed == 3 and sc.communication.strategy == "periodic-raw"
    assert [e.action for e in sc.network.schedule] == ["partition", "heal"]
    assert sc.network.schedule[0].groups == [[0, 1, 3, 5]]  # spectral cut of 4-2-1-3-5 at edge 2-1; 1 keeps the leader
    assert sc.network.schedule[0].at_s == pytest.approx(sc.duration_s / 4)
    assert all(v.delta == 0.05 and v.tau_min_s is None for v in sc.vessels)
    assert sc.vessels[1].tau_max_s == 1.0 and sc.vessels[0].tau_max_s == 3.0
    (size,) = [s for s in specs if s.block == "size" and s.scenario.communication.strategy == "self-triggered"]
    assert len(size.scenario.vessels) == 7
    # deterministic ids that follow the parameters
    again = G.expand(grid)
    assert [s.run_id for s in specs] == [s.run_id for s in again]
    assert len({s.run_id for s in specs}) == len(specs)
    assert G.expand(grid, "fleet")[0].run_id != specs[0].run_id


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[axes]\n"network.default.loss" = [0.1, 1.5]', "network.default.loss=1.5"),
        ('[axes]\n"network.default.lose" = [0.1]', "network.default.lose"),
        ('[axes]\n"netwrk.default.loss" = [0.1]', "unknown scenario field 'netwrk'"),
        ('[axes]\n"quantizer.levels" = [31, 30]', "quantizer.levels"),
        ('zip = [["network.default.delay_s", "network.default.jitter_s"]]\n'
         '[axes]\n"network.default.delay_s" = [0.1, 0.2]\n"network.default.jitter_s" = [0.1]', "equal lengths"),
        ('[axes]\npartition = ["sometimes"]', "unknown preset 'sometimes'"),
        ('[axes]\nseed = [1, 2]', "'seed' is not an axis"),
        ('[axes]\n"network.default.loss" = 0.3', "non-empty list"),
    ],
)
def test_invalid_grid_exits_2_before_any_run(tmp_path: Path, capsys, text: str, needle: str) -> None:
    grid = _grid(tmp_path, 'base = "paper"\n' + text)
    out = tmp_path / "out"
    assert W.cmd_sweep(_args(grid, out)) == 2
    assert needle in capsys.readouterr().err
    assert not (out / "runs").exists()


def test_grid_or_builtin_required(capsys) -> None:
    assert W.cmd_sweep(_args(None, None)) == 2
    assert "--builtin" in capsys.readouterr().err
    assert W.cmd_sweep(_args(None, None, builtin="no-such-grid")) == 2
    assert {"paper-stress", "scale"} <= set(G.builtin_grid_names())


def test_builtin_grids_expand_and_validate() -> None:
    for name in G.builtin_grid_names():
        specs = G.expand(G.load_grid(name))
        assert specs
    ps = G.expand(G.load_grid("paper-stress"))
    strategies = {s.scenario.communication.strategy for s in ps}
    assert strategies == set(STRATEGY_NAMES)
    losses = {s.scenario.network.default.loss for s in ps if s.block == "loss"}
    assert min(losses) == 0.0 and max(losses) >= 0.5
    assert max(s.scenario.network.default.delay_s or 0.0 for s in ps) >= 0.5
    rates = {s.scenario.network.default.rate_bps for s in ps if s.block == "capacity"}
    assert float("inf") in rates and min(rates) <= 50.0
    assert all(len({s.seed for s in ps if s.block == b}) >= 3 for b in {s.block for s in ps})
    sizes = {len(s.scenario.vessels) for s in G.expand(G.load_grid("scale"))}
    assert min(sizes) == 5 and max(sizes) == 50


# ------------------------------------------------------------- end to end
def test_inproc_end_to_end_resume_and_reproduce(tmp_path: Path, capsys) -> None:
    grid = _grid(tmp_path, TINY)
    out = tmp_path / "out"
    assert W.cmd_sweep(_args(grid, out)) == 0
    header, rows = _read_csv(out / "results.csv")
    assert tuple(header) == results.RESULT_COLUMNS
    specs = G.expand(G.load_grid(grid))
    assert [r["run_id"] for r in rows] == [s.run_id for s in specs] and len(rows) == 4
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    for r in rows:
        run = out / "runs" / r["run_id"]
        assert (run / "summary.json").is_file() and (run / "scenario.toml").is_file()
        assert (run / "radio.csv").is_file() == (r["block"] == "ideal")
        assert not (run / "timeseries.npz").exists()
        assert float(r["duration_s"]) == 3.0 and float(r["convergence_time_s"]) >= 0.0  # "inf" parses too
    loss_rows = [r for r in rows if r["block"] == "loss"]
    assert all(float(r["loss"]) == 0.3 and float(r["drops_loss"]) > 0 for r in loss_rows)
    report = (out / "report.md").read_text()
    assert "times fewer bits" in report
    for png in ("block_loss.png", "bits_per_strategy.png", "tradeoff.png", "trigger_rates.png"):
        assert (out / png).stat().st_size > 1000
    # a row re-run alone from its scenario reproduces its summary
    r0 = rows[2]
    alone = simulate(S.load(out / "runs" / r0["run_id"] / "scenario.toml"))
    kept = json.loads((out / "runs" / r0["run_id"] / "summary.json").read_text())
    for vid in kept["vessel_ids"]:
        assert alone.summary[str(vid)]["trigger_times_s"] == kept[str(vid)]["trigger_times_s"]
        assert alone.summary[str(vid)]["final_error_m"] == kept[str(vid)]["final_error_m"]
    assert alone.summary["network"] == kept["network"]
    # resume: nothing runs again; a removed run does
    mtimes = {r["run_id"]: (out / "runs" / r["run_id"] / "summary.json").stat().st_mtime_ns for r in rows}
    time.sleep(0.02)
    capsys.readouterr()
    assert W.cmd_sweep(_args(grid, out, resume=True)) == 0
    assert "0 run now, 4 resumed" in capsys.readouterr().out
    assert all((out / "runs" / i / "summary.json").stat().st_mtime_ns == m for i, m in mtimes.items())
    victim = rows[1]["run_id"]
    (out / "runs" / victim / "row.json").unlink()
    result = W.run_sweep(G.load_grid(grid), out, resume=True, progress=False, report=False)
    assert (result["ran"], result["skipped"]) == (1, 3)
    assert (out / "runs" / victim / "summary.json").stat().st_mtime_ns != mtimes[victim]
    assert len(_read_csv(out / "results.csv")[1]) == 4


def test_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path: Path, monkeypatch, capsys) -> None:
    grid = _grid(tmp_path, TINY)
    out = tmp_path / "out"
    specs = G.expand(G.load_grid(grid))
    doomed = [s.run_id for s in specs if s.block == "loss" and s.scenario.communication.strategy == "periodic-raw"]
    monkeypatch.setenv(runner.FAIL_RUNS_ENV, doomed[0])
    assert W.cmd_sweep(_args(grid, out)) == 0
    err = capsys.readouterr().err
    assert f"failed: {doomed[0]}" in err
    _, rows = _read_csv(out / "results.csv")
    assert len(rows) == 4
    by_id = {r["run_id"]: r for r in rows}
    assert by_id[doomed[0]]["status"] == "failed"
    assert "InjectedFailure" in by_id[doomed[0]]["error"] and by_id[doomed[0]]["rms_error_ss_m"] == ""
    assert by_id[doomed[0]]["strategy"] == "periodic-raw"  # parameters are still in the row
    assert (out / "runs" / doomed[0] / "error.txt").is_file()
    assert sum(r["status"] == "ok" for r in rows) == 3
    assert doomed[0] in (out / "report.md").read_text()
    # resume retries the failed run only
    monkeypatch.delenv(runner.FAIL_RUNS_ENV)
    result = W.run_sweep(G.load_grid(grid), out, resume=True, progress=False, report=False)
    assert (result["ran"], result["failed"]) == (1, [])


# ------------------------------------------------------------ bit accounting
@pytest.mark.parametrize("strategy", ["self-triggered", "event-triggered", "periodic-index", "periodic-raw"])
def test_bit_accounting_is_exact(tmp_path: Path, strategy: str) -> None:
    info_bits = 128 if strategy == "periodic-raw" else 10  # P = 31: 2 x 5 bits
    data = S.load("paper").model_dump(mode="python")
    data.update(duration_s=3.0)
    data["communication"]["strategy"] = strategy
    data["network"]["default"] = {"overhead_bits": 48, "loss_model": "bernoulli", "loss": 0.2}
    result = simulate(S.validate_data(data), tmp_path)
    s = result.summary
    fate = M.fate_log_totals(tmp_path / "radio.csv", overhead_bits=48)
    n_links = {}
    for link in s["network"]["links"]:
        src = int(link.split("->")[0])
        n_links[src] = n_links.get(src, 0) + 1
    offered = 0
    for vid in s["vessel_ids"]:
        v = s[str(vid)]
        assert v["messages_sent"] > 0
        assert v["bits_sent"] == v["messages_sent"] * info_bits
        assert fate[vid]["messages"] == v["messages_sent"]
        assert fate[vid]["info_bits"] == v["bits_sent"]
        assert fate[vid]["link_bits"] == v["messages_sent"] * n_links[vid] * (info_bits + 48)
        offered += fate[vid]["link_bits"]
    assert s["leader"]["bits_sent"] == s["leader"]["messages_sent"] * info_bits
    assert fate[0]["info_bits"] == s["leader"]["bits_sent"]
    offered += fate[0]["link_bits"]
    assert s["network"]["total"]["bits_offered"] == offered
    row = M.communication_metrics(s)
    assert row["info_bits_per_message"] == info_bits


# ------------------------------------------------------------------ fleet
def _processes_mentioning(text: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmdline and state != "Z":
            found.append(int(entry.name))
    return found


def _children_of(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            # the interpreter's multiprocessing resource tracker lives as long as its parent, by design
            if "resource_tracker" not in cmdline:
                kids.append(int(entry.name))
    return kids


@pytest.mark.fleet
def test_fleet_end_to_end_leaves_no_process(tmp_path: Path) -> None:
    grid = _grid(tmp_path, """
name = "tiny-fleet"
base = "paper"
seeds = [0]
[set]
duration_s = 3.0
[axes]
"communication.strategy" = ["self-triggered", "periodic-index"]
""")
    out = tmp_path / "fleet-out"
    before = set(_children_of(os.getpid()))
    assert W.cmd_sweep(_args(grid, out, runtime="fleet", jobs=2)) == 0
    header, rows = _read_csv(out / "results.csv")
    assert tuple(header) == results.RESULT_COLUMNS and len(rows) == 2
    assert all(r["status"] == "ok" and r["runtime"] == "fleet" for r in rows), [r["error"] for r in rows]
    for r in rows:
        run = out / "runs" / r["run_id"]
        summary = json.loads((run / "summary.json").read_text())
        assert summary["runtime"] == "fleet" and summary["status"] == "completed"
        assert float(r["messages_total"]) > 0 and float(r["duration_s"]) == 3.0
        assert not (run / "timeseries.npz").exists() and not (run / "recording.rrd").exists()
    # the two fleets ran at the same time, each with its own router and run id (key prefix)
    runs = [json.loads((out / "runs" / r["run_id"] / "run.json").read_text()) for r in rows]
    assert runs[0]["router"] != runs[1]["router"] and runs[0]["run_id"] != runs[1]["run_id"]
    spans = [((out / "runs" / r["run_id"] / "run.json").stat().st_mtime,
              (out / "runs" / r["run_id"] / "summary.json").stat().st_mtime) for r in rows]
    assert spans[0][0] < spans[1][1] and spans[1][0] < spans[0][1], f"the runs did not overlap: {spans}"
    # and each lockstep fleet equals its in-process (serial) run
    for r in rows:
        sc = S.load(out / "runs" / r["run_id"] / "scenario.toml")
        ref = simulate(sc).summary
        fleet = json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
        for i in ref["vessel_ids"]:
            assert fleet[str(i)]["trigger_times_s"] == ref[str(i)]["trigger_times_s"]
            assert fleet[str(i)]["final_error_m"] == ref[str(i)]["final_error_m"]
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (_processes_mentioning(str(out))
                                           or set(_children_of(os.getpid())) - before):
        time.sleep(0.1)
    assert _processes_mentioning(str(out)) == []
    assert set(_children_of(os.getpid())) - before == set()


def test_bit_accounting_of_the_change_code_is_exact(tmp_path: Path) -> None:
    data = S.load("paper").model_dump(mode="python")
    data.update(duration_s=3.0)
    data["communication"].update(strategy="self-triggered-lt", coding="change")
    data["network"]["default"] = {"overhead_bits": 48, "loss_model": "bernoulli", "loss": 0.2}
    s = simulate(S.validate_data(data), tmp_path).summary
    fate = M.fate_log_totals(tmp_path / "radio.csv", overhead_bits=48)
    sizes = set()
    with open(tmp_path / "radio.csv") as fh:
        for line in list(fh)[1:]:
            sizes.add(int(line.split(",")[4]) - 48)
    assert sizes == {1, 3, 10}  # every message charged its own size, header on top
    for vid in s["vessel_ids"]:
        v = s[str(vid)]
        assert fate[vid]["messages"] == v["messages_sent"] and fate[vid]["info_bits"] == v["bits_sent"]
        assert v["bits_sent"] <= 10 * v["messages_sent"]  # a vessel that found a loss sends full pairs only
    assert sum(s[str(v)]["bits_sent"] for v in s["vessel_ids"]) < 10 * sum(s[str(v)]["messages_sent"]
                                                                         for v in s["vessel_ids"])
    assert fate[0]["info_bits"] == s["leader"]["bits_sent"]
    assert s["network"]["total"]["bits_offered"] == sum(f["link_bits"] for f in fate.values())


def _row(strategy: str, coding: str, period_s: float, bits: float, rms: float) -> dict:
    return {"status": "ok", "block": "ideal", "run_id": f"{strategy}-{coding}-{period_s}", "strategy": strategy,
            "coding": coding, "period_s": period_s, "rms_error_ss_m": rms, "info_bits_total": 200 * bits,
            "messages_total": 100.0, "info_bits_per_message": 2 * bits, "info_bits_per_vessel_s": bits,
            "messages_per_vessel_s": 0.5, "link_bits_per_s": 4 * bits, "convergence_time_s": 5.0, "converged": 1.0}


def test_pareto_headline_takes_a_strategy_with_its_coding_as_a_point(tmp_path: Path) -> None:
    from usvfleet.experiments import report as R

    rows = [_row("self-triggered", "index", 0.1, 19.25, 0.227), _row("self-triggered", "change", 0.1, 11.1, 0.227),
            _row("periodic-index", "index", 0.4, 25.0, 0.131), _row("periodic-index", "change", 0.4, 22.9, 0.131),
            _row("periodic-index", "change", 0.75, 13.2, 0.244), _row("periodic-raw", "index", 0.1, 1280.0, 0.05)]
    comp = R.bits_comparison(rows, ["ideal"], 0.0, tmp_path)
    points = {(e["strategy"], e["coding"], e["period_s"]) for e in comp["table"]}
    assert ("self-triggered", "change", 0.1) not in points and len(comp["table"]) == 6
    st_change = next(e for e in comp["table"] if e["strategy"] == "self-triggered" and e["coding"] == "change")
    assert st_change["on_front"]
    assert st_change["pi_by"]["coding"] == "change" and st_change["pi_ratio"] == pytest.approx(22.9 / 11.1)
    assert comp["st"]["coding"] == "index"  # the paper's scheme (index code) against periodic-raw
    text = R.pareto_text(comp)
    assert "self-triggered (change code) (11.1 bit/s, 0.227 m) is on the front" in text
    assert "periodic-index (change code) at 0.4 s" in text and "**2.06 times**" in text
