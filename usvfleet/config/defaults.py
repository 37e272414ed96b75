"""Single registry of default values.

Every tunable default of the project lives here, so that a scenario file, the
CLI and the library agree on one number. Values are those of Section IV of the
paper as fixed in ``shared/design/algorithm.md`` unless noted.
"""

from __future__ import annotations

import json
import os
from typing import Any

from usvfleet.errors import InvalidInputError

#: Environment variable with a JSON object of default overrides (``{"fleet.receive": "direct"}``): the
#: launcher passes its own overrides to every process it starts this way.
ENV_OVERRIDES = "USVFLEET_DEFAULTS"

DEFAULTS: dict[str, Any] = {
    # time
    "time.dt_s": 0.01,  # realistic autopilot rate
    "time.duration_s": 40.0,
    "seed": 0,
    # upper bounds of a scenario (refused with a message naming the field)
    "limits.max_duration_s": 86400.0,  # simulated time (s): one day
    "limits.max_steps": 10_000_000,  # duration_s / dt_s
    "limits.max_vessels": 1000,  # followers in one scenario
    # steps x vessels: the recorded time series take about 40 bytes per vessel-step (25e6: about 1 GB)
    "limits.max_vessel_steps": 25_000_000,
    "limits.max_file_bytes": 16 * 1024 * 1024,  # scenario and grid files (bytes)
    "limits.max_toml_depth": 32,  # nesting of arrays and tables in scenario and grid files
    # leader path eta0(t) = [speed*t, amplitude*sin(rate*t)]
    "leader.speed_mps": 1.0,
    "leader.amplitude_m": 5.0,
    "leader.rate_radps": 0.1,
    "leader.radius_m": 20.0,
    "leader.waypoints_max": 1000,  # longest waypoint list a scenario may give (points)
    # guidance law and extended state observer (eq. 20-23)
    "guidance.gain": (2.0, 2.0),  # O_i = K_i = diag{2, 2}
    "guidance.beta": 0.01,  # beta_i = epsilon_i
    "guidance.delta0_m": 0.1,  # Delta_0 of the error transformation (20)
    "guidance.eso_p1": 200.0,
    "guidance.eso_p2": 1.0e4,
    # [switches] lead = "velocity": below this mean speed of the received velocities the shift fades (m/s)
    "guidance.lead_speed_floor_mps": 0.5,
    # actuators (Assumption 1)
    "actuators.surge_max_mps": 2.0,
    "actuators.yaw_rate_max_radps": 2.0,
    "actuators.sway_mps": 0.2,
    # trigger (eq. 5, 8)
    "trigger.omega": 0.1046,
    "trigger.delta": 0.01,
    "trigger.tau_max_s": 3.0,
    # quantizer (eq. 4)
    "quantizer.v0_mps": 3.0,
    "quantizer.levels": 31,
    # vessel model (issue 13; the Otter's coefficients are in usvfleet/plant/otter.py with their source)
    "plant.substeps": 2,  # RK4 sub-steps per plant step of the otter model (5 ms at dt = 10 ms)
    "plant.otter_payload_kg": 25.0,  # payload of the Python Vehicle Simulator's Otter (kg)
    "plant.otter_dt_max_s": 0.05,  # largest plant step (s) for the otter model: RK4 stays accurate (slowest pole ~1/s)
    # on-board autopilot of the otter model (surge-speed and yaw-rate PI loops, usvfleet/agents/autopilot.py)
    "autopilot.k_surge_per_s": 2.0,  # surge-speed error decays at about this rate (1/s)
    "autopilot.ki_surge_per_s2": 1.0,
    "autopilot.k_yaw_per_s": 5.0,  # yaw-rate loop bandwidth (1/s), under the thrusters' rate limit
    "autopilot.ki_yaw_per_s2": 4.0,
    # environment
    "environment.current_period_s": 600.0,  # period of the current's tidal variation (s)
    "environment.gust_time_s": 10.0,  # correlation time of the Gauss-Markov gust (s)
    # loss-tolerant self-triggering (strategy "self-triggered-lt", usvfleet/agents/strategy.py)
    "communication.repeat_s": 1.0,  # the leader repeats an unchanged index after this long (s)
    "communication.lt_innovation_gain": 2.0,  # innovation above this x delta_i G(t) halves the cap (-)
    "communication.lt_tau_floor_s": 0.25,  # the cap never goes below this (s)
    "communication.lt_cap_growth": 1.5,  # factor by which a small innovation lets the cap grow back (-)
    # a neighbour found silent: its held index is kept ("keep"), replaced by the vessel's own ("own": in a
    # settled formation every vessel moves with the leader; measured best under bursts, README), or by its
    # velocity tracked from two relative fixes and the own odometry ("track")
    "communication.lt_stale": "own",
    # rule 5: a neighbour silent for longer than lt_suspect_factor x its latest interval (at least
    # lt_suspect_floor_s) plus the link's delay is suspected lost: the vessel samples and asks it to re-send
    # (a spare word of the index pair), again after lt_request_retry_s and then doubling intervals
    "communication.lt_request": True,
    "communication.lt_suspect_factor": 3.0,  # (-)
    "communication.lt_suspect_floor_s": 0.5,  # (s)
    "communication.lt_request_retry_s": 0.2,  # first retry of a request (s)
    # rule 6: while the leader is silent beyond its limit, a vessel that sees it samples at least this
    # often (s; 0 turns the rule off)
    "communication.lt_blind_sample_s": 0.5,
    # rule 3: a sample's innovation divided by the interval since the previous sample is the rate at which the
    # vessel's prediction drifted from the truth; the next interval is capped at band / that rate (at least
    # lt_tau_floor_s), the time the prediction error would take to reach the band again
    "communication.lt_drift_cap": True,
    # change code: which samples of self-triggered-lt carry the full pair. "evidence": every sample made on loss
    # evidence (a silence, the cap, a large innovation, the answer to a request), and a silence starts the
    # fallback (communication.change_fallback_s). "request": only the answer to a request; a receiver that finds
    # a sender unsynchronised (parity, range, gap) or silent asks it for the full pair, and the request received
    # starts the asked vessel's fallback (lt_request_fallback_s; lt_request must be on)
    "communication.lt_change_full": "request",
    # ... and under "request", how long (s) a vessel asked for a sample sends only full pairs: a request says
    # that a receiver of its messages lost one, so the others may have too (one full-pair interval,
    # change_full_s)
    "communication.lt_request_fallback_s": 3.0,
    # ... and under "request", rule 5's suspicion factor (replaces lt_suspect_factor). 3 (as under the index
    # code) holds every burst seed that periodic-index holds, at 1.63x fewer ideal-link bits than its best
    # setting; 10, above the largest lengthening of consecutive intervals on the ideal paper fleet (4.3x),
    # fires no false suspicion there and gives 2.15x, but it was chosen on the seeds it was measured on and
    # holds fewer fresh burst seeds (36 of 40): README, "Message coding"
    "communication.lt_request_suspect_factor": 3.0,
    # change code ([communication] coding = "change", usvfleet/agents/quantizer.py): every sender sends
    # the full index pair at least this often (s), so that a receiver that lost a change resynchronises
    "communication.change_full_s": 3.0,
    # a receiver that finds a sender unsynchronised (parity of an unchanged message, a change out of
    # range, silence longer than the sender's guaranteed interval) ignores its changes until the next
    # full pair ("ignore"), or applies them anyway ("apply": no receiver-side detection)
    "communication.change_unsynced": "ignore",
    # after a vessel finds a sender unsynchronised it sends only full pairs for this long (s; 0 = never):
    # loss on the links it hears is evidence of loss on the links it sends on
    "communication.change_fallback_s": 10.0,
    # link emulator / fleet runtime
    "fleet.router": "tcp/127.0.0.1:0",
    # Zenoh lease (ms) of sessions and routers of a multi-host run (--allow-remote): an outage of the
    # link between hosts shorter than this is ridden out by TCP (the run pauses, nothing is lost)
    "fleet.remote_lease_ms": 15000,
    "fleet.grace_s": 3.0,
    "fleet.start_timeout_s": 30.0,
    "fleet.step_timeout_s": 20.0,
    # Zenoh session lease (ms): a frozen peer's liveliness token goes after about this long
    "fleet.lease_ms": 1000,
    # sweeps on a Dask cluster: wait (s) for the scheduler to answer; longest fleet run (s) on a worker
    "sweep.cluster_connect_timeout_s": 30.0,
    "sweep.cluster_fleet_run_timeout_s": 3600.0,
    # a participant whose liveliness token stays away this long (s; beyond the lease) is lost;
    # shorter gaps are tolerated because the VM pauses now and then
    "fleet.lost_grace_s": 10.0,
    # the plant reports progress every 0.25 s of wall time; this long (s) without one is a stalled run
    "fleet.stall_s": 60.0,
    # how often (s) the supervisor polls its children and the launcher its watch loop
    "fleet.poll_s": 0.02,
    # a child whose launcher died: how often (s) it checks its parent, and how long (s) its
    # normal shutdown may take after the parent is gone before it exits hard (no orphans: 2 s)
    "fleet.parent_poll_s": 0.1,
    "fleet.orphan_exit_s": 1.0,
    # wall time (s) between two checkpoints of the time series, fate log and recording, so that
    # a kill -9 of any process loses at most this much of what it was writing
    "fleet.checkpoint_s": 0.5,
    # longest wait (s) for the kernel to reap SIGKILLed process groups (D-state processes)
    "fleet.kill_wait_s": 5.0,
    # a process's wait (s) after publishing its final statistics before its session closes: without it
    # they were lost under load (the link's network counters went missing from summary.json). Those of a
    # large fleet (50 vessels) were also lost for another reason, their length: they now go in parts of
    # fleet.wire.MAX_MESSAGE_BYTES
    "fleet.final_linger_s": 0.05,
    # one worker thread per Zenoh runtime in every fleet process: tens of processes
    # on two cores spend less time switching (50 vessels paced: 42 % fewer late commands)
    # Zenoh transport settings of every session of a run (routers and clients must agree on the first two):
    # low-latency unicast mode (one message per write, no batching; needs QoS off), QoS priorities,
    # and link-level batching; chosen by bench/bench_transport.py (ping-pong CPU per message, loaded machine:
    # 0.38 ms defaults of Zenoh, 0.27 ms low-latency, 0.25 ms low-latency + FIFO receive)
    "fleet.zenoh_lowlatency": True,
    "fleet.zenoh_qos": False,
    "fleet.zenoh_batching": True,
    # how a fleet process receives samples in its main thread: "fifo" (a FIFO channel read by recv(),
    # no Python thread of Zenoh's), "direct" (a callback run on Zenoh's network thread pushing to a
    # queue), "thread" (a callback in a Python thread per subscriber pushing to a queue)
    "fleet.receive": "fifo",
    # how the launcher starts the fleet's processes: "fork" (from one spawner that imported numpy, scipy,
    # zenoh and pydantic once) or "exec" (a new interpreter per process, every import paid again)
    "fleet.spawn": "fork",
    # the path of the per-step messages (step, command, radio transmissions, sensing) of a run on one
    # host: "direct" (each vessel's data session is a Zenoh peer connected straight to the plant's and
    # the link emulator's, which authenticate it and enforce the run's ACL themselves) or "router"
    # (through the run's router, like everything else). Direct skips the router's hop, which costs
    # about 40 % of the CPU of a delivery (bench/bench_transport.py --all); runs across hosts (--only,
    # --router) always use the router
    "fleet.data_path": "direct",
    # vessels and the leader run under SCHED_BATCH (Linux; no privilege needed): a vessel woken by its step
    # message does not preempt the plant, the router or the link emulator in the middle of the step's
    # fan-out, and the vessels of a step run one after the other instead of interrupting each other
    # (20 vessels paced at dt 10 ms, three pairs: late steps 1.6-1.8 % against 2.2-2.4 % without, from
    # bench/bench_limit.py --pairs 0 --paced --paced-cases 20:0.01 --baseline '{"fleet.vessels_batch_sched": false}'
    # --baseline-pairs 3)
    "fleet.vessels_batch_sched": True,
    # every fleet process hides what it built before the clock starts from the garbage collector
    # (gc.freeze, also in the spawner before it forks): a collection of the older generations walked it, 3-5 ms
    # of CPU each, and the 50 vessels of a paced line (dt 20 ms) all collected within steps 300-310 of every
    # run: seven late steps in a row. Forked children no longer write to the spawner's pages to mark them
    "fleet.gc_freeze": True,
    # paced: a vessel whose previous command had not come when the plant published a step gets its
    # measurement with that step's message too (whether it senses then is not known yet): without it, it
    # queried, a wait of 5-23 ms that made its next step late as well, and one late step became a run of them
    "fleet.paced_sense_behind": True,
    # capacity (samples) of a process's FIFO channel; a full channel makes Zenoh wait, never drop
    "fleet.fifo_capacity": 4096,
    # every fleet process notes the wall time of its part of each step (tick, fan-out, step in, command out)
    # into DIR/logs/trace-<name>.json: where a paced step's time goes (usvfleet/fleet/trace.py)
    "fleet.trace_steps": False,
    # polling period (s) of a timed wait on a FIFO channel (zenoh-python has no timed recv)
    "fleet.fifo_poll_s": 0.0002,
    # the fleet's leader looks this far ahead (s of simulation time) for its next broadcast; without one it
    # is woken at the horizon with nothing to send (a search costs about 1.2 us per step looked at)
    "fleet.leader_lookahead_s": 10.0,
    # paced plant: how often (s) it looks for the step's commands until all are in (the resolution of
    # the command delays it reports); a callback per command on Zenoh's thread cost more CPU
    "fleet.paced_poll_s": 0.0005,
    # every fleet process's Zenoh runtimes (ZENOH_RUNTIME, unless the launcher's environment sets it): all
    # handed over to one runtime of one worker thread: fewer threads woken per message on a 2-core machine.
    # Against one worker per runtime (the old value below), paced, medians of three AB-BA pairs: CPU per
    # step 18.8 against 21.3 ms and late steps 6.3 against 8.7 % at 50 vessels / dt 20 ms, 8.0 against
    # 9.3 ms and 2.1 against 2.6 % at 20 vessels / dt 10 ms (bench/bench_limit.py --pairs 0 --paced
    # --paced-cases 50:0.02,20:0.01 --paced-duration 15 --baseline-pairs 3 --baseline with the old value)
    # old value: "(app: (worker_threads: 1), acc: (worker_threads: 1), tx: (worker_threads: 1), rx:
    # (worker_threads: 1), net: (worker_threads: 1))"
    "fleet.zenoh_runtime": "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), "
                           "rx: (handover: app), net: (handover: app))",
    # a vessel that will sense at its next step for certain (its strategy's senses_at) says so in its
    # command; the plant takes the measurement as it publishes that step and it comes with the step message,
    # instead of a query to the plant and the vessel's wait for the answer (False: every sensing a query).
    # A query holds a paced vessel's step for 4.8 ms (median; 0.08 ms without one: bench/bench_limit.py
    # --pairs 0 --paced --paced-cases 20:0.01 with USVFLEET_DEFAULTS='{"fleet.sense_in_step": false}')
    # and caused most late steps. Paced late steps, medians of three AB-BA pairs in two runs on
    # 2026-12-21: 0.4 and 0.9 % against 0.9 and 2.9 % at 20 vessels / dt 10 ms; at 50 vessels / dt 20 ms
    # 1.3 against 7.6 % in a calm minute, 34 against 39 % in a slow one (bench/bench_limit.py --pairs 0
    # --paced --paced-cases 20:0.01,50:0.02 --paced-duration 15 --baseline '{"fleet.sense_in_step": false}'
    # --baseline-pairs 3)
    "fleet.sense_in_step": True,
    # viewer / recording (the viz process and `simulate --viewer/--serve/--rrd`)
    # map frames every 0.2 s of simulation time (5 Hz): smooth enough to watch, cheap to log
    "viz.map_period_s": 0.2,
    # error/distance plots and network statistics every 0.05 s of simulation time (20 Hz); the fleet's
    # plant takes a truth frame for the viz process at this rate (every 5 steps at dt 10 ms)
    "viz.scalar_period_s": 0.05,
    # ... and sends them this many at a time (one message per 0.2 s of simulation time, the map's rate):
    # a quarter of the messages through the router and into the viz process. No frame waits longer than
    # viz.batch_s of wall time for its batch, so a live view lags by at most that much more. The
    # in-process runtime's recording takes its frames this many at a time too (RunViz.state): the plots
    # of a batch are computed together
    "viz.frames_per_message": 4,
    # link-counter snapshots for the plots and the drop marks, in simulation time (s)
    "viz.link_stats_period_s": 0.2,
    # the ocean current on the map: about this many arrows on a lattice (the current is uniform),
    # each as long as the drift over viz.current_arrow_s seconds (m per m/s)
    "viz.current_arrows": 20,
    "viz.current_arrow_s": 10.0,
    # a recording flushed in pieces (checkpoints, live viewer) is compacted at the end (rerun rrd
    # optimize); give up after this many seconds of wall time and keep it as written
    "viz.optimize_timeout_s": 30.0,
    # with a live viewer, buffered columns are sent every this many seconds of wall time (one message
    # per entity each time: a viewer must ingest them faster than they come)
    "viz.live_flush_s": 2.0,
    # the viz process writes its recording to the file at least this often (s of wall time), so that a
    # kill -9 of it loses at most this much of the recording (the run goes on, and its time series, fate
    # log and summary keep fleet.checkpoint_s). A flush is one chunk per entity (~55 for the paper
    # fleet, ~0.1 ms each): at fleet.checkpoint_s (0.5 s) the flushes were close to half of the
    # recording's CPU in a lockstep run (bench/bench_viz.py --paper, 2026-12-21: 179-205 of 323-464 ms
    # per paper run, 54-68 of 174-257 at this period), more the slower the run went
    "viz.checkpoint_s": 2.0,
    # what a live viewer (--serve, --connect, --viewer) gets: "decimated" (its own lighter stream:
    # the map at viz.live_map_period_s, plots at viz.live_scalar_period_s, no detail plots, layers
    # packed into few entities, at most viz.live_max_messages_per_s chunks per second; the .rrd file
    # keeps everything at full rate) or "full" (the file's stream itself, ~60 chunks per flush)
    "viz.live_stream": "decimated",
    "viz.live_map_period_s": 0.5,
    "viz.live_scalar_period_s": 0.25,
    # a software-rendered web viewer takes in one or a few messages per frame (~4.5 messages/s measured
    # on this 2-core machine at load 9): the live rate must stay well below, or a viewer that joins
    # mid-run needs (backlog) / (its rate - this rate) to catch up
    "viz.live_max_messages_per_s": 2.0,
    # the live plots show the last this many seconds of simulation time (a frame's cost stays bounded)
    "viz.live_window_s": 30.0,
    # the gRPC server keeps this much for viewers that join later (oldest temporal data dropped
    # first, static data never; a paper run's live stream is ~15 kB/s, so about a minute) and sends
    # a joining viewer the newest data first: the backlog a late viewer must take in stays bounded
    "viz.live_server_memory": "1MiB",
    "viz.live_newest_first": True,
    # nice increment of the viz process: it yields the cores to the processes of the clock
    "viz.nice": 10,
    # the viz process wakes at most once per this many seconds of wall time and logs what came
    # meanwhile in one go: a wake-up per sample (~150 per second in a lockstep paper run) preempted
    # the clock's processes each time and found its caches cold; a live viewer's delay grows by as much
    "viz.batch_s": 0.05,
}


