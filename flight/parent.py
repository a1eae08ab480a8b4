"""Helper processes (the built-in vehicle, the odometry feed) end with the flight that started
them: one left behind by a killed flight keeps its UDP port, and the next flight on that port
cannot start ("Address already in use"). Each is given ``--parent-pid`` and polls this."""
from __future__ import annotations

import os


def parent_alive(pid: int | None) -> bool:
    """Whether process ``pid`` still exists (None: no parent to watch, so always alive). A
    process of another user that exists but cannot be signalled counts as alive."""
    if pid is None:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
