"""Scenario statistics: counting rules, intersection test and the per-set table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from srpl_sumo.scenario import Lane, MapData, ObjectType, Scenario, Track
from srpl_sumo.scenario.stats import STAT_COLUMNS, scenario_stats, stats_table, study_targets
from srpl_sumo.scenario.synthetic import generate_scenario, generate_set


def _track(tid: str, kind: ObjectType, x: np.ndarray, valid: np.ndarray | None = None) -> Track:
    n = len(x)
    z = np.zeros(n)
    return Track(
        tid,
        kind,
        x,
        z,
        z,
        np.full(n, 5.0),
        z,
        np.ones(n, bool) if valid is None else valid,
        np.full(n, 4.5),
        np.full(n, 1.9),
    )


def _toy(ego_x: np.ndarray) -> Scenario:
    """A straight lane 0..50 m then an intersection lane 50..60 m along y = 0."""
    road = Lane("a", np.array([[0.0, 0.0], [50.0, 0.0]]), np.full(2, 3.5), 13.0, exit_lanes=("i",))
    inter = Lane(
        "i", np.array([[50.0, 0.0], [60.0, 0.0]]), np.full(2, 3.5), 13.0, entry_lanes=("a",), is_intersection=True
    )
    n = len(ego_x)
    tracks = (
        _track("ego", ObjectType.VEHICLE, ego_x),
        _track("v1", ObjectType.VEHICLE, np.full(n, 5.0)),
        _track("ghost", ObjectType.VEHICLE, np.full(n, 9.0), np.zeros(n, bool)),  # never valid: not counted
        _track("p1", ObjectType.PEDESTRIAN, np.full(n, 2.0)),
        _track("c1", ObjectType.CYCLIST, np.full(n, 3.0)),
    )
    return Scenario("toy", "unit", 0.1, MapData(lanes=(road, inter)), tracks, "ego")


def test_counts_length_and_intersection_on_a_hand_built_scene():
    s = _toy(np.linspace(10.0, 45.0, 11))
    st = scenario_stats(s)
    assert st["vehicles"] == 2  # the ego counts, the never-valid track does not
    assert st["pedestrians"] == 1 and st["cyclists"] == 1
    assert st["ego_track_length_m"] == pytest.approx(35.0)
    assert st["ego_crosses_intersection"] is False
    assert st["duration_s"] == pytest.approx(1.0)
    assert st["lanes"] == 2 and st["scenario_id"] == "toy" and st["dataset"] == "unit"
    assert scenario_stats(_toy(np.linspace(30.0, 55.0, 11)))["ego_crosses_intersection"] is True


def test_invalid_ego_samples_do_not_count_as_crossing():
    s = _toy(np.linspace(30.0, 55.0, 11))
    ego = s.ego
    valid = ego.x < 49.0
    masked = dataclasses.replace(ego, valid=valid)
    s2 = dataclasses.replace(s, tracks=(masked,) + s.tracks[1:])
    assert scenario_stats(s2)["ego_crosses_intersection"] is False
    assert scenario_stats(s2)["ego_track_length_m"] == pytest.approx(ego.x[valid][-1] - 30.0)


def test_stats_table_has_set_rows_and_an_all_row():
    a = generate_set("womd-like", 3, seed=1)
    b = generate_set("nuplan-like", 2, seed=1)
    table = stats_table({"A": a, "B": b})
    assert list(table.index) == ["A", "B", "all"]
    assert tuple(table.columns) == STAT_COLUMNS
    assert table.loc["A", "count"] == 3 and table.loc["all", "count"] == 5
    va = [scenario_stats(s)["vehicles"] for s in a]
    vb = [scenario_stats(s)["vehicles"] for s in b]
    assert table.loc["A", "vehicles"] == pytest.approx(np.mean(va))
    assert table.loc["all", "vehicles"] == pytest.approx(np.mean(va + vb))
    crossing = [scenario_stats(s)["ego_crosses_intersection"] for s in a]
    assert table.loc["A", "intersection_ratio"] == pytest.approx(np.mean(crossing))


def test_stats_table_of_an_empty_set_is_nan_not_an_error():
    table = stats_table({"empty": [], "one": [generate_scenario("nuplan-like", 2)]})
    assert table.loc["empty", "count"] == 0 and np.isnan(table.loc["empty", "vehicles"])
    assert table.loc["all", "count"] == 1


def test_study_targets_are_the_papers_numbers():
    t = study_targets()
    assert t["womd"] == {
        "vehicles": 85.18,
        "ego_track_length_m": 130.45,
        "intersection_ratio": 0.69,
        "pedestrians": 11.90,
    }
    assert t["nuplan"]["vehicles"] == 52.18 and t["nuplan"]["pedestrians"] == 22.06


def test_real_scenarios_give_finite_statistics(shared_scenarios):
    from srpl_sumo.scenario import load

    files = sorted(shared_scenarios.glob("*/*.pkl"))[:3] + sorted(shared_scenarios.glob("*/*.json"))[:1]
    assert files
    table = stats_table({"real": [load(p) for p in files]})
    row = table.loc["real"]
    assert row["count"] == len(files)
    assert row["vehicles"] >= 1 and row["ego_track_length_m"] > 0
    assert 0.0 <= row["intersection_ratio"] <= 1.0
