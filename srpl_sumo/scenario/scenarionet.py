"""ScenarioNet unified scenario descriptions (pickled dicts): reader, writer, dataset folders.

Reading goes only through the restricted unpickler. Writing produces the layout ScenarioNet and
MetaDrive read (`tracks`, `map_features`, `dynamic_map_states`, `metadata`) plus a few `srpl_*`
keys (exact speed limit, polyline group, ego-by-rule flag) so model -> pickle -> model is identical.
"""

from __future__ import annotations

import math
import os
import pickle
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    DEFAULT_DT_S,
    DEFAULT_SPEED_LIMIT_MPS,
    MPH_TO_MPS,
    bool_series,
    float_array,
    half_widths_to_width_m,
    id_list,
    light_state,
    make_track,
    normalise_dataset,
    object_type,
    plain_id,
    plain_value,
    polygon_width_m,
    require,
    series,
)
from .errors import ScenarioError
from .model import Lane, LaneType, MapData, ObjectType, Polyline, Scenario
from .safe_pickle import restricted_load, restricted_loads

SUMMARY_FILE = "dataset_summary.pkl"
MAPPING_FILE = "dataset_mapping.pkl"

_LANE_TYPES = {"LANE_FREEWAY": LaneType.FREEWAY, "LANE_SURFACE_STREET": LaneType.SURFACE_STREET,
               "LANE_BIKE_LANE": LaneType.BIKE}
_LANE_TYPE_NAMES = {LaneType.FREEWAY: "LANE_FREEWAY", LaneType.SURFACE_STREET: "LANE_SURFACE_STREET",
                    LaneType.BIKE: "LANE_BIKE_LANE", LaneType.UNKNOWN: "LANE_UNKNOWN"}
_TRACK_TYPE_NAMES = {ObjectType.VEHICLE: "VEHICLE", ObjectType.PEDESTRIAN: "PEDESTRIAN",
                     ObjectType.CYCLIST: "CYCLIST", ObjectType.OTHER: "TRAFFIC_OBJECT"}
_LIGHT_NAMES = {"unknown": "LANE_STATE_UNKNOWN", "stop": "LANE_STATE_STOP", "caution": "LANE_STATE_CAUTION",
                "go": "LANE_STATE_GO"}
_DATASET_NAMES = {"womd": "waymo"}
_KEPT_METADATA = ("map", "date", "source_file", "coordinate", "current_time_index", "objects_of_interest",
                  "scenario_token")


def read_scenarionet(path: str | os.PathLike, data: bytes | None = None) -> Scenario:
    """Load one ScenarioNet pickle (restricted unpickler) into the model."""
    raw = restricted_loads(data, path) if data is not None else restricted_load(path)
    return scenario_from_dict(raw, str(path))


def polyline_group(kind: str) -> str:
    """Which MapData group a ScenarioNet/GPUDrive map type belongs to."""
    k = kind.upper()
    if k.startswith("ROAD_EDGE"):
        return "road_edge"
    if k.startswith("ROAD_LINE"):
        return "road_line"
    if k.startswith("CROSSWALK"):
        return "crosswalk"
    return "other"


DRIVABLE_OUTLINE_KIND = "DRIVABLE_AREA_BOUNDARY"
"""Kind given to the drivable-area outline rings of ScenarioNet's nuScenes converter: it writes the
boundary of the map's drivable area as closed `ROAD_LINE_SOLID_SINGLE_WHITE` polylines with ids
`boundary_<n>`; they are kerbs (road edges), not painted lines."""


def _is_drivable_outline(fid: str, kind: str, pts: np.ndarray) -> bool:
    return (fid.startswith("boundary_") and kind.upper() == "ROAD_LINE_SOLID_SINGLE_WHITE" and len(pts) >= 4
            and float(np.hypot(*(pts[0] - pts[-1]))) < 1.0)


