"""Yardstick for the built-in vehicle: the real PX4 SITL recordings in
``missions/flights/px4-sih/`` and the figures that compare a flown track with PX4's.

Frame: both tracks are compared in the mission frame, ENU metres relative to the home the
waypoints were projected around (PX4's lat/lon projected with PX4's projection around that home,
heights relative to home as PX4 flies them). Window: arming to the last waypoint reported
reached ("mission window" of the recordings).

Figures (``compare``):

* ``track_distance``: for every sample of our track in the window, the 3-D distance to PX4's
  flown track (the polyline through its samples), progress-aware: a sample whose current
  mission item is ``s`` is only matched against PX4 samples whose current item is within
  ``s - 1 .. s + 1`` (so a path passing near itself is not matched to the wrong leg); median,
  95th percentile, max;
* ``duration``: arming to the last waypoint reached, ours vs PX4's (relative difference);
* ``closest_approach``: per waypoint, the 3-D closest approach from arming to the land command,
  ours vs PX4's (absolute difference); our window ends at most as long after our last waypoint
  as PX4's land command came after its own (0.04 s), whatever our client's latency.

The corridor flights (``corridor/<scene>-seed<k>``, ``load_tlog_recording``) are read from their
tlog (``flight.tlog.read_tlog``: track relative to the home PX4 flew from) and ``report.json``
(the parameters the flight set, flown here too); ``takeoff_figures`` and ``start_figures`` add
the takeoff altitude and how the mission start went.

Why PX4 takes 1.6-2x the clean time on ``zigzag_1p5`` and ``stairs_1p0`` (0.3 m acceptance
radius), found leg by leg from ``track.csv`` (vehicle vs ``sp_*``, MISSION_ITEM_REACHED) against
``fly_offline``:

* one deterministic mechanism, now modelled: PX4's off-track test in this build is 3-D against
  the target altitude (see ``Multicopter._flight_task_waypoints``). After a riser is accepted
  from below (inside ``NAV_MC_ALT_RAD``) and after the takeoff is accepted 0.8 m low, the
  vehicle is "off track" by its altitude error, so the setpoint climbs on the spot (0.02-0.08
  m/s horizontally) and the leg starts only when hypot(cross-track, altitude error) < 0.3 m
  (at every one of the 8 risers of stairs_1p0; 1.8-2.6 s each). Noise-off durations: stairs
  55.4 -> 71.0 s, zigzag 50.9 -> 52.8 s, dense_curve and corner unchanged (-8 %, -1 %);
* the rest is noise. PX4's vehicle wanders 0.27-0.31 m RMS per axis around its setpoint with a
  ~3 s correlation time (the EKF estimate the controller steers; SIH's accelerometer noise
  is 0.5-1.7 m/s^2). With a 0.3 m circle that wander decides the timing: PX4's vehicle is off
  track (3-D, > 0.3 m) for 47 % (zigzag) / 41 % (stairs) of the waypoint legs and circles a
  waypoint it passed outside the circle for another 9-10 %, and PX4 re-plans towards the track
  (setpoint stalled or pulled back) in those phases; the noise-free vehicle is on track except
  on the risers. Legs PX4 flew without an excursion take what the model takes (zigzag legs to
  seq 5 and 9: 5.45 / 5.93 s vs 5.36 / 5.46 s), the others 8-21 s for 4-6 m. The same mission in
  a second PX4 run (``zigzag_1p5_repeat``) took 138 s instead of 87 s (+59 %): the duration of a
  0.3 m-radius mission is a random variable of the noise, not a property a noise-free vehicle
  can reproduce. The noisy vehicle (``Noise`` level 1, calibrated on the recordings'
  vehicle-vs-setpoint statistics, not on durations) reproduces it: mean over seeds 0-7 79 s
  (-9 %) and 104 s (-6 %), range 60-116 s and 81-128 s over 16 seeds.
"""
from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.client import FlightResult, Timeouts, fly_mission
from flight.geo import GeoPoint, MapProjection
from flight.mission_items import item_positions, normalize_items
from flight.sim import launch_vehicle
from flight.sim.model import Multicopter, Noise
from flight.sim.params import ParamStore
from flight.sim.vocabulary import DO_CHANGE_SPEED, MODE_AUTO, NAV_LAND, NAV_WAYPOINT, SUB_MISSION
from flight.tlog import read_tlog

