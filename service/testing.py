"""A real ``corridor serve`` in a subprocess on a free port with its own data folder: what the
service tests and the load benchmark talk to (over HTTP, like any client)."""
from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from service.store import TERMINAL

_LIBC: ctypes.CDLL | None  # None off Linux: no parent-death signal
try:
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:  # pragma: no cover - not Linux
    _LIBC = None


def _die_with_parent() -> None:
    """preexec_fn (runs between fork and exec, so nothing but a syscall): the server gets
    SIGKILL when the test process that started it dies, even if that one is SIGKILLed."""
    if _LIBC is not None:
        _LIBC.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


TEST_SCENES = '["scene1", "scene2", "scene3"]'
#: how often ``start`` asks ``/health`` and the waits ask for a job's row: a bound on how late a
#: test notices, not a pause it needs (a /health or row read costs the server ~1 ms)
READY_POLL_S = 0.05
ROW_POLL_S = 0.1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class ServerProcess:
    def __init__(self, data_dir: str | Path | None = None, *, workers: int = 2, backend: str = "local",
                 token: str = "test-token", env: dict[str, str | None] | None = None, port: int | None = None,
                 extra_args: list[str] | None = None) -> None:
        self.data_dir = Path(data_dir or tempfile.mkdtemp(prefix="corridor-serve-"))
        self.workers, self.backend, self.token = workers, backend, token
        self.port = port or free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        # test servers offer the three small scenes unless told otherwise (the product offers every
        # shipped scene; registering the 1 km ones costs seconds per start, minutes the first time);
        # a None value in ``env`` removes that variable
        base = {**os.environ, "CORRIDOR_API_TOKEN": token}
        base.setdefault("CORRIDOR_SCENES", TEST_SCENES)
        self.env = {k: v for k, v in {**base, **(env or {})}.items() if v is not None}
        self.extra_args = extra_args or []
        self.proc: subprocess.Popen[bytes] | None = None
        self.log_path = self.data_dir / "server.log"

    @property
    def auth(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}

    def start(self, timeout: float = 120.0) -> ServerProcess:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "cli.main", "serve", "--port", str(self.port), "--data-dir", str(self.data_dir),
               "--workers", str(self.workers), "--backend", self.backend, "--log-level", "warning", *self.extra_args]
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=self.env,
                                     cwd=Path(__file__).resolve().parent.parent, start_new_session=True,
                                     preexec_fn=_die_with_parent)
        t0 = time.time()
        while time.time() - t0 < timeout:
            if self.proc.poll() is not None:
                self.stop()
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if httpx.get(self.base + "/health", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(READY_POLL_S)
        self.stop()
        raise RuntimeError(f"server did not answer within {timeout} s:\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-5000:]
        except OSError:
            return ""

    def kill(self) -> None:
        """SIGKILL the whole process group (server, its workers, the Manager), as a crash would."""
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self, timeout: float = 15.0) -> None:
        """SIGTERM (what a process manager sends), then SIGKILL for the whole process group
        whatever happened, so no server or worker outlives its test."""
        if self.proc is None:
            return
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGTERM)
                try:
                    self.proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    pass
        finally:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:  # pragma: no cover
                pass
            if getattr(self, "_log", None):
                self._log.close()

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # small client helpers -------------------------------------------------------------------
    def client(self, **kw: Any) -> httpx.Client:
        """A client sending the token (every route but /health needs it)."""
        kw.setdefault("headers", self.auth)
        return httpx.Client(base_url=self.base, timeout=kw.pop("timeout", 30), **kw)

    def anon_client(self, **kw: Any) -> httpx.Client:
        """A client without the token."""
        return httpx.Client(base_url=self.base, timeout=kw.pop("timeout", 30), **kw)

    def wait_plan(self, plan_id: str, timeout: float = 120.0, until: tuple[str, ...] = TERMINAL) -> dict[str, Any]:
        """The plan's row once its status is one of ``until`` (a final state by default)."""
        return self._wait("plans", plan_id, timeout, until)

    def wait_flight(self, flight_id: str, timeout: float = 300.0,
                    until: tuple[str, ...] = TERMINAL) -> dict[str, Any]:
        """The flight's row once its status is one of ``until`` (a final state by default)."""
        return self._wait("flights", flight_id, timeout, until)

    def _wait(self, kind: str, job_id: str, timeout: float, until: tuple[str, ...]) -> dict[str, Any]:
        t0 = time.time()
        d: dict[str, Any] = {"status": "unknown"}
        with self.client() as c:
            while time.time() - t0 < timeout:
                r = c.get(f"/{kind}/{job_id}")
                if r.status_code == 404:
                    raise LookupError(f"{kind[:-1]} {job_id} is gone (404) while waiting for {until}")
                row: dict[str, Any] = r.json()
                d = row
                if d["status"] in until:
                    return d
                time.sleep(ROW_POLL_S)
        raise TimeoutError(f"{kind[:-1]} {job_id} still {d['status']} after {timeout} s")
