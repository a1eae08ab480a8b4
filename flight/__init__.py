"""Flight: planned path -> MAVLink mission (PX4 items, .plan, WPL), fly it over MAVSDK on any
MAVLink vehicle (PX4 SITL or the built-in one), record the track, and report how well it
followed the plan. Imports ``mapping`` (and ``planner`` only for path.json); never the service.
"""
from flight.errors import (
                           AnchorMismatch,
                           ArmingDenied,
                           FlightError,
                           FlightFileError,
                           FlightTimeout,
                           LinkLost,
                           MissionError,
                           NoVehicle,
                           ProfileError,
                           TlogError,
                           UploadRejected,
)
from flight.geo import EARTH_RADIUS_M, GeoPoint, MapProjection, enu_to_ned, ned_to_enu
from flight.mission import Mission, PlannedPath, build_mission, mission_from_items
from flight.mission_items import item_positions
from flight.profile import Profile
from flight.track import Track

__all__ = [
    "FlightError", "MissionError", "ProfileError", "AnchorMismatch", "FlightFileError", "TlogError", "NoVehicle",
    "UploadRejected", "ArmingDenied", "FlightTimeout", "LinkLost", "GeoPoint", "MapProjection", "EARTH_RADIUS_M",
    "enu_to_ned", "ned_to_enu", "Profile", "Mission", "PlannedPath", "build_mission", "mission_from_items",
    "item_positions", "Track",
]
