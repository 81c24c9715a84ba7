"""Scenario -> SUMO network (plain XML + netconvert), routes, drivable area, cache."""

from .convert import ConversionError, ConvertedScenario, convert, load_converted
from .drivable import DrivableArea
from .settings import NetSettings
from .traffic import VehiclePlan

__all__ = ["ConversionError", "ConvertedScenario", "DrivableArea", "NetSettings", "VehiclePlan", "convert",
           "load_converted"]
