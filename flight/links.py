"""MAVLink links by URL, in MAVSDK's forms, for the tlog relay (``flight.mavlink_proxy``) and the
built-in vehicle (``flight.sim.server``).

``parse_link_url`` reads a URL into a ``LinkSpec``; ``open_link`` opens it. The forms
(``LINK_FORMS``) are MAVSDK's: ``udpin://HOST:PORT`` (listen; the old ``udp://`` too),
``udpout://HOST:PORT`` (send there), ``tcpout://HOST:PORT`` (connect; the old ``tcp://`` too:
ArduPilot SITL waits on ``tcp://127.0.0.1:5760``), ``tcpin://HOST:PORT`` (listen for one
connection) and ``serial:///dev/DEVICE[:BAUD]`` (``serial_flowcontrol://`` with RTS/CTS).

Every link has the same small surface, so the relay and the vehicle run one select loop over
any of them: ``fileno()`` (None while a TCP link is down), ``read()`` (bytes, or b"" for
nothing), ``write(bytes)`` (dropped while there is no peer), ``maintain()`` (reconnects a
dropped TCP client link, at most every ``RETRY_S``), ``close()``; ``stream`` says whether the
bytes are a stream (TCP, serial: pymavlink's parser splits it into packets) or datagrams.

Why not ``pymavlink.mavutil.mavlink_connection``: its TCP client sleeps and prints while it
retries inside the constructor and prints "EOF on TCP socket" on every read after the peer
closed (a select loop spins on it), and it parses messages where the relay must forward the
bytes it got. The sockets here are the standard library's, the serial port is pyserial's
(the package ``mavutil.mavserial`` uses), and the packet framing is pymavlink's parser.
"""
from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from urllib.parse import urlparse

from flight.errors import FlightError

#: the accepted URL forms, as error messages list them
LINK_FORMS = ("udpin://HOST:PORT (listen; udp:// too)", "udpout://HOST:PORT (send to)",
              "tcpout://HOST:PORT (connect; tcp:// too, e.g. ArduPilot SITL tcp://127.0.0.1:5760)",
              "tcpin://HOST:PORT (listen for the vehicle)", "serial:///dev/DEVICE[:BAUD] (default 57600; "
              "serial_flowcontrol:// with RTS/CTS)")
_SCHEMES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcpout": "tcpout", "tcp": "tcpout",
            "tcpin": "tcpin", "serial": "serial", "serial_flowcontrol": "serial"}
DEFAULT_BAUD = 57600
#: seconds between connection attempts of a TCP client link whose peer is not (yet) there
RETRY_S = 0.5
#: socket buffers: bursts at a high simulation speed-up must not be dropped
SOCKET_BUFFER = 4 << 20


@dataclass(frozen=True)
class LinkSpec:
    kind: str                # udpin | udpout | tcpout | tcpin | serial
    url: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    flow_control: bool = False


def _bad(url: str, why: str) -> FlightError:
    return FlightError(f"connection URL {url!r}: {why}; accepted forms: " + ", ".join(LINK_FORMS))


def parse_link_url(url: str, any_port: bool = False) -> LinkSpec:
    """A URL in one of ``LINK_FORMS`` -> ``LinkSpec``; anything else is a FlightError that names
    the accepted forms. ``any_port``: port 0 (a free one) is fine for a listening link."""
    if not isinstance(url, str) or "://" not in url:
        raise _bad(str(url), "not a URL")
    scheme, rest = url.split("://", 1)
    scheme = scheme.lower()        # split by hand: urlparse refuses the "_" of serial_flowcontrol
    kind = _SCHEMES.get(scheme)
    if kind is None:
        raise _bad(url, f"unknown scheme {scheme + '://' if scheme else '(none)'}")
    if kind == "serial":
        return _serial_spec(url, rest, flow_control=scheme == "serial_flowcontrol")
    u = urlparse("//" + rest)
    try:
        port = u.port
    except ValueError:
        port = None
    if port is None or (port == 0 and not (any_port and kind in ("udpin", "tcpin"))):
        raise _bad(url, "no valid port (1-65535)")
    host = u.hostname or ("127.0.0.1" if kind in ("udpout", "tcpout") else "0.0.0.0")
    return LinkSpec(kind, url, host=host, port=int(port))


