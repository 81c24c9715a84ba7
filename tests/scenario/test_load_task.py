"""`load_task`: FILE is the file's own ego, FILE@TRACK another logged vehicle of it as the ego."""

from __future__ import annotations

import pytest

from srpl_sumo.scenario import ScenarioError, load, load_task


def test_file_and_file_at_track(shared_scenarios):
    f = sorted((shared_scenarios / "womd_gpudrive").glob("*.json"))[0]
    own = load(f)
    assert load_task(str(f)).content_hash() == own.content_hash()
    other = own.other_ego_drives(1)[0]
    track = other.ego_id
    s = load_task(f"{f}@{track}")
    assert s.ego_id == track != own.ego_id and s.scenario_id == f"{own.scenario_id}@{track}"
    assert s.content_hash() == other.content_hash()


def test_unknown_track_is_one_line_naming_the_field(shared_scenarios):
    f = sorted((shared_scenarios / "womd_gpudrive").glob("*.json"))[0]
    with pytest.raises(ScenarioError, match="ego_id"):
        load_task(f"{f}@no-such-track")
