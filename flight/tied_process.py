"""Child processes that end with the process that started them, however it ends (SIGKILL and
SIGSEGV included, where no ``finally`` or ``atexit`` runs).

Why: a PX4 SITL left running by a flight process that died keeps its instance's UDP ports while
its instance lock (an ``flock`` held by the dead process) is free again, so the next flight takes
the same instance and cannot start. PX4 is a C++ binary: it cannot poll its parent as the
project's own helper processes do (``flight.parent``). The kernel's ``PR_SET_PDEATHSIG`` can end
it, but that signal fires when the *thread* that forked the child exits, not the process, and
flights start PX4 from pool threads that come and go. So every tied child is forked from one
daemon thread that lives as long as the process (``_Spawner``): its end is the process's end.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import queue
import signal
import subprocess
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

_PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def _tie_to(parent: int, then: Callable[[], None] | None) -> Callable[[], None]:
    """The child's ``preexec_fn`` (between fork and exec: syscalls only): SIGKILL when the forking
    thread ends, and exit at once if the parent already died before the request took effect."""

    def preexec() -> None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
        if os.getppid() != parent:
            os._exit(1)
        if then is not None:
            then()

    return preexec


_Request = tuple["Future[subprocess.Popen[Any]]", list[str], dict[str, Any]]


class _Spawner:
    """The one thread that forks tied children (started on first use, a daemon: it is never
    joined, so it ends only with the process)."""

    def __init__(self) -> None:
        self._requests: queue.SimpleQueue[_Request] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def popen(self, cmd: list[str], kwargs: dict[str, Any]) -> subprocess.Popen[Any]:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._serve, name="tied-process-spawner", daemon=True)
                self._thread.start()
        done: Future[subprocess.Popen[Any]] = Future()
        self._requests.put((done, cmd, kwargs))
        return done.result()

    def _serve(self) -> None:
        while True:
            done, cmd, kwargs = self._requests.get()
            try:
                done.set_result(subprocess.Popen(cmd, **kwargs))
            except BaseException as exc:  # handed to the caller's thread, which raises it
                done.set_exception(exc)


_SPAWNER = _Spawner()


def popen_tied(cmd: list[str], *, preexec_fn: Callable[[], None] | None = None, **kwargs: Any) -> subprocess.Popen[Any]:
    """``subprocess.Popen(cmd, **kwargs)`` for a child that the kernel kills (SIGKILL) when this
    process ends. ``preexec_fn`` runs in the child after the tie is made."""
    return _SPAWNER.popen(cmd, {**kwargs, "preexec_fn": _tie_to(os.getpid(), preexec_fn)})
