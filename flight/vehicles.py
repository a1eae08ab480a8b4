"""Which vehicle a flight flies on: the built-in simulator, a PX4 SITL SIH this process starts
from the configured build folder, or any MAVLink vehicle already running at a URL.

``open_vehicle(spec, ...)`` is a context manager yielding a ``Vehicle``: its connection ``url``,
whether its ground is a flat plane at the home altitude (both simulators; a real vehicle or a
simulator with terrain stands on the real floor), and, for the vehicles started here, their logs.

Spec strings (CLI ``--vehicle``, service vehicle kinds):
``builtin`` (or None) the built-in vehicle; ``px4-sitl`` a fresh PX4 SITL SIH per flight from
``$CORRIDOR_PX4_SITL``; a MAVLink URL in one of ``flight.links.LINK_FORMS``
(``udpin://0.0.0.0:14540``, ``tcp://127.0.0.1:5760``, ``serial:///dev/ttyACM0:57600``) a vehicle
somebody else started.

``gps="off"`` (``px4-sitl`` only) flies GPS-denied: PX4 boots with GPS and barometer fusion off
(``flight.odometry.gps_denied_params``) and the simulated LiDAR localisation
(``flight.odometry.OdometryFeed`` in its own process, error model ``odometry``) is its position source. Every
``px4-sitl`` vehicle carries a feed (``Vehicle.odometry``): with GPS it only records SIH's
ground truth beside PX4's estimate, for the estimator-error figures of the report.
"""
from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Literal

from flight.errors import FlightError
from flight.links import LINK_FORMS, parse_link_url
from flight.odometry import FeedProcess, gps_denied_params
from flight.odometry_model import OdometryErrorModel
from flight.px4_sitl import Px4Sitl, launch_px4_sitl
from flight.sim import launch_vehicle

BUILTIN = "builtin"
PX4_SITL = "px4-sitl"


@dataclass
class Vehicle:
    """A vehicle ready to be flown."""

    kind: str                       # builtin | px4-sitl | url
    url: str
    flat_ground: bool | None        # ground = plane at home altitude (SITL without terrain); None: ask the
                                    # vehicle once connected (a URL vehicle: PX4 SIH or not, flight.identity)
    description: str
    collect_logs: Callable[[str], dict] = field(default=lambda _out_dir: {})
    options: dict = field(default_factory=dict)
    odometry: FeedProcess | None = None   # px4-sitl: truth recorder, and the position feed without GPS


def vehicle_kind(spec: str | None) -> str:
    """``builtin``, ``px4-sitl`` or ``url`` for a spec string (see module doc)."""
    if spec in (None, "", BUILTIN, "sim"):
        return BUILTIN
    if spec == PX4_SITL:
        return PX4_SITL

    if "://" in spec:
        parse_link_url(spec)     # a bad URL fails here, before any planning, naming the accepted forms
        return "url"
    raise FlightError(f"vehicle {spec!r}: give 'builtin', 'px4-sitl' or a MAVLink URL: " + ", ".join(LINK_FORMS))


@contextlib.contextmanager
def open_vehicle(spec: str | None, *, speedup: float = 1.0, noise: float = 0.0, seed: int = 0,
                 vehicle_options: dict | None = None, px4_sitl: str | None = None,
                 flat_ground: bool | None = None, gps: Literal["on", "off"] = "on",
                 odometry: OdometryErrorModel | None = None) -> Iterator[Vehicle]:
    """Start (or just name) the vehicle of ``spec`` for one flight and stop it afterwards.
    ``flat_ground`` overrides the default; a URL vehicle's default is None: decided from the
    vehicle's own parameters once connected (PX4 SIH: flat, anything else: the real floor).
    ``gps="off"``: a GPS-denied ``px4-sitl`` on the simulated localisation with error model
    ``odometry`` (default: map-based localisation)."""
    kind = vehicle_kind(spec)
    if gps not in ("on", "off"):
        raise FlightError(f"gps {gps!r}: give 'on' or 'off'")
    if gps == "off" and kind != PX4_SITL:
        raise FlightError(f"gps off needs vehicle '{PX4_SITL}' (the product starts it with its position feed); "
                          f"vehicle {spec or BUILTIN!r} has no external-vision input the product controls")
    if odometry is not None and gps != "off":
        raise FlightError("an odometry error model applies to GPS-denied flights only: add gps off")
    if kind == BUILTIN:
        handle = launch_vehicle(speedup=speedup, noise=noise, seed=seed, **(vehicle_options or {}))
        try:
            yield Vehicle(BUILTIN, handle.url, True if flat_ground is None else flat_ground,
                          f"built-in vehicle (speed-up {speedup}, noise {noise})",
                          options={"speedup": speedup, "noise": noise, "seed": seed})
        finally:
            handle.stop()
    elif kind == PX4_SITL:
        with _px4_sitl(px4_sitl, gps, odometry) as (sitl, feed):
            what = "GPS-denied on simulated LiDAR localisation" if gps == "off" else "GPS"
            yield Vehicle(PX4_SITL, sitl.url, True if flat_ground is None else flat_ground,
                          f"PX4 SITL SIH instance {sitl.instance}, {what} ({sitl.options['build']}, nice {sitl.options['nice']})",
                          collect_logs=sitl.collect_logs, options={"instance": sitl.instance, "gps": gps},
                          odometry=feed)
    else:
        yield Vehicle("url", str(spec), flat_ground, f"MAVLink vehicle at {spec}")


@contextlib.contextmanager
def _px4_sitl(build: str | None, gps: str, model: OdometryErrorModel | None) -> Iterator[tuple[Px4Sitl, FeedProcess]]:
    """A fresh PX4 SITL with its feed on the SIH link: started before PX4 is waited for (a
    GPS-denied PX4 is "ready for takeoff" only with a position), stopped after PX4."""
    denied = gps == "off"
    model = model or OdometryErrorModel()
    feeds: list[FeedProcess] = []

    def start_feed(sitl: Px4Sitl) -> None:
        feeds.append(FeedProcess(sitl.instance, model, send=denied).start())

    try:
        sitl = launch_px4_sitl(build, boot_params=gps_denied_params(model) if denied else None,
                               before_ready=start_feed)
    except BaseException:
        for f in feeds:
            f.stop()
        raise
    try:
        yield sitl, feeds[0]
    finally:
        try:
            for f in feeds:
                f.stop()
        finally:
            sitl.stop()
