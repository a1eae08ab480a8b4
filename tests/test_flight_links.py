"""The tlog relay on every link MAVSDK names: a TCP vehicle (the built-in vehicle listening like
ArduPilot SITL on tcp:5760) flown with ``corridor fly --vehicle tcp://...``, a serial vehicle
through a pair of ptys wired like a null-modem cable, a vehicle that dials in to ``tcpin://``
(pymavlink's own TCP client), and a bad URL's error naming the accepted forms."""
from __future__ import annotations

import asyncio
import json
import os
import select
import socket
import threading
import time

import pytest

from cli.main import main
from flight.client import FlightSession, Timeouts
from flight.errors import FlightError
from flight.links import LINK_FORMS, parse_link_url
from flight.mavlink_proxy import MavlinkProxy
from flight.sim import launch_vehicle
from flight.vehicles import vehicle_kind

HOME = (47.0, 8.0, 400.0)


def _tlog_types(path) -> dict[str, int]:
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    types: dict[str, int] = {}
    while (msg := m.recv_match()) is not None:
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1
    return types


@pytest.mark.parametrize("url, kind, where", [
    ("udpin://0.0.0.0:14540", "udpin", ("0.0.0.0", 14540)),
    ("udp://:14550", "udpin", ("0.0.0.0", 14550)),
    ("udpout://10.0.0.2:14580", "udpout", ("10.0.0.2", 14580)),
    ("tcp://127.0.0.1:5760", "tcpout", ("127.0.0.1", 5760)),
    ("tcpout://sitl:5762", "tcpout", ("sitl", 5762)),
    ("tcpin://0.0.0.0:5760", "tcpin", ("0.0.0.0", 5760)),
])
def test_network_urls_in_mavsdk_forms(url, kind, where):
    spec = parse_link_url(url)
    assert (spec.kind, (spec.host, spec.port)) == (kind, where)


def test_serial_urls_with_and_without_baud():
    s = parse_link_url("serial:///dev/ttyUSB0:921600")
    assert (s.kind, s.device, s.baud, s.flow_control) == ("serial", "/dev/ttyUSB0", 921600, False)
    s = parse_link_url("serial_flowcontrol:///dev/ttyACM0")
    assert (s.device, s.baud, s.flow_control) == ("/dev/ttyACM0", 57600, True)


@pytest.mark.parametrize("url, why", [
    ("ws://127.0.0.1:5760", "unknown scheme ws://"),
    ("tcp://127.0.0.1", "no valid port"),
    ("udpin://127.0.0.1:99999", "no valid port"),
    ("serial:///dev/ttyUSB0:fast", "baud rate 'fast' is not a number"),
    ("serial://", "no serial device"),
])
def test_bad_url_names_what_is_wrong_and_the_accepted_forms(url, why):
    with pytest.raises(FlightError) as ei:
        parse_link_url(url)
    msg = str(ei.value)
    assert why in msg and url in msg
    assert all(form in msg for form in LINK_FORMS)


def test_fly_with_a_bad_url_fails_before_planning(capsys, monkeypatch):
    import cli.fly_cmd

    def no_planning(*a, **k):
        raise AssertionError("planned before checking --vehicle")

    monkeypatch.setattr(cli.fly_cmd, "_plan_scene", no_planning)
    code = main(["fly", "missions/scenes/scene1", "--vehicle", "tcp:/127.0.0.1:5760"])
    err = capsys.readouterr().err
    assert code == 2
    assert "tcp:/127.0.0.1:5760" in err and "tcpout://HOST:PORT" in err and "serial:///dev/DEVICE" in err
    with pytest.raises(FlightError, match="udpin://HOST:PORT"):
        vehicle_kind("/dev/ttyUSB0")


def test_service_refuses_a_vehicle_url_it_cannot_open():
    from pydantic import ValidationError

    from service.settings import VehicleConfig

    with pytest.raises(ValidationError, match="accepted forms"):
        VehicleConfig(name="ardu", kind="mavlink", url="tcp//127.0.0.1:5760")
    assert VehicleConfig(name="ardu", kind="mavlink", url="tcp://127.0.0.1:5760").url.startswith("tcp://")


def _plan_file(tmp_path) -> str:
    doc = {"format": "corridor-path/1", "scene": "scene2", "waypoints": [[2, 1.75, 1.5], [6, 1.75, 1.5], [10, 1.75, 1.6]],
           "fixed_index": [0, 2]}
    (tmp_path / "p.json").write_text(json.dumps(doc))
    assert main(["mission", "export", str(tmp_path / "p.json"), "--format", "plan", "--home", ",".join(map(str, HOME)),
                 "-o", str(tmp_path / "m.plan")]) == 0
    return str(tmp_path / "m.plan")


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_corridor_fly_over_tcp_records_the_tlog(tmp_path, capsys):
    """ArduPilot SITL's link: the vehicle listens on TCP, ``corridor fly --vehicle tcp://`` connects
    through the relay, flies the mission and the relay's tlog holds the flight."""
    plan = _plan_file(tmp_path)
    capsys.readouterr()
    with launch_vehicle(speedup=20.0, home=HOME, link="tcpin://127.0.0.1:0") as v:
        assert v.url.startswith("tcp://127.0.0.1:")
        code = main(["fly", plan, "--vehicle", v.url, "--flat-ground", "--quiet", "--json", "--out", str(tmp_path / "fly")])
    out, err = capsys.readouterr()
    rep = json.loads(out)
    assert rep["flight"]["url"] == v.url and rep["flight"]["vehicle"] == "url"
    assert rep["inspection_points_reached"] and not rep["inspection_points_missed"], err
    assert code == (0 if rep["targets"]["all_met"] else 1)
    types = _tlog_types(tmp_path / "fly" / "flight.tlog")
    assert "BAD_DATA" not in types
    assert types.get("LOCAL_POSITION_NED", 0) > 100 and types.get("MISSION_ITEM_REACHED", 0) >= 2


