"""Scenario -> SUMO network (plain XML + netconvert), routes, drivable area, cache.

Names load on first use (shapely, scipy), so building the command line stays quick."""

from ..utils.lazy import lazy_exports

_LAZY = {"ConversionError": ".convert", "ConvertedScenario": ".convert", "convert": ".convert",
         "load_converted": ".convert", "DrivableArea": ".drivable", "NetSettings": ".settings",
         "VehiclePlan": ".traffic"}
lazy_exports(__name__, _LAZY)

__all__ = ["ConversionError", "ConvertedScenario", "DrivableArea", "NetSettings", "VehiclePlan", "convert",
           "load_converted"]
