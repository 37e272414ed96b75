"""In-process runtime: the whole fleet in one loop (the reference, and the sweep engine).

Per step ``k`` at ``t = k dt`` (the fleet runtime follows the same order):

1. the link model applies its schedule and delivers the messages due at ``t``;
2. the leader beacon may broadcast (sent now, delivered at a later step);
3. every vessel, in id order, runs :meth:`agents.vessel.VesselAgent.step`;
   its broadcast goes to every neighbour through the link model;
4. the plant integrates the commands over ``[t, t + dt)`` (exactly on the kinematic model; RK4
   sub-steps on the dynamic one, whose commands are the vessels' autopilot forces).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usvfleet.config.builder import (
    build_agent,
    build_leader,
    build_link_model,
    build_plant,
    edge_names,
    environment_summary,
    radio_links,
)
from usvfleet.config.scenario import Scenario, n_steps_of, resolve
from usvfleet.output.fatelog import write_fate_log
from usvfleet.output.record import RunRecorder

StepHook = Callable[[int, float, Any, Any], None]


@dataclass
class RunResult:
    """A finished run: its summary (the shared schema) and its recorded time series."""

    summary: dict[str, Any]
    recorder: RunRecorder


def simulate(sc: Scenario, out_dir: Path | None = None, *, on_step: StepHook | None = None,
             on_trigger: Callable[[int, float, int, tuple[int, int] | None], None] | None = None,
             on_event: Callable[[float, str], None] | None = None) -> "RunResult":
    """Run ``sc`` in-process; write ``summary.json``, ``timeseries.npz`` and ``radio.csv`` to ``out_dir`` if given.

    ``on_step(k, t, plant, links)``, ``on_trigger(k, t, vessel_id, index)`` and
    ``on_event(t, text)`` are optional observers (the viewer uses them); they
    must not change the run.
    """
    if sc.faults.events:
        from usvfleet.config.scenario import ScenarioError

        raise ScenarioError("faults.events: scheduled vessel faults are applied by the fleet runtime only "
                            "(usvfleet run), not by simulate")
    wall0 = time.perf_counter()
    fp = resolve(sc)
    plant = build_plant(sc, fp)
    agents = [build_agent(sc, i, fp) for i in range(1, fp.n + 1)]
    leader = build_leader(sc)
    leader_dsts = [vp.id for vp in fp.vessels if vp.sees_leader]
    nbrs = {vp.id: vp.neighbours for vp in fp.vessels}
    links = build_link_model(sc, radio_links(fp), validate=agents[0].accepts)
    n_steps = n_steps_of(sc)
    rec = RunRecorder(fp.n, n_steps, np.array([vp.offset_m for vp in fp.vessels]), edge_names(fp))
    cmds = np.zeros((fp.n, 2))
    dt = sc.dt_s
    events: list[tuple[float, str]] = []
    for k in range(n_steps + 1):
        t = k * dt
        truth = plant.positions()
        lead_xy = plant.leader_position()
        if k == n_steps:  # final state only
            rec.record(k, t, truth, plant.psi, lead_xy, cmds)
            break
        for e in links.advance(t):
            events.append((t, e))
            if on_event is not None:
                on_event(t, e)
        inbox: dict[int, list[tuple[int, bytes]]] = {i: [] for i in range(1, fp.n + 1)}
        for d in links.deliver_due(t):
            inbox[d.dst].append((d.src, d.payload))
        positions = None
        lvx, lvy = plant.leader.velocity(t)
        payload = leader.step(t, lvx, lvy)
        if payload is not None:
            positions = _positions_map(truth, lead_xy)
            for j in leader_dsts:
                links.send(t, 0, j, payload, leader.codec.info_bits_of(payload), positions)
        for a in agents:
            i = a.cfg.vessel_id
            ob = plant.onboard(i)
            res = a.step(t, ob.u_mps, ob.v_mps, ob.r_radps, ob.psi_rad, inbox[i], lambda i=i: plant.sense(i))
            cmds[i - 1, 0], cmds[i - 1, 1] = res.plant_command  # (u_r, r_r), or (tau_X, tau_N) of the autopilot
            if res.triggered:
                rec.trigger(i, t)
                if on_trigger is not None:
                    on_trigger(k, t, i, res.index)
            # the index first, then any requests (self-triggered-lt rule 5), as the fleet's vessel publishes them
            outgoing = ([res.payload] if res.payload is not None else []) + list(res.requests)
            for message in outgoing:
                if positions is None:
                    positions = _positions_map(truth, lead_xy)
                bits = a.codec.info_bits_of(message)  # per message: 1, 3 or 10 under the change code
                for j in nbrs[i]:
                    links.send(t, i, j, message, bits, positions)
        rec.record(k, t, truth, plant.psi, lead_xy, cmds)
        if on_step is not None:
            on_step(k, t, plant, links)
        plant.advance(cmds[:, 0], cmds[:, 1], dt)
    wall = time.perf_counter() - wall0
    summary = rec.summary(
        scenario=sc.name, runtime="inproc", clock="lockstep", duration_s=n_steps * dt, dt_s=dt, seed=sc.seed,
        wall_s=wall, steps=n_steps, realtime_factor=(n_steps * dt / wall) if wall > 0 else None,
    )
    fill_vessel_stats(summary, fp, agents, leader)
    summary["network"] = links.counters()
    summary["environment"] = environment_summary(sc)
    summary["events"] = [{"t_s": t, "text": e} for t, e in events]
    if out_dir is not None:
        out_dir = Path(out_dir)
        rec.save(out_dir, summary)
        write_fate_log(out_dir / "radio.csv", links.fate_rows())
    return RunResult(summary, rec)


def fill_vessel_stats(summary: dict[str, Any], fp, agents, leader) -> None:
    """Add the per-vessel communication figures every runtime reports."""
    for a in agents:
        i = a.cfg.vessel_id
        s = summary[str(i)]
        s["messages_sent"] = a.messages_sent
        s["bits_sent"] = a.bits_sent
        s["malformed_rx"] = a.malformed
        s["requests_sent"] = a.requests_sent
        s["requests_received"] = a.requests_received
        s["tau_min_s"] = fp.vessel(i).tau_min_s
        s.update(a.change_stats())
    summary["leader"] = {"messages_sent": leader.messages_sent, "bits_sent": leader.bits_sent}


def _positions_map(truth: np.ndarray, lead_xy: tuple[float, float]) -> dict[int, tuple[float, float]]:
    pos = {0: (float(lead_xy[0]), float(lead_xy[1]))}
    for k in range(truth.shape[0]):
        pos[k + 1] = (float(truth[k, 0]), float(truth[k, 1]))
    return pos
