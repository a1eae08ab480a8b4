"""A simulated LiDAR-localisation position feed for PX4 SIH. The flight's estimator error
(estimate minus truth) is not computed here: the report's ``truth`` section defines it once
(``flight.truth.estimator_error``, from the flight's own tlog) and ``localisation`` reads it.

Why a link of its own: the MAVSDK client holds PX4's onboard/API link through the tlog relay,
and the feed must neither depend on it nor put 50 Hz of odometry into the flight's tlog.
PX4's SIH start (``px4-rc.mavlink``) opens one more link for a simulator display: PX4 listens
on UDP ``19450+i`` and sends to ``19410+i`` (instance ``i``), already streaming
``HIL_STATE_QUATERNION`` (msg 115, SIH's ground truth). ``OdometryFeed`` binds ``19410+i``,
asks PX4 (``MAV_CMD_SET_MESSAGE_INTERVAL`` on that link) for the truth and ``LOCAL_POSITION_NED``
(the estimate) at ``rate_hz`` and switches the 200 Hz ``HIL_ACTUATOR_CONTROLS`` off, and, with
``send=True``, sends ``ODOMETRY`` (pose in ``MAV_FRAME_LOCAL_NED`` around the EKF origin,
covariance from the error model, ``MAV_ESTIMATOR_TYPE_VISION``) built from the truth with the
errors of ``flight.odometry_model``. It sets the EKF's global origin once
(``SET_GPS_GLOBAL_ORIGIN``: the take-off point), so the mission's global items resolve; with
``send=False`` (a GPS flight) it only reads PX4's own origin (``GPS_GLOBAL_ORIGIN``) and
records (origin, truth rate), so every PX4 SITL flight's report has the same localisation section.

Fail-safe: airborne without a sent measurement for ``max_dropout_s`` the feed commands
``MAV_CMD_NAV_LAND`` itself, while PX4 still dead-reckons a position (it keeps one for
``EKF2_NOAID_TOUT``, 10 s on these flights; after that its mission cannot run and its own fallback chain
RTL -> Land -> Descend ends in an open-loop descent). ``summary()["failsafe"]`` says when
and why; ``flight.run`` turns it into the flight's end.
"""
from __future__ import annotations

import argparse
import os
import pickle
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flight.errors import FlightError
from flight.geo import MapProjection
from flight.odometry_model import Dropouts, ErrorProcess, OdometryErrorModel
from flight.parent import parent_alive
from flight.px4_sitl import raise_priority

MAV = mavlink
#: PX4's SIH display link (``px4-rc.mavlink``): PX4 listens on LOCAL+i and sends to REMOTE+i
SIH_LINK_PX4_PORT = 19450
SIH_LINK_FEED_PORT = 19410
#: who the feed is on MAVLink (a visual-inertial odometry component of its own system)
FEED_SYSID, FEED_COMPID = 199, MAV.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
ESTIMATE_RATE_HZ = 50.0
REQUEST_EVERY_S = 1.0
#: PX4's inertial dead-reckoning limit, raised from 5 s to its maximum for GPS-denied flights: the
#: fail-safe landing (from the corridor's 2-4 m at PX4's 0.7 m/s land speed, plus the land
#: detector's second) must end before PX4 drops the position; after that PX4 descends blind and,
#: with no height aiding, its land detector may never see the ground (a dropout test on
#: 2026-12-20: still not disarmed 90 s after the landing command)
NOAID_TIMEOUT_US = 10_000_000
#: the feed's process imports numpy and pymavlink: 1.5 s idle, 11 s seen at load average 25
START_TIMEOUT_S = 120.0
#: the altitude of the EKF origin the product sets. Without GPS and barometer a vehicle has no
#: AMSL altitude, only its height above the take-off point, and this PX4 build's EV height
#: reset (``ev_height_control.cpp``: ``resetAltitudeTo(-measurement)``) drops the origin's
#: altitude: with the origin at SIH's 489.4 m, an EV gap longer than the EKF's timeout put the
#: estimate 489.4 m below the truth when fusion restarted (scene 1, 2026-12-20, ULog
#: z_reset_counter 4 -> 5). At 0 m the reset is right.
ORIGIN_ALT_M = 0.0
#: the EKF's IMU noise for a GPS-denied SIH flight (PX4's maxima of EKF2_ACC_NOISE / EKF2_GYR_NOISE):
#: SIH's armed sensor noise (``sih.cpp``: accelerometer std 0.5 / 1.7 / 1.4 m/s^2, gyro 0.14 / 0.07
#: / 0.03 rad/s on body x / y / z; the ULog's sensor_combined shows 0.34 / 1.18 / 1.00 m/s^2 after
#: PX4's filtering) is far above PX4's defaults (0.35 m/s^2, 0.015 rad/s), most on body y and roll:
#: lateral to the heading, which a corridor mission holds along the tunnel. Modelled that low, the
#: EKF trusts its prediction over the position fixes, and the lateral estimate wanders off them:
#: scene 1 (flown east) at the defaults had y RMS / max 0.062 / 0.173 m against x 0.035 / 0.142,
#: while the fixes themselves were within 0.026 m RMS of the truth on every axis (ULog
#: vehicle_visual_odometry against vehicle_local_position_groundtruth).
SIH_IMU_NOISE = {"EKF2_ACC_NOISE": 1.0, "EKF2_GYR_NOISE": 0.1}


