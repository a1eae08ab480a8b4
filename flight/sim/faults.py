"""The built-in vehicle's fault switches, for the client's failure tests: one value that travels
from ``launch_vehicle`` (the test) over the vehicle's command line (``corridor sim``) to the
server that acts on it.

``reject_upload``: answer every mission upload with this MAV_MISSION_RESULT (a name such as
``MAV_MISSION_NO_SPACE``, or its code); ``ignore_mission_counts``: stay silent to the first N
``MISSION_COUNT`` messages (a vehicle too busy to answer: the ground station's transfer times
out); ``deny_arming``: a pre-arm check that never passes (the health report says so, an arm is
refused with PX4's text); ``link_loss_after_s``: go silent this many simulated
seconds after arming; ``failsafe_land_after_s``: land by itself this many simulated seconds
after arming, as PX4's failsafe does (the client never asked); ``no_home``: no GPS fix, no home
position."""
from __future__ import annotations

import argparse
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as M


def mission_result_code(v: str | int) -> int:
    """A MAV_MISSION_RESULT given by name (with or without the prefix) or number."""
    if isinstance(v, int) or str(v).isdigit():
        return int(v)
    name = str(v).upper()
    name = name if name.startswith("MAV_MISSION_") else "MAV_MISSION_" + name
    if not hasattr(M, name):
        raise ValueError(f"unknown MAV_MISSION_RESULT {v!r}")
    return int(getattr(M, name))


#: the failing check ``deny_arming`` reports (PX4 words its checks "Preflight Fail: ...")
DENY_ARMING_TEXT = "Preflight Fail: arming denied by fault injection"


@dataclass(frozen=True)
class Faults:
    reject_upload: str | int | None = None
    ignore_mission_counts: int = 0
    deny_arming: bool = False
    link_loss_after_s: float | None = None
    failsafe_land_after_s: float | None = None
    no_home: bool = False

    @property
    def reject_code(self) -> int | None:
        return mission_result_code(self.reject_upload) if self.reject_upload is not None else None

    def to_args(self) -> list[str]:
        """These faults as ``corridor sim`` options."""
        out: list[str] = []
        if self.reject_upload is not None:
            out += ["--reject-upload", str(self.reject_upload)]
        if self.ignore_mission_counts:
            out += ["--ignore-mission-counts", str(int(self.ignore_mission_counts))]
        if self.deny_arming:
            out += ["--deny-arming"]
        if self.link_loss_after_s is not None:
            out += ["--link-loss-after", repr(float(self.link_loss_after_s))]
        if self.failsafe_land_after_s is not None:
            out += ["--failsafe-land-after", repr(float(self.failsafe_land_after_s))]
        if self.no_home:
            out += ["--no-home"]
        return out

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Faults:
        faults = cls(reject_upload=args.reject_upload, ignore_mission_counts=args.ignore_mission_counts,
                     deny_arming=args.deny_arming, link_loss_after_s=args.link_loss_after,
                     failsafe_land_after_s=args.failsafe_land_after, no_home=args.no_home)
        _ = faults.reject_code     # an unknown result name fails at start
        return faults


def add_fault_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--reject-upload", default=None, help="fault: answer mission uploads with this MAV_MISSION_RESULT")
    p.add_argument("--ignore-mission-counts", type=int, default=0, metavar="N",
                   help="fault: no answer to the first N MISSION_COUNT messages")
    p.add_argument("--deny-arming", action="store_true",
                   help="fault: a pre-arm check that never passes (the vehicle never becomes armable)")
    p.add_argument("--link-loss-after", type=float, default=None, help="fault: go silent this many seconds after arming")
    p.add_argument("--failsafe-land-after", type=float, default=None,
                   help="fault: land by itself this many seconds after arming (as PX4's failsafe)")
    p.add_argument("--no-home", action="store_true", help="fault: no GPS fix, no home position")
