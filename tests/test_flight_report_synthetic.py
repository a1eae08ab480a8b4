"""The tracking report on synthetic tracks whose errors are known by construction."""
import numpy as np
import pytest

from flight.errors import FlightError
from flight.geo import GeoPoint
from flight.mission import build_mission
from flight.profile import Profile
from flight.report import analyse, monotone_match, segment_distances, tracking_report
from flight.report_picture import save_report_png
from flight.track import Track

HOME = GeoPoint(47.3977434, 8.5455942, 489.4)
PROFILE = Profile(acceptance_radius_m=0.5, takeoff_hold_s=0.0, hold_s=0.0)


def fly(mission, offsets=None, step=0.05):
    """A track along the planned polyline (ground -> takeoff point -> waypoints, in the vehicle
    frame) at 1 m/s, with ``offsets(leg, p) -> displacement`` added to each sample; leg k runs
    from polyline vertex k to k + 1. Every waypoint is reported reached as it is passed; then
    2 s of landing."""
    wps = mission.planned_local()
    verts, vert_of_wp = [np.array([wps[0][0], wps[0][1], 0.0]), mission.planned_local()[0] * 0 + [wps[0][0], wps[0][1], mission.takeoff_alt]], []
    for w in wps:
        if np.linalg.norm(w - verts[-1]) > 1e-3:
            verts.append(w)
        vert_of_wp.append(len(verts) - 1)
    pts, leg = [], []
    t_at_vertex = {0: 0.0}
    for k, (a, b) in enumerate(zip(verts[:-1], verts[1:], strict=False)):
        n = max(int(round(np.linalg.norm(b - a) / step)), 1)
        for u in np.arange(n) / n:
            p = a + u * (b - a)
            pts.append(p + (offsets(k, p) if offsets else 0.0))
            leg.append(k)
        t_at_vertex[k + 1] = len(pts) * step
    pts.append(verts[-1])
    leg.append(len(verts) - 2)
    t_last = t_at_vertex[len(verts) - 1]
    tail = int(2.0 / step)
    pts = np.vstack([np.array(pts), np.repeat([verts[-1]], tail, axis=0)])
    t = np.arange(len(pts)) * step
    reached = {0: t_at_vertex[1]}
    reached.update({s: t_at_vertex[v] for s, v in zip(mission.waypoint_seq, vert_of_wp, strict=True)})
    # active item: takeoff until the takeoff point, then the waypoint each leg flies to
    seq_of_vertex = {v: s for s, v in zip(mission.waypoint_seq, vert_of_wp, strict=True)}
    seq = np.array([0 if k == 0 else seq_of_vertex[k + 1] for k in leg] + [mission.items[-1]["seq"]] * tail)
    phase = ["takeoff" if ti < reached[0] else "mission" if ti < t_last else "land" for ti in t]
    phase[len(pts) - tail - 1] = "mission"
    return Track(t, pts, np.gradient(pts, step, axis=0), seq, phase, HOME, reached=reached,
                 meta={"events": {"last_waypoint_reached": t_last, "disarm": float(t[-1])}})


def square_mission(**kw):
    wps = [[0, 0, 2], [10, 0, 2], [10, 10, 2], [0, 10, 2]]
    return build_mission({"waypoints": wps, "fixed_index": [0, 2, 3]}, kw.get("profile", PROFILE), HOME, ground_z=0.0)


def test_perfect_track_has_zero_error_and_reaches_everything(tmp_path):
    m = square_mission()
    tr = fly(m)
    r = tracking_report(tr, m)
    assert r["cross_track"]["max_m"] < 1e-6
    assert r["inspection_points_reached"] and r["inspection_points_missed"] == []
    assert all(w["closest_3d_m"] < 1e-6 for w in r["waypoints"])
    assert r["planned_length_m"] == pytest.approx(2 + 30, abs=0.01)
    assert r["flown_length_mission_m"] == pytest.approx(32, abs=0.06)
    assert r["px4_metric"]["max_m"] < 1e-6


