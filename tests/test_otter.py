"""The Otter 3-DOF model against its source, its integration, and the environment."""

import math

import numpy as np
import pytest

from usvfleet.config import scenario as S
from usvfleet.config.builder import build_plant
from usvfleet.inproc import simulate
from usvfleet.plant.environment import CurrentParams, GustProcess, WindParams, wind_force
from usvfleet.plant.otter import OTTER, accelerations, crossflow


def test_parameters_match_the_python_vehicle_simulator():
    p = OTTER
    # otter.py: m = 55 + mp = 25; Xudot = -0.1 m; Yvdot = -1.5 m; T_yaw = 1 s; Umax = 6 knots
    assert p.mass_kg == 80.0
    assert p.added_mass_surge_kg == pytest.approx(5.5)
    assert p.added_mass_sway_kg == pytest.approx(82.5)
    assert p.x_g_m == pytest.approx((55 * 0.2) / 80)
    # the source's own heading autopilot states "m = 41.4 # moment of inertia in yaw including added mass"
    assert p.m33 == pytest.approx(41.4, abs=0.05)
    assert p.damping_yaw_nms == pytest.approx(p.m33)  # Nr = -M[5,5] / T_yaw
    assert p.damping_surge_ns_per_m == pytest.approx(24.4 * 9.81 / (6 * 0.5144))
    # bollard pulls: 0.5 * 24.4 kgf forward, 0.5 * 13.6 kgf reverse per propeller, arms +-0.395 m
    assert p.thrust_max_n == pytest.approx(0.5 * 24.4 * 9.81)
    assert p.thrust_min_n == pytest.approx(-0.5 * 13.6 * 9.81)
    assert p.yaw_moment_max_nm == pytest.approx(0.395 * 0.5 * 9.81 * (24.4 + 13.6))


def test_crossflow_closed_form_equals_fine_strip_sum():
    for v, r in [(0.3, 0.0), (0.3, 0.2), (-0.2, 0.5), (0.05, -1.0), (0.0, 0.4), (1e-9, 1e-3)]:
        x = np.linspace(-1.0, 1.0, 200001)
        f = np.abs(v + x * r) * (v + x * r)
        c = OTTER.crossflow_coeff_kg_per_m2
        y_ref = -c * np.trapezoid(f, x)
        n_ref = -c * np.trapezoid(x * f, x)
        y, n = crossflow(OTTER, v, r)
        assert y == pytest.approx(y_ref, rel=1e-6, abs=1e-9)
        assert n == pytest.approx(n_ref, rel=1e-6, abs=1e-9)


def test_steady_surge_speed_and_turn_direction():
    u = v = r = 0.0
    dt = 0.01
    for _ in range(3000):  # 30 s at a constant 100 N: u -> tau / (-X_u)
        du, dv, dr = accelerations(OTTER, u, v, r, 100.0, 0.0, 0.0)
        u, v, r = u + du * dt, v + dv * dt, r + dr * dt
    assert u == pytest.approx(100.0 / OTTER.damping_surge_ns_per_m, rel=1e-3)
    for _ in range(2000):  # a positive yaw moment turns to starboard; the hull slips outwards
        du, dv, dr = accelerations(OTTER, u, v, r, 100.0, 0.0, 20.0)
        u, v, r = u + du * dt, v + dv * dt, r + dr * dt
    assert r > 0.05 and v < 0.0


def test_wind_pushes_downwind():
    wind = WindParams(mean_speed_mps=10.0, direction_rad=0.0)
    fx, fy, _ = wind_force(wind, 2.0, 10.0, 0.0, 0.0, 0.0)  # wind from astern
    assert fx > 0 and abs(fy) < 1e-9
    # heading +y: the wind (towards +x) comes from starboard and pushes to port (body -y)
    fx, fy, _ = wind_force(wind, 2.0, 10.0, math.pi / 2, 0.0, 0.0)
    assert fy < 0 and abs(fx) < 1e-6


def test_gusts_are_seeded_and_stationary():
    w = WindParams(mean_speed_mps=5.0, gust_std_mps=2.0, gust_time_s=1.0)
    a, b = GustProcess(w, 3, seed=7, dt_s=0.01), GustProcess(w, 3, seed=7, dt_s=0.01)
    samples = []
    for _ in range(50000):
        a.advance()
        b.advance()
        samples.append(a.gust.copy())
    assert np.array_equal(a.gust, b.gust)
    s = np.array(samples)
    assert s.std() == pytest.approx(2.0, rel=0.15)  # 500 correlation times per vessel
    assert CurrentParams(speed_mps=0.5, variation_mps=0.2, period_s=8.0).velocity(2.0)[0] == pytest.approx(0.7)


def _otter(**env):
    sc = S.load("paper").with_overrides(duration_s=2.0)
    data = sc.model_dump(mode="python")
    data["plant"] = {"model": "otter"}
    data["environment"] = env
    return S.validate_data(data)


def test_otter_runs_deterministically_and_current_drifts_the_fleet():
    calm = simulate(_otter())
    again = simulate(_otter())
    assert np.array_equal(calm.recorder.positions, again.recorder.positions)
    cur = simulate(_otter(current={"speed_mps": 0.5, "direction_rad": math.pi / 2}))
    dy = cur.recorder.positions[-1, :, 1] - calm.recorder.positions[-1, :, 1]
    assert np.all(dy > 0.5)  # 2 s in a 0.5 m/s current towards +y (the controller reacts, but not that fast)
    assert cur.summary["environment"]["current_speed_mps"] == 0.5
    assert cur.summary["environment"]["plant_model"] == "otter"


