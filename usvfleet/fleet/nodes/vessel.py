"""Vessel and leader processes of the fleet runtime.

``python -m usvfleet.fleet.nodes.vessel --vessel I --run-dir DIR --router EP --run-id ID [--clock ...]``
``python -m usvfleet.fleet.nodes.vessel --leader --run-dir DIR --router EP --run-id ID [--clock ...]``

A vessel process runs one :class:`agents.vessel.VesselAgent`. It subscribes to
**only** its own step message ``step/<i>`` (its on-board data and the radio
deliveries addressed to it, from the link emulator, and its relative
measurement of the step when its previous command said it senses then for
certain) and queries ``sense/<i>`` for any other sensing (a trigger brought
forward by a neighbour's message, a request): it never sees an absolute position (GPS-denied by
construction; the declared keys are published in its final statistics so that
tests can check them). Its only radio output is the codec's payload on
``radio/tx/<i>`` (the bit-packed index pair, or a change-code message of 1, 3 or
10 information bits: :mod:`usvfleet.agents.quantizer`), which the link emulator
forwards; it is published before the command ``cmd/<i>``, which carries the count (and the
step's trigger event, if any: the plant passes the events on).

It acts on each step message as it comes (one message per step: nothing to
wait for). In paced mode, when several are queued, it acts on the newest with
the deliveries of all of them.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import struct

from usvfleet.config import defaults as D
from usvfleet.config.builder import build_agent, build_leader
from usvfleet.config.faults import FaultSchedule
from usvfleet.config.scenario import n_steps_of
from usvfleet.errors import RunError
from usvfleet.fleet.node import FleetProcess, add_process_args, run_main
from usvfleet.fleet.transport import MalformedMessage, unpack_f64
from usvfleet.fleet.wire import (
    CMD,
    CMD_SENSE_NEXT,
    CMD_TRIGGERED,
    LEADER_STEP,
    LEADER_TX,
    STEP,
    STOP_STEP,
    WireError,
    unpack_step,
)
from usvfleet.plant.sensors import RelativeMeasurement


class SenseError(RunError):
    """The plant did not answer a sensing query."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="usvfleet.fleet.nodes.vessel")
    who = ap.add_mutually_exclusive_group(required=True)
    who.add_argument("--vessel", type=int)
    who.add_argument("--leader", action="store_true")
    add_process_args(ap)
    args = ap.parse_args(argv)
    name = "leader" if args.leader else f"vessel-{args.vessel}"
    if D.get("fleet.vessels_batch_sched"):
        batch_scheduling()
    fp = FleetProcess(name, args)
    try:
        return run_leader(fp) if args.leader else run_vessel(fp, args.vessel)
    finally:
        fp.close()


def batch_scheduling() -> bool:
    """Put this process under ``SCHED_BATCH`` (``fleet.vessels_batch_sched``); False where the OS has none.

    A batch process that wakes up does not preempt the one running: the
    vessels, woken together by their step messages, leave the plant, the router
    and the link emulator to finish the step's fan-out, and run one after the
    other rather than interrupting each other. Their share of the CPU is
    unchanged (same nice value); lowering a process to batch needs no privilege.
    """
    policy = getattr(os, "SCHED_BATCH", None)
    if policy is None or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, policy, os.sched_param(0))
    except OSError:
        return False
    return True


