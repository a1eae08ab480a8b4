"""The flight layer's errors: one base type (``FlightError``) the CLI prints as one line and the
service maps to 4xx, with subclasses for the failures a caller may want to tell apart."""
from __future__ import annotations

from typing import Any


class FlightError(RuntimeError):
    """Anything the flight layer cannot do, with a message a user can act on."""

    #: what was flown before the failure (a ``flight.track.Track``), when a flight was under way
    track: Any = None
    #: the tracking report of that partial flight, once written
    report: dict[str, Any] | None = None



class VehicleRefusal(FlightError):
    """The vehicle said no to a request; ``result`` is its MAVLink/MAVSDK answer."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class InFlightFailure(FlightError):
    """A flight that ended before its mission's end; ``track`` holds what was flown until then
    (none when it ended before take-off)."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track


class MissionError(FlightError, ValueError):
    """A plan, profile, anchoring or mission item that cannot become (or come from) a mission."""


class ProfileError(MissionError):
    """A flight profile value out of range."""


class AnchorMismatch(MissionError):
    """The vehicle's home is not where the map's fixed georeference puts the start point."""


class FlightFileError(FlightError, ValueError):
    """A mission file (.plan, WPL, mission_items.json, path.json) that cannot be read."""


class TlogError(FlightError, ValueError):
    """A telemetry log that cannot be read or holds no usable flight."""


class NoVehicle(FlightError):
    """No MAVLink vehicle answered on the connection URL in time."""


class UploadRejected(VehicleRefusal):
    """The vehicle refused the mission upload (``result`` is the MAVLink/MAVSDK result code)."""


class ArmingDenied(VehicleRefusal):
    """The vehicle refused to arm."""


class FlightTimeout(InFlightFailure):
    """A flight phase took longer than allowed (``track`` holds what was recorded so far)."""


class LinkLost(InFlightFailure):
    """Telemetry stopped mid-flight; ``track`` is the partial track recorded until then."""


class MissionStartRefused(VehicleRefusal):
    """The vehicle kept refusing mission mode (``result``: its last answer); the message carries
    the vehicle's own reason when it gave one."""


class FlightStalled(InFlightFailure):
    """No progress towards the active mission item for too long; the vehicle was landed there
    and ``track`` holds the flight until then."""


class LandedEarly(InFlightFailure):
    """The vehicle landed and disarmed before the mission's end without being asked to (PX4's
    failsafe, most often); ``track`` holds the flight until then. A flight that ended so is not
    complete, whatever the mission protocol said last."""


class LocalisationLost(InFlightFailure):
    """A GPS-denied flight lost its position feed for longer than the error model's
    ``max_dropout_s``: the product landed the vehicle where it was (``track``: what was flown)."""
