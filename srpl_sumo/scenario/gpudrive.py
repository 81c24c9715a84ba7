"""GPUDrive / Nocturne JSON scenarios (`objects`, `roads`, `tl_states`).

Points are lists of `{x, y}`; Nocturne's earlier layout, one `{"x": [...], "y": [...]}` pair of lists per
position, velocity or road geometry, is read the same way. The format has no lane connectivity, lane width or speed limit: lanes keep their geometry with
`has_connectivity=False`, the default width (3.5 m) and the default urban speed limit (13.4 m/s).

Heading units: some files store degrees. A file is read as degrees when any valid heading exceeds
2*pi + 0.1 in magnitude; otherwise, when at least 10 samples move faster than 1 m/s, the unit whose
headings agree better with the velocity direction wins; otherwise radians. Headings are then
wrapped to [-pi, pi). The ego is `metadata.sdc_track_index`; files without it get the ego by
`_common.choose_ego` and `ego_chosen_by_rule=True`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    DEFAULT_DT_S,
    DEFAULT_LANE_WIDTH_M,
    DEFAULT_SPEED_LIMIT_MPS,
    bool_series,
    choose_ego,
    float_array,
    light_state,
    make_track,
    object_type,
    plain_value,
    require,
    series,
)
from .errors import ScenarioError
from .model import Lane, LaneType, MapData, Polyline, Scenario, Track
from .scenarionet import make_light, polyline_group

_TYPE_NAMES = {"vehicle": "VEHICLE", "pedestrian": "PEDESTRIAN", "cyclist": "CYCLIST"}


def read_gpudrive(path: str | os.PathLike, data: bytes | None = None) -> Scenario:
    """Load one GPUDrive/Nocturne JSON file into the model."""
    path = str(path)
    try:
        text = data.decode("utf-8") if data is not None else Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioError(path, "file", f"cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "json", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScenarioError(path, "json", f"{e.msg} at line {e.lineno} column {e.colno}") from None
    except RecursionError:
        raise ScenarioError(path, "json", "nesting too deep") from None
    return scenario_from_json(raw, path)


def _points(value: Any, path: str, field: str) -> np.ndarray:
    """(N, 2) from a list of {x, y} points, or from Nocturne's earlier layout `{"x": [...], "y": [...]}`."""
    if isinstance(value, Mapping) and "x" in value and "y" in value:
        return _xy_lists(value, path, field)
    if not isinstance(value, list):
        raise ScenarioError(path, field, f"expected a list of {{x, y}} points or {{x: [...], y: [...]}} lists, "
                                         f"got {type(value).__name__}")
    for i, p in enumerate(value):
        if not isinstance(p, Mapping) or "x" not in p or "y" not in p:
            raise ScenarioError(path, f"{field}[{i}]", "expected a point with x and y")
    return float_array([[p["x"], p["y"]] for p in value], path, field, min_cols=2)


def _xy_lists(value: Mapping, path: str, field: str) -> np.ndarray:
    """Nocturne's earlier layout: one list of x and one of y (a single point may be two numbers)."""
    xs, ys = value["x"], value["y"]
    if not isinstance(xs, list) and not isinstance(ys, list):
        xs, ys = [xs], [ys]
    if not isinstance(xs, list) or not isinstance(ys, list):
        raise ScenarioError(path, field, "expected x and y both lists (or both numbers)")
    if len(xs) != len(ys):
        raise ScenarioError(path, field, f"x has {len(xs)} values, y has {len(ys)}")
    return float_array(list(zip(xs, ys)), path, field, min_cols=2) if xs else np.zeros((0, 2))


def _heading_in_degrees(headings: list[np.ndarray], velocities: list[np.ndarray]) -> bool:
    h = np.concatenate(headings) if headings else np.zeros(0)
    if h.size and np.abs(h[np.isfinite(h)]).max(initial=0.0) > 2 * math.pi + 0.1:
        return True
    v = np.concatenate(velocities) if velocities else np.zeros((0, 2))
    moving = np.hypot(v[:, 0], v[:, 1]) > 1.0
    if moving.sum() < 10:
        return False
    direction = np.arctan2(v[moving, 1], v[moving, 0])

    def err(x: np.ndarray) -> float:
        return float(np.abs((x - direction + math.pi) % (2 * math.pi) - math.pi).mean())

    return err(np.deg2rad(h[moving])) < err(h[moving])


