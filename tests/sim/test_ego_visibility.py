"""Reactive vehicles see the ego's whole footprint and keep their logged speed above the map's limit."""

from __future__ import annotations

import numpy as np

from srpl_sumo.sim.session import SumoSession
from srpl_sumo.sim.traffic import BackgroundTraffic, LoggedObjects, SumoEgo, reactive_plans

from sim.helpers import LANE0_Y, LANE1_Y, Plan, road_scenario, track

STEPS = 91
EGO_Y = LANE0_Y + 1.6  # mostly on lane 0 (SUMO matches it there), its left side 0.65 m into lane 1


def _run(tiny_net, scenario, plans, ego_y: float, ego_visible: bool) -> tuple[list[float], list[float]]:
    """Per step: gap from the follower's front to the ego's rear (m), and the follower's speed."""
    objects = LoggedObjects(scenario)
    session = SumoSession()
    try:
        session.load(tiny_net[0], [tiny_net[1]], seed=1, scenario="tiny")
        traffic = BackgroundTraffic(objects, reactive_plans(objects, plans), "reactive")
        ego = SumoEgo(session, "r_road", 4.5, 1.9)
        traffic.start(session, ego=ego if ego_visible else None)
        ego.place(100.0, ego_y, 0.0, 0.0)
        session.step()
        traffic.frame(0)
        gaps, speeds = [], []
        for step in range(1, STEPS):
            ego.place(100.0, ego_y, 0.0, 0.0)
            traffic.before_step(step)
            session.step()
            frame = traffic.frame(step)
            if len(frame.corners):
                gaps.append((100.0 - 2.25) - frame.corners[0, :, 0].max())
                speeds.append(float(frame.speed_mps[0]))
        return gaps, speeds
    finally:
        session.close()


def test_follower_on_the_next_lane_brakes_for_an_ego_straddling_it(tiny_net):
    follower_x = 20.0 + 1.5 * np.arange(STEPS)  # its log drives on lane 1 straight through the ego's corner
    scenario = road_scenario([track("ego", np.full(STEPS, 100.0), EGO_Y, 0.0),
                              track("f", follower_x, LANE1_Y, 15.0)])
    plans = [Plan("f", "moving", "r_road", 0, "road_1", 20.0 + 2.25, STEPS - 1)]
    gaps, speeds = _run(tiny_net, scenario, plans, EGO_Y, ego_visible=True)
    assert min(gaps) > 0.5 and speeds[-1] < 0.1  # stopped short of the ego's footprint
    assert max(speeds) > 10.0
    blind, _ = _run(tiny_net, scenario, plans, EGO_Y, ego_visible=False)  # SUMO alone: one lane only
    assert min(blind) < -4.5  # drove through the ego's corner


def test_reactive_vehicle_keeps_a_logged_speed_above_the_lane_limit(tiny_net):
    x = 20.0 + 2.5 * np.arange(STEPS)  # 25 m/s on a road whose SUMO limit is 20 m/s
    scenario = road_scenario([track("ego", np.full(STEPS, 480.0), LANE0_Y, 0.0), track("f", x, LANE1_Y, 25.0)])
    plans = [Plan("f", "moving", "r_road", 0, "road_1", 20.0 + 2.25, STEPS - 1)]
    _, speeds = _run(tiny_net, scenario, plans, LANE0_Y, ego_visible=True)
    assert max(speeds) > 23.0
