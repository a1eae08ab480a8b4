"""The error model of the simulated LiDAR localisation a GPS-denied PX4 SIH flies on, and the
process that draws its errors (pure computation: unit-tested without PX4).

A corridor UAV that carries the corridor's map localises by scan matching against it (NDT /
ICP on the same point cloud the plan used): errors of a few centimetres, a bias that wanders
but stays bounded (the map does not drift), a latency of one scan plus processing, and
dropouts where the tunnel has too little structure (a long straight pipe: the match slides
along it). Without the map, LiDAR(-inertial) odometry drifts with the distance flown. The
figures behind the defaults and the presets are in ``docs/gps-denied.md``.

``OdometryErrorModel`` is the configuration (a pydantic model: the service and the CLI take
it as JSON); ``ErrorProcess`` draws the error of each measurement from it, deterministically
from ``seed``; ``Dropouts`` says whether a measurement is lost (by time after arming, or by
where the vehicle is).
"""
from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flight.errors import ProfileError

#: the segment length the drift figure refers to (KITTI's shortest evaluation segment)
DRIFT_REFERENCE_M = 100.0


class TimeWindow(BaseModel):
    """A dropout from ``start_s`` to ``end_s`` seconds after arming."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    start_s: float = Field(ge=0.0, le=7200.0)
    end_s: float = Field(gt=0.0, le=7200.0)

    @model_validator(mode="after")
    def _ordered(self) -> TimeWindow:
        if self.end_s <= self.start_s:
            raise ValueError(f"dropout window ends ({self.end_s} s) before it starts ({self.start_s} s)")
        return self


class Region(BaseModel):
    """A dropout wherever the vehicle is inside this box: ENU metres (x east, y north, z up)
    from the take-off point (the EKF origin the product sets), corners ``lo`` and ``hi``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    @model_validator(mode="after")
    def _ordered(self) -> Region:
        if any(not (math.isfinite(a) and math.isfinite(b)) or b <= a for a, b in zip(self.lo, self.hi, strict=True)):
            raise ValueError(f"dropout region: every hi must exceed lo and be finite, got lo {self.lo} hi {self.hi}")
        return self

    def contains(self, enu: np.ndarray) -> bool:
        return bool(np.all(np.asarray(enu) >= self.lo) and np.all(np.asarray(enu) <= self.hi))


class OdometryErrorModel(BaseModel):
    """What the simulated localisation gets wrong. Defaults: map-based localisation (see the
    module doc and ``docs/gps-denied.md``); ``preset("odometry")``: LiDAR-inertial odometry
    without the map (random-walk drift with the distance flown, no bias bound)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    rate_hz: float = Field(50.0, ge=30.0, le=50.0, description="ODOMETRY messages per second")
    noise_m: float = Field(0.02, ge=0.0, le=1.0, description="white noise, std per horizontal axis")
    noise_z_m: float = Field(0.02, ge=0.0, le=1.0, description="white noise, std vertical")
    bias_sigma_m: float = Field(0.02, ge=0.0, le=1.0,
                                description="slowly wandering bias (first-order Gauss-Markov), std per axis")
    bias_tau_s: float = Field(30.0, gt=0.0, le=3600.0, description="correlation time of the bias")
    bias_max_m: float = Field(0.05, ge=0.0, le=5.0, description="hard bound of the bias per axis (0: unbounded)")
    velocity_noise_m_s: float = Field(0.05, ge=0.0, le=1.0,
                                      description="white noise of the velocity the feed also sends, std per axis (0: "
                                                  "position only)")
    drift_pct: float = Field(0.0, ge=0.0, le=10.0,
                             description="random-walk drift with distance flown: its 3-D RMS after 100 m, in % of "
                                         "100 m (0: none, map-based localisation)")
    latency_s: float = Field(0.05, ge=0.0, le=0.3, description="age of a measurement when it reaches PX4 (mean)")
    latency_jitter_s: float = Field(0.005, ge=0.0, le=0.1, description="uniform +- jitter of the latency")
    dropouts: list[TimeWindow] = Field(default_factory=list, description="no measurements in these windows "
                                                                           "(seconds after arming)")
    dropout_regions: list[Region] = Field(default_factory=list,
                                          description="no measurements while the vehicle is in these boxes (ENU "
                                                      "from the take-off point)")
    max_dropout_s: float = Field(1.5, gt=0.0, le=4.5,
                                 description="airborne without a measurement for this long: the product lands the "
                                             "vehicle (below PX4's EKF2_NOAID_TOUT 5 s, so it lands with a position)")
    seed: int = Field(0, ge=0, le=2**31 - 1)

    @classmethod
    def preset(cls, name: Literal["map", "odometry"], **changes: Any) -> OdometryErrorModel:
        """``map``: the defaults; ``odometry``: 1 % drift per 100 m, no bias (see the docs)."""
        base = {"map": {}, "odometry": {"drift_pct": 1.0, "bias_sigma_m": 0.0, "bias_max_m": 0.0}}
        if name not in base:
            raise ProfileError(f"odometry preset {name!r}: give 'map' or 'odometry'")
        return cls.create(**{**base[name], **changes})

    @classmethod
    def create(cls, **fields: Any) -> OdometryErrorModel:
        """Build one, turning pydantic's error into one ``ProfileError`` line naming the field."""
        try:
            return cls(**fields)
        except ValidationError as exc:
            raise ProfileError("invalid odometry error model: " + "; ".join(
                f"{'.'.join(str(p) for p in e['loc']) or 'model'}: {e['msg']}" for e in exc.errors())) from None

    def position_std(self, distance_m: float = 0.0) -> np.ndarray:
        """The std of the position error per NED axis the feed reports as its covariance: noise
        and bias, plus the drift accumulated over ``distance_m``."""
        drift = self.drift_axis_std(distance_m)
        h = math.sqrt(self.noise_m ** 2 + self.bias_sigma_m ** 2 + drift ** 2)
        v = math.sqrt(self.noise_z_m ** 2 + self.bias_sigma_m ** 2 + drift ** 2)
        return np.array([h, h, v])

    def drift_axis_std(self, distance_m: float) -> float:
        """Per-axis std of the random-walk drift after ``distance_m`` of flight."""
        return (self.drift_pct / 100.0) * math.sqrt(max(distance_m, 0.0) * DRIFT_REFERENCE_M / 3.0)


