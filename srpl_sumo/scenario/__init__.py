"""Scenario data: one typed, immutable model whatever the source format."""

from .errors import ScenarioError
from .model import Lane, LaneType, MapData, ObjectType, Polyline, Scenario, Track

__all__ = ["Lane", "LaneType", "MapData", "ObjectType", "Polyline", "Scenario", "ScenarioError", "Track"]
