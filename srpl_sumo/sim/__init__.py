"""The only package that imports libsumo: session, ego dynamics, background traffic, sensors, geometry."""

from .ego import BicycleModel, EgoParams, EgoState
from .metadrive_ego import MetaDriveEgo, MetaDriveEgoParams, metadrive_vehicle_forces
from .geometry import box_circles, box_corners, boxes_overlap, ray_distances
from .sensors import BoundaryIndex, Lidar, RangeSensorConfig, SideDetector
from .session import SimulationError, SumoOptions, SumoSession
from .traffic import BackgroundTraffic, LoggedObjects, ObjectFrame, SumoEgo, TRAFFIC_MODES

__all__ = ["BackgroundTraffic", "BicycleModel", "BoundaryIndex", "EgoParams", "EgoState", "Lidar", "LoggedObjects",
           "MetaDriveEgo", "MetaDriveEgoParams", "ObjectFrame", "RangeSensorConfig", "SideDetector", "SimulationError", "SumoEgo", "SumoOptions",
           "SumoSession", "TRAFFIC_MODES", "box_circles", "box_corners", "boxes_overlap", "metadrive_vehicle_forces",
           "ray_distances"]