def run_vessel(fp: FleetProcess, vid: int) -> int:
    sc = fp.scenario
    if not 1 <= vid <= fp.params.n:
        print(f"vessel-{vid}: no such vessel in the scenario (1..{fp.params.n})", flush=True)
        return 2
    agent = build_agent(sc, vid, fp.params)
    vp = fp.params.vessel(vid)
    keys = fp.keys
    fp.subscribe(keys.step(vid), "step")
    fp.declared_keys.append(keys.sense(vid))  # queried, not subscribed
    pub_tx = fp.publisher(keys.radio_tx(vid))
    pub_cmd = fp.publisher(keys.cmd(vid))
    n_nb = len(vp.neighbours)
    sense_key = keys.sense(vid)
    sense_timeout_s = D.get("fleet.step_timeout_s")
    n_values = 2 * (n_nb + (1 if vp.sees_leader else 0))
    # sensing at the next step for certain is announced in the command; the plant's measurement then comes
    # with the step message (``attached``) instead of a query and its wait
    in_step = bool(D.get("fleet.sense_in_step"))
    dt = sc.dt_s
    attached: bytes | None = None
    sense_count = 0  # queries
    sensed_in_step = 0  # measurements that came with the step message
    sensed_unused = 0  # ... and not used (senses_at was wrong; paced: a step skipped, or sent after a late command)

    def measurement_of(raw: bytes) -> RelativeMeasurement | None:
        try:
            vals = unpack_f64(raw, n_values)
        except MalformedMessage:
            return None
        nb = tuple((vals[2 * k], vals[2 * k + 1]) for k in range(n_nb))
        ld = (vals[2 * n_nb], vals[2 * n_nb + 1]) if vp.sees_leader else None
        return RelativeMeasurement(nb, ld)

    step_k = 0  # the step being computed (for the trace)

    def sense() -> RelativeMeasurement:
        nonlocal sense_count, sensed_in_step, attached
        if attached is not None:
            raw, attached = attached, None
            m = measurement_of(raw)
            if m is not None:
                sensed_in_step += 1
                return m
            fp.counters.malformed += 1  # not this vessel's measurement: ask instead
        sense_count += 1
        fp.trace.mark("query", step_k)
        for reply in fp.data.get(sense_key, timeout=sense_timeout_s):
            fp.other_deliveries += 1
            if reply.ok is None:
                continue
            m = measurement_of(reply.ok.payload.to_bytes())
            if m is None:
                fp.counters.malformed += 1
                continue
            return m
        raise SenseError(f"vessel-{vid}: no sensing reply from the plant")

    last_t = None
    rx_received = 0
    faults = FaultSchedule(sc.faults, sc.dt_s)  # scheduled kill / freeze / radio silence of this vessel
    radio_silenced = 0
    if not fp.wait_data_path([pub_tx, pub_cmd]):
        return 0 if fp.stop.is_set() else 1
    fp.announce()
    while not fp.stop.is_set():
        kind, _key, payload, _att = fp.inbox.get()
        if kind != "step":
            continue
        try:
            k, t, u, v, r, psi, inbox, attached = unpack_step(payload)
        except WireError:
            fp.counters.malformed += 1
            continue
        if k == STOP_STEP:
            break
        fp.mark_clock("start")
        if not fp.lockstep:  # act on the newest step message; keep the deliveries of the older ones
            while True:
                try:
                    kind, _key, payload, _att = fp.inbox.get_nowait()
                except queue.Empty:
                    break
                if kind != "step":
                    continue
                try:
                    newer = unpack_step(payload)
                except WireError:
                    fp.counters.malformed += 1
                    continue
                if newer[0] == STOP_STEP:
                    fp.stop.set()
                    break
                inbox = inbox + newer[6]
                k, t, u, v, r, psi = newer[:6]
                sensed_unused += attached is not None  # the older step's measurement: that step is skipped
                attached = newer[7]
        fp.trace.mark("rx", k)
        step_k = k
        rx_received += len(inbox)
        if faults.killed(vid, k):  # a scheduled process death: no clean-up, no final statistics
            print(f"vessel-{vid}: scheduled kill at step {k} (t = {t:g} s)", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        if faults.is_frozen(vid, k):  # a stalled computer: this step's inputs are lost
            sensed_unused += attached is not None
            attached = None
            continue
        try:
            res = agent.step(t, u, v, r, psi, inbox, sense)
        except SenseError:
            if fp.lockstep:  # the plant is gone or frozen mid-step: this vessel cannot go on
                print(f"vessel-{vid}: no sensing reply from the plant at t = {t:.3f} s (plant gone, frozen or cut "
                      "off); stopping", flush=True)
                fp.mark_clock("stop")
                return 1
            # paced: a vessel behind the clock may still be in a step when the plant has stopped
            # (a lost plant is reported by the launcher); what it did so far is kept
            print(f"vessel-{vid}: no sensing reply at t = {t:.3f} s (plant stopped); stopping", flush=True)
            break
        ntx = 0
        # the index first, then any requests (self-triggered-lt rule 5), as the in-process runtime sends them
        outgoing = ([res.payload] if res.payload is not None else []) + list(res.requests)
        if outgoing and faults.radio_silent(vid, k):
            radio_silenced += len(outgoing)
        else:
            for message in outgoing:
                pub_tx.put(message, attachment=STEP.pack(k))
            ntx = len(outgoing)
        if attached is not None:
            sensed_unused += 1
            attached = None
        cmd_a, cmd_b = res.plant_command  # (u_r, r_r), or the autopilot's (tau_X, tau_N) on the otter model
        # the next step's time as its step message will carry it (the plant's k * dt)
        flags = CMD_SENSE_NEXT if in_step and agent.senses_at((k + 1) * dt) else 0
        # a trigger event rides on the command (the plant passes the step's events on to the launcher and
        # the viewer, together): one message per step, not one more at each trigger
        ix, iy = 0, 0
        if res.triggered:
            flags |= CMD_TRIGGERED
            ix, iy = res.index if res.index is not None else (0, 0)
        pub_cmd.put(CMD.pack(k, cmd_a, cmd_b, ntx, flags, ix, iy))
        fp.trace.mark("cmd", k)
        last_t = t
    fp.mark_clock("stop")
    if sensed_unused and fp.lockstep:  # a broken promise of the strategy's senses_at: the noise draws moved
        print(f"vessel-{vid}: {sensed_unused} measurements taken for it in advance were not used (its strategy's "
              "senses_at promised sensing that did not happen): with sensing noise this run differs from the "
              "in-process one", flush=True)
    fp.publish_final({
        "name": fp.name, "vessel": vid, "messages_sent": agent.messages_sent, "bits_sent": agent.bits_sent,
        "malformed_rx": agent.malformed + fp.counters.malformed, "unknown_sender_rx": agent.unknown_sender, "rx_received": rx_received,
        "requests_sent": agent.requests_sent, "requests_received": agent.requests_received,
        "trigger_times_s": agent.trigger_times_s, "sense_queries": sense_count, "sensed_in_step": sensed_in_step,
        "sensed_unused": sensed_unused, "last_step_t_s": last_t,
        "radio_silenced": radio_silenced, "declared_keys": fp.declared_keys, **agent.change_stats(),
    })
    return 0


def run_leader(fp: FleetProcess) -> int:
    """The virtual leader's beacon, woken by the link emulator only at its broadcast steps.

    The beacon's input is the leader's own path, so at each broadcast it
    computes its next one (:meth:`~usvfleet.agents.vessel.LeaderBeacon.next_broadcast_step`,
    at most ``fleet.leader_lookahead_s`` ahead) and says so in the attachment
    (``LEADER_TX``: the step, the next step); the
    link emulator sends ``step/0`` at that step and, in lockstep, serves the
    next step only once the leader's answer is in. Between wake-ups neither
    sends anything (the in-process runtime steps the same beacon every step: the
    same broadcasts at the same steps).
    """
    from usvfleet.config.builder import leader_path

    sc = fp.scenario
    beacon = build_leader(sc)
    path = leader_path(sc.leader)
    n_steps = n_steps_of(sc)
    # how far ahead it looks for its next broadcast: a wake-up without one at most this often (a look-ahead
    # over the whole run would stall a long run on a straight path at its first broadcast)
    horizon_steps = max(1, round(float(D.get("fleet.leader_lookahead_s")) / sc.dt_s))
    keys = fp.keys
    fp.subscribe(keys.step(0), "step")
    pub_tx = fp.publisher(keys.radio_tx(0))
    wake_ups = 0
    if not fp.wait_data_path([pub_tx]):
        return 0 if fp.stop.is_set() else 1
    fp.announce()
    while not fp.stop.is_set():
        kind, _key, payload, _att = fp.inbox.get()
        if kind != "step":
            continue
        try:
            k, t = LEADER_STEP.unpack(payload)
        except struct.error:
            fp.counters.malformed += 1
            continue
        if k == STOP_STEP:
            break
        fp.mark_clock("start")
        wake_ups += 1
        vx, vy = path.velocity(t)
        out = beacon.step(t, vx, vy)
        nxt = beacon.next_broadcast_step(k, sc.dt_s, n_steps, path.velocity, horizon_steps)
        # an empty payload is no transmission (the look-ahead's horizon came first, or a paced leader woken
        # late has nothing to send), only the step to wake it next
        pub_tx.put(out if out is not None else b"", attachment=LEADER_TX.pack(k, nxt))
    fp.mark_clock("stop")
    fp.publish_final({"name": "leader", "messages_sent": beacon.messages_sent, "bits_sent": beacon.bits_sent,
                      "wake_ups": wake_ups, "declared_keys": fp.declared_keys})
    return 0


if __name__ == "__main__":
    run_main(main)