def gps_denied_params(model: OdometryErrorModel) -> dict[str, float]:
    """PX4 estimator parameters of a GPS-denied flight on the feed: GPS and barometer fusion off,
    horizontal and vertical position and, when the model sends it, velocity from external vision
    (``EKF2_EV_CTRL`` 7; 3 without velocity), height reference vision (``EKF2_HGT_REF`` 3). The
    vision noise floors go to PX4's minimum so the covariances the feed sends are what the EKF
    uses (``EKF2_EV_NOISE_MD`` 0), and ``EKF2_EV_DELAY`` is the model's mean latency (a real
    integration calibrates it the same way). Set by the product at boot, never by a client.

    Why velocity: on position alone the EKF's lateral estimate wandered off good fixes (SIH's IMU
    is noisy across the body): estimator error 0.035-0.052 m RMS, up to 0.18 m, on the nine scene
    flights; with the LiDAR-inertial velocity fused as well 0.022-0.028 m RMS and at most
    0.10 m, gaps of 0.3-1.2 s in the fixes included (docs/gps-denied.md, 2026-12-21).

    No attitude and no EV yaw: heading stays the magnetometer's. With EV yaw (bit 3) and the
    attitude sent, every EV gap over PX4's 200 ms ``EV_MAX_INTERVAL`` (seen under load) stops
    EV fusion, and at the restart EV position comes back before EV yaw, in which window the EKF
    rotates EV positions by its estimated EV-to-EKF rotation: 68 m from the origin a rotation
    of about a degree put the height 1.5 m off, the innovations were rejected from then on, and
    the vehicle landed on the floor believing it was 1.5 m above it (scene 1, 2026-12-20, ULog
    estimator_aid_src_ev_hgt). Without the attitude that rotation stays the identity.

    The IMU noise is SIH's (``SIH_IMU_NOISE``): what the EKF must know to weigh the fixes right."""
    return {"EKF2_GPS_CTRL": 0, "EKF2_BARO_CTRL": 0, "EKF2_EV_CTRL": 7 if model.velocity_noise_m_s > 0 else 3,
            "EKF2_HGT_REF": 3, "EKF2_EVV_NOISE": max(model.velocity_noise_m_s, 0.01),
            "EKF2_EV_NOISE_MD": 0, "EKF2_EVP_NOISE": 0.01,
            "EKF2_EV_DELAY": round(model.latency_s * 1000.0, 1), "EKF2_RNG_CTRL": 0,
            "EKF2_NOAID_TOUT": NOAID_TIMEOUT_US, **SIH_IMU_NOISE}