def scenario_from_dict(raw: Any, path: str) -> Scenario:
    """Convert an unpickled ScenarioNet dict; every problem is a ScenarioError naming the field."""
    if not isinstance(raw, Mapping):
        raise ScenarioError(path, "scenario", f"expected a dict at the top, got {type(raw).__name__}")
    md = require(raw, "metadata", path, "metadata")
    if not isinstance(md, Mapping):
        raise ScenarioError(path, "metadata", f"expected a dict, got {type(md).__name__}")
    raw_tracks = require(raw, "tracks", path, "tracks")
    if not isinstance(raw_tracks, Mapping):
        raise ScenarioError(path, "tracks", f"expected a dict, got {type(raw_tracks).__name__}")
    raw_map = raw.get("map_features", {})
    if not isinstance(raw_map, Mapping):
        raise ScenarioError(path, "map_features", f"expected a dict, got {type(raw_map).__name__}")
    dataset = normalise_dataset(md.get("dataset"))

    steps = raw.get("length", md.get("track_length"))
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1):
        raise ScenarioError(path, "length", f"expected a positive int, got {steps!r}")
    tracks = []
    for key, t in raw_tracks.items():
        tid = plain_id(key, path, f"tracks[{key!r}]")
        track = _track(tid, t, None if steps is None else int(steps), path)
        steps = track.num_steps if steps is None else steps
        tracks.append(track)

    ego = md.get("sdc_id")
    if ego is None:
        raise ScenarioError(path, "metadata.sdc_id", "missing ego (no sdc_id)")
    ego = plain_id(ego, path, "metadata.sdc_id")
    if ego not in {t.id for t in tracks}:
        raise ScenarioError(path, "metadata.sdc_id", f"ego {ego!r} is not among the tracks")

    lanes, groups, stop_signs, dropped = [], {"road_edge": [], "road_line": [], "crosswalk": [], "other": []}, [], 0
    for key, f in raw_map.items():
        fid = plain_id(key, path, f"map_features[{key!r}]")
        field = f"map_features[{fid}]"
        kind = require(f, "type", path, f"{field}.type")
        if not isinstance(kind, str):
            raise ScenarioError(path, f"{field}.type", f"expected a str, got {type(kind).__name__}")
        if kind.upper() == "STOP_SIGN":
            stop_signs.append({"id": fid, "lane_ids": list(id_list(f.get("lane", ()), path, f"{field}.lane")),
                               "position": plain_value(f.get("position"))})
            continue
        if kind.upper().startswith("LANE"):
            lane = _lane(fid, kind, f, dataset, path)
            if lane is None:
                dropped += 1
            else:
                lanes.append(lane)
            continue
        pts_raw = f.get("polyline", f.get("polygon"))
        if pts_raw is None:
            dropped += 1
            continue
        pts = float_array(pts_raw, path, f"{field}.polyline", min_cols=2)[:, :2]
        if len(pts) == 0:
            dropped += 1
            continue
        group = f.get("srpl_group") or polyline_group(kind)
        if group == "road_line" and _is_drivable_outline(fid, kind, pts):
            group, kind = "road_edge", DRIVABLE_OUTLINE_KIND
        if group not in groups:
            raise ScenarioError(path, f"{field}.srpl_group", f"unknown group {group!r}")
        groups[group].append(Polyline(id=fid, kind=kind, points=pts))

    lights = _traffic_lights(raw.get("dynamic_map_states", {}), int(steps or 0), path)
    scenario_id = md.get("scenario_id", raw.get("id"))
    if scenario_id is None:
        raise ScenarioError(path, "metadata.scenario_id", "missing")
    metadata = {k: plain_value(md[k]) for k in _KEPT_METADATA if k in md}
    metadata.update(source_format="scenarionet", version=str(raw.get("version", "")), stop_signs=stop_signs,
                    dropped_empty_features=dropped)
    return Scenario(
        scenario_id=str(scenario_id), dataset=dataset, dt_s=_dt_s(md, path),
        map=MapData(lanes=tuple(lanes), road_edges=tuple(groups["road_edge"]), road_lines=tuple(groups["road_line"]),
                    crosswalks=tuple(groups["crosswalk"]), other_areas=tuple(groups["other"])),
        tracks=tuple(tracks), ego_id=ego, source_path=path,
        ego_chosen_by_rule=bool(md.get("srpl_ego_chosen_by_rule", False)),
        traffic_lights=lights, metadata=metadata,
    )


def _dt_s(md: Mapping, path: str) -> float:
    """`sample_rate` if given, else the median step of `ts` rounded to 1 ms, else 0.1 s."""
    rate = md.get("sample_rate")
    if rate is not None:
        dt = float_array(rate, path, "metadata.sample_rate")
        if dt.ndim != 0 or not (math.isfinite(float(dt)) and float(dt) > 0):
            raise ScenarioError(path, "metadata.sample_rate", f"expected a positive number, got {rate!r}")
        return float(dt)
    ts = md.get("ts")
    if ts is not None:
        t = float_array(ts, path, "metadata.ts").reshape(-1)
        if len(t) >= 2:
            step = round(float(np.median(np.diff(t))), 3)
            if not (math.isfinite(step) and step > 0):
                raise ScenarioError(path, "metadata.ts", "timestamps do not increase")
            return step
    return DEFAULT_DT_S


