"""The one scenario representation every reader produces and every later stage consumes.

Units: metres, seconds, radians (heading counter-clockwise from +x, as in WOMD/ScenarioNet).
All arrays are read-only numpy arrays so a `Scenario` can be shared between stages without copies
being defensive; derive a changed scenario with `dataclasses.replace` or `Scenario.with_ego`.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from enum import Enum
from typing import Mapping

import numpy as np


class ObjectType(str, Enum):
    VEHICLE = "vehicle"
    PEDESTRIAN = "pedestrian"
    CYCLIST = "cyclist"
    OTHER = "other"  # cones, barriers, unknown: static obstacles for lidar and collision


class LaneType(str, Enum):
    SURFACE_STREET = "surface_street"
    FREEWAY = "freeway"
    BIKE = "bike"
    UNKNOWN = "unknown"

    @property
    def carries_cars(self) -> bool:
        return self is not LaneType.BIKE


def _frozen(a: np.ndarray, dtype: type | np.dtype) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Lane:
    """A lane centreline with per-point width; topology by lane id (entry = predecessors)."""

    id: str
    centerline: np.ndarray  # (N, 2) float64
    width: np.ndarray  # (N,) float64, metres, full lane width
    speed_limit_mps: float
    lane_type: LaneType = LaneType.SURFACE_STREET
    entry_lanes: tuple[str, ...] = ()
    exit_lanes: tuple[str, ...] = ()
    left_neighbors: tuple[str, ...] = ()
    right_neighbors: tuple[str, ...] = ()
    is_intersection: bool = False
    polygon: np.ndarray | None = None  # (K, 2) lane surface outline where the data gives one
    has_connectivity: bool = True  # False: entry/exit must be inferred from geometry

    def __post_init__(self) -> None:
        object.__setattr__(self, "centerline", _frozen(self.centerline, np.float64).reshape(-1, 2))
        object.__setattr__(self, "width", _frozen(self.width, np.float64).reshape(-1))
        if self.polygon is not None:
            object.__setattr__(self, "polygon", _frozen(self.polygon, np.float64).reshape(-1, 2))

    @property
    def length_m(self) -> float:
        d = np.diff(self.centerline, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Lane) and _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class Polyline:
    """A road edge, road line or crosswalk/speed-bump outline. `kind` keeps the source's type name."""

    id: str
    kind: str
    points: np.ndarray  # (N, 2) float64

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _frozen(self.points, np.float64).reshape(-1, 2))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Polyline) and _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class MapData:
    lanes: tuple[Lane, ...] = ()
    road_edges: tuple[Polyline, ...] = ()
    road_lines: tuple[Polyline, ...] = ()
    crosswalks: tuple[Polyline, ...] = ()  # closed outlines
    other_areas: tuple[Polyline, ...] = ()  # driveways, speed bumps: kept for rendering and drivable area

    def lane(self, lane_id: str) -> Lane:
        for lane in self.lanes:
            if lane.id == lane_id:
                return lane
        raise KeyError(lane_id)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MapData) and _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class Track:
    """One logged object over the scenario's T steps; samples where `valid` is False are masked."""

    id: str
    object_type: ObjectType
    x: np.ndarray  # (T,) float64
    y: np.ndarray
    heading: np.ndarray  # radians
    vx: np.ndarray  # m/s
    vy: np.ndarray
    valid: np.ndarray  # (T,) bool
    length: np.ndarray  # (T,) float64, metres
    width: np.ndarray

    def __post_init__(self) -> None:
        for name in ("x", "y", "heading", "vx", "vy", "length", "width"):
            object.__setattr__(self, name, _frozen(getattr(self, name), np.float64).reshape(-1))
        object.__setattr__(self, "valid", _frozen(self.valid, bool).reshape(-1))

    @property
    def num_steps(self) -> int:
        return int(self.x.shape[0])

    @property
    def xy(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=1)

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)

    @property
    def fully_valid(self) -> bool:
        return bool(self.valid.all())

    def path_length_m(self) -> float:
        """Length of the polyline through the valid samples."""
        xy = self.xy[self.valid]
        if len(xy) < 2:
            return 0.0
        d = np.diff(xy, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    def mean_length_m(self) -> float:
        v = self.length[self.valid]
        return float(v.mean()) if v.size else 0.0

    def mean_width_m(self) -> float:
        v = self.width[self.valid]
        return float(v.mean()) if v.size else 0.0

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Track) and _fields_equal(self, other)

    __hash__ = None  # type: ignore[assignment]


