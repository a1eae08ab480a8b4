"""Where the vehicle really was, beside where its estimator said it was, on a simulator that
knows: PX4 SITL streams its simulator's ground truth as MAVLink ``HIL_STATE_QUATERNION``
(id 115, when asked for with ``MAV_CMD_SET_MESSAGE_INTERVAL``: PX4's
``streams/HIL_STATE_QUATERNION.hpp`` fills it from ``vehicle_global_position_groundtruth``), and
the built-in vehicle sends its own state the same way. A real vehicle sends none: the track then
has no truth and the report says so.

The **frame** of every series is the track's: east / north / up metres relative to the vehicle's
home at arming. The estimate is PX4's local position (``LOCAL_POSITION_NED``) minus its home in
that frame; the truth is the simulator's position relative to where the vehicle *really* stood at
arming (the truth at the arming time), projected around that point. A corridor's map is anchored
where the vehicle stands, so this is the frame in which flown clearance means something: an
estimator that is off by a constant at arming flies the same corridor, and ``estimate - truth``
is the error that grew since (how far the vehicle really was from where it believed).

``HIL_STATE_QUATERNION`` carries no time (PX4 leaves ``time_usec`` 0): each one gets the boot
time of the latest timed message before it (LOCAL_POSITION_NED at 50 Hz: within 20 ms, 2 cm at
1 m/s).
"""
from __future__ import annotations

import gzip
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pyulog import ULog

from flight.geo import GeoPoint, MapProjection

#: a truth sample counts for an estimate sample at most this far apart in time (ms)
MAX_GAP_MS = 150.0
MSG_NAME = "HIL_STATE_QUATERNION"


def truth_sample(boot_ms: float, lat_e7: int, lon_e7: int, alt_mm: int) -> tuple[float, float, float, float]:
    """One truth sample (boot ms, lat deg, lon deg, altitude m AMSL) from a HIL_STATE_QUATERNION."""
    return float(boot_ms), lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3


def truth_track(samples: Sequence[tuple[float, ...]] | np.ndarray, at_boot_ms: np.ndarray, arm_boot_ms: float | None) -> np.ndarray | None:
    """The truth at each of ``at_boot_ms`` as (T, 3) ENU metres relative to the truth at arming
    (NaN where no truth sample is within ``MAX_GAP_MS``), or None without any truth."""
    if len(samples) < 2 or len(at_boot_ms) == 0:
        return None
    a = np.asarray(samples, dtype=float)
    a = a[np.argsort(a[:, 0], kind="stable")]
    t0 = float(arm_boot_ms) if arm_boot_ms is not None else float(a[0, 0])
    k = int(np.clip(np.searchsorted(a[:, 0], t0), 0, len(a) - 1))
    ref = GeoPoint(a[k, 1], a[k, 2], a[k, 3])
    n, e = MapProjection(ref.lat, ref.lon).project(a[:, 1], a[:, 2])
    enu = np.stack([np.asarray(e, float), np.asarray(n, float), a[:, 3] - ref.alt], axis=1)
    at = np.asarray(at_boot_ms, dtype=float)
    out = np.stack([np.interp(at, a[:, 0], enu[:, i]) for i in range(3)], axis=1)
    near = np.abs(a[np.clip(np.searchsorted(a[:, 0], at), 0, len(a) - 1), 0] - at)
    near = np.minimum(near, np.abs(a[np.clip(np.searchsorted(a[:, 0], at) - 1, 0, len(a) - 1), 0] - at))
    out[near > MAX_GAP_MS] = np.nan
    return out


def global_track(samples: Sequence[tuple[float, ...]] | np.ndarray, at_boot_ms: np.ndarray, home: GeoPoint | None) -> np.ndarray | None:
    """PX4's *global* estimate (GLOBAL_POSITION_INT: boot ms, lat, lon, relative altitude m) at
    ``at_boot_ms`` as ENU relative to home's latitude / longitude: what a ground station that
    reads only the GCS link sees, the other frame the report gives. None without samples or home."""
    if len(samples) < 2 or len(at_boot_ms) == 0 or home is None:
        return None
    a = np.asarray(samples, dtype=float)
    a = a[np.argsort(a[:, 0], kind="stable")]
    n, e = MapProjection(home.lat, home.lon).project(a[:, 1], a[:, 2])
    enu = np.stack([np.asarray(e, float), np.asarray(n, float), a[:, 3]], axis=1)
    at = np.asarray(at_boot_ms, dtype=float)
    return np.stack([np.interp(at, a[:, 0], enu[:, i]) for i in range(3)], axis=1)


#: the axes of ``estimator_error``, the track's ENU frame
AXES = ("east", "north", "up")


