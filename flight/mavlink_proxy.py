"""A UDP relay between a MAVLink vehicle and MAVSDK that records the raw stream as a ``.tlog``.

MAVSDK gives no access to the bytes on the wire, so the relay sits where the user's URL says
the vehicle talks (``udpin://0.0.0.0:14540``: the relay listens there, as MAVSDK would;
``udpout://HOST:PORT``: the relay sends to the vehicle there) and MAVSDK connects to the relay
on a free loopback port (``mavsdk_url``). Every datagram is forwarded unchanged, and every
MAVLink packet in it from the vehicle (and, optionally, to it) is written to the tlog: an 8-byte
big-endian timestamp (microseconds since the Unix epoch, lowest 2 bits cleared as QGroundControl
does) followed by the packet. Datagrams that batch several packets are split, so pymavlink and
QGroundControl read the log packet by packet.
"""
from __future__ import annotations

import select
import socket
import struct
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

from pymavlink.dialects.v20 import common as mavlink

from flight.errors import FlightError


def parse_udp_url(url: str) -> tuple[str, str, int]:
    """``udpin://HOST:PORT`` / ``udp://HOST:PORT`` (listen) or ``udpout://HOST:PORT`` (send to)
    -> (mode, host, port). Anything else is a FlightError saying what is supported."""
    u = urlparse(url)
    scheme = u.scheme.lower()
    if scheme not in ("udpin", "udp", "udpout"):
        raise FlightError(f"connection URL {url!r}: the tlog relay needs udpin://HOST:PORT or udpout://HOST:PORT")
    try:
        port = u.port
    except ValueError:
        port = None
    if not port:
        raise FlightError(f"connection URL {url!r} has no valid port")
    host = u.hostname or ("0.0.0.0" if scheme != "udpout" else "127.0.0.1")
    return ("out" if scheme == "udpout" else "in"), host, int(port)


class _Splitter:
    """Splits datagrams into MAVLink packets (v1 and v2) for the log."""

    def __init__(self):
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True

    def packets(self, data: bytes) -> list[bytes]:
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            return [data]
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                continue
            out.append(bytes(m.get_msgbuf()))
        return out


class MavlinkProxy:
    """Start with ``start()``; ``mavsdk_url`` is where MAVSDK connects; ``close()`` ends it."""

    def __init__(self, url: str, tlog_path: str | Path | None = None, record_uplink: bool = False):
        self.mode, self.host, self.port = parse_udp_url(url)
        self.url = url
        self.tlog_path = Path(tlog_path) if tlog_path else None
        self.record_uplink = record_uplink
        self._vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            if self.mode == "in":
                self._vehicle_sock.bind((self.host, self.port))
                self.vehicle_addr = None
            else:
                self._vehicle_sock.bind(("0.0.0.0", 0))
                self.vehicle_addr = (socket.gethostbyname(self.host), self.port)
        except OSError as exc:
            self._vehicle_sock.close()
            raise FlightError(f"cannot listen on {self.host}:{self.port} for the vehicle ({url}): {exc}") from exc
        self._gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_sock.bind(("127.0.0.1", 0))
        for sk in (self._vehicle_sock, self._gcs_sock):   # bursts at high speed-up must not be dropped
            try:
                sk.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            except OSError:
                pass
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        self.mavsdk_port = probe.getsockname()[1]
        probe.close()
        self._mavsdk_addr = ("127.0.0.1", self.mavsdk_port)
        self._file = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self._down = _Splitter()
        self._up = _Splitter()
        self.stats = {"from_vehicle": 0, "to_vehicle": 0, "logged": 0}
        self.last_vehicle_rx = None

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://127.0.0.1:{self.mavsdk_port}"

    def start(self) -> "MavlinkProxy":
        if self.tlog_path is not None:
            self.tlog_path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.tlog_path.open("wb")
        self._thread = threading.Thread(target=self._run, name="mavlink-proxy", daemon=True)
        self._thread.start()
        return self

    def _log(self, packets: list[bytes]) -> None:
        if self._file is None or not packets:
            return
        ts = (int(time.time() * 1e6)) & ~3
        with self._lock:
            for p in packets:
                self._file.write(struct.pack(">Q", ts) + p)
            self.stats["logged"] += len(packets)

    def _run(self) -> None:
        socks = [self._vehicle_sock, self._gcs_sock]
        while not self._stop.is_set():
            try:
                r, _, _ = select.select(socks, [], [], 0.1)
            except (OSError, ValueError):
                return
            for s in r:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self._vehicle_sock:
                    if self.mode == "in":
                        self.vehicle_addr = addr
                    self.last_vehicle_rx = time.monotonic()
                    self.stats["from_vehicle"] += 1
                    self._log(self._down.packets(data))
                    try:
                        self._gcs_sock.sendto(data, self._mavsdk_addr)
                    except OSError:
                        pass
                else:
                    if self.vehicle_addr is None:
                        continue     # the vehicle has not spoken yet: nowhere to send
                    self.stats["to_vehicle"] += 1
                    if self.record_uplink:
                        self._log(self._up.packets(data))
                    try:
                        self._vehicle_sock.sendto(data, self.vehicle_addr)
                    except OSError:
                        pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for s in (self._vehicle_sock, self._gcs_sock):
            try:
                s.close()
            except OSError:
                pass
        with self._lock:
            if self._file is not None:
                self._file.flush()
                self._file.close()
                self._file = None

    def __enter__(self) -> "MavlinkProxy":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
