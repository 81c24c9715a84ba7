"""The WOMD `Scenario` proto, written here from the public field numbers (scenario.proto,
map.proto of the Waymo Open Dataset), built at runtime with `google.protobuf` descriptors in a
private pool: no generated code, no protoc.

Project extension fields (numbers >= 1000; readers that do not know them skip them) keep what
WOMD has no field for, so model -> TFRecord -> model is identical:
- `LaneCenter.srpl_width` (1001, full width per point; absent: 3.5 m), `srpl_polygon` (1002, the
  nuScenes lane outline), `srpl_no_connectivity` (1003), `srpl_speed_limit_mps` (1004, exact);
- `srpl_kind` (1001) on road lines/edges/areas when the kind is not a WOMD enum name;
- `ObjectState.srpl_*` doubles (1005-1010) only where a float field cannot hold the value exactly
  (WOMD stores length/width/heading/velocity as float32; nuScenes values are float64);
- `Scenario.srpl_dataset` (1001), `srpl_dt_s` (1002), `srpl_ego_chosen_by_rule` (1003), and id
  tables `srpl_feature_ids`/`srpl_track_ids` (1004/1005) mapping the int ids WOMD requires back
  to non-numeric source ids (nuScenes UUIDs, `ego`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError

from ._common import DEFAULT_DT_S, DEFAULT_LANE_WIDTH_M, DEFAULT_SPEED_LIMIT_MPS, MPH_TO_MPS, light_state
from .errors import ScenarioError
from .model import Lane, LaneType, MapData, ObjectType, Polyline, Scenario, Track

_F = descriptor_pb2.FieldDescriptorProto
_T = {"double": _F.TYPE_DOUBLE, "float": _F.TYPE_FLOAT, "int32": _F.TYPE_INT32, "int64": _F.TYPE_INT64,
      "bool": _F.TYPE_BOOL, "string": _F.TYPE_STRING}

_ENUMS = {
    "Track.ObjectType": ["TYPE_UNSET", "TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST", "TYPE_OTHER"],
    "LaneCenter.LaneType": ["TYPE_UNDEFINED", "TYPE_FREEWAY", "TYPE_SURFACE_STREET", "TYPE_BIKE_LANE"],
    "RoadEdge.RoadEdgeType": ["TYPE_UNKNOWN", "TYPE_ROAD_EDGE_BOUNDARY", "TYPE_ROAD_EDGE_MEDIAN"],
    "RoadLine.RoadLineType": ["TYPE_UNKNOWN", "TYPE_BROKEN_SINGLE_WHITE", "TYPE_SOLID_SINGLE_WHITE",
                              "TYPE_SOLID_DOUBLE_WHITE", "TYPE_BROKEN_SINGLE_YELLOW", "TYPE_BROKEN_DOUBLE_YELLOW",
                              "TYPE_SOLID_SINGLE_YELLOW", "TYPE_SOLID_DOUBLE_YELLOW", "TYPE_PASSING_DOUBLE_YELLOW"],
    "TrafficSignalLaneState.State": ["LANE_STATE_UNKNOWN", "LANE_STATE_ARROW_STOP", "LANE_STATE_ARROW_CAUTION",
                                     "LANE_STATE_ARROW_GO", "LANE_STATE_STOP", "LANE_STATE_CAUTION",
                                     "LANE_STATE_GO", "LANE_STATE_FLASHING_STOP", "LANE_STATE_FLASHING_CAUTION"],
}

# message -> [(field, number, type or message/enum name, repeated, packed)]
_MESSAGES = {
    "MapPoint": [("x", 1, "double", 0, 0), ("y", 2, "double", 0, 0), ("z", 3, "double", 0, 0)],
    "BoundarySegment": [("lane_start_index", 1, "int32", 0, 0), ("lane_end_index", 2, "int32", 0, 0),
                        ("boundary_feature_id", 3, "int64", 0, 0), ("boundary_type", 4, "RoadLine.RoadLineType", 0, 0)],
    "LaneNeighbor": [("feature_id", 1, "int64", 0, 0), ("self_start_index", 2, "int32", 0, 0),
                     ("self_end_index", 3, "int32", 0, 0), ("neighbor_start_index", 4, "int32", 0, 0),
                     ("neighbor_end_index", 5, "int32", 0, 0), ("boundaries", 6, "BoundarySegment", 1, 0)],
    "LaneCenter": [("speed_limit_mph", 1, "double", 0, 0), ("type", 2, "LaneCenter.LaneType", 0, 0),
                   ("interpolating", 3, "bool", 0, 0), ("polyline", 8, "MapPoint", 1, 0),
                   ("entry_lanes", 9, "int64", 1, 1), ("exit_lanes", 10, "int64", 1, 1),
                   ("left_neighbors", 11, "LaneNeighbor", 1, 0), ("right_neighbors", 12, "LaneNeighbor", 1, 0),
                   ("left_boundaries", 13, "BoundarySegment", 1, 0), ("right_boundaries", 14, "BoundarySegment", 1, 0),
                   ("srpl_width", 1001, "double", 1, 1), ("srpl_polygon", 1002, "MapPoint", 1, 0),
                   ("srpl_no_connectivity", 1003, "bool", 0, 0), ("srpl_speed_limit_mps", 1004, "double", 0, 0)],
    "RoadEdge": [("type", 1, "RoadEdge.RoadEdgeType", 0, 0), ("polyline", 2, "MapPoint", 1, 0),
                 ("srpl_kind", 1001, "string", 0, 0)],
    "RoadLine": [("type", 1, "RoadLine.RoadLineType", 0, 0), ("polyline", 2, "MapPoint", 1, 0),
                 ("srpl_kind", 1001, "string", 0, 0)],
    "StopSign": [("lane", 1, "int64", 1, 1), ("position", 2, "MapPoint", 0, 0)],
    "Crosswalk": [("polygon", 1, "MapPoint", 1, 0), ("srpl_kind", 1001, "string", 0, 0)],
    "SpeedBump": [("polygon", 1, "MapPoint", 1, 0), ("srpl_kind", 1001, "string", 0, 0)],
    "Driveway": [("polygon", 1, "MapPoint", 1, 0), ("srpl_kind", 1001, "string", 0, 0)],
    "MapFeature": [("id", 1, "int64", 0, 0), ("lane", 3, "LaneCenter", 0, 0), ("road_line", 4, "RoadLine", 0, 0),
                   ("road_edge", 5, "RoadEdge", 0, 0), ("stop_sign", 7, "StopSign", 0, 0),
                   ("crosswalk", 8, "Crosswalk", 0, 0), ("speed_bump", 9, "SpeedBump", 0, 0),
                   ("driveway", 10, "Driveway", 0, 0)],
    "ObjectState": [("center_x", 2, "double", 0, 0), ("center_y", 3, "double", 0, 0), ("center_z", 4, "double", 0, 0),
                    ("length", 5, "float", 0, 0), ("width", 6, "float", 0, 0), ("height", 7, "float", 0, 0),
                    ("heading", 8, "float", 0, 0), ("velocity_x", 9, "float", 0, 0), ("velocity_y", 10, "float", 0, 0),
                    ("valid", 11, "bool", 0, 0), ("srpl_length", 1005, "double", 0, 0),
                    ("srpl_width", 1006, "double", 0, 0), ("srpl_heading", 1008, "double", 0, 0),
                    ("srpl_velocity_x", 1009, "double", 0, 0), ("srpl_velocity_y", 1010, "double", 0, 0)],
    "Track": [("id", 1, "int32", 0, 0), ("object_type", 2, "Track.ObjectType", 0, 0), ("states", 3, "ObjectState", 1, 0)],
    "TrafficSignalLaneState": [("lane", 1, "int64", 0, 0), ("state", 2, "TrafficSignalLaneState.State", 0, 0),
                               ("stop_point", 3, "MapPoint", 0, 0)],
    "DynamicMapState": [("lane_states", 1, "TrafficSignalLaneState", 1, 0)],
    "RequiredPrediction": [("track_index", 1, "int32", 0, 0)],
    "IdAlias": [("number", 1, "int64", 0, 0), ("name", 2, "string", 0, 0)],
    "Scenario": [("timestamps_seconds", 1, "double", 1, 1), ("tracks", 2, "Track", 1, 0),
                 ("objects_of_interest", 4, "int32", 1, 1), ("scenario_id", 5, "string", 0, 0),
                 ("sdc_track_index", 6, "int32", 0, 0), ("dynamic_map_states", 7, "DynamicMapState", 1, 0),
                 ("map_features", 8, "MapFeature", 1, 0), ("current_time_index", 10, "int32", 0, 0),
                 ("tracks_to_predict", 11, "RequiredPrediction", 1, 0),
                 ("srpl_dataset", 1001, "string", 0, 0), ("srpl_dt_s", 1002, "double", 0, 0),
                 ("srpl_ego_chosen_by_rule", 1003, "bool", 0, 0), ("srpl_feature_ids", 1004, "IdAlias", 1, 0),
                 ("srpl_track_ids", 1005, "IdAlias", 1, 0)],
}
_ONEOF = {"MapFeature": ("feature_data", {"lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump",
                                          "driveway"})}
PACKAGE = "srpl_sumo.womd"


def _build() -> dict[str, type]:
    fdp = descriptor_pb2.FileDescriptorProto(name="srpl_sumo/womd_scenario.proto", package=PACKAGE, syntax="proto2")
    msgs = {}
    for name, fields in _MESSAGES.items():
        m = fdp.message_type.add(name=name)
        msgs[name] = m
        oneof = _ONEOF.get(name)
        if oneof:
            m.oneof_decl.add(name=oneof[0])
        for fname, number, ftype, repeated, packed in fields:
            f = m.field.add(name=fname, number=number,
                            label=_F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL)
            if ftype in _T:
                f.type = _T[ftype]
            elif ftype in _ENUMS:
                f.type, f.type_name = _F.TYPE_ENUM, f".{PACKAGE}.{ftype}"
            else:
                f.type, f.type_name = _F.TYPE_MESSAGE, f".{PACKAGE}.{ftype}"
            if packed:
                f.options.packed = True
            if oneof and fname in oneof[1]:
                f.oneof_index = 0
    for full, values in _ENUMS.items():
        owner, ename = full.split(".")
        e = msgs[owner].enum_type.add(name=ename)
        for i, v in enumerate(values):
            e.value.add(name=v, number=i)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return {name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}")) for name in _MESSAGES}


MESSAGES = _build()
"""Message classes by WOMD name: `MESSAGES["Scenario"]()`, `MESSAGES["Track"]`, ..."""

_OBJ = {ObjectType.VEHICLE: 1, ObjectType.PEDESTRIAN: 2, ObjectType.CYCLIST: 3, ObjectType.OTHER: 4}
_OBJ_BACK = {1: ObjectType.VEHICLE, 2: ObjectType.PEDESTRIAN, 3: ObjectType.CYCLIST}
_LANE = {LaneType.UNKNOWN: 0, LaneType.FREEWAY: 1, LaneType.SURFACE_STREET: 2, LaneType.BIKE: 3}
_LANE_BACK = {v: k for k, v in _LANE.items()}
_LIGHT = {"unknown": 0, "stop": 4, "caution": 5, "go": 6}
_EDGE_KINDS = ["ROAD_EDGE_UNKNOWN", "ROAD_EDGE_BOUNDARY", "ROAD_EDGE_MEDIAN"]
_LINE_KINDS = ["ROAD_LINE_" + v[5:] for v in _ENUMS["RoadLine.RoadLineType"]]
_INT = re.compile(r"-?[0-9]+\Z")


class _Ids:
    """String ids <-> the ints WOMD needs: decimal strings map to themselves, others to fresh ints."""

    def __init__(self, ids: Iterable[str], bits: int) -> None:
        self.limit = 2 ** (bits - 1)
        self.num: dict[str, int] = {}
        self.aliases: list[tuple[int, str]] = []
        names = list(dict.fromkeys(ids))
        for s in names:
            if _INT.match(s) and str(int(s)) == s and -self.limit <= int(s) < self.limit:
                self.num[s] = int(s)
        nxt = max(self.num.values(), default=-1) + 1
        for s in names:
            if s not in self.num:
                if nxt >= self.limit:
                    raise ValueError("too many ids")
                self.num[s] = nxt
                self.aliases.append((nxt, s))
                nxt += 1


def _set_points(repeated, pts: np.ndarray) -> None:
    for x, y in pts.tolist():
        p = repeated.add()
        p.x, p.y = x, y


def _points(repeated) -> np.ndarray:
    return np.array([(p.x, p.y) for p in repeated], dtype=np.float64).reshape(-1, 2)


def scenario_to_proto(s: Scenario):
    """The WOMD `Scenario` message for a model scenario (extensions as documented above)."""
    m = s.map
    stop_signs = [x for x in (s.metadata.get("stop_signs") or ()) if isinstance(x, dict)]
    feature_ids = [lane.id for lane in m.lanes]
    for lane in m.lanes:
        feature_ids += [*lane.entry_lanes, *lane.exit_lanes, *lane.left_neighbors, *lane.right_neighbors]
    for group in (m.road_edges, m.road_lines, m.crosswalks, m.other_areas):
        feature_ids += [p.id for p in group]
    feature_ids += [str(x["lane_id"]) for x in s.traffic_lights]
    for x in stop_signs:
        feature_ids += [str(x.get("id")), *[str(i) for i in x.get("lane_ids", ())]]
    fids = _Ids(feature_ids, 64)
    tids = _Ids([t.id for t in s.tracks], 32)

    msg = MESSAGES["Scenario"]()
    msg.scenario_id = s.scenario_id
    msg.timestamps_seconds.extend((np.arange(s.num_steps) * s.dt_s).tolist())
    cti = s.metadata.get("current_time_index")
    if isinstance(cti, int):
        msg.current_time_index = cti
    msg.srpl_dataset, msg.srpl_dt_s, msg.srpl_ego_chosen_by_rule = s.dataset, s.dt_s, s.ego_chosen_by_rule
    for num, name in fids.aliases:
        msg.srpl_feature_ids.add(number=num, name=name)
    for num, name in tids.aliases:
        msg.srpl_track_ids.add(number=num, name=name)
    for index, t in enumerate(s.tracks):
        if t.id == s.ego_id:
            msg.sdc_track_index = index
        _track_to_proto(t, tids.num[t.id], msg.tracks.add())
    for lane in m.lanes:
        f = msg.map_features.add(id=fids.num[lane.id])
        lc = f.lane
        lc.speed_limit_mph = lane.speed_limit_mps / MPH_TO_MPS
        lc.srpl_speed_limit_mps = lane.speed_limit_mps
        lc.type = _LANE[lane.lane_type]
        lc.interpolating = lane.is_intersection
        _set_points(lc.polyline, lane.centerline)
        lc.entry_lanes.extend(fids.num[i] for i in lane.entry_lanes)
        lc.exit_lanes.extend(fids.num[i] for i in lane.exit_lanes)
        for i in lane.left_neighbors:
            lc.left_neighbors.add(feature_id=fids.num[i])
        for i in lane.right_neighbors:
            lc.right_neighbors.add(feature_id=fids.num[i])
        lc.srpl_width.extend(lane.width.tolist())
        if lane.polygon is not None:
            _set_points(lc.srpl_polygon, lane.polygon)
        if not lane.has_connectivity:
            lc.srpl_no_connectivity = True
    for p in m.road_edges:
        _kinded(msg.map_features.add(id=fids.num[p.id]).road_edge, p, _EDGE_KINDS, "polyline")
    for p in m.road_lines:
        _kinded(msg.map_features.add(id=fids.num[p.id]).road_line, p, _LINE_KINDS, "polyline")
    for p in m.crosswalks:
        _kinded(msg.map_features.add(id=fids.num[p.id]).crosswalk, p, ["CROSSWALK"], "polygon", enum=False)
    for p in m.other_areas:
        f = msg.map_features.add(id=fids.num[p.id])
        if p.kind.upper() == "SPEED_BUMP":
            _kinded(f.speed_bump, p, ["SPEED_BUMP"], "polygon", enum=False)
        else:
            _kinded(f.driveway, p, ["DRIVEWAY"], "polygon", enum=False)
    for x in stop_signs:
        f = msg.map_features.add(id=fids.num[str(x.get("id"))])
        f.stop_sign.lane.extend(fids.num[str(i)] for i in x.get("lane_ids", ()))
        pos = x.get("position")
        if pos is not None and len(pos) >= 2:
            f.stop_sign.position.x, f.stop_sign.position.y = float(pos[0]), float(pos[1])
    for step in range(s.num_steps):
        dms = msg.dynamic_map_states.add()
        for light in s.traffic_lights:
            ls = dms.lane_states.add(lane=fids.num[str(light["lane_id"])], state=_LIGHT.get(light["states"][step], 0))
            sp = light.get("stop_point")
            if sp is not None:
                ls.stop_point.x, ls.stop_point.y = sp
    return msg


def _kinded(sub, p: Polyline, kinds: list[str], points_field: str, enum: bool = True) -> None:
    if enum:
        sub.type = kinds.index(p.kind) if p.kind in kinds else 0
        derived = kinds[sub.type]
    else:
        derived = kinds[0]
    if p.kind != derived:
        sub.srpl_kind = p.kind
    _set_points(getattr(sub, points_field), p.points)


def _exact_float32(a: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        return a.astype(np.float32).astype(np.float64) == a


def _track_to_proto(t: Track, number: int, tr) -> None:
    tr.id, tr.object_type = number, _OBJ[t.object_type]
    cols = {name: getattr(t, src) for name, src in (("length", "length"), ("width", "width"), ("heading", "heading"),
                                                    ("velocity_x", "vx"), ("velocity_y", "vy"))}
    exact = {name: _exact_float32(a) for name, a in cols.items()}
    lists = {name: a.tolist() for name, a in cols.items()}
    xs, ys, valid = t.x.tolist(), t.y.tolist(), t.valid.tolist()
    for i in range(t.num_steps):
        st = tr.states.add(center_x=xs[i], center_y=ys[i], valid=valid[i], length=lists["length"][i],
                           width=lists["width"][i], heading=lists["heading"][i], velocity_x=lists["velocity_x"][i],
                           velocity_y=lists["velocity_y"][i])
        for name in cols:
            if not exact[name][i]:
                setattr(st, "srpl_" + name, lists[name][i])


def scenario_to_proto_bytes(s: Scenario) -> bytes:
    return scenario_to_proto(s).SerializeToString()


def scenario_from_proto_bytes(data: bytes, path: str, index: int = 0) -> Scenario:
    """Parse one serialized WOMD `Scenario` into the model."""
    msg = MESSAGES["Scenario"]()
    try:
        msg.ParseFromString(data)
    except (DecodeError, RuntimeError, ValueError) as e:
        raise ScenarioError(path, f"record[{index}]", f"not a WOMD Scenario proto ({e})") from None
    return scenario_from_proto(msg, path, index)


def _state_array(states, name: str) -> np.ndarray:
    ext = "srpl_" + name
    return np.array([getattr(st, ext) if st.HasField(ext) else getattr(st, name) for st in states], dtype=np.float64)


def scenario_from_proto(msg, path: str, index: int = 0) -> Scenario:
    """The model of one parsed WOMD `Scenario` message (record `index` of the file at `path`)."""
    rec = f"record[{index}]"
    fname = {a.number: a.name for a in msg.srpl_feature_ids}

    def fid(n: int) -> str:
        return fname.get(n, str(n))

    steps = len(msg.timestamps_seconds)
    tracks = _tracks_from_proto(msg, steps, path, rec)
    if not msg.HasField("sdc_track_index") or not 0 <= msg.sdc_track_index < len(tracks):
        raise ScenarioError(path, f"{rec}.sdc_track_index", f"missing ego (index {msg.sdc_track_index} of {len(tracks)})")
    map_data, stop_signs = _map_from_proto(msg, fid, path, rec)
    lights = _lights_from_proto(msg, fid, steps)
    if msg.HasField("srpl_dt_s"):
        dt = msg.srpl_dt_s
    elif steps >= 2:
        dt = round(float(np.median(np.diff(np.array(msg.timestamps_seconds)))), 3) or DEFAULT_DT_S
    else:
        dt = DEFAULT_DT_S
    metadata = {"source_format": "womd_tfrecord", "record_index": index, "stop_signs": stop_signs,
                "current_time_index": msg.current_time_index}
    return Scenario(
        scenario_id=msg.scenario_id or f"{path}#{index}",
        dataset=msg.srpl_dataset if msg.HasField("srpl_dataset") else "womd", dt_s=dt, map=map_data,
        tracks=tuple(tracks), ego_id=tracks[msg.sdc_track_index].id, source_path=path,
        ego_chosen_by_rule=msg.srpl_ego_chosen_by_rule, traffic_lights=lights, metadata=metadata,
    )


def _tracks_from_proto(msg, steps: int, path: str, rec: str) -> list[Track]:
    """One track per proto track, each with a state per timestamp (the extension fields take precedence)."""
    tname = {a.number: a.name for a in msg.srpl_track_ids}
    tracks = []
    for i, tr in enumerate(msg.tracks):
        field = f"{rec}.tracks[{i}]"
        if len(tr.states) != steps:
            raise ScenarioError(path, f"{field}.states", f"{len(tr.states)} states for {steps} timestamps")
        st = tr.states
        tracks.append(Track(
            id=tname.get(tr.id, str(tr.id)), object_type=_OBJ_BACK.get(tr.object_type, ObjectType.OTHER),
            x=np.array([s.center_x for s in st], dtype=np.float64), y=np.array([s.center_y for s in st], dtype=np.float64),
            heading=_state_array(st, "heading"), vx=_state_array(st, "velocity_x"), vy=_state_array(st, "velocity_y"),
            valid=np.array([s.valid for s in st], dtype=bool), length=_state_array(st, "length"),
            width=_state_array(st, "width"),
        ))
    return tracks


def _lane_from_proto(lc, i: str, fid, path: str, rec: str) -> Lane:
    """A lane feature: widths and speed limit from the extension fields, else WOMD's mph or the defaults."""
    center = _points(lc.polyline)
    width = np.array(lc.srpl_width, dtype=np.float64) if len(lc.srpl_width) else np.full(len(center), DEFAULT_LANE_WIDTH_M)
    if len(width) != len(center):
        raise ScenarioError(path, f"{rec}.map_features[{i}].lane.srpl_width", f"{len(width)} widths for {len(center)} points")
    if lc.HasField("srpl_speed_limit_mps"):
        speed = lc.srpl_speed_limit_mps
    elif lc.speed_limit_mph > 0 and math.isfinite(lc.speed_limit_mph):
        speed = lc.speed_limit_mph * MPH_TO_MPS
    else:
        speed = DEFAULT_SPEED_LIMIT_MPS
    return Lane(
        id=i, centerline=center, width=width, speed_limit_mps=speed,
        lane_type=_LANE_BACK.get(lc.type, LaneType.UNKNOWN),
        entry_lanes=tuple(fid(n) for n in lc.entry_lanes), exit_lanes=tuple(fid(n) for n in lc.exit_lanes),
        left_neighbors=tuple(fid(n.feature_id) for n in lc.left_neighbors),
        right_neighbors=tuple(fid(n.feature_id) for n in lc.right_neighbors),
        is_intersection=lc.interpolating, polygon=_points(lc.srpl_polygon) if len(lc.srpl_polygon) else None,
        has_connectivity=not lc.srpl_no_connectivity,
    )


