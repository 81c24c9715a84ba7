"""Scenario complexity as the study reports it: vehicles, pedestrians, ego track length, intersection ratio.

Counting rules (ScenarioNet's): a track counts when it has at least one valid sample; "vehicles"
counts every vehicle track, the ego included. The ego crosses an intersection when any valid ego
position lies inside the surface of a lane marked `is_intersection` (centreline buffered by half its
mean width, flat caps). `screened_out` (per scenario: the reason, per set: how many) names the scenarios
that are no driving task (`validate.screen_reason`); they still count in the means.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import shapely

from .model import ObjectType, Scenario
from .validate import screen_reason

STAT_COLUMNS = (
    "count",
    "vehicles",
    "ego_track_length_m",
    "intersection_ratio",
    "pedestrians",
    "cyclists",
    "duration_s",
    "lanes",
    "screened_out",
)


def study_targets() -> dict[str, dict[str, float]]:
    """The study's per-scenario means of its sampled sets (PROTOCOL.md, Datasets)."""
    return {
        "womd": {"vehicles": 85.18, "ego_track_length_m": 130.45, "intersection_ratio": 0.69, "pedestrians": 11.90},
        "nuplan": {"vehicles": 52.18, "ego_track_length_m": 90.42, "intersection_ratio": 0.54, "pedestrians": 22.06},
    }


def intersection_surface(s: Scenario) -> shapely.Geometry | None:
    """Union of the intersection lanes' surfaces (prepared for fast point tests), None if there are none."""
    parts = []
    for lane in s.map.lanes:
        if not lane.is_intersection or len(lane.centerline) == 0:
            continue
        half = max(float(np.mean(lane.width)) if lane.width.size else 0.0, 0.5) / 2.0
        geom = shapely.LineString(lane.centerline) if len(lane.centerline) > 1 else shapely.Point(lane.centerline[0])
        parts.append(geom.buffer(half, cap_style="flat" if len(lane.centerline) > 1 else "round"))
    if not parts:
        return None
    union = shapely.union_all(parts)
    shapely.prepare(union)
    return union


def ego_crosses_intersection(s: Scenario) -> bool:
    surface = intersection_surface(s)
    if surface is None:
        return False
    ego = s.ego
    return bool(shapely.contains_xy(surface, ego.x[ego.valid], ego.y[ego.valid]).any())


def scenario_stats(s: Scenario) -> dict:
    """Per-scenario complexity metrics (see the module docstring for the counting rules)."""
    counts = {kind: 0 for kind in ObjectType}
    for t in s.tracks:
        if t.valid.any():
            counts[t.object_type] += 1
    return {
        "scenario_id": s.scenario_id,
        "dataset": s.dataset,
        "vehicles": counts[ObjectType.VEHICLE],
        "pedestrians": counts[ObjectType.PEDESTRIAN],
        "cyclists": counts[ObjectType.CYCLIST],
        "ego_track_length_m": s.ego.path_length_m(),
        "ego_crosses_intersection": ego_crosses_intersection(s),
        "duration_s": s.duration_s,
        "lanes": len(s.map.lanes),
        "screened_out": screen_reason(s) or "",
    }


def stats_frame(scenarios: Sequence[Scenario]) -> pd.DataFrame:
    """One row of `scenario_stats` per scenario."""
    return pd.DataFrame([scenario_stats(s) for s in scenarios])


def stats_table(sets: Mapping[str, Sequence[Scenario]]) -> pd.DataFrame:
    """Mean per scenario for each named set plus an "all" row over every scenario (index: set name)."""
    return stats_table_from_frames({name: stats_frame(list(scen)) for name, scen in sets.items()})


def stats_table_from_frames(frames: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """`stats_table` from per-scenario rows (`scenario_stats`) gathered while streaming a large set."""
    rows = {name: _summary(f) for name, f in frames.items()}
    non_empty = [f for f in frames.values() if len(f)]
    rows["all"] = _summary(pd.concat(non_empty, ignore_index=True) if non_empty else pd.DataFrame())
    table = pd.DataFrame.from_dict(rows, orient="index", columns=list(STAT_COLUMNS))
    table.index.name = "set"
    return table


def _summary(f: pd.DataFrame) -> dict[str, float]:
    if len(f) == 0:
        return {c: (0 if c == "count" else float("nan")) for c in STAT_COLUMNS}
    return {
        "count": len(f),
        "vehicles": float(f["vehicles"].mean()),
        "ego_track_length_m": float(f["ego_track_length_m"].mean()),
        "intersection_ratio": float(f["ego_crosses_intersection"].mean()),
        "pedestrians": float(f["pedestrians"].mean()),
        "cyclists": float(f["cyclists"].mean()),
        "duration_s": float(f["duration_s"].mean()),
        "lanes": float(f["lanes"].mean()),
        "screened_out": int((f["screened_out"] != "").sum()),
    }
