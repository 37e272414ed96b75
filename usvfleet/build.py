"""Build the per-vessel agents, the leader beacon and the plant from a scenario.

Both runtimes call these, so that a vessel process and the in-process loop run
the very same objects with the very same constants.
"""

from __future__ import annotations

from agents.trigger import TriggerParams
from agents.vessel import LeaderBeacon, VesselAgent, VesselConfig
from plant.plant import Plant

from .scenario import FleetParams, Scenario, resolve


def vessel_config(sc: Scenario, fp: FleetParams, vid: int) -> VesselConfig:
    """The configuration vessel ``vid`` starts with (no absolute position in it)."""
    vp = fp.vessel(vid)
    trig = TriggerParams(omega=fp.omega, delta=vp.delta, tau_min_s=vp.tau_min_s, tau_max_s=vp.tau_max_s, g0_m=fp.g0_m,
                         gamma_inf=fp.gamma_inf, gamma=fp.gamma, m_bound=fp.m_bound, phi_variant=sc.switches.phi)
    g = sc.guidance
    return VesselConfig(
        vessel_id=vid, neighbours=vp.neighbours, sees_leader=vp.sees_leader, degree=vp.degree, offset_m=vp.offset_m,
        neighbour_offsets_m=vp.neighbour_offsets_m, trigger=trig, dt_s=sc.dt_s, v0_mps=sc.quantizer.v0_mps,
        levels=sc.quantizer.levels, delta0_m=g.delta0_m, gain=g.gain, beta=g.beta, eso_p1=g.eso_p1, eso_p2=g.eso_p2,
        surge_max_mps=sc.actuators.surge_max_mps, yaw_rate_max_radps=sc.actuators.yaw_rate_max_radps,
        hold=sc.switches.hold, rotation=sc.switches.rotation, quantize=sc.switches.quantize,
        strategy=sc.communication.strategy, period_s=sc.communication.period_s,
    )


def build_agent(sc: Scenario, vid: int, fp: FleetParams | None = None) -> VesselAgent:
    return VesselAgent(vessel_config(sc, fp or resolve(sc), vid))


def build_leader(sc: Scenario) -> LeaderBeacon:
    return LeaderBeacon(sc.quantizer.v0_mps, sc.quantizer.levels, sc.communication.strategy, sc.communication.period_s)


def build_plant(sc: Scenario, fp: FleetParams | None = None) -> Plant:
    return Plant.from_scenario(sc, fp or resolve(sc))


def radio_links(fp: FleetParams) -> list[tuple[int, int]]:
    """Directed radio links (src, dst): both directions of every edge, and leader (0) -> vessel."""
    links = []
    for vp in fp.vessels:
        if vp.sees_leader:
            links.append((0, vp.id))
        links.extend((vp.id, j) for j in vp.neighbours)
    return sorted(links)


def edge_names(fp: FleetParams) -> list[tuple[int, int]]:
    """Undirected follower edges (i < j), sorted."""
    return sorted({(min(vp.id, j), max(vp.id, j)) for vp in fp.vessels for j in vp.neighbours})
