"""Shared fixtures: the real scenarios beside the project (never copied into it)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "scenarios"


@pytest.fixture(scope="session")
def shared_scenarios() -> Path:
    """The real scenario folder; missing data fails under CI=true, else skips."""
    if not SHARED.is_dir():
        msg = f"real scenarios not found at {SHARED}"
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return SHARED
