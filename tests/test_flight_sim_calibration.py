"""The built-in vehicle against real PX4 SITL (SIH) flights: each recorded mission's exact items
(``missions/flights/px4-sih/*/mission_items.json``) flown through the MAVSDK client, noise off,
compared with PX4's track (definitions in ``flight.sim.calibration``).

Asserted: the track-distance targets of the issue for every flight; the duration target noise
off for the flights whose timing PX4's noise does not dominate, and for every flight with the
noisy vehicle (``Noise`` level 1, seeds ``NOISY_SEEDS``, mean duration). In ``zigzag_1p5`` and
``stairs_1p0`` (0.3 m acceptance radius) PX4's ~0.3 m, ~3 s tracking wander keeps its vehicle
off track (> 0.3 m, 3-D) for 41-47 % of the legs, and PX4 re-plans towards the track there;
legs without an excursion take what the noise-free vehicle takes, and a second PX4 run of the
same zigzag took 59 % longer. So noise off those two must only be faster than PX4; the evidence
is in ``flight.sim.calibration``'s docstring. The per-waypoint closest approach is
noise-scattered in PX4 (0.1-0.45 m on clean passes); the test bounds the median difference.
``benchmarks/compare_sim_px4.py`` prints every figure.
"""
from __future__ import annotations

import numpy as np
import pytest
from pool import map_in_processes

from flight.sim.calibration import (
    CALIBRATION_FLIGHTS,
    NOISY_SEEDS,
    TAKEOFF_ALT_TOL_M,
    compare,
    corridor_flights,
    fly_offline,
    fly_through_client,
    limits_for,
    load_recording,
    noisy_durations,
    waypoint_positions,
    with_start,
)

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

NOISE_DOMINATED_TIMING = {"zigzag_1p5", "stairs_1p0"}


@pytest.fixture(scope="module", params=CALIBRATION_FLIGHTS)
def flown(request):
    rec = load_recording(request.param)
    t, pos, seq, reached, land_t, res = fly_through_client(rec, speedup=20.0)
    return rec, compare(t, pos, seq, reached, land_t, rec), res


@pytest.mark.slow
def test_track_follows_px4s_track(flown):
    rec, fig, _ = flown
    med, p95 = limits_for(rec)
    assert fig["track_distance_median_m"] <= med, fig
    assert fig["track_distance_p95_m"] <= p95, fig


def test_mission_duration(flown):
    rec, fig, _ = flown
    if rec.name in NOISE_DOMINATED_TIMING:
        # PX4 loses time to noise-driven off-track re-planning; the clean vehicle must be faster, not slower
        assert fig["duration_s"] < fig["px4_duration_s"], fig
    else:
        assert fig["duration_rel_diff"] <= 0.15, fig


def _noisy_durations(name: str) -> np.ndarray:
    return noisy_durations(load_recording(name), NOISY_SEEDS)


@pytest.fixture(scope="module")
def noisy_all():
    return map_in_processes(_noisy_durations, CALIBRATION_FLIGHTS)


@pytest.mark.parametrize("name", CALIBRATION_FLIGHTS)
@pytest.mark.slow
def test_noisy_mission_duration(name, noisy_all):
    """The SIH-like vehicle (level 1, fixed seeds) takes PX4's time, within 15 % on the mean."""
    rec = load_recording(name)
    d = noisy_all[name]
    assert np.all(d < 400.0), d                      # every noisy flight finished its mission
    assert abs(d.mean() - rec.last_reached_t) / rec.last_reached_t <= 0.15, (d, rec.last_reached_t)


def test_closest_approach_to_waypoints(flown):
    rec, fig, _ = flown
    ours, px4 = fig["closest_approach_ours_m"], fig["closest_approach_px4_m"]
    diffs = np.array([abs(ours[k] - px4[k]) for k in ours])
    assert np.median(diffs) <= 0.3, (ours, px4)


def test_px4_behaviours_reproduced(flown):
    """The quirks the recordings show: takeoff accepted ~NAV_MC_ALT_RAD early, risers counted
    as reached at once from below (inside NAV_MC_ALT_RAD) and then climbed on the spot before
    the tread is flown (3-D off-track test), holds reported at their end."""
    rec, fig, res = flown
    tr = res.track
    # takeoff: the first reached item (PX4 reports seq 1, the speed item, right after takeoff)
    first = min(res.reached, key=res.reached.get)
    assert first == 1
    t_to = res.reached[1]
    up_at = tr.pos[np.argmin(np.abs(tr.t - t_to)), 2]
    assert 1.55 <= up_at <= 1.85          # 2.5 m - NAV_MC_ALT_RAD (0.8), like PX4's 1.69-1.72 m
    # PX4: 7.3-7.5 s from arming (the client enters mission mode before arming, so the mission
    # starts at arming on both; PX4's climb ramps to MPC_TKO_SPEED, ``flight.sim.flight_task``)
    assert abs(t_to - min(rec.reached.values())) <= 0.8, (t_to, rec.reached)
    if rec.name == "stairs_1p0":
        wps = waypoint_positions(rec)
        risers = [s for s in wps if s - 1 in wps and np.hypot(*(wps[s] - wps[s - 1])[:2]) < 0.01]
        assert len(risers) == 8
        for s in risers:
            # reached within 1 s of the tread end before it (PX4: 0.6-0.7 s), from >= 0.45 m away
            # in altitude (PX4: 0.48-0.79 m)
            t_s = res.reached.get(s, res.reached.get(s + 1))
            assert s in res.reached and t_s - res.reached.get(s - 1, t_s) < 1.0
            k = np.argmin(np.abs(tr.t - t_s))
            assert abs(wps[s][2] - tr.pos[k, 2]) >= 0.45
            # vertical first: 0.3 m into the next tread the altitude is within 0.3 m of the riser
            # top (PX4: 0.01-0.18 m; a diagonal climb would be 0.35-0.55 m off)
            u = (wps[s + 1] - wps[s])[:2]
            u = u / np.linalg.norm(u)
            after = np.flatnonzero(tr.t >= t_s)
            along = (tr.pos[after, :2] - wps[s][:2]) @ u
            assert along.max() >= 0.3
            k = after[np.argmax(along >= 0.3)]
            assert abs(tr.pos[k, 2] - wps[s][2]) <= 0.3, (s, tr.pos[k], wps[s])
        # 2 s holds: reported >= 2 s after the vehicle first entered the acceptance circle
        holds = [it["seq"] for it in rec.items if it["command"] == 16 and it["param1"] > 0]
        assert len(holds) == 2
        for s in holds:
            r = [it["param2"] for it in rec.items if it["seq"] == s][0]
            inside = np.flatnonzero(np.hypot(*(tr.pos[:, :2] - wps[s][:2]).T) <= r)
            # (a riser right after a hold is accepted in the same cycle and reported for both)
            t_rep = res.reached.get(s, res.reached.get(s + 1))
            # tolerance: two telemetry sample intervals (20 Hz) of quantisation between the
            # first sample inside and the reached message's own time stamp
            assert inside.size and t_rep - tr.t[inside[0]] >= 2.0 - 0.1


