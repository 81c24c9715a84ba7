"""The uninterrupted local smoke run every backend test compares its tables with (once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest
from harness_reference import CACHE

from srpl_sumo.harness import PRESETS, LocalBackend, run_matrix


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke") / "reference"
    res = run_matrix(PRESETS["smoke"], out, LocalBackend(2), cache_root=CACHE, progress=False)
    assert res.ok, res.failed
    return out
