"""The built-in SITL vehicle: a separate process speaking standard MAVLink 2 over UDP like PX4
SITL (see ``flight.sim.server``), flying a PX4-like multicopter model (``flight.sim.model``).

``launch_vehicle(...)`` starts it as a subprocess and returns a handle with the connection URL a
client should use (``udpin://127.0.0.1:<port>``: the vehicle sends to that port, as PX4 SITL
sends to 14540; with ``link="tcpin://127.0.0.1:0"`` it listens on TCP like ArduPilot SITL and
the URL is ``tcp://127.0.0.1:<port>``) and ``stop()``. ``corridor sim`` runs it in the foreground.
"""
from __future__ import annotations

import dataclasses
import json
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from flight.errors import FlightError
from flight.sim.faults import Faults


def free_udp_port(host: str = "127.0.0.1") -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, 0))
        return int(s.getsockname()[1])
    finally:
        s.close()


@dataclass
class VehicleHandle:
    """A running built-in vehicle. ``url`` is what a MAVSDK client connects with."""

    process: subprocess.Popen[str]
    gcs_port: int
    vehicle_port: int
    speedup: float
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def url(self) -> str | None:
        """Where a client connects: UDP by default, the TCP port it listens on with a ``tcpin``
        link; a serial vehicle's client opens the other end of the cable (None here)."""
        link = self.options.get("link")
        if not link:
            return f"udpin://127.0.0.1:{self.gcs_port}"
        if link.startswith("tcpin://"):
            return f"tcp://127.0.0.1:{self.vehicle_port}"
        return None

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 5.0) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)
        for f in (self.process.stdout, self.process.stderr):
            if f:
                f.close()

    def __enter__(self) -> VehicleHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def launch_vehicle(gcs_port: int | None = None, speedup: float = 1.0, noise: float = 0.0, seed: int = 0,
                   home: tuple[float, float, float] | None = None, params: dict[str, float] | None = None,
                   faults: Faults | None = None, gcs_host: str = "127.0.0.1", timeout_s: float = 20.0, link: str | None = None,
                   boot_checks_s: float | None = None, mission_mode_checks_s: float | None = None) -> VehicleHandle:
    """Start the built-in vehicle in a subprocess that sends to ``gcs_host:gcs_port`` (a free
    port by default) and wait until it runs. Fault options are for testing clients; ``link`` as
    ``corridor sim --link`` (a ``tcpin://`` or ``serial://`` URL instead of UDP); ``boot_checks_s`` /
    ``mission_mode_checks_s`` how long the arming checks fail after start / after a switch to
    mission mode (default: PX4 SIH's, ``flight.sim.arming_checks``)."""
    port = gcs_port or free_udp_port(gcs_host)
    cmd = [sys.executable, "-m", "flight.sim", "--gcs-host", gcs_host, "--gcs-port", str(port),
           "--speedup", repr(float(speedup)), "--noise", repr(float(noise)), "--seed", str(int(seed)),
           "--parent-pid", str(os.getpid())]
    if home is not None:
        cmd += ["--home", ",".join(repr(float(v)) for v in home)]
    if params:
        cmd += ["--params", json.dumps(params)]
    faults = faults or Faults()
    cmd += faults.to_args()
    if link:
        cmd += ["--link", link]
    if boot_checks_s is not None:
        cmd += ["--boot-checks", repr(float(boot_checks_s))]
    if mission_mode_checks_s is not None:
        cmd += ["--mission-mode-checks", repr(float(mission_mode_checks_s))]
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None and proc.stderr is not None      # both are pipes
    deadline = time.monotonic() + timeout_s
    line = ""
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith("READY"):
            break
        if proc.poll() is not None:
            err = proc.stderr.read()
            raise FlightError(f"built-in vehicle failed to start: {err.strip().splitlines()[-1] if err.strip() else proc.returncode}")
    else:
        proc.kill()
        raise FlightError(f"built-in vehicle did not start within {timeout_s:.0f} s")
    info = dict(kv.split("=", 1) for kv in line.split()[1:])
    return VehicleHandle(proc, port, int(info.get("port", 0)), float(speedup),
                         {"noise": noise, "seed": seed, "faults": dataclasses.asdict(faults), "link": link,
                          "boot_checks_s": boot_checks_s, "mission_mode_checks_s": mission_mode_checks_s})


__all__ = ["launch_vehicle", "VehicleHandle", "free_udp_port"]