#: The values a string default may take (every other string is refused by :func:`set_defaults`).
CHOICES: dict[str, tuple[str, ...]] = {
    "communication.lt_stale": ("keep", "own", "track"),
    "communication.change_unsynced": ("ignore", "apply"),
    "fleet.receive": ("fifo", "direct", "thread"),
    "fleet.spawn": ("fork", "exec"),
    "fleet.data_path": ("direct", "router"),
    "viz.live_stream": ("decimated", "full"),
    "communication.lt_change_full": ("evidence", "request"),
}

#: Integer defaults whose range is not ``>= 0``: (lowest, highest).
INT_RANGES: dict[str, tuple[int, int]] = {"viz.nice": (-20, 19), "viz.frames_per_message": (1, 1000)}


class InvalidDefaultError(InvalidInputError):
    """A default override names no registered key, or a value its key cannot take (exit code 2)."""


class DefaultsWarning(UserWarning):
    """``USVFLEET_DEFAULTS`` was invalid and the registered defaults are used (library use; commands exit 2)."""


def get(key: str) -> Any:
    """Return the default registered under ``key`` (KeyError if unknown)."""
    return DEFAULTS[key]


def reset_defaults() -> None:
    """Restore every default to its registered value (undoes :func:`set_defaults`)."""
    DEFAULTS.clear()
    DEFAULTS.update(_REGISTERED)


