"""Screening: a parked ego is no driving task (validate, stats, env); the ego rule picks a mover."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from srpl_sumo.env.driving_env import ScenarioDrivingEnv
from srpl_sumo.net.screening import screen_scenarios, screening_summary
from srpl_sumo.scenario import find_scenario_files, load, write_scenarionet
from srpl_sumo.scenario._common import choose_ego
from srpl_sumo.scenario.model import Lane, ObjectType, Track
from srpl_sumo.scenario.stats import stats_frame
from srpl_sumo.scenario.validate import screen_reason


def _track(tid: str, x: np.ndarray, valid: np.ndarray | None = None) -> Track:
    n = len(x)
    return Track(tid, ObjectType.VEHICLE, x, np.zeros(n), np.zeros(n), np.full(n, 5.0), np.zeros(n),
                 np.ones(n, bool) if valid is None else valid, np.full(n, 4.5), np.full(n, 1.9))


def test_ego_rule_prefers_a_partly_valid_mover_over_a_fully_valid_parked_car():
    n = 91
    parked = _track("parked", np.full(n, 10.0))
    valid = np.zeros(n, bool)
    valid[:68] = True
    mover = _track("mover", np.linspace(0.0, 24.0, n), valid)
    off_lane = _track("off", np.linspace(0.0, 60.0, n))
    off_lane = Track("off", ObjectType.VEHICLE, off_lane.x, np.full(n, 40.0), off_lane.heading, off_lane.vx,
                     off_lane.vy, off_lane.valid, off_lane.length, off_lane.width)
    lane = Lane("l", np.array([[-10.0, 0.0], [200.0, 0.0]]), np.array([3.5, 3.5]), 13.0)
    assert choose_ego([parked, mover, off_lane], [lane]) == "mover"
    assert choose_ego([parked, mover, off_lane]) == "off"  # without lanes: the longest moving path
    assert choose_ego([parked]) == "parked"  # nothing moves: screening then refuses it


@pytest.fixture(scope="module")
def parked_file(shared_scenarios, tmp_path_factory):
    """A real WOMD scene with a parked vehicle as its ego."""
    f = next(p for p in find_scenario_files([shared_scenarios]) if "womd_scenarionet" in str(p))
    s = load(f)
    parked = next(t.id for t in s.tracks if t.object_type is ObjectType.VEHICLE and t.valid.all()
                  and t.path_length_m() < 1.0)
    out = tmp_path_factory.mktemp("parked") / "parked.pkl"
    write_scenarionet(s.with_ego(parked), out)
    return out, f


def test_parked_ego_is_refused_in_one_line_by_validate_and_reported_by_stats(parked_file):
    path, moving = parked_file
    reason = screen_reason(load(path))
    assert reason is not None and "parked ego" in reason and "\n" not in reason
    assert screen_reason(load(moving)) is None
    r = subprocess.run([sys.executable, "-m", "srpl_sumo.cli", "validate", str(path)], capture_output=True, text=True, check=False)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "parked ego" in lines[0]
    assert "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "srpl_sumo.cli", "stats", str(path), str(moving)],
                       capture_output=True, text=True, check=False)
    assert "parked ego" in r.stderr and "screened_out" in r.stdout
    frame = stats_frame([load(path), load(moving)])
    assert (frame.screened_out != "").tolist() == [True, False]


def test_env_refuses_a_parked_ego_and_skips_it_with_a_count_when_sampling(parked_file, tmp_path):
    path, moving = parked_file
    env = ScenarioDrivingEnv(scenarios=[path, moving], traffic="replay", sampling="sequential", cache_root=tmp_path)
    try:
        with pytest.raises(ValueError, match="parked ego") as e:
            env.reset(seed=0, options={"scenario_index": 0})
        assert "\n" not in str(e.value)
        _, info = env.reset(seed=0)
        assert info["scenario_index"] == 1 and info["scenarios_skipped"] == 1
    finally:
        env.close()
    kept, screened = screen_scenarios([path, moving], cache_root=tmp_path)
    assert kept == [moving] and len(screened) == 1 and "parked ego" in screened[0]["reason"]
    assert screening_summary(screened).startswith("screened out: 1 (1 x parked ego")
