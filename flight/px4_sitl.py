"""Start and stop a real PX4 SITL in SIH mode (PX4's own physics, quadrotor X, airframe 10040)
for one flight, from a PX4 build folder named by the setting ``CORRIDOR_PX4_SITL``.

The folder is laid out like PX4's ``build/px4_sitl_default`` (``bin/px4`` and ``etc/`` with the
init scripts); a ``modules.txt`` beside ``bin/`` (one ``px4-<module>`` name a line) is honoured
when the build ships its module links that way. Every launch is fresh: a new working folder
with its own copy of the binary and an empty ``rootfs/``, so no parameter (``parameters.bson``)
or mission (``dataman``) survives from an earlier flight.

Several flights can run at once: each launch takes the lowest free *instance* ``i`` (an
exclusive ``flock`` on a lock file per instance, released when the process ends), and PX4
instance ``i`` uses its own ports (API link: PX4 sends to 127.0.0.1:14540+i, which is the URL
MAVSDK listens on; GCS link 18570+i -> 14550; see PX4's ``px4-rc.mavlink``).

After the flight ``collect_logs`` copies PX4's console (``px4.log``) and the flight's ULog into
the flight folder: they are the first things to read when a flight looks wrong.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flight.errors import FlightError
from flight.tied_process import popen_tied

#: the environment variable (and service setting) naming the PX4 build folder
PX4_SITL_ENV = "CORRIDOR_PX4_SITL"
#: SIH quadrotor X, as PX4's ``make px4_sitl sihsim_quadx`` starts it
SIH_ENV = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx", "PX4_SIMULATOR": "sihsim"}
API_PORT_BASE = 14540
MAX_INSTANCES = 10
READY_LINE = "Ready for takeoff"
#: niceness asked for the PX4 started here (its threads inherit it): on a loaded machine PX4's
#: modules (EKF2, controllers) otherwise share the cores with everything else, and a module run
#: late in SIH's simulated time is a control delay, not only a slower flight. Without the right
#: to raise priority (not root, no CAP_SYS_NICE) PX4 runs at the normal priority. As root PX4
#: also runs its modules' threads SCHED_FIFO (ps -L: hpwork, sih, wq:INS0... class FF, 40-99),
#: so there it is the number of PX4s that matters: each takes about half a core, and more of
#: them than the cores can run slows all of them below real time (flight.recorder.clock_rate).
#: Absolute, not relative: a PX4 started from a niced test run (nice 15) still gets -10.
PX4_NICE = -10


class Px4SitlError(FlightError):
    """PX4 SITL could not be found or started."""


def px4_sitl_dir(setting: str | os.PathLike[str] | None = None) -> Path | None:
    """The configured PX4 build folder (``setting``, else ``$CORRIDOR_PX4_SITL``), or None."""
    value = setting if setting is not None else os.environ.get(PX4_SITL_ENV)
    return Path(value).expanduser().resolve() if value else None


def check_build(build: Path) -> Path:
    """``build`` if it holds ``bin/px4`` and ``etc/``, else a ``Px4SitlError`` saying what is missing."""
    if not (build / "bin" / "px4").is_file():
        raise Px4SitlError(f"{PX4_SITL_ENV}={build}: no bin/px4 there (expected a folder laid out like PX4's "
                           "build/px4_sitl_default)")
    if not (build / "etc" / "init.d-posix").is_dir():
        raise Px4SitlError(f"{PX4_SITL_ENV}={build}: no etc/init.d-posix there (PX4's ROMFS)")
    return build


def _module_links(build: Path) -> list[str]:
    listed = build / "modules.txt"
    if listed.is_file():
        return [ln.strip() for ln in listed.read_text().splitlines() if ln.strip()]
    return sorted(p.name for p in (build / "bin").glob("px4-*") if p.name != "px4-alias.sh")


def _take_instance(lock_dir: Path) -> tuple[int, int]:
    """Lowest free instance number and the open lock file descriptor that holds it."""
    lock_dir.mkdir(parents=True, exist_ok=True)
    for i in range(MAX_INSTANCES):
        fd = os.open(lock_dir / f"instance-{i}.lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return i, fd
        except BlockingIOError:
            os.close(fd)
    raise Px4SitlError(f"all {MAX_INSTANCES} PX4 SITL instances are in use")


@dataclass
class Px4Sitl:
    """A running PX4 SITL SIH. ``url`` is what MAVSDK connects with; ``flat_ground``: SIH's
    ground is a plane at the home altitude (no terrain), which mission anchoring must respect."""

    process: subprocess.Popen[bytes]
    instance: int
    workdir: Path
    lock_fd: int
    keep_workdir: bool = False
    flat_ground: bool = True
    kind: str = "px4-sitl"
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def url(self) -> str:
        return f"udpin://0.0.0.0:{API_PORT_BASE + self.instance}"

    @property
    def console_log(self) -> Path:
        return self.workdir / "px4.log"

    def alive(self) -> bool:
        return self.process.poll() is None

    def ulogs(self) -> list[Path]:
        return sorted((self.workdir / "rootfs" / "log").glob("*/*.ulg"))

    def collect_logs(self, out_dir: str | os.PathLike[str]) -> dict[str, str]:
        """Copy PX4's console log and the newest ULog into ``out_dir``; name -> path."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = {}
        if self.console_log.exists():
            shutil.copyfile(self.console_log, out / "px4.log")
            files["px4_log"] = str(out / "px4.log")
        logs = self.ulogs()
        if logs:
            shutil.copyfile(logs[-1], out / "px4.ulg")
            files["ulog"] = str(out / "px4.ulg")
        return files

    def stop(self, timeout: float = 10.0) -> None:
        """End PX4 (SIGTERM to its process group, then SIGKILL), free the instance, remove the
        working folder unless ``keep_workdir``."""
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGTERM)
                self.process.wait(timeout)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.process.wait(timeout)
        if self.lock_fd >= 0:
            os.close(self.lock_fd)
            self.lock_fd = -1
        if not self.keep_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> Px4Sitl:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _prepare_workdir(build: Path, workdir: Path) -> None:
    (workdir / "bin").mkdir(parents=True, exist_ok=True)
    shutil.rmtree(workdir / "rootfs", ignore_errors=True)
    (workdir / "rootfs").mkdir()
    # PX4 finds its module commands (px4-<module> links) beside the binary it runs as, so the
    # binary is copied into a folder of our own rather than run from a read-only build folder
    shutil.copy2(build / "bin" / "px4", workdir / "bin" / "px4")
    alias = build / "bin" / "px4-alias.sh"
    if alias.is_file():
        shutil.copy2(alias, workdir / "bin" / "px4-alias.sh")
    for name in _module_links(build):
        link = workdir / "bin" / name
        if not link.exists():
            link.symlink_to("px4")


