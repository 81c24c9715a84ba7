"""A converted intersection is a real SUMO junction: crossing vehicles do not drive through each other."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from srpl_sumo.net import NetSettings, convert
from srpl_sumo.scenario import ScenarioError
from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Scenario, Track


def _line(p0, p1, n=20):
    return np.linspace(p0, p1, n)


def crossing_scenario() -> Scenario:
    """Two two-way-free roads crossing at the origin; the crossing parts are intersection lanes."""
    w = np.full(20, 3.6)
    lanes = (
        Lane("W", _line((-120, 0), (-8, 0)), w, 13.9, exit_lanes=("IWE",)),
        Lane("IWE", _line((-8, 0), (8, 0)), w, 13.9, entry_lanes=("W",), exit_lanes=("E",), is_intersection=True),
        Lane("E", _line((8, 0), (120, 0)), w, 13.9, entry_lanes=("IWE",)),
        Lane("S", _line((0, -120), (0, -8)), w, 13.9, exit_lanes=("ISN",)),
        Lane("ISN", _line((0, -8), (0, 8)), w, 13.9, entry_lanes=("S",), exit_lanes=("N",), is_intersection=True),
        Lane("N", _line((0, 8), (0, 120)), w, 13.9, entry_lanes=("ISN",)),
    )
    t = 91
    x = np.linspace(-110, -20, t)
    ego = Track("ego", ObjectType.VEHICLE, x, np.zeros(t), np.zeros(t), np.full(t, 10.0), np.zeros(t),
                np.ones(t, bool), np.full(t, 4.5), np.full(t, 1.9))
    return Scenario("crossing", "synthetic-test", 0.1, MapData(lanes=lanes), (ego,), "ego")


_SIM = r"""
import json, sys, libsumo as ts
net, rou, a, b = sys.argv[1:5]
ts.start(["sumo", "-n", net, "-r", rou, "--step-length", "0.1", "--no-step-log", "true", "--seed", "1",
          "--collision.action", "warn", "--collision.check-junctions", "true", "--time-to-teleport", "-1"])
ts.route.add("ra", a.split()); ts.route.add("rb", b.split())
ts.vehicle.add("va", "ra", typeID="bg", depart="now", departPos="20", departSpeed="10")
ts.vehicle.add("vb", "rb", typeID="bg", depart="now", departPos="20", departSpeed="10")
dmin, collisions, steps = 1e9, 0, 0
while steps < 400 and ts.vehicle.getIDCount() == 2:
    ts.simulationStep(); steps += 1
    if ts.vehicle.getIDCount() < 2:
        break
    pa, pb = ts.vehicle.getPosition("va"), ts.vehicle.getPosition("vb")
    dmin = min(dmin, ((pa[0] - pb[0]) ** 2 + (pa[1] - pb[1]) ** 2) ** 0.5)
    collisions += len(ts.simulation.getCollisions())
ts.close()
print(json.dumps({"dmin": dmin, "collisions": collisions, "steps": steps}))
"""


def test_crossing_vehicles_do_not_pass_through_each_other(tmp_path):
    c = convert(crossing_scenario(), tmp_path)
    assert c.report["intersection_junctions"] == 1
    edge = {k: v["lane"].rsplit("_", 1)[0] for k, v in c.lane_map.items() if "lane" in v}
    route_a, route_b = f"{edge['W']} {edge['E']}", f"{edge['S']} {edge['N']}"
    proc = subprocess.run([sys.executable, "-c", _SIM, str(c.net_file), str(c.route_file), route_a, route_b],
                          capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    # symmetric arrival: without a junction both reach the origin together (distance ~0)
    assert result["collisions"] == 0
    assert result["dmin"] > 3.0, result


def test_intersection_lane_geometry_is_the_connection_shape(tmp_path):
    c = convert(crossing_scenario(), tmp_path)
    assert "via" in c.lane_map["IWE"] and "via" in c.lane_map["ISN"]
    assert c.report["geometry"]["fraction_within_tolerance"] == 1.0


def test_a_scenario_without_car_lanes_is_a_one_line_error(tmp_path):
    sc = crossing_scenario()
    import dataclasses

    empty = dataclasses.replace(sc, map=MapData(), source_path="x/empty.json")
    with pytest.raises(ScenarioError) as e:
        convert(empty, tmp_path)
    assert str(e.value).startswith("x/empty.json: map.lanes:") and "\n" not in str(e.value)


def test_settings_are_validated_and_change_the_cache_key(tmp_path):
    with pytest.raises(ValueError, match="link_heading_deg"):
        NetSettings(link_heading_deg=120)
    a = convert(crossing_scenario(), tmp_path)
    b = convert(crossing_scenario(), tmp_path, NetSettings(default_lane_width_m=3.2))
    assert a.directory != b.directory