def _value_type(key: str) -> Any:
    """The pydantic type of ``key``'s values, from its registered value (and :data:`CHOICES`, :data:`INT_RANGES`)."""
    from typing import Annotated, Literal

    from pydantic import Field, StrictBool, StrictInt, StrictStr

    registered = _REGISTERED[key]
    # strict: an integer is a number, a bool or a string is not
    finite = Annotated[float, Field(strict=True, ge=0.0, allow_inf_nan=False)]
    if isinstance(registered, bool):
        return StrictBool
    if isinstance(registered, int):
        low, high = INT_RANGES.get(key, (0, None))
        return Annotated[StrictInt, Field(ge=low, le=high)]
    if isinstance(registered, float):
        return finite
    if isinstance(registered, str):
        return Literal[CHOICES[key]] if key in CHOICES else Annotated[StrictStr, Field(min_length=1)]
    if isinstance(registered, tuple):
        return tuple[(finite,) * len(registered)]
    raise TypeError(f"default {key!r} has no value type")  # a registry entry of a new kind: add it here


def validate_default(key: str, value: Any) -> Any:
    """Check one override of the registry; return the value to store.

    Raises
    ------
    InvalidDefaultError
        If ``key`` is not registered, or ``value`` is not of the registered
        value's type (a bool for a bool, an integer for an integer, a finite
        number >= 0 for a float, one of :data:`CHOICES` for an enumerated
        string); the message names the key and the constraint.
    """
    if key not in _REGISTERED:
        import difflib

        close = difflib.get_close_matches(key, list(_REGISTERED), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InvalidDefaultError(f"unknown default {key!r}{hint}")
    from pydantic import TypeAdapter, ValidationError

    if isinstance(value, list):  # JSON has no tuples
        value = tuple(value)
    try:
        checked = TypeAdapter(_value_type(key)).validate_python(value)
    except ValidationError as err:
        why = "; ".join(e["msg"] for e in err.errors())
        raise InvalidDefaultError(f"default {key}: {why} (got {value!r})") from None
    return checked


def set_defaults(**changes: Any) -> None:
    """Change registered defaults for this process; keys use ``__`` for ``.`` (``fleet__lease_ms=500``).

    Every value is checked first (:func:`validate_default`); on an invalid one
    nothing is changed.
    """
    checked = {name.replace("__", "."): None for name in changes}
    for name, value in changes.items():
        key = name.replace("__", ".")
        checked[key] = validate_default(key, value)
    DEFAULTS.update(checked)


def overrides() -> dict[str, Any]:
    """Defaults that differ from their registered values (what child processes must be told)."""
    return {k: v for k, v in DEFAULTS.items() if _REGISTERED.get(k) != v}


def check_environment() -> None:
    """Raise :class:`InvalidDefaultError` if ``USVFLEET_DEFAULTS`` was not valid.

    Every command and fleet process calls it first (exit code 2 before anything
    starts); a library user gets a warning at import, and the registered values.
    """
    if _ENV_ERROR is not None:
        raise _ENV_ERROR


def _apply_environment() -> InvalidDefaultError | None:
    """Apply ``USVFLEET_DEFAULTS``; the error it raised, if any (then nothing of it is applied)."""
    raw = os.environ.get(ENV_OVERRIDES)
    if not raw:
        return None
    try:
        env = json.loads(raw)
    except json.JSONDecodeError as err:
        return InvalidDefaultError(f"{ENV_OVERRIDES}: not a JSON object ({err})")
    if not isinstance(env, dict):
        return InvalidDefaultError(f"{ENV_OVERRIDES}: must be a JSON object of default values, got {type(env).__name__}")
    try:
        set_defaults(**{str(k).replace(".", "__"): v for k, v in env.items()})
    except InvalidDefaultError as err:
        return InvalidDefaultError(f"{ENV_OVERRIDES}: {err}")
    return None


_REGISTERED: dict[str, Any] = dict(DEFAULTS)
_ENV_ERROR = _apply_environment()
if _ENV_ERROR is not None:
    import warnings

    warnings.warn(f"{_ENV_ERROR}; the registered defaults are used", DefaultsWarning, stacklevel=2)