RECORDINGS = Path(__file__).resolve().parents[2] / "missions" / "flights" / "px4-sih"
#: a flight as ``fly_offline`` returns it: (t s since arming, pos ENU rel. home, seq, reached, land_t)
FlownTrack = tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, float], float]
#: the recorded missions the vehicle is calibrated on (the repeat is a second, noisier run)
CALIBRATION_FLIGHTS = ("zigzag_1p5", "stairs_1p0", "dense_curve_2p0", "corner_5p0_stock")


@dataclass
class Recording:
    name: str
    items: list[dict[str, Any]]
    home: GeoPoint
    t: np.ndarray            # s since arming
    pos: np.ndarray          # (T, 3) ENU relative to home
    seq: np.ndarray          # current mission item
    phase: list[str]
    reached: dict[int, float]
    land_t: float
    cruise: float
    summary: dict[str, Any] = field(repr=False, default_factory=dict)
    #: PX4 parameters the flight set (the corridor recordings: the profile's, read back)
    params: dict[str, float] = field(default_factory=dict)
    #: what PX4 said (s since arming, text), and its answer to the first mission-mode request
    statustext: list[tuple[float, str]] = field(default_factory=list, repr=False)
    start_refusal: str | None = None

    @property
    def last_reached_t(self) -> float:
        return max(self.reached.values())

    @property
    def vehicle_params(self) -> dict[str, float]:
        """Parameters to give the built-in vehicle to fly this recording."""
        return self.params or {"MPC_XY_CRUISE": self.cruise}


def load_recording(name: str, root: Path = RECORDINGS) -> Recording:
    """A recording by folder name under ``root``: the hand-flown missions (``track.csv`` +
    ``summary.json``) or the corridor flights (``corridor/<scene>-seed<k>``: ``flight.tlog.gz`` +
    ``report.json``, as ``corridor fly --vehicle px4-sitl --out`` writes them)."""
    d = Path(root) / name
    if (d / "report.json").is_file() and not (d / "summary.json").is_file():
        return load_tlog_recording(d, name)
    items = normalize_items(json.loads((d / "mission_items.json").read_text())["items"], name)
    summ = json.loads((d / "summary.json").read_text())
    h = summ["frames"]["home_used_for_waypoint_projection"]
    home = GeoPoint(h["lat_deg"], h["lon_deg"], h["abs_alt_m"])
    rows = list(csv.DictReader((d / "track.csv").open()))
    rows = [r for r in rows if r["lat_deg"] not in ("", None)]
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    up = np.array([float(r["rel_alt_m"]) for r in rows])
    n, e = MapProjection(home.lat, home.lon).project(lat, lon)
    pos = np.stack([e, n, up], axis=1)
    t = np.array([float(r["t_s"]) for r in rows])
    seq = np.array([int(r["mission_seq"]) if r["mission_seq"] not in ("", None) else -1 for r in rows])
    reached = {int(k): float(v) for k, v in summ["mission_item_reached_t_s"].items()}
    cruise = next(float(it["param2"]) for it in items if it["command"] == DO_CHANGE_SPEED)
    return Recording(name, items, home, t, pos, seq, [r["phase"] for r in rows], reached,
                     float(summ["events_t_s"]["land_ack"]), cruise, summ)


#: the corridor flights: the project's own scenes flown by ``corridor fly SCENE --vehicle px4-sitl``
CORRIDOR_ROOT = RECORDINGS / "corridor"


def corridor_flights(root: Path = CORRIDOR_ROOT) -> tuple[str, ...]:
    """Names (``corridor/<scene>-seed<k>``) of the recorded corridor flights, sorted."""
    if not root.is_dir():
        return ()
    return tuple(f"corridor/{d.name}" for d in sorted(root.iterdir()) if (d / "mission_items.json").is_file())


#: what PX4 says when it refuses mission mode (the start race of issue 8)
REFUSAL_MARKERS = ("not available", "rejected", "denied", "refused")


def first_refusal(texts: Iterable[tuple[float, str]]) -> str | None:
    """The first refusal STATUSTEXT before arming (``texts``: (t since arming, text))."""
    return next((txt for t, txt in texts if t <= 0.0 and any(m in txt.lower() for m in REFUSAL_MARKERS)), None)


def start_figures(res: FlightResult) -> dict[str, Any]:
    """How our flight through the client started: the first refusal STATUSTEXT (None: mission
    mode accepted at once) and the mission-mode attempts the client needed."""
    texts = [(t, txt) for t, _, txt in res.statustexts]
    return {"start_refusal": first_refusal(texts),
            "mission_mode_attempts": res.track.meta.get("events", {}).get("mission_mode_attempts")}