def _map_from_proto(msg, fid, path: str, rec: str) -> tuple[MapData, list[dict]]:
    """Lanes, road edges and lines, crosswalks and other areas, and stop signs of the map features."""
    lanes, edges, lines, crosswalks, others, stop_signs = [], [], [], [], [], []
    for f in msg.map_features:
        which = f.WhichOneof("feature_data")
        i = fid(f.id)
        if which == "lane":
            lanes.append(_lane_from_proto(f.lane, i, fid, path, rec))
        elif which == "road_edge":
            e = f.road_edge
            kind = e.srpl_kind if e.HasField("srpl_kind") else _EDGE_KINDS[e.type] if e.type < len(_EDGE_KINDS) else _EDGE_KINDS[0]
            edges.append(Polyline(id=i, kind=kind, points=_points(e.polyline)))
        elif which == "road_line":
            e = f.road_line
            kind = e.srpl_kind if e.HasField("srpl_kind") else _LINE_KINDS[e.type] if e.type < len(_LINE_KINDS) else _LINE_KINDS[0]
            lines.append(Polyline(id=i, kind=kind, points=_points(e.polyline)))
        elif which in ("crosswalk", "speed_bump", "driveway"):
            e = getattr(f, which)
            kind = e.srpl_kind if e.HasField("srpl_kind") else which.upper()
            (crosswalks if which == "crosswalk" else others).append(Polyline(id=i, kind=kind, points=_points(e.polygon)))
        elif which == "stop_sign":
            pos = f.stop_sign.position
            stop_signs.append({"id": i, "lane_ids": [fid(n) for n in f.stop_sign.lane],
                               "position": [pos.x, pos.y] if f.stop_sign.HasField("position") else None})
    map_data = MapData(lanes=tuple(lanes), road_edges=tuple(edges), road_lines=tuple(lines),
                       crosswalks=tuple(crosswalks), other_areas=tuple(others))
    return map_data, stop_signs


def _lights_from_proto(msg, fid, steps: int) -> tuple[dict, ...]:
    """One light per controlled lane, its state at every step ('unknown' where the log has none)."""
    lights: dict[str, dict] = {}
    for step, dms in enumerate(msg.dynamic_map_states[:steps]):
        for ls in dms.lane_states:
            lane = fid(ls.lane)
            if lane not in lights:
                sp = (ls.stop_point.x, ls.stop_point.y) if ls.HasField("stop_point") else None
                lights[lane] = {"lane_id": lane, "stop_point": sp, "states": ["unknown"] * steps}
            name = MESSAGES["TrafficSignalLaneState"].State.Name(ls.state) if ls.state in range(9) else "unknown"
            lights[lane]["states"][step] = light_state(name)
    return tuple({**v, "states": tuple(v["states"])} for v in lights.values())
