"""``usvfleet run``: start the fleet runtime, watch it, collect its results, stop it cleanly.

Sequence: validate the scenario (exit 2 before any process starts) → write
``DIR/scenario.toml`` → start the router (unless ``--router``) and wait for its
ready file → start the link emulator, the leader, one process per vessel and
the plant, each in its own process group → the plant waits for every
participant's liveliness token, then runs the clock → the launcher shows a
progress line, collects every process's final statistics and writes
``DIR/summary.json`` (the same schema as ``simulate``, ``runtime: "fleet"``).

Ctrl-C, SIGTERM, a crashed child (reported by name, exit code 1) or a failed
start all go through one shutdown path: SIGTERM to every process group, SIGKILL
after the grace period; the plant writes the steps done so far before it exits,
and the partial summary is written with ``status`` telling what happened.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
import uuid
import zipfile
from pathlib import Path
from typing import Any

import zenoh
from pydantic import BaseModel, ConfigDict, ValidationError

from usvfleet.config import defaults as D
from usvfleet.config import scenario as S
from usvfleet.config.builder import environment_summary
from usvfleet.config.faults import FaultSchedule
from usvfleet.config.scenario import n_steps_of
from usvfleet.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_INVALID, RunError
from usvfleet.fleet.access import ENV_CREDENTIALS, AccessError, generate_access, participant_credentials
from usvfleet.fleet.router import wait_ready_file
from usvfleet.fleet.supervisor import ChildFailure, ProcessGroup, proc_cpu_s
from usvfleet.fleet.transport import (
    EndpointError,
    Keys,
    LivenessWatcher,
    client_config,
    open_session,
    validate_endpoint,
)
from usvfleet.fleet.wire import FinalParts, WireError, unpack_link_total, unpack_triggers
from usvfleet.output.record import ROWS_FILE, RunRecorder, process_figures, write_summary
from usvfleet.output.rundir import RunDirError, prepare_run_dir

#: Processes of the run whose CPU the launcher reads from /proc (they report nothing themselves).
SAMPLED = ("router", "spawner")


class _Final(BaseModel):
    """Final statistics every process publishes on ``stats/final/<name>`` (other fields are kept as sent)."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)
    cpu_s: float | None = None
    cpu_clock_s: float | None = None
    deliveries_clock: int | None = None
    max_rss_mb: float | None = None
    declared_keys: list[str] = []


class _VesselFinal(_Final):
    trigger_times_s: list[float]
    messages_sent: int | None = None
    bits_sent: int | None = None
    malformed_rx: int | None = None
    rx_received: int | None = None
    requests_sent: int | None = None
    requests_received: int | None = None


class _LeaderFinal(_Final):
    messages_sent: int | None = None
    bits_sent: int | None = None
    wake_ups: int | None = None  # steps at which the link emulator woke it (its broadcast steps)


class _LinkFinal(_Final):
    network: dict[str, Any] = {}
    transport: dict[str, Any] = {}
    events: list[dict[str, Any]] = []


def parse_final(name: str, payload: bytes, n_vessels: int) -> dict[str, Any] | None:
    """The final statistics of process ``name`` as a checked dict, or ``None`` if they cannot be used."""
    if name == "link":
        model: type[_Final] = _LinkFinal
    elif name == "leader":
        model = _LeaderFinal
    elif name.startswith("vessel-") and name[7:].isdigit() and 1 <= int(name[7:]) <= n_vessels:
        model = _VesselFinal
    elif name in ("viz", "plant"):
        model = _Final
    else:
        return None  # no such process in this run
    try:
        data = json.loads(payload)
        if not isinstance(data, dict):
            return None
        return model.model_validate(data).model_dump()
    except (ValueError, ValidationError, RecursionError):
        return None