def test_known_lateral_offset_on_one_leg():
    m = square_mission()

    def off(k, p):  # leg 1 = waypoint 0 -> waypoint 1 (east); push 0.3 m north in its middle
        return np.array([0.0, 0.3, 0.0]) if k == 1 and 2.0 < p[0] < 8.0 else 0.0

    a = analyse(fly(m, off), m)
    r = a.report
    assert r["cross_track"]["max_m"] == pytest.approx(0.3, abs=1e-9)
    assert r["cross_track"]["horizontal"]["max_m"] == pytest.approx(0.3, abs=1e-9)
    legs = {leg["name"]: leg for leg in r["legs"]}
    assert legs["start -> point 2"]["max_m"] == pytest.approx(0.3, abs=1e-9)
    assert legs["point 2 -> end"]["max_m"] < 1e-9
    # fraction of samples at 0.3 m on that leg: 6 m of the 32 m flown
    frac = np.mean(a.xte > 0.29)
    assert frac == pytest.approx(6 / 34, abs=0.02)
    assert r["cross_track"]["rms_m"] == pytest.approx(0.3 * np.sqrt(frac), rel=0.01)
    w = r["worst"]
    assert 2.0 < w["position_local"][0] < 8.0 and w["position_local"][1] == pytest.approx(0.3)
    assert r["px4_metric"]["max_m"] == pytest.approx(0.3, abs=1e-6)


def test_vertical_error_counts_in_3d_not_horizontal():
    m = square_mission()
    a = analyse(fly(m, lambda k, p: np.array([0, 0, 0.4]) if k == 3 else 0.0), m)
    ct = a.report["cross_track"]
    assert ct["max_m"] == pytest.approx(0.4, abs=1e-9)
    assert ct["horizontal"]["max_m"] < 1e-9
    assert ct["altitude_error"]["max_m"] == pytest.approx(0.4, abs=1e-9)


def test_progress_aware_matching_does_not_jump_to_a_nearby_later_leg():
    """A hairpin: out east, 1 m north, back west. Flying the outbound leg 0.8 m north of it is
    0.8 m off the path, though the return leg is only 0.2 m away."""
    wps = [[0, 0, 2], [10, 0, 2], [10, 1, 2], [0, 1, 2]]
    m = build_mission({"waypoints": wps, "fixed_index": [0, 3]}, PROFILE, HOME, ground_z=0.0)
    off = lambda k, p: np.array([0, 0.8, 0]) if k == 1 and 1.0 < p[0] < 9.0 else 0.0  # noqa: E731
    prog = tracking_report(fly(m, off), m)
    naive = tracking_report(fly(m, off), m, mode="summary")
    assert prog["cross_track"]["max_m"] == pytest.approx(0.8, abs=0.005)  # 1e-7 deg rounding of the items
    assert naive["cross_track"]["max_m"] == pytest.approx(0.2, abs=0.005)


def test_monotone_match_prefers_order():
    d = np.array([[0.0, 5.0, 0.1], [0.1, 0.2, 0.0], [3.0, 0.0, 0.3]])
    assert np.argmin(d, axis=1).tolist() == [0, 2, 1]  # nearest per row goes back
    assert monotone_match(d).tolist() == [0, 0, 1]  # cheapest non-decreasing assignment
    p = np.array([[0.5, 1.0, 0.0], [2.0, 0.0, 0.0]])
    a, b = np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.array([[1.0, 0, 0], [1.0, 0, 5.0]])
    assert segment_distances(p, a, b).round(6).tolist() == [[1.0, np.hypot(0.5, 1.0).round(6)], [1.0, 1.0]]
    assert segment_distances(p, a, b, horizontal=True)[0, 1] == pytest.approx(np.hypot(0.5, 1.0))


