"""Real-data fixtures shared by the env's figure tests: one conversion cache and one screening per session."""

from __future__ import annotations

import pytest

from srpl_sumo.net.screening import screen_scenarios
from srpl_sumo.scenario import find_scenario_files


@pytest.fixture(scope="session")
def real_nets(tmp_path_factory):
    """Conversion cache of the real scenarios, shared by the modules that drive them."""
    return tmp_path_factory.mktemp("real_nets")


@pytest.fixture(scope="session")
def real_driving_tasks(shared_scenarios, real_nets):
    """The driving tasks among the 18 real scenarios: scene-0553's logged ego never moves (screened out)."""
    files = find_scenario_files([shared_scenarios])
    assert len(files) == 18
    kept, screened = screen_scenarios(files, cache_root=real_nets)
    assert [row["kind"] for row in screened] == ["parked ego"] and "scene-0553" in screened[0]["reason"]
    return kept