class Collector:
    """Listens to the run's statistics: final figures of every process, progress and the clock phase.

    At the plant's clock start and stop (``stats/clock``) it reads the CPU
    time of the processes that do not report their own (the router and the
    spawner it started, from ``/proc``) and its own, so that the summary can
    split their CPU like every other process's.

    A message that cannot be parsed (not JSON, not the expected fields, a
    process that is not in the run) is counted in ``malformed`` and dropped:
    the summary is written whatever arrives here.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, group: ProcessGroup, n_vessels: int | None = None) -> None:
        self.lock = threading.Lock()
        self.n_vessels = n_vessels if n_vessels is not None else D.get("limits.max_vessels")
        self.malformed = 0  # statistics messages that could not be parsed
        self.finals: dict[str, dict[str, Any]] = {}
        self.progress: dict[str, Any] = {}
        self.progress_at: float | None = None  # monotonic time of the last progress message
        self.link: dict[str, Any] = {}
        self.triggers = 0
        self.trigger_times: dict[int, list[float]] = {}  # vessel -> trigger instants seen (s)
        self.group = group
        self.received = 0  # samples this launcher received (its deliveries)
        self.clock_marks: dict[str, dict[str, float | int | None]] = {}
        self._final_parts = FinalParts()
        self._subs = [
            session.declare_subscriber(keys.stats("final/*"), self._on_final),
            session.declare_subscriber(keys.stats("progress"), self._on_json("progress")),
            session.declare_subscriber(keys.stats("link/total"), self._on_json("link")),
            session.declare_subscriber(keys.stats("triggers"), self._on_trigger),
            session.declare_subscriber(keys.stats("clock"), self._on_clock),
        ]

    def _on_clock(self, sample: zenoh.Sample) -> None:
        try:
            phase = json.loads(sample.payload.to_bytes())["phase"]
        except (ValueError, KeyError, TypeError, IndexError, RecursionError):
            with self.lock:
                self.malformed += 1
            return
        with self.lock:
            self.received += 1
            mark: dict[str, float | int | None] = {"launcher": time.process_time(), "launcher_rx": self.received,
                                                   "wall": time.perf_counter()}
            for name in SAMPLED:
                if name in self.group.children:
                    mark[name] = proc_cpu_s(self.group[name].pid)
            self.clock_marks.setdefault(str(phase), mark)

    def own_figures(self) -> dict[str, dict[str, Any]]:
        """Final figures of the launcher, the router and the spawner, in the shape of the others'.

        The router forwards and the spawner forks: neither receives a message
        of the run, so their deliveries are 0 (what the router carries is
        counted where it is delivered).
        """
        start, stop = self.clock_marks.get("start") or {}, self.clock_marks.get("stop") or {}

        def figures(name: str, total: float | None, rx: int | None) -> dict[str, Any]:
            a, b = start.get(name), stop.get(name)
            clock = b - a if a is not None and b is not None else None
            return {"cpu_s": total, "cpu_clock_s": clock, "deliveries_clock": rx, "max_rss_mb": None,
                    "declared_keys": []}

        rx = stop["launcher_rx"] - start["launcher_rx"] if "launcher_rx" in start and "launcher_rx" in stop else None
        out = {"launcher": figures("launcher", time.process_time(), rx)}
        for name in SAMPLED:
            if name in self.group.children:
                out[name] = figures(name, self.group[name].cpu_before_stop_s, 0)
        return out

    def _on_final(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        attachment = None if sample.attachment is None else sample.attachment.to_bytes()
        with self.lock:
            self.received += 1
            try:  # a long one comes in parts (wire.final_parts)
                payload = self._final_parts.add(name, sample.payload.to_bytes(), attachment)
            except WireError:
                self.malformed += 1
                return
        if payload is None:
            return
        data = parse_final(name, payload, self.n_vessels)
        with self.lock:
            if data is None:
                self.malformed += 1
            else:
                self.finals[name] = data
                if name == "link" and data["network"].get("total"):  # the run's own totals: the last word
                    self.link = {"total": data["network"]["total"], "final": True}

    def _on_json(self, attr: str):
        def cb(sample: zenoh.Sample) -> None:
            try:
                if attr == "progress":
                    data = json.loads(sample.payload.to_bytes())
                    if not isinstance(data, dict):
                        raise ValueError("not an object")
                    data["t_s"] = float(data.get("t_s", 0.0))
                    data["late_steps"] = int(data.get("late_steps", 0))
                    if not math.isfinite(data["t_s"]):
                        raise ValueError("t_s not finite")
                else:  # the link emulator's totals (its full statistics are the viewer's)
                    t_s, total = unpack_link_total(sample.payload.to_bytes())
                    data = {"t_s": t_s, "total": total}
            except (ValueError, TypeError, AttributeError, OverflowError, RecursionError):
                with self.lock:
                    self.malformed += 1
                return
            with self.lock:
                self.received += 1
                if attr == "link" and self.link.get("final"):
                    return  # a progress message behind the link emulator's final statistics
                setattr(self, attr, data)
                if attr == "progress":
                    self.progress_at = time.monotonic()

        return cb

    def _on_trigger(self, sample: zenoh.Sample) -> None:
        # every trigger instant as the plant passes it on: a vessel that dies (a scheduled kill, a crash)
        # sends no final figures, and its trigger instants until then come from here
        try:
            events = unpack_triggers(sample.payload.to_bytes(), self.n_vessels)
        except WireError:
            events = None
        with self.lock:
            self.received += 1
            if events is None:  # refused whole
                self.malformed += 1
                return
            self.triggers += len(events)
            for _k, t, vid, _ix, _iy in events:
                self.trigger_times.setdefault(vid, []).append(float(t))

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001
                pass


def _run_id(name: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "-" for c in name)[:40]
    return f"{safe}-{uuid.uuid4().hex[:8]}"


def cmd_run(args: argparse.Namespace) -> int:
    from usvfleet.output.console import default_out, print_summary
    from usvfleet.output.figures import write_run_figures

    if getattr(args, "fetch_scenario", False):
        if args.router is None or not getattr(args, "run_id", None):
            print("usvfleet: --fetch-scenario needs --router and --run-id (the run whose plant serves it)",
                  file=sys.stderr)
            return EXIT_INVALID
        if getattr(args, "access", None) is None and not getattr(args, "no_access_control", False):
            print("usvfleet: --router needs --access DIR (the run's access folder: usvfleet access init)", file=sys.stderr)
            return EXIT_INVALID
        given = [f for f, v in (("--duration", args.duration), ("--dt", args.dt), ("--seed", args.seed)) if v is not None]
        if given:
            print(f"usvfleet: {', '.join(given)}: not with --fetch-scenario (the plant's scenario is the run's)",
                  file=sys.stderr)
            return EXIT_INVALID
        try:
            Keys(args.run_id)
            sc = fetch_scenario(args.router, args.run_id, allow_remote=args.allow_remote, access=args.access,
                                timeout_s=D.get("fleet.start_timeout_s"))
        except (EndpointError, ValueError) as err:
            print(f"usvfleet: {err}", file=sys.stderr)
            return EXIT_INVALID
        except RunError as err:
            print(f"usvfleet: {err}", file=sys.stderr)
            return EXIT_FAILED
    else:
        sc = S.load_with_overrides(args.scenario, duration_s=args.duration, dt_s=args.dt, seed=args.seed)  # ScenarioError -> exit 2 in the CLI, nothing started yet
    if getattr(args, "on_vessel_loss", None):
        data = sc.model_dump(mode="python")
        data["faults"]["on_vessel_loss"] = args.on_vessel_loss
        sc = S.validate_data(data)
    if args.router is not None:
        try:
            validate_endpoint(args.router, allow_remote=args.allow_remote)
        except EndpointError as err:
            print(f"usvfleet: --router: {err}", file=sys.stderr)
            return EXIT_INVALID
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0):
        print(f"usvfleet: --speed: must be a finite number > 0, got {args.speed!r}", file=sys.stderr)
        return EXIT_INVALID
    try:
        roles = parse_roles(getattr(args, "only", None), S.resolve(sc).n)
        if getattr(args, "run_id", None):
            Keys(args.run_id)
    except ValueError as err:
        print(f"usvfleet: {err}", file=sys.stderr)
        return EXIT_INVALID
    if roles != set(parse_roles(None, S.resolve(sc).n)) and args.router is None:
        print("usvfleet: --only needs --router (the processes of one run must share a router)", file=sys.stderr)
        return EXIT_INVALID
    access = getattr(args, "access", None)
    open_router = bool(getattr(args, "no_access_control", False))
    if open_router and (args.router is None or access is not None):
        print("usvfleet: --no-access-control is for a run on an existing open --router (peering routers on a "
              "trusted network), without --access", file=sys.stderr)
        return EXIT_INVALID
    if args.router is not None and access is None and not open_router:
        print("usvfleet: --router needs --access DIR (the run's access folder: usvfleet access init)", file=sys.stderr)
        return EXIT_INVALID
    if access is not None:
        if args.router is None:
            print("usvfleet: --access is for a run on an existing --router (without it each run makes its own)",
                  file=sys.stderr)
            return EXIT_INVALID
        try:
            participant_credentials(access, "launcher")
        except AccessError as err:
            print(f"usvfleet: --access: {err}", file=sys.stderr)
            return EXIT_INVALID
    out = Path(args.out or default_out("fleet", sc.name))
    try:
        moved = prepare_run_dir(out, "move" if getattr(args, "force", False) else "refuse")
    except RunDirError as err:
        print(f"usvfleet: {err}", file=sys.stderr)
        return EXIT_INVALID
    if moved is not None:
        print(f"usvfleet: the previous run in {out} was moved to {moved}", file=sys.stderr)
    result = launch(sc, out, clock=args.clock, speed=args.speed, router=args.router, allow_remote=args.allow_remote,
                    progress=not args.quiet, viewer_args=args, roles=roles, run_id=getattr(args, "run_id", None),
                    access=access, existing="clear", open_router=open_router)
    summary = result["summary"]
    if summary is not None and summary.get("status") == "completed" and not args.no_figures:
        write_run_figures(out, sc)
    if summary is not None and summary.get("vessel_ids") is not None and result["code"] == 0:
        print_summary(summary, out)
    elif result["error"]:
        print(f"usvfleet: {result['error']}", file=sys.stderr)
        print(f"usvfleet: partial results kept in {out}", file=sys.stderr)
    return result["code"]


def fetch_scenario(router: str, run_id: str, *, allow_remote: bool, timeout_s: float,
                   access: Path | None = None) -> S.Scenario:
    """The scenario served by the launcher that runs the plant of ``run_id`` (validated like a file).

    Raises
    ------
    RunError
        No launcher answered within ``timeout_s`` seconds.
    ScenarioError
        The served text is not a valid scenario.
    """
    import tomllib

    keys = Keys(run_id)
    deadline = time.monotonic() + timeout_s
    creds = participant_credentials(access, "launcher") if access is not None else None
    with open_session(client_config(router, allow_remote=allow_remote, credentials=creds)) as session:
        while True:
            for reply in session.get(keys.scenario, timeout=2.0):
                if reply.ok is not None:
                    return S.validate_data(tomllib.loads(reply.ok.payload.to_bytes().decode()))
            if time.monotonic() >= deadline:
                raise RunError(f"--fetch-scenario: no launcher of run {run_id!r} with the plant answered through "
                               f"{router} within {timeout_s:g} s (start it with the same --router and --run-id)")
            time.sleep(0.2)


def _data_path_args(own_router: bool, access: Path | None) -> dict[str, Any]:
    """Extra arguments of the processes for the direct data path (``fleet.data_path``), or ``{}``.

    Only a run whose processes all run here (the launcher starts its own
    router) goes direct: the plant and the link emulator listen on a free
    loopback port each and enforce the run's ACL from the access folder;
    vessels and the leader connect to both, and the link emulator to the
    plant's (for the tick). A run across hosts keeps its data on the routers.
    """
    if not own_router or access is None or D.get("fleet.data_path") != "direct":
        return {}
    from usvfleet.fleet.transport import free_listen_port

    # below the ephemeral range: the vessels start before the plant and retry until it listens, and a
    # retry to a free ephemeral port can connect to itself and take the port from the plant
    plant_port = free_listen_port()
    link_port = free_listen_port(exclude={plant_port})
    plant_ep, link_ep = f"tcp/127.0.0.1:{plant_port}", f"tcp/127.0.0.1:{link_port}"
    return {"plant": ["--data-listen", plant_ep, "--access", str(access)],
            "link": ["--data-listen", link_ep, "--access", str(access), "--data-upstream", plant_ep],
            "vessel": ["--data-connect", plant_ep, "--data-connect", link_ep],
            "endpoints": {"plant": plant_ep, "link": link_ep}}


def parse_roles(only: str | None, n: int) -> set[str]:
    """Process names to start from ``--only`` (``vessels`` expands to every vessel)."""
    every = {"plant", "link", "leader", "viz"} | {f"vessel-{i}" for i in range(1, n + 1)}
    if not only:
        return every
    out: set[str] = set()
    for role in (r.strip() for r in only.split(",") if r.strip()):
        if role == "vessels":
            out |= {f"vessel-{i}" for i in range(1, n + 1)}
        elif role in every:
            out.add(role)
        else:
            raise ValueError(f"--only: unknown role {role!r} (plant, link, leader, viz, vessels, vessel-1..vessel-{n})")
    return out


def launch(sc: S.Scenario, out: Path, *, clock: str = "lockstep", speed: float = 1.0, router: str | None = None,
           allow_remote: bool = False, progress: bool = False, viewer_args: argparse.Namespace | None = None,
           grace_s: float | None = None, roles: set[str] | None = None, run_id: str | None = None,
           access: Path | None = None, existing: str = "refuse", open_router: bool = False) -> dict[str, Any]:
    """Run the fleet for ``sc`` into ``out``; return ``{"code", "summary", "error"}``.

    ``roles`` limits the processes started here (several hosts share one run
    through ``router`` and ``run_id``); the launcher that runs the plant writes
    the summary.

    Access control is always on: without ``router`` the launcher generates the
    run's credentials and ACL into ``out/access`` (:mod:`usvfleet.fleet.access`)
    and starts a router that enforces them; with ``router``, ``access`` is the
    run's access folder shared by every host. ``existing`` is the policy for an
    ``out`` that already holds a run (:func:`usvfleet.output.rundir.prepare_run_dir`).
    ``open_router`` runs on an existing ``router`` without access control (peering
    routers on a trusted network: access control does not span routers yet).

    Raises
    ------
    RunDirError
        ``out`` holds a run and ``existing`` is ``"refuse"``.
    AccessError
        ``router`` without a usable ``access`` folder.
    """
    fp = S.resolve(sc)
    roles = roles if roles is not None else parse_roles(None, fp.n)
    if router is not None and not (open_router and access is None):
        if access is None:
            raise AccessError("a run on an existing router needs its access folder (access=...)")
        creds = participant_credentials(access, "launcher")
        run_id = run_id or creds.run_id
        if creds.run_id != run_id:
            raise AccessError(f"access folder {access} is for run {creds.run_id!r}, not {run_id!r}")
    prepare_run_dir(out, existing)
    (out / "scenario.toml").write_text(sc.to_toml())
    run_id = run_id or _run_id(sc.name)
    keys = Keys(run_id)
    if router is None:
        access = out / "access"
        generate_access(access, run_id, fp.n)
    assert access is not None or open_router
    faults = FaultSchedule(sc.faults, sc.dt_s)
    # vessels whose scheduled death the run is asked to survive (on_vessel_loss = "continue")
    expected_losses = {f"vessel-{i}" for i in faults.kill_step} if faults.policy == "continue" else set()
    group = ProcessGroup(out / "logs", grace_s if grace_s is not None else D.get("fleet.grace_s"))
    child_env = {} if "ZENOH_RUNTIME" in os.environ else {"ZENOH_RUNTIME": D.get("fleet.zenoh_runtime")}
    if D.overrides():  # options chosen in this process (set_defaults) hold for the whole fleet
        child_env[D.ENV_OVERRIDES] = json.dumps(D.overrides())

    forked = D.get("fleet.spawn") == "fork"

    def spawn(name: str, argv: list[str]) -> None:
        """Start ``python -m module args`` (``argv``): forked from the spawner, or exec'd (``fleet.spawn``)."""
        # each child gets the path of its own credential file, never the password on its command line
        env = {**child_env, ENV_CREDENTIALS: str(Path(access) / f"{name}.json")} if access is not None else child_env
        if forked:
            group.spawn_forked(name, argv[2], argv[3:], env=env, timeout_s=D.get("fleet.start_timeout_s"))
        else:
            group.spawn(name, argv, env=env)
        pids[name] = group[name].pid
        write_summary(out / "logs" / "pids.json", pids)  # who is who (forked children share one command line)

    pids: dict[str, int] = {}
    timeline: dict[str, float] = {}  # wall time (s since launch) of the start-up and shutdown milestones

    def milestone(name: str) -> None:
        timeline.setdefault(name, round(time.perf_counter() - wall0, 3))

    router_pid: int | None = None

    group.install_signal_handlers()
    py = sys.executable
    code = 0
    error = ""
    status = "completed"
    wall0 = time.perf_counter()
    collector: Collector | None = None
    dropped: list[str] = []  # optional processes that died while the run went on
    try:
        if forked:
            group.start_spawner(env=child_env, label=str(out))  # imports while the router starts
        if router is None:
            ready = out / "logs" / "router.ready.json"
            ready.unlink(missing_ok=True)
            router_pid = group.spawn("router", [py, "-m", "usvfleet.fleet.router", "--listen", "tcp/127.0.0.1:0",
                                                "--ready-file", str(ready), "--access", str(access)],
                                     env=child_env).pid
            pids["router"] = router_pid
            milestone("router_ready")
            try:
                endpoint = str(wait_ready_file(ready, D.get("fleet.start_timeout_s"))["endpoint"])
            except (TimeoutError, OSError, ValueError) as err:
                failure = group.first_failure()
                raise _RunFailed(f"router did not start: {failure.describe() if failure else err}") from None
        else:
            endpoint = router
        common = ["--run-dir", str(out), "--router", endpoint, "--run-id", run_id, "--clock", clock, "--speed", str(speed)]
        if allow_remote:
            common.append("--allow-remote")
        data_path = _data_path_args(router is None, access)
        write_summary(out / "run.json", {"run_id": run_id, "router": endpoint, "launcher_pid": os.getpid(),
                                         "access": str(Path(access).resolve()) if access is not None else None,
                                         "clock": clock, "speed": speed, "vessels": fp.n,
                                         "data_path": "direct" if data_path else "router",
                                         **({"data_endpoints": data_path["endpoints"]} if data_path else {})})
        launcher_creds = participant_credentials(access, "launcher") if access is not None else None
        with open_session(client_config(endpoint, allow_remote=allow_remote, credentials=launcher_creds)) as session:
            collector = Collector(session, keys, group, fp.n)
            if "plant" in roles and router is not None:  # launchers on other hosts may fetch the scenario
                scenario_toml = sc.to_toml()
                session.declare_queryable(keys.scenario, lambda q: q.reply(keys.scenario, scenario_toml.encode()))
            viz = _start_viz(spawn, py, common, viewer_args, out, sc) if "viz" in roles else None
            if "link" in roles:
                spawn("link", [py, "-m", "usvfleet.fleet.nodes.link", *common, *data_path.get("link", [])])
            if "leader" in roles:
                spawn("leader", [py, "-m", "usvfleet.fleet.nodes.vessel", "--leader", *common,
                                 *data_path.get("vessel", [])])
            for i in range(1, fp.n + 1):
                if f"vessel-{i}" in roles:
                    spawn(f"vessel-{i}", [py, "-m", "usvfleet.fleet.nodes.vessel", "--vessel", str(i), *common,
                                          *data_path.get("vessel", [])])
            if "plant" not in roles:  # another host runs the plant: wait for our processes to finish
                with LivenessWatcher(session, keys.alive_prefix) as alive:
                    plant_watch = _RemotePlantWatch(session, alive, endpoint)
                    status, error = _watch(group, lambda: all(rc is not None for n, rc in group.returncodes().items()
                                                              if n not in ("router", "spawner")),
                                           lost=plant_watch.lost, describe_lost=plant_watch.describe)
                group.shutdown()
                collector.close()
                return {"code": {"completed": 0, "interrupted": EXIT_INTERRUPTED}.get(status, EXIT_FAILED),
                        "summary": None, "error": error}
            spawn("plant", [py, "-m", "usvfleet.fleet.nodes.plant", *common, *data_path.get("plant", []),
                            *(["--also-wait", viz] if viz else [])])
            milestone("all_started")
            bar = _Progress(collector, sc, wall0, progress)
            with LivenessWatcher(session, keys.alive_prefix) as alive:
                participants = ({"link", "leader"} | {f"vessel-{i}" for i in range(1, fp.n + 1)}) - expected_losses

                gone_since: dict[str, float] = {}
                started_at = time.monotonic()
                # the plant gives up on missing participants after fleet.start_timeout_s; a process that
                # hangs before it can even say so (e.g. inside Zenoh's session set-up) is caught here
                start_limit_s = 2 * D.get("fleet.start_timeout_s") + D.get("fleet.lost_grace_s")
                never_started: list[str] = []
                exited_at: dict[str, float] = {}  # participants that exited (code 0) while the clock ran

                def router_silent() -> bool:
                    """This launcher's view through the router lost every token while the router process runs."""
                    return (group.returncodes().get("router") is None and "router" in group.children
                            and not alive.alive() & (participants | {"plant"}))

                def lost() -> str | None:
                    # only while the plant runs: after its stop marker everyone leaves
                    codes = group.returncodes()
                    if codes.get("plant") is not None:
                        return None
                    now = time.monotonic()
                    with collector.lock:
                        last = collector.progress_at
                        clock_started = "start" in collector.clock_marks
                        clock_stopped = "stop" in collector.clock_marks
                    if last is not None and now - last > D.get("fleet.stall_s"):
                        return "plant"  # the clock stopped moving
                    # a participant that ended cleanly (a SIGTERM from outside) while the clock still runs: the
                    # run cannot go on. Its exit may be seen just before the plant's stop marker, hence 1 s
                    for n in participants:
                        if codes.get(n) is not None and not clock_stopped:
                            if now - exited_at.setdefault(n, now) >= 1.0:
                                return n
                    present = alive.alive()
                    if not clock_started and now - started_at > start_limit_s:
                        never_started[:] = sorted((participants | {"plant"}) - set(present))
                        return "start-up"
                    # the plant too: a frozen plant's token goes after the lease, long before fleet.stall_s
                    for n in set(alive.disappeared()) & (participants | {"plant"}):
                        if n in present:
                            gone_since.pop(n, None)  # came back (a pause shorter than the grace)
                        elif now - gone_since.setdefault(n, now) >= D.get("fleet.lost_grace_s"):
                            # every token gone at once: the launcher's own view through the router went
                            # (a frozen router), not each participant
                            return "router" if router_silent() else n
                    return None

                def describe_lost(name: str) -> str:
                    if name == "router":
                        return ("the router is not passing messages: every participant's liveliness token went at "
                                "once while the router process is still there (frozen?); see "
                                f"{out / 'logs' / 'router.log'}")
                    if name in exited_at:
                        return (f"process '{name}' exited with code {group.returncodes().get(name)} before the end of "
                                f"the run (stopped from outside?); see {out / 'logs' / (name + '.log')}")
                    if name == "start-up":
                        return (f"the clock did not start within {start_limit_s:g} s; never alive: "
                                f"{', '.join(never_started) or 'none (the plant did not start the clock)'} "
                                f"(see their logs in {out / 'logs'})")
                    return (f"process '{name}' lost: no liveliness token or no progress while its process is "
                            "still there (frozen, stalled, or cut off from the router)")

                def explain(failure: ChildFailure) -> str:
                    """The failure's description, or the frozen router's or plant's that caused it."""
                    text = failure.describe()
                    # a participant that failed because the router froze (its session could not even close)
                    # is not the cause: say so when this launcher's view through the router lost everyone
                    if router_silent():
                        return f"{describe_lost('router')}; first failure: {text}"
                    # nor is a participant that stopped with an error because the plant froze (a vessel's
                    # sensing query gets no reply once the plant's session lease ran out): the plant's token
                    # goes within that lease, so wait for it that long, and only for such a failure
                    lease_s = D.get("fleet.remote_lease_ms" if allow_remote else "fleet.lease_ms") / 1000.0
                    if (failure.name in participants and failure.returncode == 1 and "plant" in group.children
                            and group.returncodes().get("plant") is None and not alive.wait_gone({"plant"}, lease_s)):
                        return f"{describe_lost('plant')}; first failure: {text}"
                    return text

                status, error = _watch(group, lambda: group.returncodes().get("plant") == 0, bar.tick, lost,
                                       describe_lost=describe_lost, dropped=dropped,
                                       optional=OPTIONAL_PROCESSES | expected_losses, explain=explain)
            if status != "completed":  # tell the viewer before everything stops
                with collector.lock:
                    t_now = float(collector.progress.get("t_s", 0.0))
                what = error.splitlines()[0] if error else status
                session.put(keys.events, json.dumps({"t_s": t_now, "text": f"run {status}: {what}",
                                                     "level": "ERROR"}).encode())
                time.sleep(0.1)
            # the other processes finish by themselves after the plant's stop marker
            expected = ({"link", "leader"} | {f"vessel-{i}" for i in range(1, fp.n + 1)}) - expected_losses
            _wait_finals(collector, expected, 5.0 if status == "completed" else 0.0)
            if status == "completed":
                bar.final()  # with the link emulator's final totals
            if status != "completed":
                group.shutdown()
                _wait_finals(collector, expected, 1.0)
            else:
                _wait_exit(group, [n for n in group.children if n not in ("router", "spawner") and n not in dropped], 15.0)
                milestone("participants_exited")
                group.shutdown()
                failure = group.first_failure(ignore=dropped)
                # a completed run stays completed when only an optional process (the viewer) had to be
                # killed at shutdown: its data are in; it is reported and listed as lost
                while failure is not None and failure.name in OPTIONAL_PROCESSES:
                    dropped.append(failure.name)
                    print(f"usvfleet: {failure.name} process did not stop cleanly ({failure.describe().splitlines()[0]}); "
                          f"the run's results are complete", file=sys.stderr, flush=True)
                    failure = group.first_failure(ignore=dropped)
                if failure is not None:
                    status, error = "failed", failure.describe()
            collector.close()
    except _RunFailed as err:
        status, error = "failed", str(err)
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted"
    finally:
        group.shutdown()
        milestone("shut_down")
    if collector is not None:
        for phase in ("start", "stop"):
            if phase in collector.clock_marks:
                timeline[f"clock_{phase}"] = round(float(collector.clock_marks[phase]["wall"]) - wall0, 3)
    code = {"completed": 0, "interrupted": EXIT_INTERRUPTED}.get(status, EXIT_FAILED)
    if "viz" in dropped:  # its recording lost its footer: make it readable again
        try:
            from usvfleet.output.checkpoint import repair_recording

            if repair_recording(out / "recording.rrd"):
                print(f"usvfleet: {out / 'recording.rrd'} repaired (kept up to the viz process's death)",
                      file=sys.stderr)
        except (RuntimeError, OSError, subprocess.SubprocessError) as err:
            print(f"usvfleet: recording not repaired: {err}", file=sys.stderr)
    wall_s = time.perf_counter() - wall0
    try:
        summary = build_summary(sc, out, collector, status, error, wall_s, clock, speed)
    except Exception as err:  # noqa: BLE001 - the summary is always written, if only its header
        summary = {"scenario": sc.name, "runtime": "fleet", "status": status, "error": error or None,
                   "summary_error": f"{type(err).__name__}: {err}", "dt_s": sc.dt_s, "seed": sc.seed,
                   "wall_s": wall_s, "clock": clock,
                   "malformed_stats": collector.malformed if collector is not None else 0}
    if summary is not None and dropped:
        summary["processes_lost"] = sorted(set(dropped))
    if summary is not None and summary.get("vessel_ids") is not None:
        summary["on_vessel_loss"] = faults.policy
        for i, _k in sorted(faults.kill_step.items()):
            if str(i) in summary and summary.get("steps", 0) * sc.dt_s >= faults.lost_at_s(i) - 1e-9:
                summary[str(i)]["lost"] = True
                summary[str(i)]["lost_at_s"] = faults.lost_at_s(i)
    if summary is not None:
        summary["timeline_s"] = dict(sorted(timeline.items(), key=lambda e: e[1]))
        write_summary(out / "summary.json", summary)
    return {"code": code, "summary": summary, "error": error}