def with_start(fig: dict[str, Any], res: FlightResult, rec: Recording) -> dict[str, Any]:
    """``fig`` plus the start figures of our flight (``res``) and of PX4's (``rec``)."""
    ours = start_figures(res)
    px4 = {"start_refusal": rec.start_refusal,
           "mission_mode_attempts": rec.summary.get("report", {}).get("flight", {}).get("mission_mode_attempts")}
    return {**fig, **ours, **{"px4_" + k: v for k, v in px4.items()}}


def load_tlog_recording(d: Path, name: str) -> Recording:
    """A corridor flight recorded by the client (``flight.tlog[.gz]``, ``mission_items.json``,
    ``report.json``): track relative to the home PX4 flew from, the parameters it set."""

    items = normalize_items(json.loads((d / "mission_items.json").read_text())["items"], name)
    report = json.loads((d / "report.json").read_text())
    tlog = d / "flight.tlog.gz" if (d / "flight.tlog.gz").is_file() else d / "flight.tlog"
    fl = read_tlog(tlog, items=items)
    tr = fl.track
    params = {k: float(v) for k, v in (report.get("flight", {}).get("params_set") or {}).items()}
    if "MPC_YAW_MODE" in params:
        params["MPC_YAW_MODE"] = int(params["MPC_YAW_MODE"])
    cruise = next((float(it["param2"]) for it in items if it["command"] == DO_CHANGE_SPEED and it["param2"] > 0),
                  params.get("MPC_XY_CRUISE", 1.0))
    last_wp = max(s for s, it in enumerate(items) if it["command"] == NAV_WAYPOINT)
    land_t = fl.events.get("land", tr.reached.get(last_wp, float(tr.t[-1])))
    texts = [(float(t), str(txt)) for t, txt in fl.statustext]
    if tr.home is None:
        raise ValueError(f"{d}: the tlog has no home position")
    return Recording(name, items, tr.home, tr.t, tr.pos, tr.mission_seq, list(tr.phase), dict(tr.reached), float(land_t),
                     cruise, {"report": report, "events": dict(fl.events)}, params, texts, first_refusal(texts))


def waypoint_positions(rec: Recording) -> dict[int, np.ndarray]:
    """seq -> ENU (relative to the projection home) of every NAV_WAYPOINT."""
    pos = item_positions(rec.items, rec.home)
    return {s: p for s, p in pos.items() if rec.items[s]["command"] == NAV_WAYPOINT}


#: points x segments per block of ``_points_to_polyline`` (bounds its temporaries to a few MB)
_BLOCK_ELEMENTS = 1 << 17