class Dropouts:
    """Whether a measurement is lost: inside a time window (after arming) or a region."""

    def __init__(self, model: OdometryErrorModel):
        self.windows = [(w.start_s, w.end_s) for w in model.dropouts]
        self.regions = list(model.dropout_regions)

    def lost(self, t_since_arm: float | None, enu: np.ndarray) -> str | None:
        """The reason (``"window"`` / ``"region"``) the measurement is lost, or None."""
        if t_since_arm is not None and any(a <= t_since_arm < b for a, b in self.windows):
            return "window"
        if any(r.contains(enu) for r in self.regions):
            return "region"
        return None


class ErrorProcess:
    """Draws the position error (NED, metres) of successive measurements. ``step(dt, moved_m)``: ``dt`` seconds since the previous measurement,
    ``moved_m`` metres flown since then (drives the drift)."""

    def __init__(self, model: OdometryErrorModel):
        self.m = model
        self.rng = np.random.default_rng(model.seed)
        # the velocity's own stream: the position errors of a seed are the same with or without it
        self.velocity_rng = np.random.default_rng([model.seed, 1])
        self.bias = self._clip(self.rng.normal(0.0, model.bias_sigma_m, 3)) if model.bias_sigma_m > 0 else np.zeros(3)
        self.drift = np.zeros(3)
        self.distance_m = 0.0

    def _clip(self, b: np.ndarray) -> np.ndarray:
        return np.clip(b, -self.m.bias_max_m, self.m.bias_max_m) if self.m.bias_max_m > 0 else b

    def step(self, dt: float, moved_m: float) -> np.ndarray:
        m, rng = self.m, self.rng
        dt, moved_m = max(float(dt), 0.0), max(float(moved_m), 0.0)
        if m.bias_sigma_m > 0:
            a = math.exp(-dt / m.bias_tau_s)
            self.bias = self._clip(a * self.bias + math.sqrt(1.0 - a * a) * rng.normal(0.0, m.bias_sigma_m, 3))
        if m.drift_pct > 0 and moved_m > 0:
            self.drift = self.drift + rng.normal(0.0, m.drift_axis_std(moved_m), 3)
        self.distance_m += moved_m
        noise = rng.normal(0.0, 1.0, 3) * np.array([m.noise_m, m.noise_m, m.noise_z_m])
        error: np.ndarray = self.bias + self.drift + noise
        return error

    def velocity_noise(self) -> np.ndarray:
        """The velocity error (NED, m/s) of this measurement: white noise only (a LiDAR-inertial
        filter's velocity does not drift with the map's bias)."""
        v = self.m.velocity_noise_m_s
        return self.velocity_rng.normal(0.0, v, 3) if v > 0 else np.zeros(3)

    def latency(self) -> float:
        """This measurement's latency (s): the mean plus uniform jitter, never negative."""
        j = self.m.latency_jitter_s
        return max(0.0, self.m.latency_s + (float(self.rng.uniform(-j, j)) if j > 0 else 0.0))