def _mission_items() -> list[dict]:
    from flight.geo import deg_to_e7
    from flight.mission import make_item

    return [make_item(0, 22, 6, deg_to_e7(HOME[0]), deg_to_e7(HOME[1]), 2.0, param4=float("nan"), current=1),
            make_item(1, 16, 6, deg_to_e7(HOME[0] + 3e-5), deg_to_e7(HOME[1]), 2.0, param2=0.5, param4=float("nan")),
            make_item(2, 21, 6, deg_to_e7(HOME[0] + 3e-5), deg_to_e7(HOME[1]), 0.0, param4=float("nan"))]


async def _connect_and_round_trip(url: str, tlog) -> tuple[dict, dict]:
    """MAVSDK through the relay: heartbeat, health, home, a mission uploaded and read back
    (``upload_mission`` downloads it and compares field by field)."""
    s = FlightSession(url, Timeouts(connect=15.0, health=20.0), tlog, record_uplink=False, progress=None)
    try:
        await s.connect()
        await s.wait_until_healthy()
        home = await s.read_home()
        s.use_items(_mission_items())
        await s.upload_mission(_mission_items())
        return {"lat": home.lat, "lon": home.lon}, dict(s.proxy.stats)
    finally:
        await s.close()


class NullModem:
    """Two pty pairs wired master to master: what one slave writes the other reads, like two
    serial ports joined by a cable (the vehicle opens one slave, the relay the other)."""

    def __init__(self):
        (self.ma, sa), (self.mb, sb) = os.openpty(), os.openpty()
        self.a, self.b = os.ttyname(sa), os.ttyname(sb)
        self._slaves = (sa, sb)   # kept open so a master never reads EIO before its port is opened
        self._stop = threading.Event()
        self.bytes = {"a->b": 0, "b->a": 0}
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        pair = {self.ma: (self.mb, "a->b"), self.mb: (self.ma, "b->a")}
        while not self._stop.is_set():
            r, _, _ = select.select(list(pair), [], [], 0.1)
            for fd in r:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                out, key = pair[fd]
                os.write(out, data)
                self.bytes[key] += len(data)

    def close(self):
        self._stop.set()
        self._t.join(2.0)
        for fd in (self.ma, self.mb, *self._slaves):
            os.close(fd)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serial_vehicle_through_a_pty_pair(tmp_path):
    cable = NullModem()
    try:
        with launch_vehicle(speedup=5.0, home=HOME, link=f"serial://{cable.a}:57600"):
            home, stats = asyncio.run(_connect_and_round_trip(f"serial://{cable.b}:57600", tmp_path / "s.tlog"))
    finally:
        cable.close()
    assert home["lat"] == pytest.approx(HOME[0], abs=1e-6) and home["lon"] == pytest.approx(HOME[1], abs=1e-6)
    assert stats["from_vehicle"] > 10 and stats["to_vehicle"] > 5 and cable.bytes["b->a"] > 0
    types = _tlog_types(tmp_path / "s.tlog")
    assert "BAD_DATA" not in types
    assert types.get("HEARTBEAT", 0) >= 1 and types.get("MISSION_ACK", 0) >= 1   # the upload's answer is logged
    assert types.get("MISSION_ITEM_INT", 0) == len(_mission_items())             # ... and the download's items


def test_tcpin_relay_takes_a_vehicle_that_dials_in(tmp_path):
    """A vehicle that connects to the relay (pymavlink's TCP client): its packets reach MAVSDK's
    side one datagram each and the tlog; the ground station's answer reaches the vehicle."""
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as mavlink

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    with MavlinkProxy(f"tcpin://127.0.0.1:{port}", tmp_path / "in.tlog") as proxy:
        gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        gcs.bind(("127.0.0.1", proxy.mavsdk_port))
        gcs.settimeout(5.0)
        vehicle = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=1, source_component=1)
        try:
            for i in range(5):
                vehicle.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3)
                vehicle.mav.statustext_send(mavlink.MAV_SEVERITY_INFO, f"hello {i}".encode())
            got, relay = [], None
            while len(got) < 10:
                data, relay = gcs.recvfrom(65535)
                got.append(data)
            parser = mavlink.MAVLink(None)
            assert [len(parser.parse_buffer(d) or []) for d in got] == [1] * 10          # one packet per datagram
            answer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            gcs.sendto(answer.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
                       .pack(answer), relay)        # MAVSDK answers where the datagrams came from
            msg = vehicle.recv_match(type="COMMAND_LONG", blocking=True, timeout=5.0)
            assert msg is not None and msg.param1 == 242
        finally:
            vehicle.close()
            gcs.close()
    types = _tlog_types(tmp_path / "in.tlog")
    assert types == {"HEARTBEAT": 5, "STATUSTEXT": 5}


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_tcp_vehicle_not_listening_is_a_clear_error():
    from flight.client import fly_mission
    from flight.errors import NoVehicle

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    t0 = time.monotonic()
    with pytest.raises(NoVehicle, match=rf"tcp://127\.0\.0\.1:{port} within 2 s.*cannot connect to 127\.0\.0\.1:{port}"):
        fly_mission(_mission_items(), f"tcp://127.0.0.1:{port}", timeouts=Timeouts(connect=2.0))
    assert time.monotonic() - t0 < 10.0