def _points_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point of ``p`` (n, 3) to the polyline ``line`` (k, 3): per point, the
    same arithmetic as one point at a time (projection clipped to each segment, nearest), in
    blocks of points."""
    if len(line) == 1:
        return np.array([float(np.linalg.norm(line[0] - q)) for q in p])
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    den = np.where(L2 > 0, L2, 1.0)
    out = np.empty(len(p))
    step = max(1, _BLOCK_ELEMENTS // len(a))
    for i in range(0, len(p), step):
        pb = p[i:i + step, None, :]                            # (m, 1, 3)
        u = np.clip(np.einsum("mkj,kj->mk", pb - a, ab) / den, 0.0, 1.0)   # (m, k)
        # |a + ab u - p| per component: what np.linalg.norm(q - p, axis=1) sums, in its order
        d = [a[:, c] + ab[:, c] * u - pb[:, :, c] for c in range(3)]
        out[i:i + step] = np.min(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), axis=1)
    return out


def track_distances(t: np.ndarray, pos: np.ndarray, seq: np.ndarray, rec: Recording, t_end: float) -> np.ndarray:
    """Progress-aware distance of each of our samples (0 <= t <= t_end) to PX4's track: the
    samples of one current item ``s`` together, against the polylines of PX4's samples whose
    item is within ``s - 1 .. s + 1``."""
    m_px = (rec.t >= 0.0) & (rec.t <= rec.last_reached_t)
    px_pos, px_seq = rec.pos[m_px], rec.seq[m_px]
    m = (t >= 0.0) & (t <= t_end)
    pts, sq = pos[m], seq[m]
    out = np.empty(len(pts))
    for s in np.unique(sq):
        mine = np.flatnonzero(sq == s)
        sel = np.flatnonzero(np.abs(px_seq - s) <= 1)
        if sel.size == 0:
            sel = np.arange(len(px_pos))
        # contiguous runs of selected samples form polylines
        runs = np.split(sel, np.flatnonzero(np.diff(sel) > 1) + 1)
        out[mine] = np.min([_points_to_polyline(pts[mine], px_pos[r]) for r in runs if r.size], axis=0)
    return out


def closest_approaches(t: np.ndarray, pos: np.ndarray, wps: dict[int, np.ndarray], t_land: float) -> dict[int, float]:
    m = (t >= 0.0) & (t <= t_land)
    return {s: float(np.min(np.linalg.norm(pos[m] - w, axis=1))) for s, w in wps.items()}


#: how far from the start the vehicle must be to count as departed horizontally (m)
DEPARTURE_M = 0.5
#: takeoff altitude target: within this of PX4's (m)
TAKEOFF_ALT_TOL_M = 0.2


def takeoff_figures(t: npt.ArrayLike, pos: npt.ArrayLike, reached: dict[int, float]) -> dict[str, Any]:
    """Altitude above home when the takeoff is reported reached (the first MISSION_ITEM_REACHED)
    and when the vehicle first leaves the takeoff point horizontally (``DEPARTURE_M``): together
    they show where PX4 stops the takeoff and how far it climbs on the spot before flying."""
    t, pos = np.asarray(t, float), np.asarray(pos, float)
    m = t >= 0.0
    t, pos = t[m], pos[m]
    out = {}
    if reached:
        t_to = min(reached.values())
        out["takeoff_alt_m"] = float(pos[min(int(np.searchsorted(t, t_to)), len(t) - 1), 2])
    away = np.flatnonzero(np.hypot(*(pos[:, :2] - pos[0, :2]).T) > DEPARTURE_M)
    if away.size:
        out["departure_alt_m"] = float(pos[away[0], 2])
    return out


def compare(t: npt.ArrayLike, pos: npt.ArrayLike, seq: npt.ArrayLike, reached: dict[int, float], land_t: float,
            rec: Recording) -> dict[str, Any]:
    """Figures of one flown track against the recording (see module docstring)."""
    t = np.asarray(t, float)
    pos = np.asarray(pos, float)
    seq = np.asarray(seq, int)
    last_wp = max(s for s in waypoint_positions(rec))
    our_end = reached.get(last_wp)
    if our_end is None:
        return {"flight": rec.name, "error": f"our flight never reached the last waypoint (seq {last_wp})"}
    d = track_distances(t, pos, seq, rec, our_end)
    wps = waypoint_positions(rec)
    # closest approaches until the land command; our client's land command may come later after
    # the last waypoint than PX4's recorded one (0.04 s; speed-up adds latency), so it is capped there
    land_t = min(land_t, our_end + max(rec.land_t - rec.last_reached_t, 0.0))
    ca_ours = closest_approaches(t, pos, wps, land_t)
    ca_px4 = closest_approaches(rec.t, rec.pos, wps, rec.land_t)
    ca_diff = {s: abs(ca_ours[s] - ca_px4[s]) for s in wps}
    px_dur = rec.last_reached_t
    ours_to, px4_to = takeoff_figures(t, pos, reached), takeoff_figures(rec.t, rec.pos, rec.reached)
    return {
        **dict(ours_to.items()), **{"px4_" + k: v for k, v in px4_to.items()},
        "flight": rec.name,
        "cruise_m_s": rec.cruise,
        "samples": int(d.size),
        "track_distance_median_m": float(np.median(d)),
        "track_distance_p95_m": float(np.percentile(d, 95)),
        "track_distance_max_m": float(np.max(d)),
        "duration_s": float(our_end),
        "px4_duration_s": float(px_dur),
        "duration_rel_diff": float(abs(our_end - px_dur) / px_dur),
        "closest_approach_max_diff_m": float(max(ca_diff.values())),
        "closest_approach_ours_m": {int(k): round(v, 3) for k, v in ca_ours.items()},
        "closest_approach_px4_m": {int(k): round(v, 3) for k, v in ca_px4.items()},
    }


def limits_for(rec: Recording) -> tuple[float, float]:
    """(median, p95) limits for the track distance: the issue's targets by cruise speed."""
    return (0.25, 0.6) if rec.cruise <= 2.0 + 1e-9 else (0.5, 1.2)