class _RunFailed(RunError):
    pass


class _RemotePlantWatch:
    """For a launcher without the plant: is the run's plant still there, seen from this host?

    Lost (a named cause, never a hang) when this host's session has had no
    router for ``fleet.lost_grace_s`` (the link between the hosts is down: a
    client does not always hear the plant's token go then), when the plant's
    token went away and stayed away that long, or when the plant never
    appeared within the start time-out plus that grace.
    """

    def __init__(self, session: zenoh.Session, alive: LivenessWatcher, router: str) -> None:
        self.session, self.alive, self.router = session, alive, router
        self.t0 = time.monotonic()
        self.since: dict[str, float] = {}  # condition -> monotonic time it began
        self.cause = ""

    def _lasting(self, condition: str, now: float, holds: bool) -> bool:
        if not holds:
            self.since.pop(condition, None)
            return False
        return now - self.since.setdefault(condition, now) >= D.get("fleet.lost_grace_s")

    def lost(self) -> str | None:
        now = time.monotonic()
        grace = D.get("fleet.lost_grace_s")
        try:
            no_router = not list(self.session.info.routers_zid())
        except Exception:  # noqa: BLE001 - a closing session has no router either
            no_router = True
        if self._lasting("router", now, no_router):
            self.cause = (f"this host has been cut off from the router {self.router} for {grace:g} s "
                          "(the link between the hosts is down, or the router stopped)")
            return "plant"
        present = "plant" in self.alive.alive()
        if self._lasting("gone", now, not present and "plant" in self.alive.disappeared()):
            self.cause = (f"the plant's liveliness token went away and stayed away for {grace:g} s "
                          "(its host stopped the run, or the link between the hosts is down)")
            return "plant"
        start = D.get("fleet.start_timeout_s") + grace
        if not present and "plant" not in self.alive.disappeared() and now - self.t0 > start:
            self.cause = (f"the plant of this run never appeared through the router {self.router} within {start:g} s "
                          "(is its launcher started, with the same --router and --run-id?)")
            return "plant"
        return None

    def describe(self, _name: str) -> str:
        return self.cause