def _track(tid: str, t: Any, steps: int | None, path: str):
    field = f"tracks[{tid}]"
    state = require(t, "state", path, f"{field}.state")
    pos = float_array(require(state, "position", path, f"{field}.state.position"), path,
                      f"{field}.state.position", min_cols=2)
    n = len(pos) if steps is None else steps
    if len(pos) != n:
        raise ScenarioError(path, f"{field}.state.position", f"expected {n} steps, got {len(pos)}")
    vel_raw = state.get("velocity")
    vel = np.zeros((n, 2)) if vel_raw is None else float_array(vel_raw, path, f"{field}.state.velocity", min_cols=2)
    if len(vel) != n:
        raise ScenarioError(path, f"{field}.state.velocity", f"expected {n} steps, got {len(vel)}")
    kind = require(t, "type", path, f"{field}.type")
    if not isinstance(kind, str):
        raise ScenarioError(path, f"{field}.type", f"expected a str, got {type(kind).__name__}")
    return make_track(
        tid, object_type(kind), pos[:, 0], pos[:, 1],
        series(require(state, "heading", path, f"{field}.state.heading"), n, path, f"{field}.state.heading"),
        vel[:, 0], vel[:, 1],
        bool_series(require(state, "valid", path, f"{field}.state.valid"), n, path, f"{field}.state.valid"),
        series(state.get("length", 0.0), n, path, f"{field}.state.length"),
        series(state.get("width", 0.0), n, path, f"{field}.state.width"),
    )


def _speed_limit_mps(f: Mapping, dataset: str, path: str, field: str) -> float:
    """srpl exact value > source mph > source km/h > default. nuScenes files carry only the
    converter's 100 km/h placeholder on connector lanes, so nuScenes uses the default."""
    candidates = [("srpl_speed_limit_mps", 1.0)]
    if dataset != "nuscenes":
        candidates += [("speed_limit_mph", MPH_TO_MPS), ("speed_limit_kmh", 1 / 3.6)]
    for key, scale in candidates:
        v = f.get(key)
        if v is None:
            continue
        a = float_array(v, path, f"{field}.{key}")
        if a.ndim != 0:
            raise ScenarioError(path, f"{field}.{key}", f"expected a number, got shape {a.shape}")
        if math.isfinite(float(a)) and float(a) > 0:
            return float(a) if scale == 1.0 else float(a) * scale
    return DEFAULT_SPEED_LIMIT_MPS


def _lane(fid: str, kind: str, f: Mapping, dataset: str, path: str) -> Lane | None:
    field = f"map_features[{fid}]"
    center = float_array(require(f, "polyline", path, f"{field}.polyline"), path, f"{field}.polyline",
                         min_cols=2)[:, :2]
    if len(center) == 0:
        return None
    poly_raw = f.get("polygon")
    polygon = None
    if poly_raw is not None:
        polygon = float_array(poly_raw, path, f"{field}.polygon", min_cols=2)[:, :2]
        polygon = polygon if len(polygon) else None
    w_raw = f.get("width")
    if w_raw is not None:
        w = float_array(w_raw, path, f"{field}.width")
        if w.ndim == 2 and w.shape[1] == 2 and len(w) == len(center):
            width = half_widths_to_width_m(w)
        elif w.ndim == 1 and len(w) == len(center):
            width = half_widths_to_width_m(np.stack([w / 2, w / 2], axis=1))
        else:
            raise ScenarioError(path, f"{field}.width", f"expected ({len(center)}, 2) half-widths, got shape {w.shape}")
    else:
        width = np.full(len(center), polygon_width_m(polygon, center))
    connected = "entry_lanes" in f or "exit_lanes" in f
    is_intersection = bool(f["interpolating"]) if "interpolating" in f else polygon is None
    return Lane(
        id=fid, centerline=center, width=width, speed_limit_mps=_speed_limit_mps(f, dataset, path, field),
        lane_type=_LANE_TYPES.get(kind.upper(), LaneType.UNKNOWN),
        entry_lanes=id_list(f.get("entry_lanes"), path, f"{field}.entry_lanes"),
        exit_lanes=id_list(f.get("exit_lanes"), path, f"{field}.exit_lanes"),
        left_neighbors=id_list(f.get("left_neighbor"), path, f"{field}.left_neighbor"),
        right_neighbors=id_list(f.get("right_neighbor"), path, f"{field}.right_neighbor"),
        is_intersection=is_intersection, polygon=polygon, has_connectivity=connected,
    )


