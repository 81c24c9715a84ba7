"""Reactive traffic never drives into an ego that is where the log had it: a SUMO vehicle that touches the ego
while its logged self does not is handed back to the log (the real cause: departures off the logged spot)."""

from __future__ import annotations

import numpy as np

from srpl_sumo.sim.geometry import box_corners
from srpl_sumo.sim.session import SumoSession
from srpl_sumo.sim.traffic import BackgroundTraffic, LoggedObjects, SumoEgo, reactive_plans
from srpl_sumo.utils.geometry import boxes_overlap

from sim.helpers import LANE0_Y, LANE1_Y, Plan, road_scenario, track

STEPS = 30


def _run(tiny_net, plan_lane: str) -> tuple[list[bool], BackgroundTraffic]:
    """The ego stands at x = 30 on lane 0; "v" is logged beside it on lane 1, driving by at 5 m/s, but its
    plan departs on `plan_lane` at the logged spot."""
    v_x = 28.0 + 0.5 * np.arange(STEPS)
    scenario = road_scenario([track("ego", np.full(STEPS, 30.0), LANE0_Y, 0.0), track("v", v_x, LANE1_Y, 5.0)])
    plans = [Plan("v", "moving", "r_road", 0, plan_lane, 28.0 + 2.25, STEPS - 1)]
    objects = LoggedObjects(scenario)
    session = SumoSession()
    contacts = []
    try:
        session.load(tiny_net[0], [tiny_net[1]], seed=1, scenario="tiny")
        traffic = BackgroundTraffic(objects, reactive_plans(objects, plans), "reactive")
        ego = SumoEgo(session, "r_road", 4.5, 1.9)
        traffic.start(session, ego=ego)
        ego_box = box_corners(30.0, LANE0_Y, 0.0, 4.5, 1.9)[0]
        for step in range(STEPS):
            ego.place(30.0, LANE0_Y, 0.0, 0.0)
            if step:
                traffic.before_step(step)
            session.step()
            frame = traffic.frame(step)
            contacts.append(bool(boxes_overlap(ego_box, frame.corners).any()))
    finally:
        session.close()
    return contacts, traffic


def test_reactive_car_departing_onto_the_ego_is_handed_back_to_the_log(tiny_net):
    contacts, traffic = _run(tiny_net, "road_0")  # SUMO would put it on the ego's lane, on top of the ego
    assert not any(contacts)
    assert traffic.handed_over == 1


def test_reactive_car_on_its_logged_lane_stays_reactive(tiny_net):
    contacts, traffic = _run(tiny_net, "road_1")
    assert not any(contacts) and traffic.handed_over == 0 and traffic.num_active == 1