MOVING_DISPLACEMENT_M = 2.0
"""A track counts as moving when its valid positions span more than this (used for ego choice)."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A recorded driving scene: map, tracks over T steps of `dt_s`, and the ego (SDC) to control."""

    scenario_id: str
    dataset: str  # "womd", "nuscenes", "nuplan", "synthetic-womd-like", ...
    dt_s: float
    map: MapData
    tracks: tuple[Track, ...]
    ego_id: str
    source_path: str = ""
    ego_chosen_by_rule: bool = False  # True when the file named no ego and one was picked
    traffic_lights: tuple[Mapping[str, object], ...] = ()  # raw per-lane light states, if any
    metadata: Mapping[str, object] = field(default_factory=dict)

    @property
    def num_steps(self) -> int:
        return self.tracks[0].num_steps if self.tracks else 0

    @property
    def duration_s(self) -> float:
        return max(self.num_steps - 1, 0) * self.dt_s

    def track(self, track_id: str) -> Track:
        for t in self.tracks:
            if t.id == track_id:
                return t
        raise KeyError(track_id)

    @property
    def ego(self) -> Track:
        return self.track(self.ego_id)

    def ego_candidates(self) -> list[str]:
        """Ids of fully valid, moving vehicles: each can be the ego of a further driving task."""
        out = []
        for t in self.tracks:
            if t.object_type is ObjectType.VEHICLE and t.fully_valid and _displacement(t) > MOVING_DISPLACEMENT_M:
                out.append(t.id)
        return out

    def other_ego_drives(self, count: int, min_length_m: float = 10.0) -> list[Scenario]:
        """The `count` longest drives (over `min_length_m`) of candidates other than the ego, each as the ego of
        its own copy of the scene: further driving tasks on the same map."""
        others = sorted((t for t in self.ego_candidates() if t != self.ego_id),
                        key=lambda t: -self.track(t).path_length_m())
        return [self.with_ego(t) for t in others if self.track(t).path_length_m() > min_length_m][:count]

    def with_ego(self, track_id: str) -> "Scenario":
        """The same scene with another vehicle as the controlled ego (a new driving task)."""
        from .errors import ScenarioError  # local: errors imports nothing from here

        try:
            t = self.track(track_id)
        except KeyError:
            raise ScenarioError(self.source_path, "ego_id", f"no track with id {track_id!r}") from None
        if t.object_type is not ObjectType.VEHICLE:
            raise ScenarioError(self.source_path, "ego_id", f"track {track_id!r} is a {t.object_type.value}, not a vehicle")
        return dataclasses.replace(
            self,
            ego_id=track_id,
            scenario_id=self.scenario_id if track_id == self.ego_id else f"{self.scenario_id}@{track_id}",
            ego_chosen_by_rule=False,
        )

    def content_hash(self) -> str:
        """Stable hash of everything the network and simulation depend on (not the source path)."""
        h = hashlib.sha256()
        h.update(f"{self.scenario_id}|{self.dataset}|{self.dt_s!r}|{self.ego_id}".encode())
        for lane in self.map.lanes:
            h.update(f"L{lane.id}|{lane.lane_type.value}|{lane.speed_limit_mps!r}|{lane.is_intersection}|".encode())
            h.update(",".join(lane.entry_lanes).encode() + b"|" + ",".join(lane.exit_lanes).encode())
            h.update(",".join(lane.left_neighbors).encode() + b"|" + ",".join(lane.right_neighbors).encode())
            h.update(lane.centerline.tobytes() + lane.width.tobytes())
            if lane.polygon is not None:
                h.update(lane.polygon.tobytes())
        for group in (self.map.road_edges, self.map.road_lines, self.map.crosswalks, self.map.other_areas):
            for p in group:
                h.update(f"P{p.id}|{p.kind}".encode() + p.points.tobytes())
        for t in self.tracks:
            h.update(f"T{t.id}|{t.object_type.value}".encode())
            for a in (t.x, t.y, t.heading, t.vx, t.vy, t.valid, t.length, t.width):
                h.update(a.tobytes())
        return h.hexdigest()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scenario) and _fields_equal(self, other, skip=("source_path", "metadata"))

    __hash__ = None  # type: ignore[assignment]


def _displacement(t: Track) -> float:
    xy = t.xy[t.valid]
    if len(xy) < 2:
        return 0.0
    return float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))


def _fields_equal(a: object, b: object, skip: tuple[str, ...] = ()) -> bool:
    for f in dataclasses.fields(a):  # type: ignore[arg-type]
        if f.name in skip:
            continue
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
            if va is None or vb is None:
                if va is not vb:
                    return False
                continue
            if va.shape != vb.shape or not np.array_equal(va, vb):
                return False
        elif va != vb:
            return False
    return True