def scenario_from_json(raw: Any, path: str) -> Scenario:
    """One GPUDrive JSON scenario; refusals name the file and the field."""
    if not isinstance(raw, Mapping):
        raise ScenarioError(path, "scenario", f"expected a JSON object at the top, got {type(raw).__name__}")
    objects = require(raw, "objects", path, "objects")
    roads = require(raw, "roads", path, "roads")
    if not isinstance(objects, list) or not objects:
        raise ScenarioError(path, "objects", "expected a non-empty list of objects")
    if not isinstance(roads, list):
        raise ScenarioError(path, "roads", f"expected a list, got {type(roads).__name__}")
    tracks, steps, degrees = _tracks(objects, path)
    md = raw.get("metadata") or {}
    if not isinstance(md, Mapping):
        raise ScenarioError(path, "metadata", f"expected an object, got {type(md).__name__}")
    ego, by_rule = _ego(md, tracks, path)
    map_data, stop_signs = _map(roads, path)
    if by_rule:  # now with the lanes: a moving vehicle that drives on them
        ego = choose_ego(tracks, map_data.lanes) or ego
    lights = _traffic_lights(raw.get("tl_states") or {}, steps, path)

    metadata = {"source_format": "gpudrive", "name": raw.get("name"), "heading_unit": "deg" if degrees else "rad",
                "stop_signs": stop_signs}
    metadata.update({k: plain_value(md[k]) for k in ("objects_of_interest", "tracks_to_predict") if k in md})
    scenario_id = raw.get("scenario_id") or os.path.splitext(str(raw.get("name") or os.path.basename(path)))[0]
    return Scenario(
        scenario_id=str(scenario_id), dataset="womd", dt_s=DEFAULT_DT_S, map=map_data,
        tracks=tuple(tracks), ego_id=ego, source_path=path, ego_chosen_by_rule=by_rule,
        traffic_lights=tuple(lights), metadata=metadata,
    )


def _object_series(o: Any, i: int, steps: int | None, path: str) -> tuple:
    """(id, type, position, velocity, valid, heading, length, width) of `objects[i]`, all `steps` long
    (`steps` None: the first object sets it)."""
    field = f"objects[{i}]"
    if not isinstance(o, Mapping):
        raise ScenarioError(path, field, f"expected an object, got {type(o).__name__}")
    pos = _points(require(o, "position", path, f"{field}.position"), path, f"{field}.position")
    steps = len(pos) if steps is None else steps
    if len(pos) != steps or steps == 0:
        raise ScenarioError(path, f"{field}.position", f"expected {steps} steps, got {len(pos)}")
    vel_raw = o.get("velocity")
    vel = np.zeros((steps, 2)) if vel_raw is None else _points(vel_raw, path, f"{field}.velocity")
    if len(vel) != steps:
        raise ScenarioError(path, f"{field}.velocity", f"expected {steps} steps, got {len(vel)}")
    valid = bool_series(require(o, "valid", path, f"{field}.valid"), steps, path, f"{field}.valid")
    heading = series(require(o, "heading", path, f"{field}.heading"), steps, path, f"{field}.heading")
    kind = require(o, "type", path, f"{field}.type")
    if not isinstance(kind, str):
        raise ScenarioError(path, f"{field}.type", f"expected a str, got {type(kind).__name__}")
    tid = o.get("id", i)
    if isinstance(tid, bool) or not isinstance(tid, (int, str)):
        raise ScenarioError(path, f"{field}.id", f"expected an int or str id, got {type(tid).__name__}")
    return (str(tid), kind, pos, vel, valid, heading, series(o.get("length", 0.0), steps, path, f"{field}.length"),
            series(o.get("width", 0.0), steps, path, f"{field}.width"))


