"""A relay between a MAVLink vehicle and MAVSDK that records the raw stream as a ``.tlog``.

MAVSDK gives no access to the bytes on the wire, so the relay sits where the user's URL says
the vehicle talks (any form of ``flight.links.LINK_FORMS``: ``udpin://0.0.0.0:14540``, the relay
listens there, as MAVSDK would; ``udpout://HOST:PORT``, it sends to the vehicle there;
``tcp://HOST:PORT`` / ``tcpout://``, it connects, e.g. to ArduPilot SITL on 5760; ``tcpin://``,
it waits for the vehicle to connect; ``serial:///dev/ttyUSB0:57600``, a radio or USB) and MAVSDK
connects to the relay over UDP on a free loopback port (``mavsdk_url``). UDP datagrams are
forwarded unchanged; a TCP or serial byte stream is split into packets by pymavlink's parser
and each packet goes to MAVSDK as one datagram (bytes that are no MAVLink packet, line noise on
a radio, are dropped as a router would). Every MAVLink packet from the vehicle (and, optionally,
to it) is written to the tlog: an 8-byte big-endian timestamp (microseconds since the Unix
epoch, lowest 2 bits cleared as QGroundControl does) followed by the packet. Datagrams that
batch several packets are split, so pymavlink and QGroundControl read the log packet by packet.
"""
from __future__ import annotations

import logging
import select
import socket
import struct
import threading
import time
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from flight.links import LINK_FORMS, LinkSpec, link_filenos, open_link, parse_link_url

log = logging.getLogger("corridor.flight")

__all__ = ["MavlinkProxy", "parse_link_url", "LINK_FORMS", "LinkSpec"]


class _Splitter:
    """Splits datagrams or a byte stream into MAVLink packets (v1 and v2; messages outside the
    common dialect pass as pymavlink's unknown messages with their bytes)."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True

    def packets(self, data: bytes, stream: bool = False) -> list[bytes]:
        """The packets completed by ``data`` (a stream's packet may span reads: the parser keeps
        the partial one). A datagram the parser chokes on is logged whole; stream bytes are not
        (they are no packet)."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            return [] if stream else [data]
        return [bytes(m.get_msgbuf()) for m in msgs if m.get_type() != "BAD_DATA"]


#: datagrams the relay takes from the vehicle per wake-up, before it looks at MAVSDK's side again
DRAIN_MAX = 64


class MavlinkProxy:
    """Start with ``start()``; ``mavsdk_url`` is where MAVSDK connects; ``close()`` ends it."""

    def __init__(self, url: str, tlog_path: str | Path | None = None, record_uplink: bool = False):
        self.spec = parse_link_url(url)
        self.url = url
        self.tlog_path = Path(tlog_path) if tlog_path else None
        self.record_uplink = record_uplink
        self._link = open_link(self.spec)
        self._gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_sock.bind(("127.0.0.1", 0))
        try:
            self._gcs_sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        except OSError:
            pass
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        self.mavsdk_port = probe.getsockname()[1]
        probe.close()
        self._mavsdk_addr = ("127.0.0.1", self.mavsdk_port)
        self._file: BinaryIO | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._down = _Splitter()
        self._up = _Splitter()
        self.stats = {"from_vehicle": 0, "to_vehicle": 0, "logged": 0}
        self.last_vehicle_rx: float | None = None
        self.record_error: str | None = None  # why the tlog stopped early (a full disk), if it did

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://127.0.0.1:{self.mavsdk_port}"

    @property
    def link_error(self) -> str | None:
        """Why the vehicle link is down (a TCP peer not listening, a serial port gone), if it is."""
        return getattr(self._link, "error", None)

    @property
    def vehicle_addr(self) -> tuple[str, int] | None:
        """Where a UDP vehicle was heard from / is sent to (None before it spoke)."""
        return getattr(self._link, "peer", None)

    def start(self) -> MavlinkProxy:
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
            try:
                for p in packets:
                    self._file.write(struct.pack(">Q", ts) + p)
            except OSError as exc:  # a full disk: the relay (the vehicle's only link) must go on
                self._stop_recording(exc)
                return
            self.stats["logged"] += len(packets)

    def _stop_recording(self, exc: OSError) -> None:
        """The tlog cannot be written (a full disk): stop recording, keep relaying, and keep the
        reason (``record_error``) for the flight's report."""
        self.record_error = f"the telemetry log stopped at {self.stats['logged']} messages: {exc.strerror or exc}"
        log.error("%s", self.record_error)
        f, self._file = self._file, None
        if f is None:
            return
        try:
            f.close()
        except OSError:
            pass

    def _from_vehicle(self, data: bytes) -> None:
        self.last_vehicle_rx = time.monotonic()
        self.stats["from_vehicle"] += 1
        packets = self._down.packets(data, stream=self._link.stream)
        self._log(packets)
        for chunk in (packets if self._link.stream else [data]):
            try:
                self._gcs_sock.sendto(chunk, self._mavsdk_addr)
            except OSError:
                pass

    def _to_vehicle(self, data: bytes) -> None:
        if not self._link.connected:
            return     # the vehicle has not spoken (UDP) or is not connected (TCP): nowhere to send
        self.stats["to_vehicle"] += 1
        if self.record_uplink:
            self._log(self._up.packets(data))
        self._link.write(data)

    def _read_vehicle(self) -> None:
        """What the vehicle sent: over UDP every datagram already queued (up to ``DRAIN_MAX``),
        not one per ``select``: a sped-up built-in vehicle sends thousands a second (20x: ~2,000),
        and a wake-up per datagram cost the relay a fifth of a core; a byte stream's one read
        takes what is there."""
        for _ in range(1 if self._link.stream else DRAIN_MAX):
            data = self._link.read()
            if not data:
                return
            self._from_vehicle(data)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._link.maintain()
            vehicle_fds = link_filenos(self._link)
            try:
                r, _, _ = select.select([self._gcs_sock.fileno()] + vehicle_fds, [], [], 0.1)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                continue     # a descriptor closed under us (a TCP peer went away): select again
            for fd in r:
                if fd == self._gcs_sock.fileno():
                    try:
                        data, _ = self._gcs_sock.recvfrom(65535)
                    except OSError:
                        continue
                    self._to_vehicle(data)
                else:
                    self._read_vehicle()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for closer in (self._link.close, self._gcs_sock.close):
            try:
                closer()
            except OSError:
                pass
        with self._lock:
            if self._file is not None:
                try:
                    self._file.flush()
                    self._file.close()
                    self._file = None
                except OSError as exc:
                    self._stop_recording(exc)

    def __enter__(self) -> MavlinkProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
