"""The ``px4`` group, mission starts on a real PX4 SITL SIH in real time: ten starts, five
consecutive on each of two PX4s, each right after a fresh upload, and a flight started the
moment PX4 is ready. It
runs whenever ``CORRIDOR_PX4_SITL`` names a PX4 build folder (``.ci/run`` points it at the
shared build) and skips, saying why, on a machine without one. The group's other files:
``test_px4_gps_denied.py`` (a full scene flight GPS-denied and its targets), ``test_px4_ctrl_c.py`` (the
stop path through ``corridor fly``)."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from _px4 import PX4_MARKS

from flight.px4_sitl import launch_px4_sitl

pytestmark = PX4_MARKS


def _hop_mission(k: int) -> list[dict]:
    """Takeoff to 1.5 m and one waypoint 2 m away, a different one each time (a new upload)."""
    from flight.geo import MapProjection, deg_to_e7
    from flight.mission_items import make_item

    lat0, lon0 = 47.397742, 8.545594
    proj = MapProjection(lat0, lon0)
    ang = 2 * np.pi * k / 10
    lat, lon = proj.reproject(2.0 * np.cos(ang), 2.0 * np.sin(ang))
    return [make_item(0, 22, 6, deg_to_e7(lat0), deg_to_e7(lon0), 1.5, param4=float("nan"), current=1),
            make_item(1, 16, 6, deg_to_e7(float(lat)), deg_to_e7(float(lon)), 1.5, param2=0.5, param4=float("nan")),
            make_item(2, 21, 6, deg_to_e7(float(lat)), deg_to_e7(float(lon)), 0.0, param4=float("nan"))]


def _consecutive_starts(ks: range) -> list[int | None]:
    """One PX4, a start right after a fresh upload for each ``k``: the mission-mode attempts of each."""
    from flight.client import Timeouts, fly_mission

    attempts = []
    with launch_px4_sitl() as sitl:
        for k in ks:
            res = fly_mission(_hop_mission(k), sitl.url, params={"MIS_TAKEOFF_ALT": 1.5},
                              timeouts=Timeouts(flight=120.0), stall_s=30.0)
            assert not res.aborted and res.reached, f"start {k}: {res.statustexts[-5:]}"
            assert np.max(res.track.pos[:, 2]) > 1.0, f"start {k} never climbed"
            attempts.append(res.meta["events"].get("mission_mode_attempts"))
    return attempts


def test_ten_consecutive_mission_starts_are_accepted():
    """Each start follows a fresh upload at once: PX4 validates an upload for about a second and
    refused half of such starts before the client waited for mission mode to be accepted. Two
    PX4s at once (one per core, as the GPS-denied file flies), five consecutive starts on each,
    so the ten take five starts' time."""
    with ThreadPoolExecutor(2, thread_name_prefix="px4-starts") as pool:
        runs = [pool.submit(_consecutive_starts, range(i, 10, 2)) for i in (0, 1)]
        attempts = [a for f in runs for a in f.result()]
    assert len(attempts) == 10 and all(a is not None for a in attempts)
    # the waits are real: PX4 refused mission mode right after some uploads
    print("mission-mode attempts per start:", attempts)


def test_a_flight_started_the_moment_px4_is_ready_arms_and_flies():
    """Connect the moment PX4 prints "Ready for takeoff", write the corridor profile's
    parameters (estimator setting included), upload and arm at once: the start waits for PX4's
    own health report (a heartbeat in mission mode saying STANDBY) and is not refused."""
    from flight.client import Timeouts, fly_mission
    from flight.profile import Profile

    with launch_px4_sitl() as sitl:
        res = fly_mission(_hop_mission(3), sitl.url, params={**Profile().px4_params(), "MIS_TAKEOFF_ALT": 1.5},
                          timeouts=Timeouts(flight=120.0), stall_s=30.0)
    ev = res.meta["events"]
    assert not res.aborted and {0, 1} <= set(res.reached), res.statustexts[-5:]
    assert res.params_set["EKF2_RNG_CTRL"] == 0
    assert ev["arm_attempts"] >= 1 and "armable_in_mission_mode_s" in ev and "armable_after_params_s" in ev
    # a PX4 flown by URL says it is SIH: its missions are anchored as the px4-sitl vehicle's
    assert ev["vehicle_identity"].startswith("PX4 SIH (SYS_AUTOSTART 10040, SIH_VEHICLE_TYPE 0)"), ev
    print("start waits:", {k: v for k, v in ev.items() if k.startswith(("armable", "arm_", "mission_mode"))})
