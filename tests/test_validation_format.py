"""Every config refuses a bad value with one message format: `Owner.field: why, got value`."""

from __future__ import annotations

import re

import pytest

from srpl_sumo.env.driving_env import DrivingConfig
from srpl_sumo.env.reward import RewardConfig
from srpl_sumo.harness.spec import DatasetSpec, MatrixSpec
from srpl_sumo.net.matching import MatchSettings
from srpl_sumo.net.settings import NetSettings
from srpl_sumo.net.traffic import VehiclePlan
from srpl_sumo.scenario.synthetic import FlavourSpec
from srpl_sumo.sim.ego import EgoParams
from srpl_sumo.sim.sensors import RangeSensorConfig
from srpl_sumo.sim.session import SumoOptions
from srpl_sumo.srpl.config import S2CConfig

CASES = [
    (lambda: NetSettings(route_min_fit=2.0), "NetSettings", "route_min_fit", "2.0"),
    (lambda: NetSettings(link_heading_deg=95.0), "NetSettings", "link_heading_deg", "95.0"),
    (lambda: NetSettings(speed_floor_mps=-1.0), "NetSettings", "speed_floor_mps", "-1.0"),
    (lambda: NetSettings(min_lane_width_m=5.0, max_lane_width_m=4.0), "NetSettings", "min_lane_width_m", "5.0"),
    (lambda: MatchSettings(sigma_m=0.0), "MatchSettings", "sigma_m", "0.0"),
    (lambda: _plan("teleported"), "VehiclePlan", "kind", "'teleported'"),
    (lambda: RewardConfig(crash_cost=-1.0), "RewardConfig", "crash_cost", "-1.0"),
    (lambda: DrivingConfig(horizon_factor=0.5), "DrivingConfig", "horizon_factor", "0.5"),
    (lambda: DrivingConfig(ego_control="autopilot"), "DrivingConfig", "ego_control", "'autopilot'"),
    (lambda: EgoParams(max_steer_rad=2.0), "EgoParams", "max_steer_rad", "2.0"),
    (lambda: RangeSensorConfig(num_beams=0), "RangeSensorConfig", "num_beams", "0"),
    (lambda: SumoOptions(collision_action="explode"), "SumoOptions", "collision_action", "'explode'"),
    (lambda: S2CConfig(lr=0.0), "S2CConfig", "lr", "0.0"),
    (lambda: S2CConfig(heldout_every=1), "S2CConfig", "heldout_every", "1"),
    (lambda: S2CConfig(bin_size=100), "S2CConfig", "bin_size", "100"),
    (lambda: DatasetSpec("womd", val_count=0), "DatasetSpec", "val_count", "0"),
    (lambda: MatrixSpec(name="x", datasets=(DatasetSpec("womd"),), total_steps=0), "MatrixSpec", "total_steps", "0"),
    (lambda: FlavourSpec("f", 5, 1.0, 1.0, 0.5, 1.0, 0.5, (1.0, 2.0), False), "FlavourSpec", "num_steps", "5"),
]


def _plan(kind: str):
    import dataclasses

    fields = {f.name: None for f in dataclasses.fields(VehiclePlan) if f.default is dataclasses.MISSING
              and f.default_factory is dataclasses.MISSING}
    return VehiclePlan(**{**fields, "kind": kind})


@pytest.mark.parametrize(("make", "owner", "field", "value"), CASES, ids=[f"{c[1]}.{c[2]}" for c in CASES])
def test_one_message_format(make, owner, field, value):
    with pytest.raises(ValueError) as e:
        make()
    msg = str(e.value)
    assert "\n" not in msg
    assert re.fullmatch(rf"{re.escape(owner)}\.{re.escape(field)}: .+, got {re.escape(value)}", msg), msg