#: Processes outside the clock: their death is reported and the run goes on without them.
OPTIONAL_PROCESSES = frozenset({"viz"})


def _start_viz(spawn, py: str, common: list[str], viewer_args, out: Path, sc: S.Scenario) -> str | None:
    """Start the viewer process if the viz package provides one (it never gates the clock)."""
    try:
        from usvfleet.fleet.nodes.viz import viz_argv
    except ImportError:
        return None
    try:
        argv = viz_argv(viewer_args, out)
    except Exception as err:  # noqa: BLE001 - a viewer problem must not stop the fleet
        print(f"usvfleet: viewer disabled: {err}", file=sys.stderr)
        return None
    if argv is None:
        return None
    if "--serve" in argv:
        # the launcher picks the port (unless given) so that it can tell the user where to connect
        from usvfleet.fleet.transport import free_loopback_port

        if "--serve-port" in argv:
            port = int(argv[argv.index("--serve-port") + 1])
        else:
            port = free_loopback_port()
            argv += ["--serve-port", str(port)]
        print(f"usvfleet: live recording served at rerun+http://127.0.0.1:{port}/proxy "
              f"(open it with: rerun rerun+http://127.0.0.1:{port}/proxy)", file=sys.stderr, flush=True)
    spawn("viz", [py, "-m", "usvfleet.fleet.nodes.viz", *common, *argv])
    return "viz"


