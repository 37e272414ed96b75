"""Leader paths: circles both ways and waypoint paths (scenario validation included)."""

import math

import pytest

from usvfleet.config import scenario as S
from usvfleet.config.builder import leader_path
from usvfleet.plant.leader import LeaderPath


def test_circle_turns_both_ways():
    left = LeaderPath(kind="circle", speed_mps=1.0, radius_m=10.0)
    right = LeaderPath(kind="circle", speed_mps=1.0, radius_m=10.0, clockwise=True)
    for t in (1.0, 5.0, 20.0):
        (xl, yl), (xr, yr) = left.position(t), right.position(t)
        assert xl == pytest.approx(xr) and yl == pytest.approx(-yr)
        assert yl > 0 > yr
        assert math.hypot(*right.velocity(t)) == pytest.approx(1.0)
    assert left.position(10 * math.pi)[1] == pytest.approx(20.0)  # half a lap: the far side


def test_waypoints_at_constant_speed():
    lawnmower = LeaderPath(kind="waypoints", speed_mps=2.0, waypoints=((0.0, 0.0), (10.0, 0.0), (10.0, 4.0), (0.0, 4.0)))
    assert lawnmower.position(2.5) == pytest.approx((5.0, 0.0))
    assert lawnmower.velocity(2.5) == pytest.approx((2.0, 0.0))
    assert lawnmower.position(6.0) == pytest.approx((10.0, 2.0))
    assert lawnmower.velocity(6.0) == pytest.approx((0.0, 2.0))
    assert lawnmower.position(10.0) == pytest.approx((4.0, 4.0))
    assert lawnmower.position(13.0) == pytest.approx((-2.0, 4.0))  # past the end: along the last leg


def test_scenario_fields():
    data = S.load("paper").model_dump(mode="python")
    data["leader"] = {"path": "waypoints", "waypoints_m": [[0, 0], [20, 0], [20, 10]]}
    sc = S.validate_data(data)
    assert leader_path(sc.leader).position(25.0) == pytest.approx((20.0, 5.0))
    data["leader"] = {"path": "circle", "direction": "right"}
    assert leader_path(S.validate_data(data).leader).clockwise
    for bad, field in (({"path": "waypoints", "waypoints_m": [[0, 0]]}, "waypoints_m"),
                       ({"path": "waypoints", "waypoints_m": [[0, 0], [0, 0]]}, "waypoints_m"),
                       ({"path": "sine", "waypoints_m": [[0, 0], [1, 0]]}, "waypoints_m"),
                       ({"path": "waypoints", "waypoints_m": [[0, 0], [math.nan, 0]]}, "waypoints_m"),
                       ({"path": "circle", "direction": "up"}, "direction")):
        data["leader"] = bad
        with pytest.raises(S.ScenarioError, match=field):
            S.validate_data(data)


@pytest.mark.parametrize("strategy", ["self-triggered", "self-triggered-lt", "event-triggered", "periodic-index",
                                      "periodic-raw"])
@pytest.mark.parametrize("path", ["sine", "circle", "line"])
def test_beacon_knows_its_next_broadcast_step(strategy, path):
    """The fleet's leader is woken only at the steps next_broadcast_step names: stepping the beacon every
    step (the in-process runtime) must broadcast at exactly those steps, and never in between."""
    from usvfleet.agents.vessel import LeaderBeacon

    lp = LeaderPath(kind=path, speed_mps=1.0, radius_m=15.0, amplitude_m=5.0, rate_radps=0.2)
    dt, n_steps = 0.05, 600
    every = LeaderBeacon(0.5, 9, strategy, 0.5, 2.0)
    sent = [k for k in range(n_steps) if every.step(k * dt, *lp.velocity(k * dt)) is not None]
    for horizon in (None, 40):  # 40 steps: 2 s, shorter than some gaps between broadcasts
        beacon = LeaderBeacon(0.5, 9, strategy, 0.5, 2.0)
        woken, broadcast, k = [], [], 0
        while k < n_steps:
            woken.append(k)
            if beacon.step(k * dt, *lp.velocity(k * dt)) is not None:
                broadcast.append(k)
            k = beacon.next_broadcast_step(k, dt, n_steps, lp.velocity, horizon)
        assert broadcast == sent and len(sent) >= 1, horizon
        assert beacon.bits_sent == every.bits_sent
        if horizon is None:
            assert woken == sent  # woken at its broadcasts only
        else:
            assert max(b - a for a, b in zip(woken, woken[1:] + [n_steps])) <= horizon + 1