# ---- the corridor flights: the project's own scene missions flown on PX4 SIH with the final
# profile (tight gains, MIS_TAKEOFF_ALT, DO_CHANGE_SPEED on tight segments), 3 scenes x 3 seeds.
# Their items flown on the model with the parameters the flight set (noise off, offline: the same
# model the vehicle process runs), and one flight per scene through the MAVSDK client for the
# start (the mission-validation window of the vehicle process is what refuses a too-early start).

CORRIDOR = corridor_flights()


def test_the_corridor_recordings_are_there():
    scenes = {n.split("/")[1].split("-seed")[0] for n in CORRIDOR}
    assert len(CORRIDOR) == 9 and scenes == {"scene1", "scene2", "scene3"}, CORRIDOR


def _offline_figures(name: str):
    rec = load_recording(name)
    t, pos, seq, reached, land_t = fly_offline(rec)
    return rec, compare(t, pos, seq, reached, land_t, rec)


@pytest.fixture(scope="module")
def corridor_offline_all():
    """The nine corridor recordings flown offline, on both cores at once."""
    return map_in_processes(_offline_figures, CORRIDOR)


@pytest.fixture(scope="module", params=CORRIDOR)
def corridor_offline(request, corridor_offline_all):
    return corridor_offline_all[request.param]


def test_corridor_track_follows_px4s_track(corridor_offline):
    rec, fig = corridor_offline
    assert "error" not in fig, fig
    assert fig["track_distance_median_m"] <= 0.25, fig
    assert fig["track_distance_p95_m"] <= 0.6, fig


def test_corridor_mission_duration(corridor_offline):
    rec, fig = corridor_offline
    assert fig["duration_rel_diff"] <= 0.15, (fig["duration_s"], fig["px4_duration_s"])


def test_corridor_takeoff_altitude(corridor_offline):
    """PX4 climbs to the mission's takeoff altitude (MIS_TAKEOFF_ALT = the takeoff item, several
    metres where the start floor is above home) and reports it NAV_MC_ALT_RAD early."""
    rec, fig = corridor_offline
    assert abs(fig["takeoff_alt_m"] - fig["px4_takeoff_alt_m"]) <= TAKEOFF_ALT_TOL_M, fig
    assert abs(fig["departure_alt_m"] - fig["px4_departure_alt_m"]) <= 0.3, fig


def _first_per_scene(names, scenes=("scene1", "scene3")):
    """The first recording of each of ``scenes``: scene 1 (anchored on its lowest floor, a
    descent) and scene 3 (the junction) through the client; all nine fly offline above."""
    seen, out = set(), []
    for n in names:
        scene = n.split("/")[1].split("-seed")[0]
        if scene in scenes and scene not in seen:
            seen.add(scene)
            out.append(n)
    return out


#: PX4's answer while it validates a new upload (issue 8: 7 of 14 early starts)
PX4_VALIDATION_REFUSAL = "Switching to Mission is currently not available"


@pytest.mark.slow
@pytest.mark.parametrize("name", _first_per_scene(CORRIDOR))
def test_corridor_start_and_track_through_the_client(name):
    """Through the client: the start is refused for PX4's reason only (none in the nine PX4
    flights: PX4 answers the upload's download-back in real time, so the client's mission-mode
    request came after PX4's 1.2 s validation; at speed-up 20 it can come inside the built-in
    vehicle's window, which then refuses with PX4's text and the client retries), and the flight
    meets the track and duration targets as the offline one does."""
    rec = load_recording(name)
    t, pos, seq, reached, land_t, res = fly_through_client(rec, speedup=20.0)
    fig = with_start(compare(t, pos, seq, reached, land_t, rec), res, rec)
    assert fig["start_refusal"] in (fig["px4_start_refusal"], PX4_VALIDATION_REFUSAL), fig
    assert fig["track_distance_median_m"] <= 0.25 and fig["track_distance_p95_m"] <= 0.6, fig
    assert fig["duration_rel_diff"] <= 0.15, fig