def _watch(group: ProcessGroup, finished, on_idle=None, lost=None, describe_lost=None, dropped: list[str] | None = None,
           optional: frozenset[str] | set[str] = OPTIONAL_PROCESSES, explain=None) -> tuple[str, str]:
    """Wait until ``finished()``; stop at the first crash, lost participant or signal. Returns (status, error).

    A process in ``optional`` (the viz process; vessels whose scheduled death the
    run survives) that fails is reported once on stderr and appended to
    ``dropped``; the run goes on. ``explain(failure)`` may replace a failure's
    description by one that names its cause.
    """
    dropped = [] if dropped is None else dropped
    while True:
        group.wait(0.2)
        if group.stop_requested:
            return "interrupted", "interrupted by signal"
        failure = group.first_failure(ignore=dropped)
        while failure is not None and failure.name in optional:
            dropped.append(failure.name)
            print(f"usvfleet: {failure.name} process died (exit code {failure.returncode}); the run goes on "
                  f"without it (see {failure.log_path})", file=sys.stderr, flush=True)
            failure = group.first_failure(ignore=dropped)
        if failure is not None:
            return "failed", explain(failure) if explain is not None else failure.describe()
        if finished():
            return "completed", ""
        gone = lost() if lost is not None else None
        if gone and describe_lost is not None:
            return "failed", describe_lost(gone)
        if gone:
            return "failed", (f"process '{gone}' lost: no liveliness token or no progress while its process is "
                              "still there (frozen, stalled, or cut off from the router)")
        if on_idle is not None:
            on_idle()


