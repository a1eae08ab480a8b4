"""``die_with_parent``: a child process of the server (a local worker, the progress Manager)
exits when the server is gone.

Its own module, importing nothing but the standard library: the Manager process is spawned
with it as its initializer, so what this module imports is what the Manager imports. In
``service.workers`` it pulled in ``mapping`` (scipy, numba) there, ~1.2 CPU-s on every server
start before the Manager answered and the server could start serving."""
from __future__ import annotations

import os
import threading
import time


def die_with_parent() -> None:
    """Exit when the parent (the server) is gone, so a killed server never leaves workers (or a
    Manager) behind computing for nobody. A watcher thread polls ``getppid`` once a second:
    ``PR_SET_PDEATHSIG`` is no use here, it fires when the *thread* that started the process
    exits, and pebble starts workers from short-lived threads."""

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