def _serial_spec(url: str, rest: str, flow_control: bool) -> LinkSpec:
    device, baud = rest, DEFAULT_BAUD
    head, sep, tail = rest.rpartition(":")
    if sep and tail.isdigit():
        device, baud = head, int(tail)
    elif sep and tail:
        raise _bad(url, f"baud rate {tail!r} is not a number")
    if not device:
        raise _bad(url, "no serial device")
    if baud <= 0:
        raise _bad(url, "baud rate must be > 0")
    return LinkSpec("serial", url, device=device, baud=baud, flow_control=flow_control)


class UdpLink:
    """Datagrams. Bound to ``bind``; sends to ``peer`` (None: to whoever spoke last), and with
    ``follow_sender`` always answers whoever spoke last (a UDP "server": PX4 and the built-in
    vehicle answer the GCS that talks to them)."""

    stream = False

    def __init__(self, bind: tuple[str, int], peer: tuple[str, int] | None, follow_sender: bool = True):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCKET_BUFFER)
        except OSError:
            pass
        try:
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.peer = peer
        self.follow_sender = follow_sender
        self.error: str | None = None

    @property
    def connected(self) -> bool:
        return self.peer is not None

    @property
    def local_port(self) -> int:
        return int(self.sock.getsockname()[1])

    def fileno(self) -> int | None:
        return self.sock.fileno()

    def maintain(self) -> None:
        pass

    def read(self) -> bytes:
        try:
            data, addr = self.sock.recvfrom(65535)
        except OSError:
            return b""
        if self.follow_sender or self.peer is None:
            self.peer = addr
        return data

    def write(self, data: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass

    def close(self) -> None:
        self.sock.close()


class _StreamSocket:
    """A connected TCP socket shared by the client and server links."""

    stream = True

    def __init__(self) -> None:
        self.conn: socket.socket | None = None
        self.error: str | None = None

    @property
    def connected(self) -> bool:
        return self.conn is not None

    def _adopt(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        self.conn = conn

    def _drop(self, why: str) -> None:
        self.error = why
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
        self.conn = None

    def _recv(self) -> bytes:
        if self.conn is None:
            return b""
        try:
            data = self.conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            self._drop(f"connection lost: {exc}")
            return b""
        if not data:
            self._drop("the peer closed the connection")
        return data

    def write(self, data: bytes) -> None:
        if self.conn is None:
            return
        try:
            self.conn.setblocking(True)      # a full send buffer waits rather than losing a packet's tail
            self.conn.settimeout(2.0)
            self.conn.sendall(data)
        except OSError as exc:
            self._drop(f"send failed: {exc}")
        finally:
            if self.conn is not None:
                self.conn.setblocking(False)

    def close(self) -> None:
        self._drop("closed")


class TcpClientLink(_StreamSocket):
    """Connects to ``host:port`` and reconnects (every ``RETRY_S``) when the peer goes away."""

    def __init__(self, host: str, port: int, connect_timeout: float = 1.0):
        super().__init__()
        self.addr = (host, port)
        self.connect_timeout = connect_timeout
        self._next_try = 0.0
        self.maintain()

    def fileno(self) -> int | None:
        return self.conn.fileno() if self.conn is not None else None

    def maintain(self) -> None:
        if self.conn is not None or time.monotonic() < self._next_try:
            return
        self._next_try = time.monotonic() + RETRY_S
        try:
            self._adopt(socket.create_connection(self.addr, timeout=self.connect_timeout))
            self.error = None
        except OSError as exc:
            self.error = f"cannot connect to {self.addr[0]}:{self.addr[1]}: {exc}"

    def read(self) -> bytes:
        return self._recv() if self.conn is not None else b""


class TcpServerLink(_StreamSocket):
    """Listens on ``host:port``; the latest connection is the peer (a reconnecting client
    replaces the old one, as a vehicle restarting would)."""

    def __init__(self, host: str, port: int):
        super().__init__()
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((host, port))
            self.listener.listen(1)
        except OSError:
            self.listener.close()
            raise
        self.listener.setblocking(False)

    @property
    def local_port(self) -> int:
        return int(self.listener.getsockname()[1])

    def fileno(self) -> int | None:
        return self.conn.fileno() if self.conn is not None else self.listener.fileno()

    def filenos(self) -> list[int]:
        return [self.listener.fileno()] + ([self.conn.fileno()] if self.conn is not None else [])

    def maintain(self) -> None:
        pass

    def read(self) -> bytes:
        try:
            conn, _ = self.listener.accept()
        except (BlockingIOError, InterruptedError, OSError):
            conn = None
        if conn is not None:
            self._drop("replaced by a new connection")
            self._adopt(conn)
            self.error = None
        return self._recv() if self.conn is not None else b""

    def close(self) -> None:
        super().close()
        self.listener.close()


class SerialLink:
    """A serial port through pyserial (a USB telemetry radio, a flight controller's USB, a pty)."""

    stream = True

    def __init__(self, device: str, baud: int, flow_control: bool = False):
        import serial  # lazy: pyserial only for serial:// links

        self.device = device
        self.error: str | None = None
        try:
            self.port = serial.Serial(device, baud, timeout=0, write_timeout=0.5, rtscts=flow_control,
                                      dsrdtr=False, xonxoff=False)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise OSError(f"cannot open serial device {device} at {baud} baud: {exc}") from exc
        self._serial_error = serial.SerialException

    @property
    def connected(self) -> bool:
        return self.port is not None

    def fileno(self) -> int | None:
        return self.port.fileno() if self.port is not None else None

    def maintain(self) -> None:
        pass

    def read(self) -> bytes:
        if self.port is None:
            return b""
        try:
            data: bytes = self.port.read(max(self.port.in_waiting, 1))  # pyserial is untyped
            return data
        except (self._serial_error, OSError) as exc:
            self.error = f"serial device {self.device}: {exc}"
            self._close()
            return b""

    def write(self, data: bytes) -> None:
        if self.port is None:
            return
        try:
            self.port.write(data)
        except (self._serial_error, OSError) as exc:
            self.error = f"serial device {self.device}: {exc}"

    def _close(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except (self._serial_error, OSError):
                pass
        self.port = None

    def close(self) -> None:
        self._close()


#: every link ``open_link`` makes (the surface the module docstring describes)
Link = UdpLink | TcpClientLink | TcpServerLink | SerialLink


def open_link(spec: LinkSpec) -> Link:
    """Open the vehicle side of ``spec`` (FlightError saying what failed, e.g. a port in use or
    a missing serial device)."""
    try:
        if spec.kind == "udpin":
            return UdpLink((spec.host, spec.port), None, follow_sender=True)
        if spec.kind == "udpout":
            return UdpLink(("0.0.0.0", 0), (socket.gethostbyname(spec.host), spec.port), follow_sender=False)
        if spec.kind == "tcpout":
            return TcpClientLink(spec.host, spec.port)
        if spec.kind == "tcpin":
            return TcpServerLink(spec.host, spec.port)
        return SerialLink(spec.device, spec.baud, spec.flow_control)
    except OSError as exc:
        raise FlightError(f"cannot open the vehicle link {spec.url}: {exc}") from exc


def link_filenos(link: Link) -> list[int]:
    """The descriptors to select on for ``link`` (a listening TCP link waits on two)."""
    if hasattr(link, "filenos"):
        return link.filenos()
    fd = link.fileno()
    return [] if fd is None else [fd]