class _Progress:
    """The live progress line: every 0.5 s on a terminal, every 5 s into a log."""

    def __init__(self, collector: Collector, sc: S.Scenario, wall0: float, enabled: bool) -> None:
        self.collector, self.n_steps, self.dt, self.wall0 = collector, n_steps_of(sc), sc.dt_s, wall0
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def tick(self) -> None:
        now = time.perf_counter()
        if self.enabled and now - self.last >= (0.5 if self.tty else 5.0):
            self.last = now
            _print_progress(self.collector, self.n_steps, self.dt, self.wall0, self.tty)

    def final(self) -> None:
        if self.enabled:
            _print_progress(self.collector, self.n_steps, self.dt, self.wall0, self.tty, final=True)


def _print_progress(collector: Collector, n_steps: int, dt: float, wall0: float, tty: bool, final: bool = False) -> None:
    with collector.lock:
        prog = dict(collector.progress)
        link = dict(collector.link)
    t = n_steps * dt if final else prog.get("t_s", 0.0)
    wall = time.perf_counter() - wall0
    tot = link.get("total") or {}
    dropped = tot.get("dropped", {})
    ndrop = sum(dropped.values()) if isinstance(dropped, dict) else dropped
    line = (f"t={t:7.2f}/{n_steps * dt:g} s  {t / wall if wall > 0 else 0:5.1f}x real time  "
            f"triggers {collector.triggers}  radio sent {tot.get('sent', 0)} ({tot.get('bits_offered', 0)} bit)  "
            f"dropped {ndrop}  late steps {prog.get('late_steps', 0)}")
    if tty:
        print("\r" + line, end="\n" if final else "", file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def _wait_finals(collector: Collector, names: set[str], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with collector.lock:
            if names <= set(collector.finals):
                return
        time.sleep(0.02)


def _wait_exit(group: ProcessGroup, names: list[str], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rcs = group.returncodes()
        if all(rcs.get(n) is not None for n in names):
            return
        group.wait(0.05)


def _recorded_rows(out: Path) -> RunRecorder | None:
    """What the plant recorded: its ``timeseries.npz`` (a plant that finished), else its checkpoint, else None."""
    ts = out / "timeseries.npz"
    if ts.exists():
        try:
            return RunRecorder.load(ts)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            pass  # cut off while the plant wrote it: the checkpoint has the rows
    rows = out / ROWS_FILE
    if rows.exists():
        try:
            return RunRecorder.load_rows(rows)
        except (OSError, ValueError):
            return None
    return None


def build_summary(sc: S.Scenario, out: Path, collector: Collector | None, status: str, error: str, wall_s: float,
                  clock: str, speed: float) -> dict[str, Any] | None:
    """The shared summary schema from the plant's time series and the processes' final figures."""
    fp = S.resolve(sc)
    finals = dict(collector.finals) if collector is not None else {}
    plant_info: dict[str, Any] = {}
    if (out / "plant.json").exists():
        plant_info = json.loads((out / "plant.json").read_text())
    header: dict[str, Any] = {"scenario": sc.name, "runtime": "fleet", "status": status}
    if error:
        header["error"] = error
    malformed = collector.malformed if collector is not None else 0
    rec = _recorded_rows(out)
    if rec is None:
        return {**header, "duration_s": 0.0, "dt_s": sc.dt_s, "seed": sc.seed, "wall_s": wall_s, "clock": clock,
                "malformed_stats": malformed}
    for i in range(1, fp.n + 1):
        f = finals.get(f"vessel-{i}")
        if f is not None:
            rec.trigger_times[i] = list(f["trigger_times_s"])
        elif collector is not None:  # died without final figures: the instants it announced
            with collector.lock:
                rec.trigger_times[i] = sorted(collector.trigger_times.get(i, []))
    rec.save_timeseries(out)  # with the trigger instants the vessels reported
    (out / ROWS_FILE).unlink(missing_ok=True)
    steps = max(rec.rows - 1, 0)
    summary = rec.summary(
        **header, clock=clock, speed=speed if clock == "paced" else None, duration_s=steps * sc.dt_s, dt_s=sc.dt_s,
        seed=sc.seed, wall_s=wall_s, steps=steps, plant_wall_s=plant_info.get("wall_s"),
        realtime_factor=plant_info.get("realtime_factor"), late_steps=plant_info.get("late_steps"),
        late_commands=plant_info.get("late_commands"), command_delay_ms=plant_info.get("command_delay_ms"),
    )
    for i in range(1, fp.n + 1):
        f = finals.get(f"vessel-{i}", {})
        s = summary[str(i)]
        s["messages_sent"] = f.get("messages_sent")
        s["bits_sent"] = f.get("bits_sent")
        s["malformed_rx"] = f.get("malformed_rx")
        s["rx_received"] = f.get("rx_received")
        s["radio_silenced"] = f.get("radio_silenced")
        s["requests_sent"] = f.get("requests_sent")
        s["requests_received"] = f.get("requests_received")
        # relative measurements: with the step message (announced in the previous command) and by query
        s["sensed_in_step"] = f.get("sensed_in_step")
        s["sense_queries"] = f.get("sense_queries")
        s["sensed_unused"] = f.get("sensed_unused")  # taken for it and not used (paced: a step it skipped)
        s["tau_min_s"] = fp.vessel(i).tau_min_s
        for key in ("change_full_sent", "change_desyncs_rx", "change_ignored_rx"):  # change code only
            if key in f:
                s[key] = f[key]
        if not f:
            s["lost"] = True  # no final figures: the process died
    lf = finals.get("leader", {})
    summary["leader"] = {"messages_sent": lf.get("messages_sent"), "bits_sent": lf.get("bits_sent"),
                         "wake_ups": lf.get("wake_ups")}
    link = finals.get("link", {})
    summary["network"] = link.get("network", {})
    summary["environment"] = environment_summary(sc)
    summary["transport"] = link.get("transport", {})
    summary["events"] = link.get("events", [])
    summary["malformed_stats"] = malformed  # statistics messages the launcher could not parse (dropped)
    if plant_info:
        finals["plant"] = {**plant_info, "declared_keys": []}
    if collector is not None:
        finals.update(collector.own_figures())
    summary["processes"] = process_figures(finals, steps)
    return summary