def estimator_error(estimate: np.ndarray, truth: np.ndarray, t_s: np.ndarray) -> dict[str, Any]:
    """The estimator error of a flight, defined once: ``estimate - truth`` at the same PX4 times
    (``t_s``, seconds after arming), both in the track's frame (ENU relative to home / to where
    the vehicle truly stood at arming, so the error is the one grown since arming: the corridor's
    map is anchored where the vehicle stands). Per axis RMS, max |.| and mean, the horizontal and
    3-D norms, and when the 3-D worst was. The report's ``truth.estimator_error`` is this, and
    ``localisation.estimator_error`` is the same dict (``flight.run``)."""
    err = np.asarray(estimate, dtype=np.float64).reshape(-1, 3) - np.asarray(truth, dtype=np.float64).reshape(-1, 3)
    if not len(err):
        return {"samples": 0}
    h, d3 = np.linalg.norm(err[:, :2], axis=1), np.linalg.norm(err, axis=1)
    k = int(np.argmax(d3))
    out: dict[str, Any] = {"definition": "estimate - truth, airborne samples, ENU relative to the arming position",
                 "samples": int(len(err))}
    for i, name in enumerate(AXES):
        e = err[:, i]
        out[name] = {"rms_m": round(float(np.sqrt(np.mean(e ** 2))), 4), "max_m": round(float(np.abs(e).max()), 4),
                     "mean_m": round(float(e.mean()), 4)}
    out["horizontal"] = {"max_m": round(float(h.max()), 4), "rms_m": round(float(np.sqrt(np.mean(h ** 2))), 4)}
    out["3d"] = {"max_m": round(float(d3[k]), 4), "rms_m": round(float(np.sqrt(np.mean(d3 ** 2))), 4),
                 "t_s": round(float(np.asarray(t_s)[k]), 2)}
    return out


#: PX4's ULog topics of the estimate and of SIH's truth, both stamped on PX4's own clock (µs)
ULOG_ESTIMATE, ULOG_TRUTH = "vehicle_local_position", "vehicle_local_position_groundtruth"


@dataclass(frozen=True)
class UlogTruth:
    """PX4's local estimate and SIH's local truth as PX4 logged them (NED metres, boot µs).

    Why beside the tlog's truth: ``HIL_STATE_QUATERNION`` carries no time of its own, so in the
    tlog a truth sample gets the time of the message before it (up to 20 ms off: 2-3 cm at the
    mission's speed), which ``estimate - truth`` counts as estimator error. In the ULog both
    topics carry the time PX4 sampled them, so the error at one instant is the estimator's alone
    (the tlog's figure overstated it 1.2-2x on the nine GPS-denied flights of 2026-12-21). The
    true *track* (cross-track, clearance) stays the tlog's: a 2 cm shift along the path does not
    change it."""

    t_us: np.ndarray
    estimate_ned: np.ndarray
    truth_t_us: np.ndarray
    truth_ned: np.ndarray
    arm_boot_ms: float
    source: str

    def relative_at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(estimate, truth) at ``t_s`` seconds after arming, ENU, each relative to its own value
        at arming: the track's frame (``estimator_error``'s definition)."""
        at = self.arm_boot_ms * 1000.0 + np.asarray(t_s, dtype=np.float64) * 1e6
        arm = np.array([self.arm_boot_ms * 1000.0])
        est = _interp3(self.t_us, self.estimate_ned, at) - _interp3(self.t_us, self.estimate_ned, arm)
        tru = _interp3(self.truth_t_us, self.truth_ned, at) - _interp3(self.truth_t_us, self.truth_ned, arm)
        return ned_to_enu_rows(est), ned_to_enu_rows(tru)


def _interp3(t: np.ndarray, v: np.ndarray, at: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(at, t, v[:, i]) for i in range(3)], axis=1)


def ned_to_enu_rows(ned: np.ndarray) -> np.ndarray:
    """(T, 3) NED rows as ENU rows."""
    return np.stack([ned[:, 1], ned[:, 0], -ned[:, 2]], axis=1)


def read_ulog_truth(path: str | Path | None, arm_boot_ms: float | None) -> UlogTruth | None:
    """PX4's estimate and SIH's truth from the flight's ULog (``pyulog``; ``.ulg`` or ``.ulg.gz``),
    or None when there is no ULog, no arming time, or the log lacks either topic (a PX4 without
    SIH logs no truth)."""
    if path is None or arm_boot_ms is None or not Path(path).is_file():
        return None
    try:
        with (gzip.open(path, "rb") if str(path).endswith(".gz") else open(path, "rb")) as fh:
            log = ULog(fh, [ULOG_ESTIMATE, ULOG_TRUTH])
    except Exception:  # noqa: BLE001 -- pyulog raises bare errors on a truncated or foreign file
        return None
    topics = {d.name: d.data for d in log.data_list if d.multi_id == 0}
    if ULOG_ESTIMATE not in topics or ULOG_TRUTH not in topics:
        return None
    e, g = topics[ULOG_ESTIMATE], topics[ULOG_TRUTH]
    if len(e["timestamp"]) < 2 or len(g["timestamp"]) < 2:
        return None
    return UlogTruth(np.asarray(e["timestamp"], dtype=np.float64), np.stack([e["x"], e["y"], e["z"]], axis=1).astype(np.float64),
                     np.asarray(g["timestamp"], dtype=np.float64), np.stack([g["x"], g["y"], g["z"]], axis=1).astype(np.float64),
                     float(arm_boot_ms), f"PX4's ULog: {ULOG_ESTIMATE} - {ULOG_TRUTH} at the same instants")