def test_kinematic_current_is_a_drift():
    sc = S.load("paper").with_overrides(duration_s=1.0)
    data = sc.model_dump(mode="python")
    data["environment"] = {"current": {"speed_mps": 0.3, "direction_rad": 0.0}}
    plant = build_plant(S.validate_data(data))
    ref = build_plant(sc)
    zeros = np.zeros(plant.n)
    for _ in range(100):
        plant.advance(zeros, zeros, 0.01)
        ref.advance(zeros, zeros, 0.01)
    assert np.allclose(plant.x - ref.x, 0.3, atol=1e-12)
    assert np.allclose(plant.u, 0.3)  # over ground (Doppler log): the drift shows on board


def test_wind_on_the_kinematic_model_is_refused():
    data = S.load("paper").model_dump(mode="python")
    data["environment"] = {"wind": {"mean_speed_mps": 5.0}}
    with pytest.raises(S.ScenarioError, match="environment.wind"):
        S.validate_data(data)
    data["environment"] = {"current": {"speed_mps": math.inf}}
    with pytest.raises(S.ScenarioError, match="environment.current.speed_mps"):
        S.validate_data(data)


# ----------------------------------------------------------------- the formation on the dynamic model


def _final_errors(result) -> np.ndarray:
    return np.array([result.summary[str(i)]["final_error_m"] for i in range(1, 6)])


def test_paper_otter_keeps_the_formation_and_lead_removes_the_delta0_offset():
    sc = S.load("paper-otter").with_overrides(duration_s=25.0)
    assert sc.plant.model == "otter" and sc.switches.lead == "velocity"
    kept = simulate(sc)
    err = np.linalg.norm(kept.recorder.errors(), axis=2)  # (K, N) distance from the slot
    tail = err[int(0.9 * err.shape[0]):]
    assert tail.max() < 0.5, tail.max(axis=0)  # every vessel within 0.5 m over the last 2.5 s
    # the paper's equilibrium (lead "none") puts every vessel Delta0 = 2 m behind its slot
    behind = simulate(sc.with_overrides(switches={**sc.switches.model_dump(), "lead": "none"}))
    assert np.all(np.abs(_final_errors(behind) - sc.guidance.delta0_m) < 0.5), _final_errors(behind)


def test_autopilot_limits_its_output_to_what_the_propellers_can_do():
    from usvfleet.agents.autopilot import SpeedYawAutopilot
    from usvfleet.config.builder import autopilot_params
    from usvfleet.plant.otter import allocate

    params = autopilot_params(S.load("paper-otter"))
    assert params is not None and params.propeller_arm_m == OTTER.propeller_arm_m
    ap = SpeedYawAutopilot(params)
    cases = [(0.0, 2.0, 0.6, 0.0), (2.0, -2.0, 0.0, 0.3), (-1.0, 0.1, 1.0, 0.0), (1.0, 0.0, 1.0, 0.0)]
    for u_ref, r_ref, u, r in cases:
        tau_x, tau_n = ap.step(u_ref, r_ref, u, r)
        t1, t2 = allocate(OTTER, tau_x, tau_n)
        for thrust in (t1, t2):  # no propeller is asked beyond its bollard pull
            assert OTTER.thrust_min_n - 1e-9 <= thrust <= OTTER.thrust_max_n + 1e-9
    # a saturated turn still leaves the surge loop in charge: slowing down asks for less thrust than the
    # sum of the two limits the unlimited command used to produce
    ap = SpeedYawAutopilot(params)
    tau_x, tau_n = ap.step(0.0, 2.0, 0.6, 0.0)
    assert abs(tau_n) == pytest.approx(OTTER.yaw_moment_max_nm)
    assert tau_x == pytest.approx(OTTER.thrust_max_n + OTTER.thrust_min_n)
    tau_x, tau_n = ap.step(0.0, 0.05, 0.6, 0.0)
    assert tau_x < 0.0 and abs(tau_n) < OTTER.yaw_moment_max_nm


def test_feedforward_ablation_keeps_the_neighbours_drift_and_none_loses_the_formation():
    sc = S.load("paper").with_overrides(duration_s=15.0)
    ff = simulate(sc.with_overrides(switches={**sc.switches.model_dump(), "observer": "feedforward"}))
    assert _final_errors(ff).max() < 0.5, _final_errors(ff)
    none = simulate(sc.with_overrides(switches={**sc.switches.model_dump(), "observer": "none"}))
    assert _final_errors(none).max() > 2.0, _final_errors(none)


def test_quantizer_range_must_cover_the_current_over_ground():
    data = S.load("paper").model_dump(mode="python")
    data["environment"] = {"current": {"speed_mps": 1.0, "variation_mps": 0.2}}
    with pytest.raises(S.ScenarioError, match=r"quantizer\.v0_mps: must be >= .*current.* = 3\.4"):
        S.validate_data(data)
    data["plant"] = {"onboard_velocity": "water"}  # through the water the current is not in the velocity
    S.validate_data(data)
    data["plant"] = {"onboard_velocity": "ground"}
    data["quantizer"] = {"v0_mps": 3.5, "levels": 31}
    S.validate_data(data)
