"""Nocturne's earlier JSON layout (`{"x": [...], "y": [...]}` per position, velocity and road geometry) reads
as the same scenario as today's list-of-points layout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from srpl_sumo.scenario import ScenarioError, load


def _to_xy_lists(points: list) -> dict:
    return {"x": [p["x"] for p in points], "y": [p["y"] for p in points]}


def _older_layout(raw: dict) -> dict:
    for o in raw["objects"]:
        o["position"] = _to_xy_lists(o["position"])
        if "velocity" in o:
            o["velocity"] = _to_xy_lists(o["velocity"])
    for r in raw["roads"]:
        r["geometry"] = _to_xy_lists(r["geometry"])
    return raw


def test_older_nocturne_layout_reads_equal(shared_scenarios: Path, tmp_path: Path) -> None:
    src = sorted((shared_scenarios / "womd_gpudrive").glob("*.json"))[0]
    raw = json.loads(src.read_text())
    older = tmp_path / src.name
    older.write_text(json.dumps(_older_layout(raw)))
    today, earlier = load(src), load(older)
    assert earlier.content_hash() == today.content_hash()
    assert earlier.ego_id == today.ego_id and len(earlier.tracks) == len(today.tracks) > 0
    assert earlier.metadata["heading_unit"] == today.metadata["heading_unit"]


def test_older_layout_unequal_lists_named(tmp_path: Path) -> None:
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"objects": [{"position": {"x": [0, 1], "y": [0]}, "heading": [0, 0], "valid": [1, 1],
                                          "type": "vehicle"}], "roads": []}))
    with pytest.raises(ScenarioError, match=r"bad.json: objects\[0\].position: x has 2 values, y has 1"):
        load(f)
