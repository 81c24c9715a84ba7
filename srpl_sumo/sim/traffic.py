"""Background traffic around the ego: replayed from the log, or reactive in SUMO.

`replay`: every object follows its log exactly (nothing but the ego is in SUMO).
`reactive`: routed moving vehicles drive their matched routes in SUMO from their depart step, with
the IDM of vType `bg`; each step they are asked for their logged speed with `setSpeed`, which under
SUMO's default speed mode is capped by the car-following safe speed, so they still brake for what is
ahead of them, the ego included; as SUMO sees the ego on one lane only, the command is also capped for
vehicles that have any part of the ego's footprint ahead in their path (`_brake_for_ego`), and each
vehicle's speed factor is lifted so that the map's speed limit does not hold a faster logged driver back.
Parked, unrouted and non-vehicle objects are replayed.
Objects appear and disappear with their log validity; reactive vehicles leave at their arrival step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..scenario.model import ObjectType, Scenario
from .geometry import box_corners, boxes_overlap
from .session import SumoSession, TraCIException

TRAFFIC_MODES = ("replay", "reactive")

KIND_VEHICLE, KIND_HUMAN, KIND_OBJECT = 0, 1, 2
"""Object classes for crash bookkeeping: vehicles, pedestrians and cyclists, static objects."""

_KIND_OF = {ObjectType.VEHICLE: KIND_VEHICLE, ObjectType.PEDESTRIAN: KIND_HUMAN, ObjectType.CYCLIST: KIND_HUMAN,
            ObjectType.OTHER: KIND_OBJECT}

_VAR_POSITION = 0x42
_VAR_ANGLE = 0x43
_VAR_SPEED = 0x40
_LANE_CHANGE_STRATEGIC_ONLY = 0b000000000001
_SPEED_MODE_FOLLOW_LOG = 0b00111
"""Safe speed (car following), acceleration and deceleration limits on; junction right of way and red
lights off: the log already holds when each vehicle crossed, SUMO's own yielding only adds drift."""
POSITION_GAIN_PER_S = 1.0
"""Reactive guidance: commanded speed = logged speed + gain x (logged - SUMO position along the heading)."""
MAX_CORRECTION_MPS = 5.0
SPEED_CAP_REFERENCE_MPS = 10.0
"""Lane speed the speed factor is sized against (below the network's speed floor, so the cap is never hit)."""
EGO_LOOKAHEAD_M = 25.0
"""Reactive vehicles see the ego when any part of its footprint lies ahead within this distance (or
their stopping distance, when longer)..."""
EGO_LATERAL_MARGIN_M = 0.3
"""...and within their own half width plus this of their heading line (the lanes they sweep), so a
vehicle behind an ego straddling two lanes, or one merging towards it, brakes for it too."""
CONTACT_MARGIN_M = 0.3
"""A reactive vehicle within this of the ego, where its logged self is not, is handed back to the log."""
EGO_BRAKE_MPS2 = 4.0
EGO_MIN_GAP_M = 2.0
"""Their speed is capped so that, one step on, braking at EGO_BRAKE_MPS2 stops them EGO_MIN_GAP_M short of
the ego (a kinematic limit: SUMO's car following does the same, but only on the ego's matched lane)."""
SPAWN_AHEAD_M = 8.0
SPAWN_BESIDE_M = 2.0
"""MetaDrive's spawn rule (`ScenarioTrafficManager.GENERATION_FORWARD_CONSTRAINT` / `_SIDE_CONSTRAINT`): a logged
vehicle whose centre lies within SPAWN_AHEAD_M ahead or behind and SPAWN_BESIDE_M beside the ego's centre, in
the ego's frame, is not put in the scene; it is tried again every step."""


