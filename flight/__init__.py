"""Flight: planned path -> MAVLink mission (PX4 items, .plan, WPL), fly it over MAVSDK on any
MAVLink vehicle (PX4 SITL or the built-in one), record the track, and report how well it
followed the plan. Imports ``mapping`` (and ``planner`` only for path.json); never the service.
"""
# Only the light names are re-exported here: ``import flight.sim`` (the built-in vehicle's own
# process, started for every flight) used to load the map stack through ``flight.mission`` (~1 s
# of CPU and 2.6 s wall on a loaded machine before the vehicle answered). Missions, profiles and
# tracks are imported from their modules (``flight.mission``, ``flight.profile``, ``flight.track``).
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

__all__ = [
    "AnchorMismatch", "ArmingDenied", "FlightError", "FlightFileError", "FlightTimeout", "LinkLost", "MissionError",
    "NoVehicle", "ProfileError", "TlogError", "UploadRejected", "EARTH_RADIUS_M", "GeoPoint", "MapProjection",
    "enu_to_ned", "ned_to_enu",
]
