"""Which vehicle a flight flies on: the built-in simulator, a PX4 SITL SIH this process starts
from the configured build folder, or any MAVLink vehicle already running at a URL.

``VehicleSpec`` says which vehicle one flight flies and how the product starts it (the one value
that travels from the CLI and the service through ``flight.run.fly_plan``); ``open_vehicle(spec)``
is a context manager yielding a ``Vehicle``: its connection ``url``,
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
from typing import Any, Literal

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
    collect_logs: Callable[[str], dict[str, str]] = field(default=lambda _out_dir: {})
    options: dict[str, Any] = field(default_factory=dict)
    odometry: FeedProcess | None = None   # px4-sitl: truth recorder, and the position feed without GPS


@dataclass(frozen=True)
class VehicleSpec:
    """Which vehicle one flight flies, checked when it is made (a GPS-denied built-in vehicle or a
    bad URL is an error before any planning or vehicle start).

    ``url``: None / ``builtin`` the built-in vehicle, ``px4-sitl`` a fresh PX4 SITL SIH from
    ``px4_sitl`` (default ``$CORRIDOR_PX4_SITL``), else a MAVLink URL. ``speedup``, ``noise``,
    ``seed``, ``options`` (``launch_vehicle``'s keywords: home, fault switches): the built-in
    vehicle's. ``flat_ground`` overrides the default ground (a URL vehicle's default None is
    decided from its own parameters once connected: PX4 SIH flat, anything else the real floor).
    ``gps="off"``: ``px4-sitl`` GPS-denied on the simulated localisation with error model
    ``odometry`` (``error_model()``: default map-based localisation)."""

    url: str | None = None
    speedup: float = 1.0
    noise: float = 0.0
    seed: int = 0
    options: dict[str, Any] | None = None
    px4_sitl: str | None = None
    flat_ground: bool | None = None
    gps: Literal["on", "off"] = "on"
    odometry: OdometryErrorModel | None = None

    def __post_init__(self) -> None:
        kind = self.kind
        if self.gps not in ("on", "off"):
            raise FlightError(f"gps {self.gps!r}: give 'on' or 'off'")
        if self.gps == "off" and kind != PX4_SITL:
            raise FlightError(f"gps off needs vehicle '{PX4_SITL}' (the product starts it with its position feed); "
                              f"vehicle {self.url or BUILTIN!r} has no external-vision input the product controls")
        if self.odometry is not None and self.gps != "off":
            raise FlightError("an odometry error model applies to GPS-denied flights only: add gps off")
        if self.speedup <= 0:
            raise FlightError(f"speed-up must be > 0, got {self.speedup}")

    @property
    def kind(self) -> str:
        return vehicle_kind(self.url)

    def error_model(self) -> OdometryErrorModel | None:
        """The localisation error model of a GPS-denied flight (the default one unless given),
        None with GPS: what the clearance gate's drift margin and the feed both read."""
        if self.gps != "off":
            return None
        return self.odometry or OdometryErrorModel()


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
def open_vehicle(spec: VehicleSpec) -> Iterator[Vehicle]:
    """Start (or just name) the vehicle of ``spec`` for one flight and stop it afterwards."""
    kind, flat = spec.kind, spec.flat_ground
    if kind == BUILTIN:
        handle = launch_vehicle(speedup=spec.speedup, noise=spec.noise, seed=spec.seed, **(spec.options or {}))
        try:
            if handle.url is None:
                raise FlightError("the built-in vehicle on a serial link has no URL to fly it through: "
                                  "connect to the cable's other end with a serial:// vehicle URL")
            yield Vehicle(BUILTIN, handle.url, True if flat is None else flat,
                          f"built-in vehicle (speed-up {spec.speedup}, noise {spec.noise})",
                          options={"speedup": spec.speedup, "noise": spec.noise, "seed": spec.seed})
        finally:
            handle.stop()
    elif kind == PX4_SITL:
        with _px4_sitl(spec.px4_sitl, spec.error_model()) as (sitl, feed):
            what = "GPS-denied on simulated LiDAR localisation" if spec.gps == "off" else "GPS"
            yield Vehicle(PX4_SITL, sitl.url, True if flat is None else flat,
                          f"PX4 SITL SIH instance {sitl.instance}, {what} ({sitl.options['build']}, nice {sitl.options['nice']})",
                          collect_logs=sitl.collect_logs, options={"instance": sitl.instance, "gps": spec.gps},
                          odometry=feed)
    else:
        yield Vehicle("url", str(spec.url), flat, f"MAVLink vehicle at {spec.url}")


@contextlib.contextmanager
def _px4_sitl(build: str | None, denied_model: OdometryErrorModel | None) -> Iterator[tuple[Px4Sitl, FeedProcess]]:
    """A fresh PX4 SITL with its feed on the SIH link: started before PX4 is waited for (a
    GPS-denied PX4 is "ready for takeoff" only with a position), stopped after PX4.
    ``denied_model``: the GPS-denied flight's error model; None with GPS (the feed only records)."""
    denied = denied_model is not None
    model = denied_model or OdometryErrorModel()    # with GPS the feed sends nothing: any model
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