def raise_priority() -> None:
    """In the PX4 child (and the odometry feed's, ``flight.odometry``) before exec: ``PX4_NICE`` if allowed, else leave the priority alone."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, PX4_NICE)
    except OSError:
        pass


def _niceness(pid: int) -> int | None:
    try:
        return os.getpriority(os.PRIO_PROCESS, pid)
    except OSError:
        return None


def _wait_ready(proc: subprocess.Popen[bytes], log: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = log.read_text(errors="replace").strip().splitlines()[-5:] if log.exists() else []
            raise Px4SitlError(f"PX4 SITL exited during start-up (code {proc.returncode}): " + " | ".join(tail))
        if log.exists() and READY_LINE in log.read_text(errors="replace"):
            return
        time.sleep(0.1)
    raise Px4SitlError(f"PX4 SITL not ready within {timeout_s:.0f} s (no '{READY_LINE}' in {log})")


def _boot_params_dir(workdir: Path, params: dict[str, float]) -> Path:
    """A folder holding a ``px4-rc.params`` that sets ``params``: PX4's SITL start script sources
    the first ``px4-rc.params`` on its PATH after the airframe ("user defined params for
    instances can be in PATH") and before it starts the estimator, so the EKF never runs with
    the airframe's values (a GPS-denied flight's EKF never fuses GPS, not even at boot)."""
    d = workdir / "boot-params"
    d.mkdir(parents=True, exist_ok=True)
    lines = ["#!/bin/sh", "# written by corridor-planner (flight/px4_sitl.py) for this flight"]
    for name, value in params.items():
        if not name.replace("_", "").isalnum():
            raise Px4SitlError(f"boot parameter {name!r} is not a PX4 parameter name")
        lines.append(f"param set {name} {value}")
    (d / "px4-rc.params").write_text("\n".join(lines) + "\n")
    return d


def launch_px4_sitl(build: str | os.PathLike[str] | None = None, *, workdir: str | os.PathLike[str] | None = None,
                    keep_workdir: bool = False, timeout_s: float = 60.0,
                    lock_dir: str | os.PathLike[str] | None = None, boot_params: dict[str, float] | None = None,
                    before_ready: Callable[[Px4Sitl], None] | None = None) -> Px4Sitl:
    """Start a fresh PX4 SITL SIH from ``build`` (default ``$CORRIDOR_PX4_SITL``) on the lowest
    free instance and wait for "Ready for takeoff" (about 5 s). ``boot_params`` are set before
    PX4's modules start (``_boot_params_dir``); ``before_ready(sitl)`` runs once the process is
    up, before the wait (a GPS-denied PX4 is ready only once the odometry feed runs)."""
    b = px4_sitl_dir(build)
    if b is None:
        raise Px4SitlError(f"no PX4 SITL configured: set {PX4_SITL_ENV} to a PX4 build folder "
                           "(bin/px4 and etc/, like PX4's build/px4_sitl_default)")
    check_build(b)
    instance, fd = _take_instance(Path(lock_dir or Path(tempfile.gettempdir()) / "corridor-px4-sitl"))
    try:
        wd = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix=f"px4sitl-{instance}-"))
        _prepare_workdir(b, wd)
        log = wd / "px4.log"
        env = {**os.environ, **SIH_ENV}
        if boot_params:
            env["PATH"] = f"{_boot_params_dir(wd, boot_params)}{os.pathsep}{env.get('PATH', '')}"
        with open(log, "wb") as out:
            # tied: a flight process that dies without stop() (SIGKILL, a crash) takes its PX4 with it
            proc = popen_tied([str(wd / "bin" / "px4"), "-d", "-i", str(instance), "-w", str(wd / "rootfs"),
                               str(b / "etc")], cwd=wd / "rootfs", stdout=out, stderr=subprocess.STDOUT,
                              stdin=subprocess.DEVNULL, env=env, start_new_session=True, preexec_fn=raise_priority)
        sitl = Px4Sitl(proc, instance, wd, fd, keep_workdir=keep_workdir,
                       options={"build": str(b), "nice": _niceness(proc.pid)})
    except BaseException:
        os.close(fd)
        raise
    try:
        if before_ready is not None:
            before_ready(sitl)
        _wait_ready(proc, log, timeout_s)
    except BaseException:
        sitl.keep_workdir = True  # keep px4.log for the error's reader
        sitl.stop()
        raise
    return sitl