def _traffic_lights(raw: Any, steps: int, path: str) -> tuple[dict, ...]:
    if not isinstance(raw, Mapping):
        raise ScenarioError(path, "dynamic_map_states", f"expected a dict, got {type(raw).__name__}")
    out = []
    for key, s in raw.items():
        field = f"dynamic_map_states[{key!r}]"
        if not isinstance(s, Mapping):
            raise ScenarioError(path, field, f"expected a dict, got {type(s).__name__}")
        states = s.get("state", {})
        states = states.get("object_state", []) if isinstance(states, Mapping) else states
        if isinstance(states, (str, bytes)) or not hasattr(states, "__iter__"):
            raise ScenarioError(path, f"{field}.state", "expected a list of light states")
        out.append(make_light(plain_id(s.get("lane", key), path, f"{field}.lane"),
                              s.get("stop_point"), [light_state(x) for x in states], steps, path, field))
    return tuple(out)


def make_light(lane_id: str, stop_point: Any, states: list[str], steps: int, path: str, field: str) -> dict:
    """The model's plain light record; states padded with 'unknown' (or cut) to the scenario's steps."""
    sp = None
    if stop_point is not None:
        a = float_array(stop_point, path, f"{field}.stop_point").reshape(-1)
        if len(a) < 2:
            raise ScenarioError(path, f"{field}.stop_point", f"expected x, y, got {len(a)} values")
        sp = (float(a[0]), float(a[1]))
    states = (list(states) + ["unknown"] * steps)[:steps] if steps else list(states)
    return {"lane_id": lane_id, "stop_point": sp, "states": tuple(states)}


def scenario_to_dict(scenario: Scenario) -> dict:
    """The ScenarioNet dict for `scenario` (numpy arrays, plain builtins only)."""
    steps = scenario.num_steps
    tracks = {}
    for t in scenario.tracks:
        tracks[t.id] = {
            "type": _TRACK_TYPE_NAMES[t.object_type],
            "state": {
                "position": np.stack([t.x, t.y, np.zeros(steps)], axis=1),
                "heading": t.heading.copy(), "velocity": np.stack([t.vx, t.vy], axis=1),
                "valid": t.valid.copy(), "length": t.length.copy(), "width": t.width.copy(),
                "height": np.zeros(steps),
            },
            "metadata": {"track_length": steps, "type": _TRACK_TYPE_NAMES[t.object_type], "object_id": t.id},
        }
    features: dict[str, dict] = {}
    for lane in scenario.map.lanes:
        f: dict[str, Any] = {
            "type": _LANE_TYPE_NAMES[lane.lane_type], "polyline": lane.centerline.copy(),
            "width": np.stack([lane.width / 2, lane.width / 2], axis=1),
            "speed_limit_kmh": lane.speed_limit_mps * 3.6, "srpl_speed_limit_mps": lane.speed_limit_mps,
            "interpolating": lane.is_intersection,
        }
        if lane.has_connectivity:
            f.update(entry_lanes=list(lane.entry_lanes), exit_lanes=list(lane.exit_lanes),
                     left_neighbor=[{"feature_id": i} for i in lane.left_neighbors],
                     right_neighbor=[{"feature_id": i} for i in lane.right_neighbors])
        if lane.polygon is not None:
            f["polygon"] = lane.polygon.copy()
        features[lane.id] = f
    m = scenario.map
    for group, items in (("road_edge", m.road_edges), ("road_line", m.road_lines), ("crosswalk", m.crosswalks),
                         ("other", m.other_areas)):
        for p in items:
            key = "polygon" if group in ("crosswalk", "other") else "polyline"
            features[p.id] = {"type": p.kind, key: p.points.copy(), "srpl_group": group}
    for s in scenario.metadata.get("stop_signs", ()) or ():
        if isinstance(s, Mapping) and str(s.get("id")) not in features:
            features[str(s.get("id"))] = {"type": "STOP_SIGN", "lane": list(s.get("lane_ids", [])),
                                          "position": np.asarray(s.get("position") or [0.0, 0.0, 0.0], float)}
    lights = {}
    for light in scenario.traffic_lights:
        sp = light.get("stop_point")
        lights[str(light["lane_id"])] = {
            "type": "TRAFFIC_LIGHT", "lane": light["lane_id"],
            "state": {"object_state": [_LIGHT_NAMES.get(s, "LANE_STATE_UNKNOWN") for s in light["states"]]},
            "metadata": {"track_length": steps, "type": "TRAFFIC_LIGHT", "object_id": str(light["lane_id"])},
        }
        if sp is not None:  # MetaDrive shifts every stop point it finds: a None there fails its loader
            lights[str(light["lane_id"])]["stop_point"] = np.array([sp[0], sp[1], 0.0])
    md = {k: v for k, v in scenario.metadata.items() if k in _KEPT_METADATA}
    md.setdefault("coordinate", "right-handed")  # one of the metadata keys MetaDrive's sanity check requires
    md.update(
        scenario_id=scenario.scenario_id, id=scenario.scenario_id,
        dataset=_DATASET_NAMES.get(scenario.dataset, scenario.dataset), sdc_id=scenario.ego_id,
        sdc_track_index=[t.id for t in scenario.tracks].index(scenario.ego_id) if scenario.tracks else -1,
        sample_rate=scenario.dt_s, ts=np.arange(steps) * scenario.dt_s, track_length=steps,
        metadrive_processed=False, srpl_ego_chosen_by_rule=scenario.ego_chosen_by_rule,
        number_summary={"object": len(tracks), "map_features": len(features), "dynamic_object_states": len(lights)},
    )
    return {"id": scenario.scenario_id, "version": "srpl-sumo", "length": steps, "metadata": md,
            "tracks": tracks, "map_features": features, "dynamic_map_states": lights}