def _tracks(objects: list, path: str) -> tuple[list[Track], int, bool]:
    """The tracks, the step count and whether the file's headings are in degrees (decided over all objects)."""
    parsed, steps = [], None
    for i, o in enumerate(objects):
        parsed.append(_object_series(o, i, steps, path))
        steps = len(parsed[0][2])
    if len({p[0] for p in parsed}) != len(parsed):
        raise ScenarioError(path, "objects.id", "duplicate object ids")
    degrees = _heading_in_degrees([p[5][p[4]] for p in parsed], [p[3][p[4]] for p in parsed])
    tracks = []
    for tid, kind, pos, vel, valid, heading, length, width in parsed:
        h = np.deg2rad(heading) if degrees else heading
        h = (h + math.pi) % (2 * math.pi) - math.pi
        tracks.append(make_track(tid, object_type(_TYPE_NAMES.get(kind.lower(), kind)), pos[:, 0], pos[:, 1], h,
                                 vel[:, 0], vel[:, 1], valid, length, width))
    return tracks, steps, degrees


def _ego(md: Mapping, tracks: list[Track], path: str) -> tuple[str, bool]:
    """The ego's id (the logged SDC, else chosen by rule) and whether it was chosen by rule."""
    sdc = md.get("sdc_track_index")
    if sdc is None:
        ego = choose_ego(tracks)
        if ego is None:
            raise ScenarioError(path, "objects", "missing ego: no sdc_track_index and no vehicle to choose")
        return ego, True
    if isinstance(sdc, bool) or not isinstance(sdc, int) or not 0 <= sdc < len(tracks):
        raise ScenarioError(path, "metadata.sdc_track_index", f"expected an index below {len(tracks)}, got {sdc!r}")
    return tracks[sdc].id, False


def _map(roads: list, path: str) -> tuple[MapData, list[dict]]:
    """Lanes (without connectivity: the format has none), road edges and lines, crosswalks, stop signs."""
    lanes, groups, stop_signs = [], {"road_edge": [], "road_line": [], "crosswalk": [], "other": []}, []
    for i, r in enumerate(roads):
        field = f"roads[{i}]"
        if not isinstance(r, Mapping):
            raise ScenarioError(path, field, f"expected an object, got {type(r).__name__}")
        kind = require(r, "type", path, f"{field}.type")
        if not isinstance(kind, str):
            raise ScenarioError(path, f"{field}.type", f"expected a str, got {type(kind).__name__}")
        pts = _points(require(r, "geometry", path, f"{field}.geometry"), path, f"{field}.geometry")
        rid = str(r.get("id", i))
        if kind == "stop_sign":
            stop_signs.append({"id": rid, "lane_ids": [], "position": pts[0].tolist() if len(pts) else None})
        elif len(pts) == 0:
            continue
        elif kind == "lane":
            lanes.append(Lane(id=rid, centerline=pts, width=np.full(len(pts), DEFAULT_LANE_WIDTH_M),
                              speed_limit_mps=DEFAULT_SPEED_LIMIT_MPS, lane_type=LaneType.SURFACE_STREET,
                              has_connectivity=False))
        else:
            groups[polyline_group(kind)].append(Polyline(id=rid, kind=kind, points=pts))
    map_data = MapData(lanes=tuple(lanes), road_edges=tuple(groups["road_edge"]),
                       road_lines=tuple(groups["road_line"]), crosswalks=tuple(groups["crosswalk"]),
                       other_areas=tuple(groups["other"]))
    return map_data, stop_signs


def _traffic_lights(tl: Any, steps: int, path: str) -> list:
    """One light per controlled lane, its state at every step ('unknown' where the file has none)."""
    if not isinstance(tl, Mapping):
        raise ScenarioError(path, "tl_states", f"expected an object, got {type(tl).__name__}")
    lights = []
    for lane_id, s in tl.items():
        field = f"tl_states[{lane_id}]"
        if not isinstance(s, Mapping) or not isinstance(s.get("state"), list):
            raise ScenarioError(path, f"{field}.state", "expected a list of light states")
        states = ["unknown"] * steps
        idx = s.get("time_index", list(range(len(s["state"]))))
        if not isinstance(idx, list) or len(idx) != len(s["state"]):
            raise ScenarioError(path, f"{field}.time_index", "expected one time index per state")
        for t, st in zip(idx, s["state"]):
            if isinstance(t, int) and 0 <= t < steps:
                states[t] = light_state(st)
        stop = None
        if isinstance(s.get("x"), list) and isinstance(s.get("y"), list) and s["x"] and s["y"]:
            stop = [s["x"][0], s["y"][0]]
        lights.append(make_light(str(lane_id), stop, states, steps, path, field))
    return lights
