"""``die_with_parent``: a child process of the server (a local worker, the progress Manager)
exits when the server is gone.

Its own module, importing nothing but the standard library: the Manager process is spawned
with it as its initializer, so what this module imports is what the Manager imports. In
``service.workers`` it pulled in ``mapping`` (scipy, numba) there, ~1.2 CPU-s on every server
start before the Manager answered and the server could start serving."""
from __future__ import annotations

import os
import select
import threading
import time


def die_with_parent(server: int | None = None) -> None:
    """Exit when the parent is gone, or when ``server`` (the server's pid, for a process whose
    parent is not the server: a local worker, forked by the forkserver) is gone, so a killed
    server never leaves workers (or a Manager) behind computing for nobody. A watcher thread
    polls once a second: ``PR_SET_PDEATHSIG`` is no use here, it fires when the *thread* that
    started the process exits, and pebble starts workers from short-lived threads.

    A forkserver's worker must watch the server itself: the forkserver exits only once every
    process holding its "alive" pipe has, the workers included, so a worker waiting for its
    parent to go would wait for ever beside a forkserver waiting for it. The server is watched
    through a pidfd (it names that process, never a later one given the same pid)."""

    parent = os.getppid()
    pidfd = None
    if server is not None and server != parent:
        try:
            pidfd = os.pidfd_open(server)
        except ProcessLookupError:  # the server is gone already
            os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent or (pidfd is not None and select.select([pidfd], [], [], 0)[0]):
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
