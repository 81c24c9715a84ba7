"""Helpers shared by the readers: checked field access, documented defaults, the ego rule."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .errors import ScenarioError
from .model import Lane, ObjectType, Track

DEFAULT_LANE_WIDTH_M = 3.5
"""Lane width when the source gives none (GPUDrive) or only zeros (some WOMD lanes)."""
LANE_WIDTH_RANGE_M = (2.5, 5.0)
"""Estimated or derived lane widths are clipped to this range (WOMD half-widths measure to the
nearest boundary, which can be a far road edge: 90 m was seen)."""
DEFAULT_SPEED_LIMIT_MPS = 13.4
"""30 mph, an urban default where the source has no speed limit (GPUDrive, nuScenes)."""
DEFAULT_DT_S = 0.1
MPH_TO_MPS = 0.44704
ABSURD_COORDINATE_M = 1e7

LIGHT_STATES = ("unknown", "stop", "caution", "go")
_LIGHT_ALIASES = {
    "LANE_STATE_UNKNOWN": "unknown", "LANE_STATE_ARROW_STOP": "stop", "LANE_STATE_STOP": "stop",
    "LANE_STATE_FLASHING_STOP": "stop", "LANE_STATE_ARROW_CAUTION": "caution", "LANE_STATE_CAUTION": "caution",
    "LANE_STATE_FLASHING_CAUTION": "caution", "LANE_STATE_ARROW_GO": "go", "LANE_STATE_GO": "go",
    "STOP": "stop", "CAUTION": "caution", "GO": "go", "UNKNOWN": "unknown", "RED": "stop", "YELLOW": "caution",
    "GREEN": "go",
}

_OBJECT_TYPES = {"VEHICLE": ObjectType.VEHICLE, "PEDESTRIAN": ObjectType.PEDESTRIAN, "CYCLIST": ObjectType.CYCLIST}


def object_type(name: Any) -> ObjectType:
    """VEHICLE/PEDESTRIAN/CYCLIST (any case); cones, barriers and unknown kinds are OTHER."""
    return _OBJECT_TYPES.get(str(name).upper(), ObjectType.OTHER)


def light_state(name: Any) -> str:
    """One of `LIGHT_STATES`; arrows and flashing lights fold into their colour."""
    s = str(name)
    return s if s in LIGHT_STATES else _LIGHT_ALIASES.get(s.upper(), "unknown")


def normalise_dataset(name: Any) -> str:
    s = str(name or "").strip().lower()
    return {"waymo": "womd", "womd": "womd", "nuscenes": "nuscenes", "nuplan": "nuplan"}.get(s, s or "unknown")


def require(mapping: Any, key: str, path: str, field: str) -> Any:
    if not isinstance(mapping, Mapping):
        raise ScenarioError(path, field.rsplit(".", 1)[0] or field, f"expected a mapping, got {type(mapping).__name__}")
    if key not in mapping:
        raise ScenarioError(path, field, "missing")
    return mapping[key]


def float_array(value: Any, path: str, field: str, *, min_cols: int | None = None) -> np.ndarray:
    """`value` as float64; with `min_cols`, an (N, >=min_cols) table. Never lets numpy raise."""
    if isinstance(value, (str, bytes, Mapping)) or value is None:
        raise ScenarioError(path, field, f"expected numbers, got {type(value).__name__}")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as e:
        raise ScenarioError(path, field, f"expected numbers ({type(e).__name__}: {e})") from None
    if min_cols is not None:
        if a.size == 0:
            return np.zeros((0, min_cols))
        if a.ndim != 2 or a.shape[1] < min_cols:
            raise ScenarioError(path, field, f"expected an (N, {min_cols}+) array, got shape {a.shape}")
    return a


def series(value: Any, steps: int, path: str, field: str) -> np.ndarray:
    """A per-step series of length `steps` from (T,), (T,1) or a scalar (broadcast)."""
    a = float_array(value, path, field)
    if a.ndim == 0:
        return np.full(steps, float(a))
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != 1 or a.shape[0] != steps:
        raise ScenarioError(path, field, f"expected {steps} values, got shape {a.shape}")
    return a


def bool_series(value: Any, steps: int, path: str, field: str) -> np.ndarray:
    if isinstance(value, (list, tuple)) and not all(isinstance(v, (bool, int, float, np.bool_, np.number)) for v in value):
        bad = next(v for v in value if not isinstance(v, (bool, int, float, np.bool_, np.number)))
        raise ScenarioError(path, field, f"expected booleans, got {type(bad).__name__}")
    a = series(value, steps, path, field)
    if not np.isfinite(a).all():
        raise ScenarioError(path, field, "non-finite validity flag")
    return a > 0.5


def make_track(track_id: str, kind: ObjectType, x: np.ndarray, y: np.ndarray, heading: np.ndarray,
               vx: np.ndarray, vy: np.ndarray, valid: np.ndarray, length: np.ndarray, width: np.ndarray) -> Track:
    """A Track whose masked samples are zeroed (sources put 0, -1e4 or 1e-4 there)."""
    def clean(a: np.ndarray) -> np.ndarray:
        return np.where(valid, a, 0.0)

    return Track(id=track_id, object_type=kind, x=clean(x), y=clean(y), heading=clean(heading), vx=clean(vx),
                 vy=clean(vy), valid=valid, length=clean(length), width=clean(width))


MIN_EGO_PATH_M = 5.0
"""An ego whose logged path is shorter than this is parked: no driving task (screened out)."""
EGO_MIN_VALID_STEPS = 21
"""A vehicle chosen as ego is valid for at least this many steps (2 s at 10 Hz)."""
EGO_MIN_ON_LANE = 0.5
"""...and at least this fraction of its valid positions lie on a car lane (within half the lane's
width + `EGO_LANE_SLACK_M` of its centreline, heading within 60 deg): a proxy, in the scenario stage,
for a path the network stage can route."""
EGO_LANE_SLACK_M = 1.0


def choose_ego(tracks: Sequence[Track], lanes: Sequence[Lane] = ()) -> str | None:
    """The documented rule when a file names no ego: among vehicles valid for at least
    `EGO_MIN_VALID_STEPS` whose path is at least `MIN_EGO_PATH_M` and whose validity has no gap over 10% of its span, and (when lanes are given) that
    drive on car lanes (`EGO_MIN_ON_LANE`), the one with the longest path; failing that, the longest
    moving path; failing that, the vehicle with the most valid samples (a parked ego, which screening
    then refuses). Full validity is not asked: a vehicle seen for 68 of 91 steps drives a real task."""
    vehicles = [t for t in tracks if t.object_type is ObjectType.VEHICLE]
    moving = [t for t in vehicles if int(t.valid.sum()) >= EGO_MIN_VALID_STEPS and _gap_free(t)
              and t.path_length_m() >= MIN_EGO_PATH_M]
    on_lane = [t for t in moving if _on_lane_fraction(t, lanes) >= EGO_MIN_ON_LANE] if lanes else moving
    for pool in (on_lane, moving):
        if pool:
            return max(pool, key=lambda t: (t.path_length_m(), int(t.valid.sum()))).id
    if vehicles:
        return max(vehicles, key=lambda t: (int(t.valid.sum()), t.path_length_m())).id
    return None


def _gap_free(t: Track) -> bool:
    """Valid for at least 90% of the steps between its first and last valid one (gaps are interpolated)."""
    idx = np.flatnonzero(t.valid)
    return len(idx) > 0 and len(idx) >= 0.9 * (idx[-1] - idx[0] + 1)


def _on_lane_fraction(t: Track, lanes: Sequence[Lane]) -> float:
    import shapely  # local: only files that name no ego need it

    xy = t.xy[t.valid]
    if len(xy) == 0:
        return 0.0
    heading = t.heading[t.valid]
    lines, halves, lane_heading = [], [], []
    for lane in lanes:
        c = lane.centerline
        if not lane.lane_type.carries_cars or len(c) < 2:
            continue
        seg_h = np.arctan2(np.diff(c[:, 1]), np.diff(c[:, 0]))
        for k in range(len(c) - 1):
            lines.append(c[k:k + 2])
            halves.append(0.5 * float(np.mean(lane.width)) if lane.width.size else DEFAULT_LANE_WIDTH_M / 2)
            lane_heading.append(seg_h[k])
    if not lines:
        return 0.0
    tree = shapely.STRtree(shapely.linestrings(np.asarray(lines)))
    reach = max(halves) + EGO_LANE_SLACK_M
    pt, seg = tree.query(shapely.points(xy), predicate="dwithin", distance=reach)
    if len(pt) == 0:
        return 0.0
    dist = shapely.distance(shapely.points(xy[pt]), tree.geometries[seg])
    dh = np.abs((heading[pt] - np.asarray(lane_heading)[seg] + np.pi) % (2 * np.pi) - np.pi)
    ok = (dist <= np.asarray(halves)[seg] + EGO_LANE_SLACK_M) & (dh <= np.radians(60.0))
    return float(len(np.unique(pt[ok])) / len(xy))


def _span_m(t: Track) -> float:
    xy = t.xy[t.valid]
    return float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0)))) if len(xy) >= 2 else 0.0


def polygon_width_m(polygon: np.ndarray | None, centerline: np.ndarray) -> float:
    """Lane width from its outline: area / centreline length, clipped; the default when unusable."""
    length = float(np.hypot(*np.diff(centerline, axis=0).T).sum()) if len(centerline) >= 2 else 0.0
    if polygon is None or len(polygon) < 3 or length < 0.5:
        return DEFAULT_LANE_WIDTH_M
    x, y = polygon[:, 0], polygon[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if not math.isfinite(area) or area <= 0:
        return DEFAULT_LANE_WIDTH_M
    return float(np.clip(area / length, *LANE_WIDTH_RANGE_M))


def half_widths_to_width_m(half: np.ndarray) -> np.ndarray:
    """WOMD/ScenarioNet (N, 2) left/right half-widths -> full width per point.

    Both sides known: their sum; one side 0 (no boundary there): twice the other; both 0: the
    default; then clipped to `LANE_WIDTH_RANGE_M`."""
    left, right = half[:, 0], half[:, 1]
    full = np.where((left > 0) & (right > 0), left + right, 2.0 * np.maximum(left, right))
    full = np.where(np.isfinite(full) & (full > 0), full, DEFAULT_LANE_WIDTH_M)
    return np.clip(full, *LANE_WIDTH_RANGE_M)


def id_list(value: Any, path: str, field: str) -> tuple[str, ...]:
    """Lane references: ids, or dicts with a `feature_id` (WOMD neighbours)."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes, int, Mapping)) or not hasattr(value, "__iter__"):
        raise ScenarioError(path, field, f"expected a list of lane ids, got {type(value).__name__}")
    out = []
    for v in value:
        if isinstance(v, Mapping):
            v = v.get("feature_id", v.get("id"))
        if isinstance(v, (np.integer, np.floating)):
            v = v.item()
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if not isinstance(v, (str, int)) or isinstance(v, bool):
            raise ScenarioError(path, field, f"expected a lane id, got {type(v).__name__}")
        out.append(str(v))
    return tuple(out)


def plain_id(value: Any, path: str, field: str) -> str:
    if isinstance(value, (np.integer,)):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ScenarioError(path, field, f"expected a str or int id, got {type(value).__name__}")
    return str(value)


def plain_value(v: Any) -> Any:
    """JSON-friendly copy for `Scenario.metadata`."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): plain_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, set, frozenset)):
        return [plain_value(x) for x in v]
    return v
