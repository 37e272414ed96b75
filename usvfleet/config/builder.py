"""The one place where a scenario becomes objects of the pure core.

Both runtimes call these, so that a vessel process and the in-process loop run
the very same objects with the very same constants: the per-vessel agents, the
leader beacon, the leader path, the plant and the link emulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from usvfleet.agents.autopilot import AutopilotParams
from usvfleet.agents.strategy import make_strategy
from usvfleet.agents.trigger import TriggerParams
from usvfleet.agents.vessel import AgentConfig, LeaderBeacon, VesselAgent
from usvfleet.config import defaults as D
from usvfleet.config.scenario import FleetParams, LeaderConfig, Scenario, resolve
from usvfleet.netem import LinkEmulator
from usvfleet.plant.environment import CurrentParams, WindParams
from usvfleet.plant.leader import LeaderPath
from usvfleet.plant.otter import OtterParams, otter_params
from usvfleet.plant.plant import Plant


def vessel_config(sc: Scenario, fp: FleetParams, vid: int) -> AgentConfig:
    """The configuration vessel ``vid`` starts with (no absolute position in it)."""
    vp = fp.vessel(vid)
    trig = TriggerParams(omega=fp.omega, delta=vp.delta, tau_min_s=vp.tau_min_s, tau_max_s=vp.tau_max_s, g0_m=fp.g0_m,
                         gamma_inf=fp.gamma_inf, gamma=fp.gamma, m_bound=fp.m_bound, phi_variant=sc.switches.phi)
    g = sc.guidance
    by_request = resync_by_request(sc)
    return AgentConfig(
        vessel_id=vid, neighbours=vp.neighbours, sees_leader=vp.sees_leader, degree=vp.degree, offset_m=vp.offset_m,
        neighbour_offsets_m=vp.neighbour_offsets_m, trigger=trig, dt_s=sc.dt_s, v0_mps=sc.quantizer.v0_mps,
        levels=sc.quantizer.levels, delta0_m=g.delta0_m, gain=g.gain, beta=g.beta, eso_p1=g.eso_p1, eso_p2=g.eso_p2,
        surge_max_mps=sc.actuators.surge_max_mps, yaw_rate_max_radps=sc.actuators.yaw_rate_max_radps,
        hold=sc.switches.hold, rotation=sc.switches.rotation, quantize=sc.switches.quantize,
        strategy=sc.communication.strategy, period_s=sc.communication.period_s,
        coding=sc.communication.coding, change_full_s=D.get("communication.change_full_s"),
        change_unsynced=D.get("communication.change_unsynced"),
        change_fallback_s=D.get("communication.lt_request_fallback_s" if by_request else "communication.change_fallback_s"),
        sender_silence_s=sender_silence(sc, fp, vid), sender_slack_s=sender_slack(sc, fp, vid),
        lt_innovation_gain=D.get("communication.lt_innovation_gain"),
        lt_tau_floor_s=D.get("communication.lt_tau_floor_s"), lt_cap_growth=D.get("communication.lt_cap_growth"),
        lt_stale=D.get("communication.lt_stale"), lt_request=D.get("communication.lt_request"),
        lt_request_retry_s=D.get("communication.lt_request_retry_s"),
        lt_suspect_factor=D.get("communication.lt_request_suspect_factor" if by_request
                                else "communication.lt_suspect_factor"),
        lt_suspect_floor_s=D.get("communication.lt_suspect_floor_s"),
        lt_blind_sample_s=D.get("communication.lt_blind_sample_s"),
        lt_drift_cap=D.get("communication.lt_drift_cap"), resync_by_request=by_request,
        observer=sc.switches.observer, autopilot=autopilot_params(sc), lead=sc.switches.lead,
        lead_speed_floor_mps=D.get("guidance.lead_speed_floor_mps"),
    )


def resync_by_request(sc: Scenario) -> bool:
    """Whether the change code is resynchronised by request (self-triggered-lt, ``lt_change_full = "request"``).

    Decided here once for a vessel's configuration (``AgentConfig.resync_by_request``): it also chooses
    the fallback after a loss (``communication.lt_request_fallback_s``: started by a request received, a
    receiver found a loss on this vessel's link) and rule 5's suspicion factor
    (``communication.lt_request_suspect_factor``).
    """
    return (sc.communication.coding == "change" and make_strategy(sc.communication.strategy).asks
            and D.get("communication.lt_request") and D.get("communication.lt_change_full") == "request")


def sender_slack(sc: Scenario, fp: FleetParams, vid: int) -> tuple[tuple[int, float], ...]:
    """Per sender of vessel ``vid``: the link's configured delay + jitter (its known delay) + one step (s).

    Messages arrive at step boundaries, hence the step.
    """
    vp = fp.vessel(vid)
    senders = list(vp.neighbours) + ([0] if vp.sees_leader else [])
    out = []
    for j in senders:
        link = sc.network.params_for(j, vid)
        out.append((j, float(link["delay_s"]) + float(link["jitter_s"]) + sc.dt_s))
    return tuple(out)


def sender_silence(sc: Scenario, fp: FleetParams, vid: int) -> tuple[tuple[int, float], ...]:
    """Per sender of vessel ``vid``: the longest silence (s) that does not yet reveal a lost message.

    A neighbour j transmits at least once per tau_max_j (once per ``period_s`` under a
    periodic strategy), the leader once per ``repeat_s`` (strategy ``self-triggered-lt``),
    per ``period_s`` (periodic strategies) or with no guarantee (inf: it sends on a change);
    add the link's known delay and a step (:func:`sender_slack`).
    """
    strategy = make_strategy(sc.communication.strategy)
    leader_s = strategy.leader_guaranteed_s(sc.communication.period_s, sc.communication.repeat_s)
    out = []
    for j, slack in sender_slack(sc, fp, vid):
        if j == 0:
            interval = leader_s
        else:
            interval = sc.communication.period_s if strategy.periodic else fp.vessel(j).tau_max_s
        out.append((j, interval + slack))
    return tuple(out)


def otter_model(sc: Scenario) -> OtterParams:
    """The dynamic model's coefficients for the scenario's payload."""
    return otter_params(sc.plant.payload_kg)


def autopilot_params(sc: Scenario) -> AutopilotParams | None:
    """The on-board autopilot of the dynamic model (None on the kinematic model)."""
    if sc.plant.model != "otter":
        return None
    p = otter_model(sc)
    return AutopilotParams(
        mass_surge_kg=p.m11, inertia_yaw_kgm2=p.m33, damping_surge_ns_per_m=p.damping_surge_ns_per_m,
        damping_yaw_nms=p.damping_yaw_nms, damping_yaw_quadratic_nms2=p.damping_yaw_quadratic_nms2,
        k_surge_per_s=D.get("autopilot.k_surge_per_s"), ki_surge_per_s2=D.get("autopilot.ki_surge_per_s2"),
        k_yaw_per_s=D.get("autopilot.k_yaw_per_s"), ki_yaw_per_s2=D.get("autopilot.ki_yaw_per_s2"),
        surge_force_max_n=p.surge_force_max_n, yaw_moment_max_nm=p.yaw_moment_max_nm, dt_s=sc.dt_s,
        thrust_max_n=p.thrust_max_n, thrust_min_n=p.thrust_min_n, propeller_arm_m=p.propeller_arm_m,
    )


def environment_params(sc: Scenario) -> tuple[CurrentParams, WindParams]:
    """The current and the wind of the scenario's ``[environment]``."""
    c, w = sc.environment.current, sc.environment.wind
    return (CurrentParams(speed_mps=c.speed_mps, direction_rad=c.direction_rad, variation_mps=c.variation_mps,
                          period_s=c.period_s),
            WindParams(mean_speed_mps=w.mean_speed_mps, direction_rad=w.direction_rad, gust_std_mps=w.gust_std_mps,
                       gust_time_s=w.gust_time_s))


def environment_summary(sc: Scenario) -> dict:
    """The ``environment`` block of ``summary.json``: the model, the current and the wind as configured."""
    c, w = sc.environment.current, sc.environment.wind
    return {
        "plant_model": sc.plant.model, "onboard_velocity": sc.plant.onboard_velocity,
        "observer": sc.switches.observer,
        "current_speed_mps": c.speed_mps, "current_direction_rad": c.direction_rad,
        "current_variation_mps": c.variation_mps, "current_period_s": c.period_s,
        "wind_mean_speed_mps": w.mean_speed_mps, "wind_direction_rad": w.direction_rad,
        "wind_gust_std_mps": w.gust_std_mps, "wind_gust_time_s": w.gust_time_s,
    }


def build_agent(sc: Scenario, vid: int, fp: FleetParams | None = None) -> VesselAgent:
    return VesselAgent(vessel_config(sc, fp or resolve(sc), vid))


def build_leader(sc: Scenario) -> LeaderBeacon:
    return LeaderBeacon(sc.quantizer.v0_mps, sc.quantizer.levels, sc.communication.strategy, sc.communication.period_s,
                        sc.communication.repeat_s, sc.communication.coding, D.get("communication.change_full_s"))


def leader_path(cfg: LeaderConfig) -> LeaderPath:
    """The virtual leader's path from the scenario's ``[leader]`` section."""
    return LeaderPath(kind=cfg.path, speed_mps=cfg.speed_mps, amplitude_m=cfg.amplitude_m, rate_radps=cfg.rate_radps,
                      radius_m=cfg.radius_m, heading_rad=cfg.heading_rad, start_m=tuple(cfg.start_m),
                      clockwise=cfg.direction == "right", waypoints=tuple(tuple(p) for p in cfg.waypoints_m))


def build_plant(sc: Scenario, fp: FleetParams | None = None) -> Plant:
    """Ground truth of the whole fleet at t = 0 (initial states, graph, leader path, sensor noise)."""
    fp = fp or resolve(sc)
    vs = sorted(sc.vessels, key=lambda v: v.id)
    current, wind = environment_params(sc)
    return Plant(
        positions_m=[v.position_m for v in vs], headings_rad=[v.heading_rad for v in vs],
        surge_mps=[v.surge_mps for v in vs], sway_mps=[v.sway_mps for v in vs],
        neighbours={p.id: p.neighbours for p in fp.vessels}, sees_leader={p.id: p.sees_leader for p in fp.vessels},
        leader=leader_path(sc.leader), surge_max_mps=sc.actuators.surge_max_mps,
        yaw_rate_max_radps=sc.actuators.yaw_rate_max_radps, noise_std_m=sc.sensing.noise_std_m, seed=sc.seed,
        model=sc.plant.model, otter=otter_model(sc) if sc.plant.model == "otter" else None,
        current=current, wind=wind, substeps=sc.plant.substeps, onboard_velocity=sc.plant.onboard_velocity,
        dt_s=sc.dt_s,
    )


def build_link_model(sc: Scenario, links: Sequence[tuple[int, int]],
                     validate: Callable[[bytes], bool] | None = None) -> LinkEmulator:
    """The link emulator for a scenario's ``[network]`` section, seeded by the run's seed."""
    return LinkEmulator(sc.network, list(links), seed=sc.seed, dt_s=sc.dt_s, validate=validate)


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
