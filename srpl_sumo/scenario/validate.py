"""Drivability checks: a scenario that cannot be driven is refused with one ScenarioError line.

Rules (documented thresholds):
- at least 2 steps, `dt_s` finite in (0, 1] s, every track with the same number of steps;
- the ego exists, is a vehicle, and is valid for at least `MIN_EGO_VALID_S` (2 s) in total; its
  logged path may be short (a waiting ego is a legitimate task), so no minimum distance is asked;
- every valid sample of every track is finite, |x|, |y| <= 1e7 m, |v| <= 150 m/s, sizes >= 0;
- lane, road-edge, road-line and area points are finite and within 1e7 m; lane widths finite > 0;
- at least one usable lane: carries cars, >= 2 points, >= 1 m long.

Screening (`screen_reason`, separate because a parked ego is readable data, just no driving task):
the ego's logged path must be at least `MIN_EGO_PATH_M` (5 m); `net.screening` adds routability.
"""

from __future__ import annotations

import math

import numpy as np

from ._common import ABSURD_COORDINATE_M, MIN_EGO_PATH_M
from .errors import ScenarioError
from .model import ObjectType, Scenario

MIN_EGO_VALID_S = 2.0
MAX_SPEED_MPS = 150.0
MIN_USABLE_LANE_M = 1.0


def validate_scenario(s: Scenario) -> Scenario:
    """Return `s` unchanged if drivable, else raise ScenarioError(path, field, reason)."""
    path = s.source_path or s.scenario_id
    if not (isinstance(s.dt_s, (int, float)) and math.isfinite(s.dt_s) and 0 < s.dt_s <= 1.0):
        raise ScenarioError(path, "dt_s", f"time step {s.dt_s!r} s is not in (0, 1]")
    if not s.tracks:
        raise ScenarioError(path, "tracks", "no tracks")
    steps = s.num_steps
    if steps < 2:
        raise ScenarioError(path, "tracks", f"only {steps} step(s)")
    ids = set()
    for t in s.tracks:
        field = f"tracks[{t.id}]"
        if t.id in ids:
            raise ScenarioError(path, field, "duplicate track id")
        ids.add(t.id)
        for name in ("x", "y", "heading", "vx", "vy", "valid", "length", "width"):
            if getattr(t, name).shape != (steps,):
                raise ScenarioError(path, f"{field}.{name}", f"has {getattr(t, name).shape[0]} steps, expected {steps}")
        v = t.valid
        for name in ("x", "y", "heading", "vx", "vy", "length", "width"):
            bad = ~np.isfinite(getattr(t, name)[v])
            if bad.any():
                raise ScenarioError(path, f"{field}.{name}", f"non-finite value at step {int(np.flatnonzero(v)[bad][0])}")
        for name in ("x", "y"):
            a = getattr(t, name)[v]
            if a.size and np.abs(a).max() > ABSURD_COORDINATE_M:
                raise ScenarioError(path, f"{field}.{name}", f"absurd coordinate {float(a[np.argmax(np.abs(a))]):.6g} m")
        speed = np.hypot(t.vx[v], t.vy[v])
        if speed.size and speed.max() > MAX_SPEED_MPS:
            raise ScenarioError(path, f"{field}.velocity", f"absurd speed {float(speed.max()):.6g} m/s")
        for name in ("length", "width"):
            a = getattr(t, name)[v]
            if a.size and a.min() < 0:
                raise ScenarioError(path, f"{field}.{name}", f"negative size {float(a.min()):.6g} m")

    if s.ego_id not in ids:
        raise ScenarioError(path, "ego_id", f"missing ego: no track {s.ego_id!r}")
    ego = s.ego
    if ego.object_type is not ObjectType.VEHICLE:
        raise ScenarioError(path, "ego_id", f"ego {ego.id!r} is a {ego.object_type.value}, not a vehicle")
    n_valid = int(ego.valid.sum())
    if n_valid == 0:
        raise ScenarioError(path, f"tracks[{ego.id}].valid", "ego is never valid")
    if (n_valid - 1) * s.dt_s < MIN_EGO_VALID_S - 1e-9:
        raise ScenarioError(path, f"tracks[{ego.id}].valid",
                            f"ego valid for {(n_valid - 1) * s.dt_s:.2f} s, need >= {MIN_EGO_VALID_S} s")

    m = s.map
    for group, items in (("road_edges", m.road_edges), ("road_lines", m.road_lines), ("crosswalks", m.crosswalks),
                         ("other_areas", m.other_areas)):
        for p in items:
            _check_points(path, f"map.{group}[{p.id}]", p.points)
    usable = 0
    for lane in m.lanes:
        field = f"map.lanes[{lane.id}]"
        _check_points(path, f"{field}.centerline", lane.centerline)
        if lane.width.shape != (len(lane.centerline),):
            raise ScenarioError(path, f"{field}.width", f"{lane.width.shape[0]} widths for {len(lane.centerline)} points")
        if lane.width.size and not (np.isfinite(lane.width).all() and lane.width.min() > 0):
            raise ScenarioError(path, f"{field}.width", "width must be finite and > 0")
        if not (math.isfinite(lane.speed_limit_mps) and lane.speed_limit_mps > 0):
            raise ScenarioError(path, f"{field}.speed_limit_mps", f"bad speed limit {lane.speed_limit_mps!r}")
        if lane.polygon is not None:
            _check_points(path, f"{field}.polygon", lane.polygon)
        if lane.lane_type.carries_cars and len(lane.centerline) >= 2 and lane.length_m >= MIN_USABLE_LANE_M:
            usable += 1
    if usable == 0:
        raise ScenarioError(path, "map.lanes", "no usable lanes (none carries cars with >= 2 points over >= 1 m)")
    return s


def _check_points(path: str, field: str, pts: np.ndarray) -> None:
    if not np.isfinite(pts).all():
        raise ScenarioError(path, field, "non-finite coordinate")
    if pts.size and np.abs(pts).max() > ABSURD_COORDINATE_M:
        raise ScenarioError(path, field, f"absurd coordinate {float(np.abs(pts).max()):.6g} m")


def screen_reason(s: Scenario) -> str | None:
    """One line `PATH: FIELD: reason` when the scenario is no driving task (parked ego), else None."""
    path = s.source_path or s.scenario_id
    length = s.ego.path_length_m()
    if length < MIN_EGO_PATH_M:
        return str(ScenarioError(path, f"tracks[{s.ego_id}]",
                                 f"parked ego: logged path {length:.1f} m < {MIN_EGO_PATH_M:g} m (no driving task)"))
    return None