def test_missed_inspection_point_is_reported_with_closest_approach():
    m = square_mission()
    # cut the corner at waypoint 2 (10, 10): stay 1 m away from it
    def off(k, p):
        d = np.linalg.norm(p[:2] - np.array([10.0, 10.0]))
        return np.array([-1.0, 0, 0]) * max(0.0, 1.0 - d) if k == 2 else (np.array([0, -1.0, 0]) * max(0.0, 1.0 - d) if k == 3 else 0.0)

    r = tracking_report(fly(m, off), m)
    assert r["inspection_points_missed"] == [2]
    w2 = r["waypoints"][2]
    assert not w2["within_acceptance"] and w2["closest_horizontal_m"] == pytest.approx(np.sqrt(2) / 2, abs=0.05)
    assert r["waypoints"][1]["kind"] == "waypoint" and r["waypoints"][3]["within_acceptance"]


@pytest.mark.slow
def test_clearance_of_the_flown_track_against_the_map(tmp_path):
    from mapping import Map

    # a corridor box map: wall along y = 1.5..2.0 next to the first leg (y = 0)
    m_map = Map.from_boxes([{"min": [-1, 1.5, 0], "max": [12, 2.0, 4]}, {"min": [-1, -1, -0.2], "max": [12, 12, 0]}],
                           bounds=np.array([[-1.0, -1.0, -0.2], [12.0, 12.0, 4.0]]), resolution=0.1)
    wps = [[0, 0, 2], [10, 0, 2]]
    m = build_mission({"waypoints": wps, "fixed_index": [0, 1], "uav_radius": 0.25}, PROFILE, HOME, corridor_map=m_map)
    assert m.home_map[2] == pytest.approx(0.0, abs=0.11)
    off = lambda k, p: np.array([0, 1.2, 0]) if k == 1 and 4.0 < p[0] < 6.0 else 0.0  # noqa: E731
    a = analyse(fly(m, off), m, corridor_map=m_map)
    cl = a.report["clearance"]
    # the wall's first voxel centre is at y 1.55 -> clearance from y 1.2 is ~0.3 m (the EDT is between voxel centres)
    assert cl["min_m"] == pytest.approx(0.35, abs=0.06)
    assert cl["uav_radius_m"] == 0.25 and cl["ok"] is True
    assert 4.0 <= cl["position_map"][0] <= 6.0
    png = save_report_png(a, tmp_path / "r.png", corridor_map=m_map)
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_report_png_without_map(tmp_path):
    m = square_mission()
    a = analyse(fly(m), m)
    assert save_report_png(a, tmp_path / "r.png").stat().st_size > 10_000


def test_report_errors():
    m = square_mission()
    empty = Track(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=int), [])
    with pytest.raises(FlightError, match="empty"):
        tracking_report(empty, m)
    ground = Track(np.arange(3.0), np.zeros((3, 3)), np.zeros((3, 3)), [0, 0, 0], ["pre_arm"] * 3, HOME)
    with pytest.raises(FlightError, match="armed"):
        tracking_report(ground, m)
    with pytest.raises(FlightError, match="mode"):
        tracking_report(fly(m), m, mode="fast")


def test_track_csv_round_trip(tmp_path):
    m = square_mission()
    tr = fly(m)
    tr.origin = GeoPoint(47.39774, 8.54559, 489.0)
    tr.home_offset = np.array([0.1, -0.2, 0.05])
    tr.to_csv(tmp_path / "t.csv")
    back = Track.from_csv(tmp_path / "t.csv")
    assert np.allclose(back.pos, tr.pos, atol=1e-4) and np.allclose(back.t, tr.t, atol=1e-4)
    assert back.phase == tr.phase and back.mission_seq.tolist() == tr.mission_seq.tolist()
    assert back.home == tr.home and back.origin == tr.origin and np.allclose(back.home_offset, tr.home_offset)
    assert back.reached == pytest.approx(tr.reached)
    with pytest.raises(FlightError, match="not a track CSV"):
        Track.from_csv("a,b\n1,2\n")
    with pytest.raises(FlightError, match="phase"):
        Track(np.arange(2.0), np.zeros((2, 3)), np.zeros((2, 3)), [0, 0], ["takeoff", "flying"])