def passes(fig: dict[str, Any], rec: Recording) -> list[str]:
    """Which targets a comparison misses (empty list: all met)."""
    if "error" in fig:
        return [fig["error"]]
    med, p95 = limits_for(rec)
    bad = []
    if fig["track_distance_median_m"] > med:
        bad.append(f"median track distance {fig['track_distance_median_m']:.3f} m > {med}")
    if fig["track_distance_p95_m"] > p95:
        bad.append(f"95th percentile track distance {fig['track_distance_p95_m']:.3f} m > {p95}")
    if fig["duration_rel_diff"] > 0.15:
        bad.append(f"duration {fig['duration_s']:.1f} s vs PX4 {fig['px4_duration_s']:.1f} s (> 15 %)")
    if "takeoff_alt_m" in fig and "px4_takeoff_alt_m" in fig and \
            abs(fig["takeoff_alt_m"] - fig["px4_takeoff_alt_m"]) > TAKEOFF_ALT_TOL_M:
        bad.append(f"takeoff reached at {fig['takeoff_alt_m']:.2f} m vs PX4 {fig['px4_takeoff_alt_m']:.2f} m")
    if "start_refusal" in fig and fig["start_refusal"] != fig.get("px4_start_refusal"):
        bad.append(f"start refusal {fig['start_refusal']!r} vs PX4 {fig.get('px4_start_refusal')!r}")
    if fig["closest_approach_max_diff_m"] > 0.25:
        bad.append(f"closest approach differs by up to {fig['closest_approach_max_diff_m']:.3f} m (> 0.25)")
    return bad


def fly_offline(rec: Recording, noise_level: float = 0.0, seed: int = 0, dt: float = 0.02,
                max_s: float = 400.0) -> FlownTrack:
    """Fly the recording's items on the model directly (no MAVLink): the same sequence the
    recorded flights used (arm, mission start, land command once the mission is finished).
    Returns (t, pos ENU rel. home, seq, reached, land_t)."""

    params = ParamStore(dict(rec.vehicle_params))
    lands_itself = rec.items[-1]["command"] == NAV_LAND
    v = Multicopter(rec.home, params, dt=dt, noise=Noise(level=noise_level, seed=seed))
    v.set_mission(rec.items)
    v.set_mode(MODE_AUTO, SUB_MISSION)
    for _ in range(int(0.5 / dt)):
        v.step()
    v.arm()
    t0 = v.state.t
    ts, ps, ss = [], [], []
    reached: dict[int, float] = {}
    land_t = None
    while v.state.t - t0 < max_s:
        v.step()
        for ev in v.events:
            if ev.kind == "reached":
                reached[int(ev.value)] = v.state.t - t0
        v.events.clear()
        ts.append(v.state.t - t0)
        n, e, dd = v.state.pos
        ps.append((e - v.status.home_local[1], n - v.status.home_local[0], -(dd - v.status.home_local[2])))
        ss.append(v.cur_seq)
        if v.mission_finished and land_t is None:
            if not lands_itself:
                v.land()
            land_t = v.state.t - t0
        if land_t is not None and not v.status.armed:
            break
    return np.array(ts), np.array(ps), np.array(ss), reached, (land_t if land_t is not None else ts[-1])


#: seeds of the noisy-vehicle figures (test and benchmark)
NOISY_SEEDS = tuple(range(8))


def noisy_durations(rec: Recording, seeds: Iterable[int] = NOISY_SEEDS, noise_level: float = 1.0) -> np.ndarray:
    """Mission durations (arming -> last waypoint reached) of the noisy vehicle, one per seed
    (offline; a flight that never reaches its last waypoint counts as ``max_s`` = 400 s)."""
    last_wp = max(waypoint_positions(rec))
    out = []
    for seed in seeds:
        _, _, _, reached, _ = fly_offline(rec, noise_level=noise_level, seed=seed)
        out.append(reached.get(last_wp, 400.0))
    return np.array(out)


def fly_through_client(rec: Recording, speedup: float = 20.0, noise: float = 0.0, seed: int = 0,
                       tlog_path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, float],
                                                                     float, FlightResult]:
    """Fly the recording's items on the built-in vehicle *through the MAVSDK client* (the same
    code that flies PX4), with the cruise speed set as a PX4 parameter as the recordings did.
    Returns (t, pos, seq, reached, land_t, FlightResult)."""

    with launch_vehicle(speedup=speedup, noise=noise, seed=seed, home=(rec.home.lat, rec.home.lon, rec.home.alt)) as v:
        assert v.url is not None       # a UDP vehicle
        res = fly_mission(rec.items, v.url, params=dict(rec.vehicle_params), tlog_path=tlog_path,
                          timeouts=Timeouts(connect=15.0, flight=600.0))
    tr = res.track
    land_t = tr.meta["events"].get("land_command", float(tr.t[-1]))
    return tr.t, tr.pos, tr.mission_seq, dict(tr.reached), land_t, res