@dataclass(frozen=True)
class ObjectFrame:
    """Every object present at one step: oriented boxes and their class."""

    corners: np.ndarray
    """(N, 4, 2) box corners."""
    kind: np.ndarray
    """(N,) int: KIND_VEHICLE / KIND_HUMAN / KIND_OBJECT."""
    speed_mps: np.ndarray
    """(N,) speed (logged for replayed objects, SUMO's for reactive ones)."""
    rows: np.ndarray | None = None
    """(N,) int: each box's row in `LoggedObjects` (its track), or None where not known. The metadrive
    observation reads it to give each object the body MetaDrive gives its class (`env.metadrive_obs`)."""


class LoggedObjects:
    """The non-ego tracks of a scenario as (K, T) arrays, with footprints precomputed once per scenario."""

    def __init__(self, scenario: Scenario) -> None:
        tracks = [t for t in scenario.tracks if t.id != scenario.ego_id]
        self.ids = [t.id for t in tracks]
        self.index = {tid: i for i, tid in enumerate(self.ids)}
        self.num_steps = scenario.num_steps
        k, steps = len(tracks), self.num_steps
        if k:
            self.valid = np.stack([t.valid for t in tracks])
            x = np.stack([t.x for t in tracks])
            y = np.stack([t.y for t in tracks])
            h = np.stack([t.heading for t in tracks])
            self.speed = np.stack([t.speed for t in tracks])
            length = np.stack([np.where(t.valid, t.length, 0.0) for t in tracks])
            width = np.stack([np.where(t.valid, t.width, 0.0) for t in tracks])
        else:
            self.valid = np.zeros((0, steps), bool)
            x = y = h = self.speed = length = width = np.zeros((0, steps))
        length = np.where(self.valid & (length > 0.1), length, 0.5)
        width = np.where(self.valid & (width > 0.1), width, 0.5)
        self.valid = self.valid & np.isfinite(x) & np.isfinite(y) & np.isfinite(h)
        x, y, h = (np.where(self.valid, a, 0.0) for a in (x, y, h))
        self.kind = np.array([_KIND_OF.get(t.object_type, KIND_OBJECT) for t in tracks], dtype=np.int64)
        self.mean_length_m = np.array([t.mean_length_m() or 4.5 for t in tracks])
        self.mean_width_m = np.array([t.mean_width_m() or 1.9 for t in tracks])
        self.corners = box_corners(x.ravel(), y.ravel(), h.ravel(), length.ravel(), width.ravel()).reshape(k, steps, 4, 2)
        self.guide_speed = _forward_fill(self.speed, self.valid)
        top = np.where(self.valid, self.speed, 0.0).max(axis=1) if k else np.zeros(0)
        self.speed_factor = np.maximum(1.0, (top + MAX_CORRECTION_MPS) / SPEED_CAP_REFERENCE_MPS)
        """SUMO caps a vehicle at lane speed x speedFactor: lifted so that a logged driver faster than the
        map's (often default) limit keeps its logged speed; the commanded speed still rules."""
        self.front_x = x + 0.5 * length * np.cos(h)  # logged front bumper (SUMO's reference point)
        self.front_y = y + 0.5 * length * np.sin(h)
        self.all_rows = np.arange(k)

    def frame(self, step: int, rows: np.ndarray) -> ObjectFrame:
        """The replayed objects among `rows` that are valid at `step` (none after the log ends)."""
        if step >= self.num_steps or len(rows) == 0:
            return ObjectFrame(np.zeros((0, 4, 2)), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        rows = rows[self.valid[rows, step]]
        return ObjectFrame(self.corners[rows, step], self.kind[rows], self.speed[rows, step], rows)


def _forward_fill(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Each row's last valid value at every step (its first valid value before it appears)."""
    k, steps = values.shape
    if k == 0:
        return np.zeros((0, steps))
    cols = np.arange(steps)[None, :]
    last = np.maximum.accumulate(np.where(valid, cols, 0), axis=1)
    first = valid.argmax(axis=1)[:, None]
    rows = np.arange(k)[:, None]
    out = np.where(cols < first, values[rows, first], values[rows, last])
    return np.where(valid.any(axis=1)[:, None], np.nan_to_num(out), 0.0)


@dataclass(frozen=True)
class ReactivePlan:
    """A routed moving vehicle as SUMO drives it (from the network stage's VehiclePlan)."""

    row: int
    vehicle_id: str
    route_id: str
    depart_step: int
    arrival_step: int
    depart_lane: str
    depart_pos_m: float | None


def reactive_plans(objects: LoggedObjects, plans: Sequence[object]) -> list[ReactivePlan]:
    """The plans that SUMO drives in reactive mode: moving vehicles with a route."""
    out = []
    for p in plans:
        track_id = str(getattr(p, "track_id"))
        row = objects.index.get(track_id)
        if row is None or objects.kind[row] != KIND_VEHICLE:
            continue
        if getattr(p, "kind", "moving") != "moving" or not getattr(p, "route_id", None):
            continue
        valid_steps = np.flatnonzero(objects.valid[row])
        if len(valid_steps) == 0:
            continue
        depart = int(getattr(p, "depart_step", valid_steps[0]) or 0)
        arrival = getattr(p, "arrival_step", None)
        arrival = int(valid_steps[-1]) if arrival is None else int(arrival)
        lane = getattr(p, "depart_lane_id", None)
        pos = getattr(p, "depart_pos_m", None)
        out.append(ReactivePlan(row, f"bg.{track_id}", str(p.route_id), depart, arrival,
                                str(lane) if lane else "first", None if pos is None else float(pos)))
    return out


class BackgroundTraffic:
    """Steps the background objects of one episode and reports every object present."""

    def __init__(self, objects: LoggedObjects, plans: Sequence[ReactivePlan], mode: str,
                 spawn_filter: bool = False) -> None:
        if mode not in TRAFFIC_MODES:
            raise ValueError(f"traffic: must be one of {TRAFFIC_MODES}, got {mode!r}")
        self.objects = objects
        self.mode = mode
        self.spawn_filter = bool(spawn_filter)
        self._shown = np.zeros(len(objects.ids), dtype=bool)
        """With `spawn_filter`: the replayed objects in the scene now (`admit`)."""
        self.plans = list(plans) if mode == "reactive" else []
        reactive_rows = np.array([p.row for p in self.plans], dtype=np.int64)
        self._replay_mask = np.ones(len(objects.ids), dtype=bool)
        self._replay_mask[reactive_rows] = False
        self.replay_rows = np.flatnonzero(self._replay_mask)
        self.fallback_rows: list[int] = []
        self.handed_over = 0
        """Reactive vehicles handed back to the log for a contact with the ego the log does not show."""
        self._subscribed: set[str] = set()
        self._pending: dict[str, int] = {}
        self._last_rows = np.zeros(0, dtype=np.int64)
        self._last_front = np.zeros((0, 2))
        self._last_heading = np.zeros(0)
        self._last_speed = np.zeros(0)
        self._by_depart: dict[int, list[ReactivePlan]] = {}
        self._by_arrival: dict[int, list[ReactivePlan]] = {}
        for p in self.plans:
            self._by_depart.setdefault(p.depart_step, []).append(p)
            self._by_arrival.setdefault(p.arrival_step + 1, []).append(p)
        self._row_of = {p.vehicle_id: p.row for p in self.plans}
        self._active: dict[str, int] = {}
        self._lane_speed: dict[str, float] = {}
        self.sumo = None
        self._ego: SumoEgo | None = None
        self._dt = 0.1

    def start(self, session: SumoSession, ego: SumoEgo | None = None) -> None:
        """Insert the vehicles that depart at step 0 (call right after the scenario is loaded).
        `ego`: the ego's stand-in, whose footprint reactive vehicles brake for on every lane."""
        self.sumo = session.sumo
        self._ego = ego
        self._dt = float(session.options.step_length_s)
        self._active.clear()
        self._subscribed.clear()
        self._pending.clear()
        for step in [s for s in self._by_depart if s <= 0]:
            for p in self._by_depart[step]:
                self._insert(p, 0)

    def before_step(self, next_step: int) -> None:
        """Add, remove and guide SUMO vehicles so that after the coming SUMO step they are at `next_step`."""
        if not self.plans:
            return
        for p in self._by_depart.get(next_step, ()):
            self._insert(p, next_step)
        for p in self._by_arrival.get(next_step, ()):
            self._remove(p.vehicle_id)
        if next_step >= self.objects.num_steps:
            for vid in list(self._active):
                self._remove(vid)
            return
        vehicle = self.sumo.vehicle
        o = self.objects
        guide = o.guide_speed[:, next_step].copy()
        if len(self._last_rows):  # close the gap to the logged position along the heading (P control)
            r = self._last_rows
            along = ((o.front_x[r, next_step] - self._last_front[:, 0]) * np.cos(self._last_heading)
                     + (o.front_y[r, next_step] - self._last_front[:, 1]) * np.sin(self._last_heading))
            correction = np.minimum(np.maximum(POSITION_GAIN_PER_S * along, -MAX_CORRECTION_MPS), MAX_CORRECTION_MPS)
            guide[r] = np.where(o.valid[r, next_step], np.maximum(guide[r] + correction, 0.0), guide[r])
        if self._ego is not None and self._ego.pose is not None and len(self._last_rows):
            self._brake_for_ego(guide)
        lost = []
        speeds = guide.tolist()  # Python floats: no numpy scalar per call
        for vid, row in self._active.items():
            try:
                vehicle.setSpeed(vid, speeds[row])
            except TraCIException:  # arrived at its route's end, or refused at insertion
                lost.append(vid)
        for vid in lost:
            self._lose(vid)

    def _brake_for_ego(self, guide: np.ndarray) -> None:
        """Cap the commanded speed of each reactive vehicle that has the ego's footprint ahead in its
        path (SUMO's car following sees the ego only on the one lane it is matched to)."""
        x, y, h, length, width = self._ego.pose
        dt, b = self._dt, EGO_BRAKE_MPS2
        d = (x, y) - self._last_front
        top = float(self._last_speed.max())
        far = max(EGO_LOOKAHEAD_M, top * top * (0.5 / b) + EGO_MIN_GAP_M + 2.0 * top * dt) + 0.5 * (length + width)
        near = np.flatnonzero(np.einsum("ij,ij->i", d, d) < far * far)  # cheap cull: most vehicles are far
        if len(near) == 0:
            return
        # the few near vehicles in plain floats: a dozen numpy calls would cost more than the arithmetic
        rows = self._last_rows[near]
        for row, v, hv, (dx, dy), half in zip(rows.tolist(), self._last_speed[near].tolist(),
                                             self._last_heading[near].tolist(), d[near].tolist(),
                                             self.objects.mean_width_m[rows].tolist()):
            reach = max(EGO_LOOKAHEAD_M, v * v * (0.5 / b) + EGO_MIN_GAP_M + 2.0 * v * dt)
            c, sn = math.cos(hv), math.sin(hv)
            lon = dx * c + dy * sn  # the ego's centre in the vehicle's frame (front bumper origin)
            lat = dy * c - dx * sn
            rc, rs = abs(math.cos(h - hv)), abs(math.sin(h - hv))
            ext_lon = 0.5 * (length * rc + width * rs)  # the ego box's half extents along / across it
            ext_lat = 0.5 * (length * rs + width * rc)
            gap = lon - ext_lon - v * dt  # the positions are one SUMO step old
            if lon + ext_lon > 0 and gap < reach and abs(lat) <= 0.5 * half + EGO_LATERAL_MARGIN_M + ext_lat:
                g = max(gap - EGO_MIN_GAP_M, 0.0)  # the speed that still stops EGO_MIN_GAP_M short one step on
                guide[row] = min(guide[row], -b * dt + math.sqrt((b * dt) ** 2 + 2.0 * b * g))

    def _insert(self, p: ReactivePlan, step: int) -> None:
        vehicle = self.sumo.vehicle
        speed = float(self.objects.guide_speed[p.row, min(step, self.objects.num_steps - 1)])
        if p.depart_lane != "first":
            limit = self._lane_speed.get(p.depart_lane)
            if limit is None:
                try:
                    limit = self.sumo.lane.getMaxSpeed(p.depart_lane)
                except TraCIException:
                    limit = speed
                self._lane_speed[p.depart_lane] = limit
            speed = min(speed, 0.99 * limit)
        lane = p.depart_lane.rsplit("_", 1)[-1] if p.depart_lane != "first" else "first"
        try:
            vehicle.add(p.vehicle_id, p.route_id, typeID="bg", depart="now", departLane=lane,
                        departPos="base" if p.depart_pos_m is None else repr(max(p.depart_pos_m, 0.0)),
                        departSpeed=repr(max(speed, 0.0)))
            vehicle.setLength(p.vehicle_id, float(self.objects.mean_length_m[p.row]))
            vehicle.setWidth(p.vehicle_id, float(self.objects.mean_width_m[p.row]))
            vehicle.setLaneChangeMode(p.vehicle_id, _LANE_CHANGE_STRATEGIC_ONLY)
            vehicle.setSpeedMode(p.vehicle_id, _SPEED_MODE_FOLLOW_LOG)
        except TraCIException:
            self._fall_back(p.row)
            return
        self._active[p.vehicle_id] = p.row
        self._pending[p.vehicle_id] = step

    def _lose(self, vid: str) -> None:
        """A vehicle SUMO no longer knows: after its route's end it is gone; refused at insertion, it is replayed."""
        row = self._active.pop(vid)
        self._pending.pop(vid, None)
        if vid in self._subscribed:
            self._subscribed.discard(vid)
        else:
            self._fall_back(row)

    def _fall_back(self, row: int) -> None:
        self.fallback_rows.append(row)
        self._replay_mask[row] = True
        self.replay_rows = np.flatnonzero(self._replay_mask)

    def _remove(self, vid: str) -> None:
        if self._active.pop(vid, None) is None:
            return
        try:
            if vid in self._subscribed:
                self.sumo.vehicle.unsubscribe(vid)
            self.sumo.vehicle.remove(vid)
        except TraCIException:
            pass  # already arrived at its route's end
        self._subscribed.discard(vid)

    def admit(self, step: int, ego_x: float, ego_y: float, ego_heading: float) -> None:
        """MetaDrive's spawn rule for the replayed objects at `step` (a no-op without `spawn_filter`): an object
        in the scene stays while its log is valid (leaving at a gap, to be admitted again); one not in it
        enters at its first valid step, unless it is a vehicle whose logged centre lies within
        SPAWN_AHEAD_M / SPAWN_BESIDE_M of the ego's centre in the ego's frame (`ego_heading`, radians): then
        it is tried again next step. Pedestrians, cyclists and other objects are never held back. Call once
        per step, with the ego's pose at that step, before `frame`."""
        if not self.spawn_filter:
            return
        o = self.objects
        if step >= o.num_steps:
            self._shown[:] = False
            return
        valid = o.valid[:, step] & self._replay_mask
        shown = self._shown & valid
        new = np.flatnonzero(valid & ~shown)
        if len(new):
            centre = o.corners[new, step].mean(axis=1)
            dx, dy = centre[:, 0] - ego_x, centre[:, 1] - ego_y
            c, sn = math.cos(ego_heading), math.sin(ego_heading)
            near = (np.abs(dx * c + dy * sn) < SPAWN_AHEAD_M) & (np.abs(dy * c - dx * sn) < SPAWN_BESIDE_M)
            shown[new[~(near & (o.kind[new] == KIND_VEHICLE))]] = True
        self._shown = shown

    def frame(self, step: int) -> ObjectFrame:
        """Every object present now: replayed ones from the log (with `spawn_filter`, those `admit` let in),
        reactive ones from SUMO's subscriptions."""
        if self._pending:  # subscribe only once inserted: a vehicle refused at insertion breaks subscriptions
            for vid in self.sumo.simulation.getDepartedIDList():
                if self._pending.pop(vid, None) is not None:
                    self.sumo.vehicle.setSpeedFactor(vid, float(self.objects.speed_factor[self._row_of[vid]]))
                    self.sumo.vehicle.subscribe(vid, [_VAR_POSITION, _VAR_ANGLE, _VAR_SPEED])
                    self._subscribed.add(vid)
            for vid in list(self._pending):  # not inserted at its step (blocked): replay it instead
                self._pending.pop(vid)
                self._remove(vid)
                self._fall_back(self._row_of[vid])
        rows = self.replay_rows[self._shown[self.replay_rows]] if self.spawn_filter else self.replay_rows
        replay = self.objects.frame(step, rows)
        if not self._subscribed:
            return replay
        rows_list, values_list, vids = [], [], []
        subscribed, active = self._subscribed, self._active
        for vid, r in self.sumo.vehicle.getAllSubscriptionResults().items():  # one read for all vehicles
            pos = r.get(_VAR_POSITION)
            if pos is None or vid not in subscribed or pos[0] < -1e9:  # -1e9: off the network
                continue
            rows_list.append(active[vid])
            vids.append(vid)
            values_list.append((pos[0], pos[1], r[_VAR_ANGLE], r[_VAR_SPEED]))
        if not rows_list:
            return replay
        rows = np.array(rows_list, dtype=np.int64)
        values = np.array(values_list)
        heading = np.radians(90.0 - values[:, 2])
        self._last_rows, self._last_front, self._last_heading = rows, values[:, :2], heading
        self._last_speed = values[:, 3]
        length = self.objects.mean_length_m[rows]
        cx = values[:, 0] - 0.5 * length * np.cos(heading)
        cy = values[:, 1] - 0.5 * length * np.sin(heading)
        corners = box_corners(cx, cy, heading, length, self.objects.mean_width_m[rows])
        if self._hand_over_contacts(step, rows, vids, cx, cy, corners):
            return self.frame(step)  # once more, the handed-over vehicles now replayed
        return ObjectFrame(np.concatenate([replay.corners, corners]),
                           np.concatenate([replay.kind, self.objects.kind[rows]]),
                           np.concatenate([replay.speed_mps, values[:, 3]]),
                           None if replay.rows is None else np.concatenate([replay.rows, rows]))

    def _hand_over_contacts(self, step: int, rows: np.ndarray, vids: list[str], cx: np.ndarray, cy: np.ndarray,
                            corners: np.ndarray) -> bool:
        """Reactive vehicles whose SUMO box (grown by CONTACT_MARGIN_M a side) touches the ego's while their
        logged box does not are handed back to the log: SUMO's drift from the log (a departure off the
        logged spot, a lane the logged driver straddled) must not drive into a driver where the log shows
        no contact. True when any was handed over."""
        pose = self._ego.pose if self._ego is not None else None
        if pose is None or step >= self.objects.num_steps:
            return False
        x, y, h, length_m, width_m = pose
        near = np.flatnonzero(np.hypot(cx - x, cy - y) < 0.5 * (length_m + self.objects.mean_length_m[rows]) + 2.0)
        if len(near) == 0:
            return False
        m = CONTACT_MARGIN_M
        ego = box_corners(x, y, h, length_m + 2 * m, width_m + 2 * m)[0]
        touching = near[boxes_overlap(ego, corners[near])]
        if len(touching) == 0:
            return False
        logged = self.objects.corners[rows[touching], step]
        in_log = boxes_overlap(ego, logged) & self.objects.valid[rows[touching], step]
        handed = [int(k) for k in touching[~in_log]]
        for k in handed:
            self._remove(vids[k])
            self._fall_back(int(rows[k]))
            self._shown[int(rows[k])] = True
            self.handed_over += 1
        return bool(handed)

    @property
    def num_active(self) -> int:
        return len(self._active)


def front_bumper(x: float, y: float, heading: float, length_m: float) -> tuple[float, float, float]:
    """SUMO's reference point (front bumper centre) and SUMO angle (degrees, clockwise from north)."""
    return (x + 0.5 * length_m * math.cos(heading), y + 0.5 * length_m * math.sin(heading),
            (90.0 - math.degrees(heading)) % 360.0)


EGO_VEHICLE_ID = "__ego__"
_EGO_ROUTE_FALLBACK = "__ego_route__"


class SumoEgo:
    """The Python-driven ego's stand-in inside SUMO, so that SUMO vehicles in its lane react to it.

    It is moved each step with `moveToXY(keepRoute=2, matchThreshold=5)` (front bumper); more than
    5 m from any lane SUMO leaves it lane-less, invisible to the traffic. No call that can crash
    libsumo for an off-network vehicle (`getRoadID`) is ever made.
    """

    def __init__(self, session: SumoSession, route_id: str | None, length_m: float, width_m: float) -> None:
        self.sumo = session.sumo
        self.length_m = float(length_m)
        self.width_m = float(width_m)
        self.pose: tuple[float, float, float, float, float] | None = None
        """Last placed centre pose and size (x, y, heading, length, width), for the traffic's braking."""
        self.has_route = bool(route_id)
        self.present = self._add(route_id, width_m)

    def _add(self, route_id: str | None, width_m: float) -> bool:
        sumo = self.sumo
        try:
            if not route_id:
                edges = [e for e in sumo.edge.getIDList() if not e.startswith(":")]
                if not edges:
                    return False
                if _EGO_ROUTE_FALLBACK not in sumo.route.getIDList():  # a warm reset keeps routes
                    sumo.route.add(_EGO_ROUTE_FALLBACK, [edges[0]])
                route_id = _EGO_ROUTE_FALLBACK
            sumo.vehicle.add(EGO_VEHICLE_ID, route_id, typeID="ego", depart="now")
            sumo.vehicle.setLength(EGO_VEHICLE_ID, self.length_m)
            sumo.vehicle.setWidth(EGO_VEHICLE_ID, float(width_m))
            sumo.vehicle.setSpeedMode(EGO_VEHICLE_ID, 0)
            sumo.vehicle.setLaneChangeMode(EGO_VEHICLE_ID, 0)
        except TraCIException:
            return False
        return True

    def place(self, x: float, y: float, heading: float, speed_mps: float, on_route: bool = False) -> None:
        """Put the ego (centre pose) into SUMO for the coming step.

        `on_route`: the ego is known to be close to its logged path, so it is matched onto its own
        route (`keepRoute=1`, ~0.01 ms) instead of onto any lane (`keepRoute=2`, ~0.1-0.6 ms).
        """
        self.pose = (x, y, heading, self.length_m, self.width_m)
        if not self.present:
            return
        fx, fy, angle = front_bumper(x, y, heading, self.length_m)
        keep_route = 1 if (on_route and self.has_route) else 2
        try:
            self.sumo.vehicle.moveToXY(EGO_VEHICLE_ID, "", 0, fx, fy, angle, keepRoute=keep_route, matchThreshold=5)
            self.sumo.vehicle.setSpeed(EGO_VEHICLE_ID, speed_mps)
        except TraCIException:
            pass  # SUMO could not place it: it stays where it was for one step

    def lane_id(self) -> str:
        """SUMO lane of the ego ("" off the network): the safe query for off-network vehicles."""
        if not self.present:
            return ""
        try:
            return self.sumo.vehicle.getLaneID(EGO_VEHICLE_ID)
        except TraCIException:
            return ""
