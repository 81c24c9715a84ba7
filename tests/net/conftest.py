"""Real scenarios converted once per session into a temporary cache (shared by the net tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

from srpl_sumo.net import convert
from srpl_sumo.scenario import find_scenario_files, load


@pytest.fixture(scope="session")
def converted_real(shared_scenarios: Path, tmp_path_factory: pytest.TempPathFactory) -> list[tuple]:
    """(scenario, ConvertedScenario) for every real scenario file."""
    cache = tmp_path_factory.mktemp("sumo_nets")
    out = []
    for f in find_scenario_files([shared_scenarios]):
        sc = load(f)
        out.append((sc, convert(sc, cache)))
    return out
