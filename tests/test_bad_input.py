"""Bad input is refused in one line per problem naming the field, exit code 2, never a traceback.

A corpus of bad scenario files (generated from the table below) and bad ``usvfleet net``
commands goes through the command line's ``main`` (in-process, so that the corpus stays
fast); a few cases run the real executable, and one a real fleet run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from usvfleet import cli
from usvfleet.config import scenario as S
from usvfleet.fleet.launcher import parse_final


def paper() -> dict:
    return tomllib.loads(S.load("paper").to_toml())


def _set(path: str, value):
    """A mutation that sets ``a.b[2].c`` of the paper scenario to ``value``."""

    def mutate(d: dict) -> None:
        node = d
        parts = path.replace("]", "").replace("[", ".").split(".")
        for p in parts[:-1]:
            node = node[int(p)] if p.isdigit() else node.setdefault(p, {})
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


def _drop(path: str):
    def mutate(d: dict) -> None:
        node = d
        parts = path.replace("]", "").replace("[", ".").split(".")
        for p in parts[:-1]:
            node = node[int(p)] if p.isdigit() else node[p]
        del node[parts[-1]]

    return mutate


NAN, INF = float("nan"), float("inf")

# (case id, mutation of the paper scenario, text the message must contain: the field)
MUTATIONS = [
    *[(f"nan-{f}", _set(f, NAN), f.replace("[", ".").replace("]", "")) for f in (
        "dt_s", "duration_s", "leader.speed_mps", "leader.amplitude_m", "leader.rate_radps", "leader.radius_m",
        "leader.heading_rad", "guidance.beta", "guidance.delta0_m", "guidance.eso_p1", "guidance.eso_p2",
        "actuators.surge_max_mps", "actuators.yaw_rate_max_radps", "trigger.omega", "trigger.delta",
        "trigger.tau_max_s", "trigger.g0_m", "trigger.m_bound", "trigger.gamma_inf", "quantizer.v0_mps",
        "sensing.noise_std_m", "communication.period_s", "vessels[0].heading_rad", "vessels[1].surge_mps",
        "vessels[2].sway_mps", "vessels[3].delta", "vessels[4].tau_max_s", "vessels[0].tau_min_s")],
    *[(f"inf-{f}", _set(f, INF), f.replace("[", ".").replace("]", "")) for f in (
        "dt_s", "duration_s", "leader.speed_mps", "leader.amplitude_m", "leader.rate_radps", "guidance.beta",
        "trigger.tau_max_s", "trigger.gamma_inf", "quantizer.v0_mps", "sensing.noise_std_m",
        "vessels[0].heading_rad", "vessels[1].surge_mps")],
    *[(f"-inf-{f}", _set(f, -INF), f.replace("[", ".").replace("]", "")) for f in (
        "leader.amplitude_m", "vessels[2].heading_rad", "trigger.omega")],
    ("nan-position", _set("vessels[0].position_m", [NAN, 0.0]), "vessels.0.position_m.0"),
    ("inf-position", _set("vessels[1].position_m", [0.0, INF]), "vessels.1.position_m.1"),
    ("nan-offset", _set("vessels[2].offset_m", [NAN, NAN]), "vessels.2.offset_m"),
    ("inf-offset", _set("vessels[3].offset_m", [INF, 0.0]), "vessels.3.offset_m.0"),
    ("nan-gain", _set("guidance.gain", [NAN, 2.0]), "guidance.gain.0"),
    ("inf-leader-start", _set("leader.start_m", [INF, 0.0]), "leader.start_m.0"),
    *[(f"string-{f}", _set(f, v), f.replace("[", ".").replace("]", "")) for f, v in (
        ("dt_s", "0.01"), ("duration_s", "40"), ("seed", "1"), ("leader.speed_mps", "1.0"),
        ("quantizer.levels", "31"), ("quantizer.v0_mps", "3"), ("trigger.omega", "0.1"),
        ("vessels[0].id", "1"), ("vessels[0].heading_rad", "0"), ("guidance.beta", "0.01"),
        ("communication.period_s", "0.1"), ("sensing.noise_std_m", "0"))],
    ("string-position", _set("vessels[0].position_m", ["1", "2"]), "vessels.0.position_m.0"),
    ("string-edge", _set("topology.edges", [["4", "2"], [2, 1], [1, 3], [3, 5]]), "topology.edges.0.0"),
    ("bool-dt", _set("dt_s", True), "dt_s"),
    ("bool-levels", _set("quantizer.levels", True), "quantizer.levels"),
    ("float-seed", _set("seed", 1.5), "seed"),
    ("float-levels", _set("quantizer.levels", 31.0), "quantizer.levels"),
    ("float-id", _set("vessels[0].id", 1.0), "vessels.0.id"),
    ("list-dt", _set("dt_s", [0.01]), "dt_s"),
    ("table-dt", _set("dt_s", {"value": 0.01}), "dt_s"),
    ("duration-1e9", _set("duration_s", 1e9), "duration_s"),
    ("duration-1e300", _set("duration_s", 1e300), "duration_s"),
    ("too-many-steps", lambda d: d.update(duration_s=80000.0, dt_s=0.001), "duration_s"),
    ("too-many-vessel-steps", lambda d: d.update(duration_s=60000.0, dt_s=0.01), "vessel-steps"),
    ("duration-below-dt", lambda d: d.update(duration_s=0.001), "duration_s"),
    ("dt-too-large", _set("dt_s", 0.5), "dt_s"),
    ("negative-seed", _set("seed", -3), "seed"),
    ("unknown-top", _set("colour", "red"), "colour"),
    ("unknown-leader", _set("leader.colour", "red"), "leader.colour"),
    ("unknown-vessel-field", _set("vessels[0].mass_kg", 20.0), "vessels.0.mass_kg"),
    ("missing-position", _drop("vessels[1].position_m"), "vessels.1.position_m"),
    ("missing-topology", _drop("topology"), "topology"),
    ("position-three", _set("vessels[0].position_m", [1.0, 2.0, 3.0]), "vessels.0.position_m"),
    ("position-scalar", _set("vessels[0].position_m", 1.0), "vessels.0.position_m"),
    ("edge-three", _set("topology.edges", [[4, 2, 1], [2, 1], [1, 3], [3, 5]]), "topology.edges.0"),
    ("even-levels", _set("quantizer.levels", 30), "quantizer.levels"),
    ("levels-huge", _set("quantizer.levels", 1_000_001), "quantizer.levels"),
    ("bad-path", _set("leader.path", "spiral"), "leader.path"),
    ("bad-strategy", _set("communication.strategy", "telepathy"), "communication.strategy"),
    ("bad-coding", _set("communication.coding", "delta"), "communication.coding"),
    ("change-code-of-raw", lambda d: d["communication"].update(strategy="periodic-raw", coding="change"),
     "communication.coding"),
    ("negative-noise", _set("sensing.noise_std_m", -1.0), "sensing.noise_std_m"),
    ("zero-speed", _set("leader.speed_mps", 0.0), "leader.speed_mps"),
    ("too-many-vessels", lambda d: d.update(vessels=[dict(d["vessels"][0], id=i) for i in range(1, 1003)],
                                            topology={"edges": [[i, i + 1] for i in range(1, 1002)],
                                                      "leader_links": [1]}), "vessels"),
    ("ids-gap", _set("vessels[4].id", 9), "vessels.id"),
    ("self-loop", _set("topology.edges", [[1, 1]]), "topology.edges[0]"),
    ("unknown-edge-vessel", _set("topology.edges", [[1, 77]]), "topology.edges[0]"),
]

# (case id, raw file bytes, text the message must contain)
RAW_FILES = [
    ("binary-nul", b"\x00\x01\x02\x7fELF\x00" * 20, "binary"),
    ("binary-png", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary"),
    ("latin-1", "name = \"caf\xe9\"\n".encode("latin-1"), "UTF-8"),
    ("utf-16", "name = \"x\"\n".encode("utf-16"), "scenario"),
    ("deep-arrays", b"x = " + b"[" * 100_000 + b"]" * 100_000 + b"\n", "nested"),
    ("deep-inline-tables", b"x = " + b"{a = " * 5_000 + b"1" + b"}" * 5_000 + b"\n", "nested"),
    ("not-toml", b"this is : not = toml ]]\n", "not valid TOML"),
    ("empty", b"", "vessels"),
]


def _write_case(tmp_path: Path, case: str, mutate=None, raw: bytes | None = None) -> Path:
    path = tmp_path / f"{case}.toml"
    if raw is not None:
        path.write_bytes(raw)
        return path
    d = paper()
    mutate(d)
    text = _dumps_with_specials(d)
    path.write_text(text)
    return path


def _dumps_with_specials(d: dict) -> str:
    """TOML with nan/inf literals (tomli_w writes them as TOML's nan/inf)."""
    import tomli_w

    return tomli_w.dumps(d)


def _refused(capsys, argv: list[str], field: str, *, prefixed: bool = True) -> str:
    code = cli.main(argv)  # an uncaught exception here is the traceback the user would see
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert field in err, err
    if prefixed:
        assert all(line.startswith("usvfleet: ") for line in err.splitlines()), err
    assert "For further information" not in err
    return err


def test_corpus_is_large_enough():
    assert len(MUTATIONS) + len(RAW_FILES) >= 80
    assert len(NET_COMMANDS) >= 20


@pytest.mark.parametrize("case, mutate, field", MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_bad_scenario_file_is_refused_naming_the_field(tmp_path, capsys, case, mutate, field):
    path = _write_case(tmp_path, case, mutate)
    _refused(capsys, ["scenario", "validate", str(path)], field)


@pytest.mark.parametrize("case, raw, words", RAW_FILES, ids=[r[0] for r in RAW_FILES])
def test_unreadable_scenario_file_is_refused_in_one_line(tmp_path, capsys, case, raw, words):
    path = _write_case(tmp_path, case, raw=raw)
    err = _refused(capsys, ["scenario", "validate", str(path)], words)
    if case != "empty":
        assert len(err.splitlines()) == 1, err


@pytest.mark.parametrize("argv, field", [
    (["run", "--speed", "inf"], "--speed"),
    (["run", "--speed", "nan"], "--speed"),
    (["run", "--speed", "-1"], "--speed"),
    (["simulate", "--duration", "nan"], "--duration"),
    (["simulate", "--dt", "inf"], "--dt"),
    (["simulate", "--duration", "1e300"], "duration_s"),
    (["simulate", "--seed", "-1"], "--seed"),
    (["scenario", "generate", "--n", "1000000"], "--n"),
    (["sweep", "--builtin", "scale", "--jobs", "0"], "--jobs"),
])
def test_bad_command_line_numbers_are_refused(tmp_path, capsys, argv, field):
    _refused(capsys, [*argv, *(["--out", str(tmp_path / "never")] if argv[0] in ("run", "simulate") else [])], field)
    assert not (tmp_path / "never").exists()


def test_run_with_nan_position_exits_2_before_any_process(tmp_path):
    path = _write_case(tmp_path, "nan-pos", _set("vessels[0].position_m", [NAN, 0.0]))
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--scenario", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "vessels.0.position_m.0" in proc.stderr and "finite" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("env, words", [
    ('{"fleet.receive": "nope"}', ["fleet.receive", "'fifo', 'direct' or 'thread'", "nope"]),
    ('{"fleet.recieve": "fifo"}', ["unknown default 'fleet.recieve'", "did you mean 'fleet.receive'"]),
    ('{"communication.lt_request": 1}', ["communication.lt_request", "valid boolean"]),
    ('{"trigger.tau_max_s": -3}', ["trigger.tau_max_s", "greater than or equal to 0"]),
    ('{"fleet.lease_ms": "1000"}', ["fleet.lease_ms", "valid integer"]),
    ("fleet.receive=fifo", ["USVFLEET_DEFAULTS", "not a JSON object"]),
])
def test_bad_defaults_override_exits_2_before_any_process(tmp_path, env, words):
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--scenario", "paper", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, env={**os.environ, "USVFLEET_DEFAULTS": env})
    assert proc.returncode == 2, proc.stderr
    for word in words:
        assert word in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_binary_grid_file_is_refused_in_one_line(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_bytes(b"\xff\xfe\x00\x00garbage")
    proc = subprocess.run([sys.executable, "-m", "usvfleet.cli", "sweep", str(grid), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "grid" in proc.stderr and "binary" in proc.stderr and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[0] == "usvfleet sweep: invalid grid:"  # sweep's header, then the problem


def test_grid_scenarios_get_the_same_checks(tmp_path, capsys):
    grid = tmp_path / "grid.toml"
    grid.write_text('[blocks.b]\nbase = "paper"\nseeds = [0]\n[blocks.b.axes]\n"leader.speed_mps" = ["1.0"]\n')
    _refused(capsys, ["sweep", str(grid), "--out", str(tmp_path / "o")], "leader.speed_mps", prefixed=False)
    grid.write_text('[blocks.b]\nbase = "paper"\nseeds = [0]\n[blocks.b.axes]\n"trigger.omega" = [nan]\n')
    _refused(capsys, ["sweep", str(grid), "--out", str(tmp_path / "o")], "trigger.omega", prefixed=False)


def test_a_thousand_vessels_validate(tmp_path, capsys):
    from usvfleet.config.formations import generate

    sc = generate("line", 1000)
    fp = S.resolve(sc)
    assert fp.n == 1000 and fp.gamma_inf == pytest.approx(2 * 999 / 1000, rel=1e-9)


# ------------------------------------------------------------------ net commands

def _fake_run(tmp_path: Path, launcher_pid: int | None = None) -> Path:
    """A run folder as the launcher writes it (scenario.toml and run.json) for a launcher that is alive."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.toml").write_text(S.load("paper").to_toml())
    (run / "run.json").write_text(json.dumps({"run_id": "paper-00000000", "router": "tcp/127.0.0.1:9",
                                              "launcher_pid": launcher_pid or os.getpid(), "vessels": 5}))
    return run


# (case id, arguments after `net`, text the message must contain)
NET_COMMANDS = [
    ("link-99", ["set", "--link", "1-99", "loss=0.1"], "dst 99"),
    ("link-src-99", ["down", "--link", "99-1"], "src 99"),
    ("link-not-a-link", ["down", "--link", "4-5"], "no radio link 4->5"),
    ("link-garbage", ["up", "--link", "one-two"], "--link"),
    ("link-three", ["up", "--link", "1-2-3"], "--link"),
    ("link-negative", ["down", "--link=-1-2"], "--link"),
    ("partition-99", ["partition", "99", "1"], "groups[0]: 99"),
    ("partition-duplicate", ["partition", "1,2", "2,3"], "more than one group"),
    ("partition-word", ["partition", "a,b"], "groups"),
    ("set-no-equals", ["set", "--link", "1-2", "loss"], "KEY=VALUE"),
    ("set-unknown-key", ["set", "--link", "1-2", "colour=1"], "params.colour"),
    ("set-loss-7", ["set", "--link", "1-2", "loss=7"], "params.loss"),
    ("set-loss-string", ["set", "--link", "1-2", "loss=lots"], "params.loss"),
    ("set-loss-nan", ["set", "--link", "1-2", "loss=NaN"], "params.loss"),
    ("set-delay-negative", ["set", "--link", "1-2", "delay_s=-1"], "params.delay_s"),
    ("set-jitter-dist", ["set", "--link", "1-2", "jitter_distribution=cauchy"], "params.jitter_distribution"),
    ("set-bad-profile", ["set", "--link", "1-2", 'profile="stormy"'], "profile"),
    ("set-bad-loss-model", ["set", "--link", "1-2", "loss_model=sometimes"], "params.loss_model"),
    ("set-gilbert-unrealisable", ["set", "--link", "1-2", "loss_model=gilbert", "loss=0.6"], "params.burst_length"),
    ("set-gilbert-loss-1", ["set", "--link", "all", "loss_model=gilbert", "loss=1.0"], "params.loss"),
    ("set-queue-negative", ["set", "--link", "1-2", "queue_limit=-3"], "params.queue_limit"),
    ("set-queue-float", ["set", "--link", "1-2", "queue_limit=2.5"], "params.queue_limit"),
]


@pytest.mark.parametrize("case, args, field", NET_COMMANDS, ids=[c[0] for c in NET_COMMANDS])
def test_bad_net_command_is_refused_naming_the_problem(tmp_path, capsys, case, args, field):
    run = _fake_run(tmp_path)
    action, rest = args[0], args[1:]
    _refused(capsys, ["net", action, *rest, "--run", str(run)], field)


def test_net_against_a_run_whose_launcher_is_gone_says_so(tmp_path, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(timeout=30)
    run = _fake_run(tmp_path, launcher_pid=dead.pid)
    err = _refused(capsys, ["net", "heal", "--run", str(run)], "not running")
    assert len(err.splitlines()) == 1


def test_net_against_an_ended_run_says_so_at_once(tmp_path):
    out = tmp_path / "ended"
    run = subprocess.run([sys.executable, "-m", "usvfleet.cli", "run", "--duration", "0.5", "--quiet", "--no-figures",
                          "--out", str(out)], capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr
    proc = subprocess.run([sys.executable, "-m", "usvfleet.cli", "net", "set", "--run", str(out), "--link", "1-2",
                           "loss=0.1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "has ended" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------ final statistics

@pytest.mark.parametrize("name, payload", [
    ("vessel-1", b"{}"),  # the crash of the issue: KeyError 'trigger_times_s'
    ("vessel-1", b'{"trigger_times_s": "soon"}'),
    ("vessel-1", b'{"trigger_times_s": [NaN]}'),
    ("vessel-1", b'{"trigger_times_s": [], "messages_sent": "many"}'),
    ("vessel-1", b"[1, 2, 3]"),
    ("vessel-1", b"\xff\xfe"),
    ("vessel-1", b""),
    ("vessel-9", b'{"trigger_times_s": []}'),  # not in a 5-vessel run
    ("stranger", b'{"cpu_s": 1}'),
    ("link", b'{"network": 5}'),
    ("leader", b'{"bits_sent": [1]}'),
    ("link", b"[" * 100_000),
])
def test_malformed_final_statistics_are_refused(name, payload):
    assert parse_final(name, payload, 5) is None


def test_wellformed_final_statistics_are_kept():
    data = parse_final("vessel-2", b'{"trigger_times_s": [0.0, 1], "messages_sent": 3, "extra": 1}', 5)
    assert data is not None and data["trigger_times_s"] == [0.0, 1.0] and data["extra"] == 1
