"""Scenario data: one typed, immutable model whatever the source format, its readers, writers,
validation, and (from the synthetic module) generated sets, statistics and rendering."""

from __future__ import annotations

from ..utils.lazy import lazy_exports
from .errors import ScenarioError
from .io import find_scenario_files, iter_scenarios, load, load_all, load_task
from .model import Lane, LaneType, MapData, ObjectType, Polyline, Scenario, Track
from .scenarionet import write_scenarionet, write_scenarionet_dataset
from .tfrecord import write_tfrecord
from .validate import validate_scenario

# pandas and matplotlib load only when these are used
_LAZY = {"generate_set": ".synthetic", "scenario_stats": ".stats", "stats_table": ".stats", "render_scenario": ".render"}
lazy_exports(__name__, _LAZY)


__all__ = [
    "Lane", "LaneType", "MapData", "ObjectType", "Polyline", "Scenario", "ScenarioError", "Track",
    "find_scenario_files", "generate_set", "iter_scenarios", "load", "load_all", "load_task", "render_scenario",
    "scenario_stats", "stats_table", "validate_scenario", "write_scenarionet", "write_scenarionet_dataset",
    "write_tfrecord",
]
