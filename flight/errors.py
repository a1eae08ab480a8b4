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


class UploadRejected(FlightError):
    """The vehicle refused the mission upload (``result`` is the MAVLink/MAVSDK result code)."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class ArmingDenied(FlightError):
    """The vehicle refused to arm."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class FlightTimeout(FlightError):
    """A flight phase took longer than allowed (``track`` holds what was recorded so far)."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track


class LinkLost(FlightError):
    """Telemetry stopped mid-flight; ``track`` is the partial track recorded until then."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track


class MissionStartRefused(FlightError):
    """The vehicle kept refusing mission mode (``result``: its last answer); the message carries
    the vehicle's own reason when it gave one."""

    def __init__(self, message: str, result: Any = None):
        super().__init__(message)
        self.result = result


class FlightStalled(FlightError):
    """No progress towards the active mission item for too long; the vehicle was landed there
    and ``track`` holds the flight until then."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track


class LandedEarly(FlightError):
    """The vehicle landed and disarmed before the mission's end without being asked to (PX4's
    failsafe, most often); ``track`` holds the flight until then. A flight that ended so is not
    complete, whatever the mission protocol said last."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track


class LocalisationLost(FlightError):
    """A GPS-denied flight lost its position feed for longer than the error model's
    ``max_dropout_s``: the product landed the vehicle where it was (``track``: what was flown)."""

    def __init__(self, message: str, track: Any = None):
        super().__init__(message)
        self.track = track