def write_scenarionet(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write `scenario` as a ScenarioNet pickle, atomically (temp file + rename)."""
    from ..utils.io import atomic_write_bytes

    return atomic_write_bytes(path, pickle.dumps(scenario_to_dict(scenario), protocol=4))


def scenarionet_file_name(scenario: Scenario) -> str:
    """ScenarioNet's naming: `sd_<dataset>_<scenario id>.pkl` (path separators replaced)."""
    safe = "".join(c if c.isalnum() or c in "-_.@" else "_" for c in scenario.scenario_id)
    return f"sd_{scenario.dataset}_{safe}.pkl"


def write_scenarionet_dataset(scenarios: Iterable[Scenario], directory: str | os.PathLike) -> list[Path]:
    """A ScenarioNet dataset folder: one pickle per scenario plus `dataset_summary.pkl` and
    `dataset_mapping.pkl` (written last, so a folder with a summary is complete)."""
    from ..utils.io import atomic_write_bytes

    directory = Path(directory)
    summary, mapping, written = {}, {}, []
    for s in scenarios:
        name = scenarionet_file_name(s)
        if name in summary:
            raise ScenarioError(str(directory / name), "scenario_id", "two scenarios map to the same file name")
        written.append(write_scenarionet(s, directory / name))
        summary[name] = {"id": s.scenario_id, "dataset": s.dataset, "sdc_id": s.ego_id, "track_length": s.num_steps,
                         "number_summary": {"object": len(s.tracks), "lanes": len(s.map.lanes)}}
        mapping[name] = ""
    atomic_write_bytes(directory / SUMMARY_FILE, pickle.dumps(summary, protocol=4))
    atomic_write_bytes(directory / MAPPING_FILE, pickle.dumps(mapping, protocol=4))
    return written


def dataset_files(directory: str | os.PathLike) -> list[Path]:
    """The scenario files a ScenarioNet dataset folder lists (summary order; mapping gives subfolders)."""
    directory = Path(directory)
    summary = restricted_load(directory / SUMMARY_FILE)
    if not isinstance(summary, Mapping):
        raise ScenarioError(str(directory / SUMMARY_FILE), "summary", f"expected a dict, got {type(summary).__name__}")
    mapping: Any = {}
    if (directory / MAPPING_FILE).exists():
        mapping = restricted_load(directory / MAPPING_FILE)
        if not isinstance(mapping, Mapping):
            raise ScenarioError(str(directory / MAPPING_FILE), "mapping", f"expected a dict, got {type(mapping).__name__}")
    out = []
    for name in summary:
        if not isinstance(name, str) or "/" in name or "\\" in name or name.startswith("."):
            raise ScenarioError(str(directory / SUMMARY_FILE), "summary", f"bad file name {name!r}")
        sub = mapping.get(name, "")
        if not isinstance(sub, str) or Path(sub).is_absolute() or ".." in Path(sub).parts:
            raise ScenarioError(str(directory / MAPPING_FILE), f"mapping[{name}]", f"bad folder {sub!r}")
        out.append(directory / sub / name)
    return out