def test_progress_without_mission_progress_still_monotone():
    """With no MISSION_CURRENT (seq -1) the matching is purely geometric but never goes back."""
    wps = [[0, 0, 2], [10, 0, 2], [10, 1, 2], [0, 1, 2]]
    m = build_mission({"waypoints": wps, "fixed_index": [0, 3]}, PROFILE, HOME, ground_z=0.0)
    tr = fly(m, lambda k, p: np.array([0, 0.3, 0]) if k == 1 and 1.0 < p[0] < 9.0 else 0.0)
    tr.mission_seq[:] = -1
    a = analyse(tr, m)
    assert np.all(np.diff(a.report and a.leg) >= 0)
    assert a.report["cross_track"]["max_m"] == pytest.approx(0.3, abs=0.005)


def test_lagging_mission_progress_on_a_dense_path():
    """The active item arrives 1 s late (live telemetry on a path with waypoints 0.5 m apart):
    a perfect flight still shows no cross-track error."""
    xs = np.arange(0.0, 10.01, 0.5)
    wps = [[x, 0.0, 2.0] for x in xs] + [[10.0, y, 2.0] for y in np.arange(0.5, 5.01, 0.5)]
    m = build_mission({"waypoints": wps, "fixed_index": [0, len(wps) - 1]}, PROFILE, HOME, ground_z=0.0)
    tr = fly(m)
    lag = int(1.0 / 0.05)
    tr.mission_seq = np.concatenate([np.zeros(lag, dtype=int), tr.mission_seq[:-lag]])
    assert tracking_report(tr, m)["cross_track"]["max_m"] < 0.01


def test_report_picture_shows_centimetre_errors_coloured_by_error(tmp_path):
    """3 cm off on one leg of a 10 m square: the colours are the report's errors (cm), the
    close-up and the error axis are scaled to the errors, not to the corridor, and the threshold
    line and the inspection points are on the error plot."""
    from flight.report_picture import report_figure

    m = square_mission()
    a = analyse(fly(m, lambda k, p: np.array([0.0, 0.03, 0.0]) if k == 1 and 2.0 < p[0] < 8.0 else 0.0), m)
    assert a.report["cross_track"]["max_m"] == pytest.approx(0.03, abs=1e-9)
    fig, ax = report_figure(a, threshold_m=0.05)
    for name in ("top", "zoom_top", "zoom_side"):
        coloured = [c for c in ax[name].collections if c.get_array() is not None]
        assert len(coloured) == 1, name
        np.testing.assert_allclose(coloured[0].get_array(), 100 * a.xte)      # colour = the error in cm
        assert coloured[0].get_clim() == (0.0, pytest.approx(3.0))
    # the close-up spans a few times the worst error around it (cm), not the 10 m square
    lo, hi = ax["zoom_top"].get_xlim()
    assert lo == pytest.approx(-9.0) and hi == pytest.approx(9.0)
    assert ax["top"].get_xlim()[1] - ax["top"].get_xlim()[0] > 10.0           # the overview shows the whole square
    assert "cm" in ax["colorbar"].get_ylabel()
    # error over time in cm: the axis covers the max error and the 5 cm threshold line, no more
    err = ax["err"]
    lines = {ln.get_label(): ln for ln in err.get_lines()}
    np.testing.assert_allclose(lines["cross-track 3-D"].get_ydata(), 100 * a.xte)
    assert list(lines["threshold 5 cm"].get_ydata()) == [5.0, 5.0]
    assert err.get_ylim() == (0.0, pytest.approx(5.6))
    marks = {t.get_text() for t in err.texts}
    assert {"start", "P1", "end"} <= marks                                       # inspection points marked
    # a far threshold is named, not drawn: the 3 cm curve keeps the axis
    _, ax2 = report_figure(a, threshold_m=1.0)
    assert ax2["err"].get_ylim() == (0.0, pytest.approx(3.36))
    assert any("threshold 100 cm (above this axis)" in t.get_text() for t in ax2["err"].texts)
    fig.savefig(tmp_path / "r.png")
    assert (tmp_path / "r.png").stat().st_size > 10_000
