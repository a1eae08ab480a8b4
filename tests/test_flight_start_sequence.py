"""The start sequence against the built-in vehicle, which refuses to arm as PX4 SIH does (for a
while after boot, and right after a switch to mission mode while it validates the mission:
``px4-flights/arming_denied_after_params``), with its health report (HEARTBEAT state, SYS_STATUS
pre-arm bit) saying so. The client arms only once that report says it may, retries an arm
PX4 answered TEMPORARILY_REJECTED once the report recovers, and fails with the vehicle's own
words when it does not. The check durations are made longer than PX4's so that a client that
arms at once is refused every time, whatever the machine's load (the vehicle's clock is
simulated time: a slow client does not get past them by being slow)."""
from __future__ import annotations

import asyncio

import pytest
from test_flight_client_failures import HOME, short_mission

from flight.client import FlightSession, Timeouts, fly_mission
from flight.errors import ArmingDenied
from flight.sim import launch_vehicle

pytestmark = pytest.mark.slow  # starts vehicles


def test_a_flight_started_at_boot_waits_for_the_health_report_then_arms_first_time():
    """Arming checks fail for the first 64 simulated seconds (4 s at speed-up 16) and for 8 s
    after the switch to mission mode (0.5 s): the client sends its arm once, after both. (The
    same wall-time windows as at speed-up 4 with 16 s and 2 s, the flight after them 4x faster.)"""
    events = []
    with launch_vehicle(speedup=16.0, home=HOME, boot_checks_s=64.0, mission_mode_checks_s=8.0) as v:
        res = fly_mission(short_mission(), v.url, params={"EKF2_RNG_CTRL": 0, "MPC_XY_CRUISE": 2.0},
                          timeouts=Timeouts(connect=10.0), progress=events.append)
    ev = res.meta["events"]
    assert ev["arm_attempts"] == 1, res.statustexts
    assert not any("Arming denied" in s for _, _, s in res.statustexts)
    # the waits are real: the boot checks ran out only after the parameters were written, and the
    # vehicle's mission-mode checks held the arm back for 8 s of its time (0.5 s wall)
    assert ev["armable_after_params_s"] > 0.5
    assert ev["armable_in_mission_mode_s"] >= 0.4
    assert {2, 3} <= set(res.reached) and not res.aborted
    assert not [e for e in events if e["event"] == "arming_retry"]


async def _arm_at_once(url: str) -> tuple[int, FlightSession]:
    """Connect and arm straight away, while the boot checks still fail."""
    s = FlightSession(url, Timeouts(connect=10.0, arming=30.0), None, False, None)
    try:
        await s.connect()
        await s.wait_until_healthy()
        attempts = await s.arm()
        return attempts, s
    finally:
        await s.close()


def test_an_arm_refused_while_the_checks_fail_is_retried_once_the_report_recovers():
    """Boot checks for 12 simulated seconds (6 s at speed-up 2); the first arm comes within
    about 1 s of the vehicle's start."""
    with launch_vehicle(speedup=2.0, home=HOME, boot_checks_s=12.0) as v:
        attempts, s = asyncio.run(_arm_at_once(v.url))
    assert attempts == 2
    texts = [t for _, _, t in s.rec.statustexts]
    assert "Arming denied: Resolve system health failures first" in texts
    assert "Preflight: estimator still initializing" in texts      # the failing check, in the vehicle's words
    assert s.rec.events["armable_after_refused_arm_s"] > 1.0        # it waited for the report, then armed
    assert s.rec.readiness.state == 4                               # MAV_STATE_ACTIVE: armed


def test_a_vehicle_that_never_becomes_armable_ends_the_start_with_its_own_reason():
    with launch_vehicle(speedup=4.0, home=HOME, boot_checks_s=1e6) as v:
        with pytest.raises(ArmingDenied, match=r"not ready to arm after params after \d+ s: its health report says "
                                               r"MAV_STATE_UNINIT.*vehicle says: Preflight: estimator still "
                                               r"initializing") as ei:
            fly_mission(short_mission(), v.url, timeouts=Timeouts(connect=10.0, arming=3.0))
    assert ei.value.result == "NOT_READY"
