"""Geodesy and frames, in one place.

* PX4's azimuthal-equidistant projection (``MapProjection::project`` / ``reproject`` in PX4
  ``src/lib/geo/geo.cpp``, sphere R = 6 371 000 m), so that what we upload lands exactly where
  PX4 puts it. PX4's local x is north and y is east.
* The only ENU <-> NED conversion of the project (map frame is ENU, MAVLink local is NED).
* MAVLink ``*_INT`` degree encoding (1e-7 degrees).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.errors import MissionError

#: PX4 ``CONSTANTS_RADIUS_OF_EARTH`` (metres).
EARTH_RADIUS_M = 6371000.0


@dataclass(frozen=True)
class GeoPoint:
    """A geodetic position: latitude / longitude in degrees, altitude AMSL in metres."""

    lat: float
    lon: float
    alt: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.lat, self.lon, self.alt)
        if not all(np.isfinite(v) for v in vals):
            raise MissionError(f"geodetic position must be finite numbers, got lat={self.lat} lon={self.lon} alt={self.alt}")
        if not -90.0 <= self.lat <= 90.0:
            raise MissionError(f"latitude {self.lat} is outside [-90, 90] degrees")
        if not -180.0 <= self.lon <= 180.0:
            raise MissionError(f"longitude {self.lon} is outside [-180, 180] degrees")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GeoPoint:
        """Accept ``{lat, lon, alt}`` or the recordings' ``{lat_deg, lon_deg, abs_alt_m|alt_amsl_m}``."""
        try:
            lat = d["lat"] if "lat" in d else d["lat_deg"]
            lon = d["lon"] if "lon" in d else d["lon_deg"]
            alt = next((d[k] for k in ("alt", "abs_alt_m", "alt_amsl_m", "alt_m") if k in d), 0.0)
            return cls(float(lat), float(lon), float(alt))
        except (KeyError, TypeError, ValueError) as exc:
            raise MissionError(f"not a geodetic position (need lat, lon, alt): {d!r}") from exc


#: PX4 SITL SIH's spawn point (its SIH_LOC_LAT0, SIH_LOC_LON0 and SIH_LOC_H0 defaults, Zurich, 489.4 m
#: AMSL): where the built-in vehicle spawns too, and the home a mission is anchored to when neither
#: its map has a georeference nor the caller gives one. One value: a mission exported for SITL
#: said 488.0 m (Gazebo's iris world) while the vehicles it was for stood at 489.4 m.
PX4_SITL_HOME = GeoPoint(47.397742, 8.545594, 489.4)


class MapProjection:
    """PX4's ``MapProjection`` around a reference point, vectorised over numpy arrays."""

    def __init__(self, ref_lat_deg: float, ref_lon_deg: float):
        self.ref_lat = np.radians(float(ref_lat_deg))
        self.ref_lon = np.radians(float(ref_lon_deg))
        self._sin = np.sin(self.ref_lat)
        self._cos = np.cos(self.ref_lat)

    def project(self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """lat/lon (degrees) -> (north, east) metres from the reference."""
        lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
        lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
        sin_lat, cos_lat = np.sin(lat), np.cos(lat)
        cos_d_lon = np.cos(lon - self.ref_lon)
        arg = np.clip(self._sin * sin_lat + self._cos * cos_lat * cos_d_lon, -1.0, 1.0)
        c = np.arccos(arg)
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(np.abs(c) > 0, c / np.sin(c), 1.0)
        north = k * (self._cos * sin_lat - self._sin * cos_lat * cos_d_lon) * EARTH_RADIUS_M
        east = k * cos_lat * np.sin(lon - self.ref_lon) * EARTH_RADIUS_M
        return north, east

    def reproject(self, north: npt.ArrayLike, east: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(north, east) metres from the reference -> lat/lon degrees."""
        x = np.asarray(north, dtype=np.float64) / EARTH_RADIUS_M
        y = np.asarray(east, dtype=np.float64) / EARTH_RADIUS_M
        c = np.sqrt(x * x + y * y)
        sin_c, cos_c = np.sin(c), np.cos(c)
        with np.errstate(invalid="ignore", divide="ignore"):
            lat = np.arcsin(np.where(c > 0, cos_c * self._sin + x * sin_c * self._cos / np.where(c > 0, c, 1.0), self._sin))
            lon = self.ref_lon + np.where(c > 0, np.arctan2(y * sin_c, c * self._cos * cos_c - x * self._sin * sin_c), 0.0)
        return np.degrees(lat), np.degrees(lon)


def enu_to_ned(p: npt.ArrayLike) -> np.ndarray:
    """(..., 3) ENU -> NED (the project's single frame swap)."""
    a = np.asarray(p, dtype=np.float64)
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def ned_to_enu(p: npt.ArrayLike) -> np.ndarray:
    """(..., 3) NED -> ENU (the same swap; it is its own inverse)."""
    return enu_to_ned(p)


def enu_to_geodetic(ref: GeoPoint, enu: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ENU metres relative to ``ref`` -> (lat deg, lon deg, alt AMSL m)."""
    a = np.asarray(enu, dtype=np.float64)
    lat, lon = MapProjection(ref.lat, ref.lon).reproject(a[..., 1], a[..., 0])
    return lat, lon, ref.alt + a[..., 2]


def geodetic_to_enu(ref: GeoPoint, lat: npt.ArrayLike, lon: npt.ArrayLike, alt: npt.ArrayLike | None = None) -> np.ndarray:
    """(lat, lon[, alt AMSL]) -> ENU metres relative to ``ref`` (up = 0 when alt is None)."""
    north, east = MapProjection(ref.lat, ref.lon).project(lat, lon)
    up = np.zeros_like(north) if alt is None else np.asarray(alt, dtype=np.float64) - ref.alt
    return np.stack([east, north, up], axis=-1)


def deg_to_e7(deg: npt.ArrayLike) -> np.ndarray | int:
    """Degrees -> MAVLink ``int32`` 1e-7 degrees (rounded, as PX4 and QGC do)."""
    v = np.rint(np.asarray(deg, dtype=np.float64) * 1e7).astype(np.int64)
    return int(v) if v.ndim == 0 else v


def e7_to_deg(v: npt.ArrayLike) -> np.ndarray | float:
    d = np.asarray(v, dtype=np.float64) / 1e7
    return float(d) if d.ndim == 0 else d
