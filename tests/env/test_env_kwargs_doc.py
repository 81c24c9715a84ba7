"""docs/env_kwargs.md names every keyword of the env and every field of DrivingConfig (and the configs it holds)."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pytest

from srpl_sumo.env import DrivingConfig, ScenarioDrivingEnv
from srpl_sumo.env.reward import RewardConfig
from srpl_sumo.env.rules import MetaDriveWeights
from srpl_sumo.sim.ego import EgoParams
from srpl_sumo.sim.sensors import RangeSensorConfig
from srpl_sumo.sim.session import SumoOptions

DOC = Path(__file__).resolve().parents[2] / "docs" / "env_kwargs.md"


def _rows(doc: str) -> set[str]:
    return {line.split("|")[1].strip().strip("`") for line in doc.splitlines() if line.startswith("| `")}


def test_every_env_keyword_is_documented():
    names = set(inspect.signature(ScenarioDrivingEnv.__init__).parameters) - {"self"}
    assert names - _rows(DOC.read_text()) == set()


@pytest.mark.parametrize("cls", [DrivingConfig, RewardConfig, MetaDriveWeights, EgoParams, RangeSensorConfig,
                                 SumoOptions])
def test_every_config_field_is_documented(cls):
    doc = DOC.read_text()
    section = doc.split(f"### `{cls.__name__}`", 1)[1].split("\n### ", 1)[0]
    assert {f.name for f in dataclasses.fields(cls)} - _rows(section) == set()
