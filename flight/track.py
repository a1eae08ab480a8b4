"""A flown track: samples in the local ENU frame relative to the vehicle's home (the home PX4
set at arming), time in vehicle seconds since arming, with mission progress and flight phase.

Phases (as in the PX4 recordings' ``track.csv``): ``pre_arm``, ``takeoff`` (arming until the
takeoff item is reached), ``mission`` (until the last waypoint is reached), ``loiter``, ``land``
(land command until disarm), ``disarmed``.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flight.errors import FlightError
from flight.geo import GeoPoint

PHASES = ("pre_arm", "takeoff", "mission", "loiter", "land", "disarmed")

_COLUMNS = ["t_s", "east_m", "north_m", "up_m", "ve_m_s", "vn_m_s", "vu_m_s", "mission_seq", "phase"]
#: optional column groups: (Track attribute, column names); written when the track has them
_SERIES = [("truth", ["true_east_m", "true_north_m", "true_up_m"]),
           ("global_pos", ["global_east_m", "global_north_m", "global_up_m"])]


@dataclass
class Track:
    """``t`` (T,) s since arming; ``pos``/``vel`` (T, 3) ENU relative to ``home``; ``mission_seq``
    (T,) int, -1 when unknown; ``phase`` list of T names from ``PHASES``.

    ``home`` is the home position during the flight; ``origin`` the vehicle's local-frame origin
    (EKF origin, GPS_GLOBAL_ORIGIN) and ``home_offset`` home's ENU position in that frame, when
    known (needed to redo analyses in PX4's own local frame). ``reached`` maps mission seq ->
    time it was reported reached (MISSION_ITEM_REACHED).

    ``truth`` (T, 3) is where the vehicle really was at each sample, on a simulator that says so
    (``flight.truth``: ENU relative to the true position at arming; NaN rows where no truth
    sample was near), None without any; ``global_pos`` (T, 3) PX4's global estimate
    (GLOBAL_POSITION_INT) relative to home, the GCS link's view, None when not recorded."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    mission_seq: np.ndarray
    phase: list[str]
    home: GeoPoint | None = None
    origin: GeoPoint | None = None
    home_offset: np.ndarray | None = None
    reached: dict[int, float] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    truth: np.ndarray | None = None
    global_pos: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        n = self.t.size
        self.pos = np.asarray(self.pos, dtype=np.float64).reshape(n, 3) if n else np.zeros((0, 3))
        self.vel = np.asarray(self.vel, dtype=np.float64).reshape(n, 3) if n else np.zeros((0, 3))
        self.mission_seq = np.asarray(self.mission_seq, dtype=np.int64).reshape(-1)
        self.phase = [str(p) for p in self.phase]
        if self.mission_seq.size != n or len(self.phase) != n:
            raise FlightError(f"track columns differ in length: t {n}, mission_seq {self.mission_seq.size}, phase {len(self.phase)}")
        bad = sorted(set(self.phase) - set(PHASES))
        if bad:
            raise FlightError(f"unknown track phase(s) {bad}; expected one of {list(PHASES)}")
        if n > 1 and np.any(np.diff(self.t) < 0):
            raise FlightError("track times must not decrease")
        if self.home_offset is not None:
            self.home_offset = np.asarray(self.home_offset, dtype=np.float64).reshape(3)
        self.reached = {int(k): float(v) for k, v in self.reached.items()}
        for name in ("truth", "global_pos"):
            series = getattr(self, name)
            if series is not None:
                series = np.asarray(series, dtype=np.float64).reshape(-1, 3) if n else np.zeros((0, 3))
                if len(series) != n:
                    raise FlightError(f"track {name} has {len(series)} rows for {n} samples")
                setattr(self, name, series if np.isfinite(series).any() else None)

    @property
    def has_truth(self) -> bool:
        return self.truth is not None

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def mask(self, *phases: str) -> np.ndarray:
        want = set(phases)
        return np.array([p in want for p in self.phase], dtype=bool)

    def airborne(self) -> np.ndarray:
        """Bool mask: from arming to disarm (phases takeoff, mission, loiter, land)."""
        return self.mask("takeoff", "mission", "loiter", "land")

    def select(self, m: np.ndarray) -> Track:
        idx = np.flatnonzero(m)
        return Track(self.t[idx], self.pos[idx], self.vel[idx], self.mission_seq[idx],
                     [self.phase[i] for i in idx], self.home, self.origin, self.home_offset,
                     dict(self.reached), dict(self.meta),
                     None if self.truth is None else self.truth[idx],
                     None if self.global_pos is None else self.global_pos[idx])

    def flown_length(self, m: np.ndarray | None = None) -> float:
        p = self.pos if m is None else self.pos[m]
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0

    # ---- CSV ------------------------------------------------------------------------------
    def to_csv(self, path: str | Path | None = None) -> str:
        """Write the samples as CSV; home/origin/reached go into ``# key: value`` header lines."""
        buf = io.StringIO()
        if self.home:
            buf.write(f"# home: {self.home.lat!r} {self.home.lon!r} {self.home.alt!r}\n")
        if self.origin:
            buf.write(f"# origin: {self.origin.lat!r} {self.origin.lon!r} {self.origin.alt!r}\n")
        if self.home_offset is not None:
            buf.write("# home_offset: " + " ".join(repr(float(v)) for v in self.home_offset) + "\n")
        if self.reached:
            buf.write("# reached: " + " ".join(f"{k}:{v!r}" for k, v in sorted(self.reached.items())) + "\n")
        w = csv.writer(buf, lineterminator="\n")
        extra = [(getattr(self, name), cols) for name, cols in _SERIES if getattr(self, name) is not None]
        w.writerow(_COLUMNS + [c for _, cols in extra for c in cols])
        for i in range(len(self)):
            w.writerow([f"{self.t[i]:.4f}", *(f"{v:.4f}" for v in self.pos[i]), *(f"{v:.4f}" for v in self.vel[i]),
                        int(self.mission_seq[i]), self.phase[i],
                        *("" if not math.isfinite(v) else f"{v:.4f}" for series, _ in extra for v in series[i])])
        text = buf.getvalue()
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_csv(cls, source: str | Path) -> Track:
        """Read ``to_csv`` output (a path, or the CSV text itself)."""
        name = str(source)[:80]
        try:
            text = Path(source).read_text() if (isinstance(source, Path) or "\n" not in str(source)) else str(source)
        except OSError as exc:
            raise FlightError(f"cannot read track {source}: {exc}") from exc
        header: dict[str, str] = {}
        lines = text.splitlines()
        body = []
        for ln in lines:
            if ln.startswith("#"):
                k, _, v = ln[1:].partition(":")
                header[k.strip()] = v.strip()
            elif ln.strip():
                body.append(ln)
        rows = list(csv.DictReader(body))
        if not body or set(_COLUMNS) - set(csv.reader([body[0]]).__next__()):
            raise FlightError(f"{name}: not a track CSV (need columns {', '.join(_COLUMNS)})")
        try:
            t = [float(r["t_s"]) for r in rows]
            pos = [[float(r["east_m"]), float(r["north_m"]), float(r["up_m"])] for r in rows]
            vel = [[float(r["ve_m_s"]), float(r["vn_m_s"]), float(r["vu_m_s"])] for r in rows]
            seq = [int(r["mission_seq"]) for r in rows]
            ph = [r["phase"] for r in rows]
            series = {name: np.array([[float(r[c]) if r[c] else np.nan for c in cols] for r in rows])
                      for name, cols in _SERIES if cols[0] in rows[0]} if rows else {}

            def geo(key: str) -> GeoPoint | None:
                if key not in header:
                    return None
                a, b, c = (float(v) for v in header[key].split())
                return GeoPoint(a, b, c)

            off = np.array([float(v) for v in header["home_offset"].split()]) if "home_offset" in header else None
            reached = {}
            for tok in header.get("reached", "").split():
                k, _, v = tok.partition(":")
                reached[int(k)] = float(v)
        except (ValueError, TypeError, KeyError) as exc:
            raise FlightError(f"{name}: bad value in track CSV: {exc}") from exc
        if any(not math.isfinite(v) for v in t):
            raise FlightError(f"{name}: non-finite time in track CSV")
        return cls(np.array(t), np.array(pos).reshape(-1, 3), np.array(vel).reshape(-1, 3), np.array(seq, dtype=np.int64),
                   ph, geo("home"), geo("origin"), off, reached, truth=series.get("truth"),
                   global_pos=series.get("global_pos"))
