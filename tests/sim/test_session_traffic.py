"""The libsumo session and reactive traffic on a real (tiny) SUMO network."""

from __future__ import annotations

import numpy as np
import pytest

from srpl_sumo.sim.session import SimulationError, SumoSession, sumo_command, SumoOptions
from srpl_sumo.sim.traffic import BackgroundTraffic, LoggedObjects, SumoEgo, reactive_plans

from sim.helpers import LANE0_Y, Plan, road_scenario, track

STEPS = 91


def _scene(follower_speed: float = 15.0):
    ego_x = np.full(STEPS, 100.0)  # the ego stands still at x = 100 on lane 0
    follower_x = 20.0 + follower_speed * 0.1 * np.arange(STEPS)  # its log drives straight through the ego
    scenario = road_scenario([track("ego", ego_x, LANE0_Y, 0.0), track("f", follower_x, LANE0_Y, follower_speed)])
    plans = [Plan("f", "moving", "r_road", 0, "road_0", 20.0 + 2.25, STEPS - 1)]
    return scenario, plans


def test_command_line_has_explicit_seed_and_options(tiny_net):
    args = sumo_command(tiny_net[0], [tiny_net[1]], 7, SumoOptions())
    assert args[args.index("--seed") + 1] == "7"
    assert args[args.index("--step-length") + 1] == "0.1"
    assert "--time-to-teleport" in args


def test_idm_follower_brakes_behind_stopped_ego(tiny_net):
    scenario, plans = _scene()
    objects = LoggedObjects(scenario)
    session = SumoSession()
    try:
        session.load(*tiny_net[:1], [tiny_net[1]], seed=1, scenario="tiny")
        traffic = BackgroundTraffic(objects, reactive_plans(objects, plans), "reactive")
        ego = SumoEgo(session, "r_road", 4.5, 1.9)
        traffic.start(session)
        ego.place(100.0, LANE0_Y, 0.0, 0.0)
        session.step()
        traffic.frame(0)  # after every SUMO step: picks up the inserted vehicles
        assert ego.lane_id() == "road_0"
        rear_gaps, speeds = [], []
        for step in range(1, STEPS):
            ego.place(100.0, LANE0_Y, 0.0, 0.0)
            traffic.before_step(step)
            session.step()
            frame = traffic.frame(step)
            assert len(frame.corners) == 1
            follower_front_x = frame.corners[0, :, 0].max()
            rear_gaps.append((100.0 - 2.25) - follower_front_x)
            speeds.append(frame.speed_mps[0])
        # logged guidance is 15 m/s into the ego; car-following makes it stop behind, never overlap
        assert min(rear_gaps) > 0.5
        assert speeds[-1] < 0.1
        assert rear_gaps[-1] == pytest.approx(2.0, abs=0.6)  # vType minGap
        assert max(speeds) > 10.0  # it did drive at the logged speed before braking
    finally:
        session.close()


def test_replay_mode_follows_log_and_ego_goes_off_network(tiny_net):
    scenario, plans = _scene()
    objects = LoggedObjects(scenario)
    session = SumoSession()
    try:
        session.load(tiny_net[0], [tiny_net[1]], seed=1)
        traffic = BackgroundTraffic(objects, reactive_plans(objects, plans), "replay")
        ego = SumoEgo(session, "r_road", 4.5, 1.9)
        traffic.start(session)
        for step in range(1, 20):
            traffic.before_step(step)
            ego.place(100.0, LANE0_Y - 30.0, 0.0, 0.0)  # 30 m off the road
            session.step()
            frame = traffic.frame(step)
            np.testing.assert_allclose(frame.corners[0].mean(axis=0), [20.0 + 1.5 * step, LANE0_Y])
        assert ego.lane_id() == ""
        assert traffic.num_active == 0
    finally:
        session.close()


def test_bad_network_is_a_simulation_error(tmp_path):
    bad = tmp_path / "broken.net.xml"
    bad.write_text("<net><edge")
    session = SumoSession()
    with pytest.raises(SimulationError, match="broken"):
        session.load(bad, [], seed=0)
    session.close()