@dataclass
class _Log:
    """What the feed saw and did (monotonic arrival times: SIH's ``HIL_STATE_QUATERNION`` carries
    no time, ``time_usec`` is 0 on this build)."""

    truth_rx: list[float] = field(default_factory=list)
    truth_llh: list[tuple[float, float, float]] = field(default_factory=list)
    est_t: list[float] = field(default_factory=list)
    est_rx: list[float] = field(default_factory=list)
    est_ned: list[tuple[float, float, float]] = field(default_factory=list)
    sent: int = 0
    sent_armed: int = 0
    sent_latency: list[float] = field(default_factory=list)
    sent_rx: list[float] = field(default_factory=list)
    dropped: int = 0
    dropout_spans: list[list[float | str | None]] = field(default_factory=list)
    arm_rx: float | None = None
    disarm_rx: float | None = None


class OdometryFeed:
    """Start with ``start()`` (a thread), end with ``stop()``; ``summary()`` the figures."""

    def __init__(self, instance: int, model: OdometryErrorModel | None = None, *, send: bool = True,
                 host: str = "127.0.0.1", ports: tuple[int, int] | None = None):
        """``ports`` (PX4's, the feed's): default the SIH link of PX4 instance ``instance``."""
        self.model = model or OdometryErrorModel()
        self.send = send
        px4_port, feed_port = ports or (SIH_LINK_PX4_PORT + instance, SIH_LINK_FEED_PORT + instance)
        self.px4_addr = (host, px4_port)
        self.bind_addr = (host, feed_port)
        self.sock: socket.socket | None = None
        self.mav = MAV.MAVLink(None, srcSystem=FEED_SYSID, srcComponent=FEED_COMPID)
        self.mav.robust_parsing = True
        self.errors = ErrorProcess(self.model)
        self.dropouts = Dropouts(self.model)
        self.log = _Log()
        self.px4_sysid: int | None = None
        self.origin: tuple[float, float, float] | None = None    # lat, lon (deg), alt AMSL (m)
        self.origin_confirmed = False
        self.proj: MapProjection | None = None
        self.failsafe: dict[str, Any] | None = None
        self._queue: list[tuple[float, bytes, float]] = []       # (due monotonic, packet, latency)
        self._last_due = 0.0
        self._last_truth: tuple[float, np.ndarray] | None = None
        self._t0 = time.monotonic()
        self._armed_mono: float | None = None
        self._last_sent_mono: float | None = None
        self._gap: list[float | str | None] | None = None
        self._rates_ok = {115: 0, 32: 0}
        self._next_request = 0.0
        self._land_acked = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: str | None = None
        self.commands_sent = 0

    @property
    def _udp(self) -> socket.socket:
        """The feed's socket: ``start`` opens it before the thread that uses it runs."""
        if self.sock is None:
            raise RuntimeError("odometry feed used before start()")
        return self.sock

    # ---- life cycle ---------------------------------------------------------------------------
    def start(self) -> OdometryFeed:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(self.bind_addr)
        self.sock.setblocking(False)
        self._thread = threading.Thread(target=self._run, name="odometry-feed", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.sock is not None:
            self.sock.close()

    #: what ``state()`` carries from the feed's process to the flight's (see ``FeedProcess``)
    STATE = ("log", "origin", "origin_confirmed", "proj", "failsafe", "error", "commands_sent")

    def state(self) -> dict[str, Any]:
        return {**{k: getattr(self, k) for k in self.STATE}, "distance_m": self.errors.distance_m}

    @classmethod
    def from_state(cls, instance: int, model: OdometryErrorModel, send: bool, state: dict[str, Any]) -> OdometryFeed:
        """A stopped feed holding the record ``state()`` of one that ran elsewhere."""
        feed = cls(instance, model, send=send)
        for k in cls.STATE:
            setattr(feed, k, state[k])
        feed.errors.distance_m = state["distance_m"]
        return feed

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= self._next_request:
                    self._next_request = now + REQUEST_EVERY_S
                    self._requests()
                wait = min([0.05] + [max(0.0, d - now) for d, _, _ in self._queue[:1]])
                r, _, _ = select.select([self._udp], [], [], wait)
                if r:
                    self._read()
                self._emit_due(time.monotonic())
                self._check_failsafe(time.monotonic())
        except Exception as exc:          # the flight goes on; the summary says the feed died
            self.error = f"{type(exc).__name__}: {exc}"

    # ---- MAVLink out --------------------------------------------------------------------------
    def _write(self, msg: mavlink.MAVLink_message) -> None:
        try:
            self._udp.sendto(msg.pack(self.mav), self.px4_addr)
        except OSError:
            pass

    def _command(self, command: int, *params: float) -> None:
        self.commands_sent += 1
        p = list(params) + [0.0] * (7 - len(params))
        self._write(self.mav.command_long_encode(self.px4_sysid or 1, 1, command, 0, *p))

    def _requests(self) -> None:
        """Once PX4's heartbeat says who it is: ask for the streams until they flow at the rate
        asked (counted over the last second), and set or read the origin until it is known."""
        if self.px4_sysid is None:
            return
        now = time.monotonic()
        if _recent(self.log.truth_rx, now) < 0.8 * self.model.rate_hz:
            self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 115, 1e6 / self.model.rate_hz)
            self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, -1)
        if _recent(self.log.est_rx, now) < 0.8 * ESTIMATE_RATE_HZ:
            self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 1e6 / ESTIMATE_RATE_HZ)
        if self.origin_confirmed:
            return
        if self.send and self.origin is not None:
            lat, lon, _ = self.origin
            # altitude 0: see ORIGIN_ALT_M
            self._write(self.mav.set_gps_global_origin_encode(self.px4_sysid, int(round(lat * 1e7)),
                                                               int(round(lon * 1e7)), int(ORIGIN_ALT_M * 1000),
                                                               int(time.time() * 1e6)))
        self._command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)

    # ---- MAVLink in ---------------------------------------------------------------------------
    def _read(self) -> None:
        while True:
            try:
                data, _ = self._udp.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            for m in self.mav.parse_buffer(data) or []:
                handler = getattr(self, "_on_" + m.get_type().lower(), None)
                if handler is not None:
                    handler(m)

    def _on_heartbeat(self, m: mavlink.MAVLink_message) -> None:
        if m.get_srcComponent() != 1 or m.type == MAV.MAV_TYPE_GCS:
            return
        self.px4_sysid = m.get_srcSystem()
        armed = bool(m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and self._armed_mono is None:
            self._armed_mono = self.log.arm_rx = time.monotonic()
        elif not armed and self._armed_mono is not None and self.log.disarm_rx is None:
            self.log.disarm_rx = time.monotonic()

    def _on_gps_global_origin(self, m: mavlink.MAVLink_message) -> None:
        got = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        if self.send and self.origin is not None:
            want = self.origin
            self.origin_confirmed = (abs(got[0] - want[0]) < 2e-7 and abs(got[1] - want[1]) < 2e-7
                                     and abs(got[2] - ORIGIN_ALT_M) < 0.01)
        elif not self.send:
            self.origin, self.origin_confirmed = got, True
            self.proj = MapProjection(got[0], got[1])

    def _on_local_position_ned(self, m: mavlink.MAVLink_message) -> None:
        self._rates_ok[32] += 1
        self.log.est_t.append(m.time_boot_ms / 1000.0)
        self.log.est_rx.append(time.monotonic())
        self.log.est_ned.append((m.x, m.y, m.z))

    def _on_command_ack(self, m: mavlink.MAVLink_message) -> None:
        if m.command == MAV.MAV_CMD_NAV_LAND and m.result == MAV.MAV_RESULT_ACCEPTED:
            self._land_acked = True
            if self.failsafe is not None:
                self.failsafe["land_acked"] = True

    def _on_hil_state_quaternion(self, m: mavlink.MAVLink_message) -> None:
        self._rates_ok[115] += 1
        llh = (m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
        now = time.monotonic()
        self.log.truth_rx.append(now)
        self.log.truth_llh.append(llh)
        if self.send and self.origin is None:
            self.origin = llh        # the take-off point: the EV frame's and the EKF's origin
            self.proj = MapProjection(llh[0], llh[1])
        if self.proj is None:
            return
        ned = self._ned(llh)
        prev = self._last_truth
        self._last_truth = (now, ned)
        if self.send:
            dt = now - prev[0] if prev else 0.0
            moved = float(np.linalg.norm(ned - prev[1])) if prev else 0.0
            self._measure(ned, np.array([m.vx, m.vy, m.vz], dtype=float) / 100.0, dt, moved, now)

    def _ned(self, llh: tuple[float, float, float]) -> np.ndarray:
        if self.proj is None or self.origin is None:  # set together with the origin, before any truth is used
            raise RuntimeError("odometry feed: no origin yet")
        n, e = self.proj.project(llh[0], llh[1])
        return np.array([float(n), float(e), -(llh[2] - self.origin[2])])

    # ---- the measurement ----------------------------------------------------------------------
    def _measure(self, ned: np.ndarray, vel_ned: np.ndarray, dt: float, moved: float, now: float) -> None:
        err = self.errors.step(dt, moved)
        vel = vel_ned + self.errors.velocity_noise()
        latency = self.errors.latency()
        t_arm = now - self._armed_mono if self._armed_mono is not None else None
        why = self.dropouts.lost(t_arm, np.array([ned[1], ned[0], -ned[2]]))
        if why is not None:
            self.log.dropped += 1
            if self._gap is None:
                self._gap = [round(t_arm, 2) if t_arm is not None else None, None, why]
                self.log.dropout_spans.append(self._gap)
            return
        if self._gap is not None:
            self._gap[1] = round(t_arm, 2) if t_arm is not None else None
            self._gap = None
        pos = ned + err
        std = self.model.position_std(self.errors.distance_m)
        cov = [float("nan")] * 21
        cov[0], cov[6], cov[11] = float(std[0] ** 2), float(std[1] ** 2), float(std[2] ** 2)
        nan = float("nan")
        v, vcov = [nan] * 3, [nan] * 21
        if self.model.velocity_noise_m_s > 0:
            v = [float(x) for x in vel]
            vcov[0] = vcov[6] = vcov[11] = float(self.model.velocity_noise_m_s ** 2)
        # no attitude: see gps_denied_params; velocity (when the model sends it) in NED
        msg = self.mav.odometry_encode(int((now - self._t0) * 1e6), MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_FRAME_LOCAL_NED,
                                       float(pos[0]), float(pos[1]), float(pos[2]), [nan] * 4,
                                       v[0], v[1], v[2], nan, nan, nan, cov, vcov, 0,
                                       MAV.MAV_ESTIMATOR_TYPE_VISION, 100)
        due = max(now + latency, self._last_due)     # jitter never reorders measurements
        self._last_due = due
        self._queue.append((due, msg.pack(self.mav), latency))

    def _emit_due(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, packet, latency = self._queue.pop(0)
            try:
                self._udp.sendto(packet, self.px4_addr)
            except OSError:
                continue
            self.log.sent += 1
            self.log.sent_armed += self._armed_mono is not None and self.log.disarm_rx is None
            self.log.sent_latency.append(latency)
            self.log.sent_rx.append(now)
            self._last_sent_mono = now

    def _check_failsafe(self, now: float) -> None:
        if not self.send or self._armed_mono is None or self.log.disarm_rx is not None:
            return
        last = max(self._last_sent_mono or 0.0, self._armed_mono)
        gap = now - last
        if self.failsafe is None and gap > self.model.max_dropout_s:
            self.failsafe = {"t_s": round(now - self._armed_mono, 2), "gap_s": round(gap, 2), "action": "land",
                             "land_acked": False,
                             "why": f"no localisation for {gap:.1f} s (limit max_dropout_s "
                                    f"{self.model.max_dropout_s} s): landing where the vehicle is"}
        if self.failsafe is not None and not self._land_acked and now >= self.failsafe.get("_next", 0.0):
            self.failsafe["_next"] = now + 0.5
            nan = float("nan")
            self._command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, nan, nan, nan, nan)

    # ---- figures ------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"gps": "on" if not self.send else "off",
               "source": "simulated LiDAR localisation (flight.odometry)" if self.send else "PX4's GPS/baro EKF",
               "origin": dict(zip(("lat", "lon", "alt_m"), self.origin, strict=True)) if self.origin else None,
               "origin_confirmed": self.origin_confirmed,
               "ekf_origin_alt_m": ORIGIN_ALT_M if self.send else (self.origin[2] if self.origin else None), "truth_samples": len(self.log.truth_rx),
               "estimate_samples": len(self.log.est_t), "feed_error": self.error}
        if self.send:
            lat = np.asarray(self.log.sent_latency)
            span = _armed_seconds(self.log)
            out.update({"error_model": self.model.model_dump(), "sent": self.log.sent, "dropped": self.log.dropped,
                        "rate_hz": round(self.log.sent_armed / span, 1) if span else None,
                        "truth_rate_hz": round(_count_between(self.log.truth_rx, self.log.arm_rx, self.log.disarm_rx)
                                               / span, 1) if span else None,
                        "truth_max_gap_s": _max_gap(self.log.truth_rx, self.log.arm_rx, self.log.disarm_rx),
                        "sent_max_gap_s": _max_gap(self.log.sent_rx, self.log.arm_rx, self.log.disarm_rx),
                        "latency_s": round(float(lat.mean()), 4) if len(lat) else None,
                        "dropout_spans": [list(s) for s in self.log.dropout_spans],
                        "failsafe": {k: v for k, v in self.failsafe.items() if not k.startswith("_")}
                        if self.failsafe else None,
                        "distance_m": round(self.errors.distance_m, 2)})
        return out


class FeedProcess:
    """An ``OdometryFeed`` in a process of its own (``python -m flight.odometry``). In the
    flight's process it missed its 50 Hz for seconds at a time: MAVSDK's native calls (parameter
    retries on a loaded machine) held the interpreter, and PX4's ULog showed ODOMETRY gaps of
    1.5-5 s while its own simulation ran on (scene 1, 2026-12-20), enough for the EKF to drop
    vision and for the fail-safe to land. ``stop()`` ends it (SIGTERM) and loads its record;
    then ``summary`` answers as the feed's own does.

    The process runs at PX4's priority (``flight.px4_sitl.raise_priority``): it is part of the
    vehicle's real-time loop. Started from a flight process at nice 15 it inherited nice 15 and,
    at load average 35, PX4 received no fix for 8.4 s after take-off; the EKF dead-reckoned 127 m
    off and PX4 fell back to a blind landing (scene 2 seed 2, 2026-12-20, ULog
    vehicle_visual_odometry), and the feed's own fail-safe, starved with it, never fired."""

    def __init__(self, instance: int, model: OdometryErrorModel | None = None, *, send: bool = True):

        self.instance, self.model, self.send = instance, model or OdometryErrorModel(), send
        self._dir = Path(tempfile.mkdtemp(prefix="odometry-feed-"))
        self.proc: subprocess.Popen[bytes] | None = None
        self.feed: OdometryFeed | None = None

    def start(self) -> FeedProcess:

        cmd = [sys.executable, "-m", "flight.odometry", "--instance", str(self.instance), "--model",
               self.model.model_dump_json(), "--state", str(self._dir / "state.pickle"), "--ready",
               str(self._dir / "ready"), "--parent-pid", str(os.getpid())] + ([] if self.send else ["--record-only"])
        with open(self._dir / "stderr.txt", "wb") as err:
            self.proc = subprocess.Popen(cmd, cwd=Path(__file__).resolve().parents[1], stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=err, preexec_fn=raise_priority)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (self._dir / "ready").exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.proc.kill()
                self.proc.wait(5.0)
                raise FlightError(f"the odometry feed for PX4 instance {self.instance} did not start: "
                                  f"{self._stderr() or f'no ready sign within {START_TIMEOUT_S:.0f} s'}")
            time.sleep(0.05)
        return self

    def _stderr(self) -> str:
        p = self._dir / "stderr.txt"
        return p.read_text(errors="replace").strip()[-500:] if p.exists() else ""

    def stop(self) -> None:
        if self.feed is not None or self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        state_file = self._dir / "state.pickle"
        if state_file.exists():
            self.feed = OdometryFeed.from_state(self.instance, self.model, self.send,
                                                pickle.loads(state_file.read_bytes()))
        else:
            self.feed = OdometryFeed(self.instance, self.model, send=self.send)
            self.feed.error = f"the feed's process left no record (exit {self.proc.returncode}): {self._stderr()}"
        shutil.rmtree(self._dir, ignore_errors=True)

    def _stopped(self) -> OdometryFeed:
        self.stop()
        assert self.feed is not None
        return self.feed

    def summary(self) -> dict[str, Any]:
        return self._stopped().summary()


def main(argv: list[str] | None = None) -> int:
    """The feed's process: run until SIGTERM, then write the record for ``FeedProcess``."""

    ap = argparse.ArgumentParser(prog="python -m flight.odometry", description=FeedProcess.__doc__)
    ap.add_argument("--instance", type=int, required=True)
    ap.add_argument("--model", required=True, help="OdometryErrorModel as JSON")
    ap.add_argument("--state", required=True, help="where to write the record at the end")
    ap.add_argument("--ready", required=True, help="a file created once the link is bound")
    ap.add_argument("--record-only", action="store_true", help="record truth and estimate, send nothing (GPS flights)")
    ap.add_argument("--parent-pid", type=int, default=None,
                    help="end when this process is gone (a flight killed without stopping its feed)")
    args = ap.parse_args(argv)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    feed = OdometryFeed(args.instance, OdometryErrorModel.model_validate_json(args.model), send=not args.record_only)
    feed.start()
    Path(args.ready).touch()
    # a feed that outlives its flight keeps the instance's port: the next PX4 on that instance
    # then cannot start its feed ("Address already in use"), so it ends with its parent
    while not done.wait(0.5) and parent_alive(args.parent_pid):
        pass
    feed.stop()
    tmp = Path(args.state + ".tmp")
    tmp.write_bytes(pickle.dumps(feed.state()))
    tmp.replace(args.state)
    return 0


def _armed_seconds(log: _Log) -> float | None:
    if log.arm_rx is None or not log.truth_rx:
        return None
    end = log.disarm_rx if log.disarm_rx is not None else log.truth_rx[-1]
    return (end - log.arm_rx) or None


def _recent(times: list[float], now: float, window_s: float = 1.0) -> int:
    """How many of ``times`` (ascending) fall in the last ``window_s``."""
    n = 0
    for t in reversed(times):
        if t < now - window_s:
            break
        n += 1
    return n


def _max_gap(times: list[float], lo: float | None, hi: float | None) -> float | None:
    t = np.asarray(times)
    t = t[(t >= (lo if lo is not None else -np.inf)) & (t <= (hi if hi is not None else np.inf))]
    return round(float(np.max(np.diff(t))), 3) if len(t) > 1 else None


def _count_between(times: list[float], lo: float | None, hi: float | None) -> int:
    t = np.asarray(times)
    return int(np.sum((t >= (lo if lo is not None else -np.inf)) & (t <= (hi if hi is not None else np.inf))))


if __name__ == "__main__":
    # run the importable module's main, so the record pickles as flight.odometry's classes
    from flight.odometry import main as _main

    raise SystemExit(_main())
