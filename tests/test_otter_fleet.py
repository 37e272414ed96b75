"""The Otter model in the fleet runtime: real OS processes, real Zenoh sessions on 127.0.0.1.

The vessel processes run their autopilots and send surge force and yaw moment; the plant process
integrates the 3-DOF model with current, wind and seeded gusts. Lockstep fleet == in-process, bit for
bit: same positions, headings and on-board velocities, same trigger instants, same radio log.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import assert_no_leftovers, finish, start_run

from usvfleet.config import scenario as S
from usvfleet.inproc import simulate

pytestmark = pytest.mark.fleet

DURATION_S = 3.0

# cross current and wind with gusts: every part of the dynamic model's environment is exercised
ENVIRONMENT = {
    "current": {"speed_mps": 0.3, "direction_rad": 1.5707963267948966, "variation_mps": 0.1, "period_s": 20.0},
    "wind": {"mean_speed_mps": 5.0, "direction_rad": 1.0, "gust_std_mps": 1.5, "gust_time_s": 2.0},
}


def test_otter_fleet_equals_inprocess_bit_for_bit(tmp_path):
    data = S.load("paper-otter").model_dump(mode="python")
    data["environment"] = ENVIRONMENT
    scenario = tmp_path / "otter.toml"
    scenario.write_text(S.validate_data(data).to_toml())
    sc = S.load(scenario).with_overrides(duration_s=DURATION_S)
    assert sc.plant.model == "otter" and sc.environment.wind.gust_std_mps == 1.5
    ref = simulate(sc, tmp_path / "inproc")

    out = tmp_path / "fleet"
    proc = start_run(out, scenario=str(scenario), duration=DURATION_S)
    code, _, err = finish(proc)
    assert code == 0, err[-3000:]
    assert_no_leftovers(proc.pid)  # no process of the run is left

    fleet = json.loads((out / "summary.json").read_text())
    assert fleet["runtime"] == "fleet" and fleet["status"] == "completed"
    assert fleet["environment"] == ref.summary["environment"]
    assert fleet["environment"]["plant_model"] == "otter"
    za, zb = np.load(out / "timeseries.npz"), np.load(tmp_path / "inproc" / "timeseries.npz")
    assert set(za.files) == set(zb.files)
    for name in zb.files:
        assert np.array_equal(za[name], zb[name]), name
    # the hull moved (the comparison is not between two fleets at rest)
    assert np.abs(zb["positions"][-1] - zb["positions"][0]).max() > 0.5
    for i in range(1, 6):
        assert fleet[str(i)]["trigger_times_s"] == ref.summary[str(i)]["trigger_times_s"]
        assert fleet[str(i)]["final_error_m"] == ref.summary[str(i)]["final_error_m"]
    assert (out / "radio.csv").read_text() == (tmp_path / "inproc" / "radio.csv").read_text()
