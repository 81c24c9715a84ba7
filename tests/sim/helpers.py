"""Tiny scenarios on the straight test road (tests/sim/conftest.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srpl_sumo.scenario.model import Lane, MapData, ObjectType, Scenario, Track

LANE0_Y = -5.25
LANE1_Y = -1.75


def track(track_id: str, x: np.ndarray, y: float, speed: float, kind: ObjectType = ObjectType.VEHICLE,
          valid: np.ndarray | None = None, length: float = 4.5, width: float = 1.9) -> Track:
    n = len(x)
    return Track(track_id, kind, x, np.full(n, y), np.zeros(n), np.full(n, speed), np.zeros(n),
                 np.ones(n, bool) if valid is None else valid, np.full(n, length), np.full(n, width))


def road_scenario(tracks: list[Track], ego_id: str = "ego", steps: int = 91) -> Scenario:
    lanes = tuple(Lane(f"l{i}", np.array([[0.0, y], [500.0, y]]), np.array([3.5, 3.5]), 20.0)
                  for i, y in enumerate((LANE0_Y, LANE1_Y)))
    return Scenario("tiny-road", "test", 0.1, MapData(lanes=lanes), tuple(tracks), ego_id)


@dataclass(frozen=True)
class Plan:
    """The fields of the network stage's VehiclePlan that the traffic reads."""

    track_id: str
    kind: str
    route_id: str | None
    depart_step: int
    depart_lane_id: str | None
    depart_pos_m: float
    arrival_step: int
