"""What the local workers' forkserver imports before it forks them (``service.workers``,
``set_forkserver_preload``): the tasks' modules (``WARM_MODULES``), once for every worker and
every replacement of one, instead of in each.

A module of its own so that the preload cannot fail: the forkserver survives an
``ImportError`` in a module it preloads but no other error, and without a forkserver no worker
starts. ``warm_imports`` logs any failure and leaves it to the task that needs the module, as
in a worker."""
from __future__ import annotations

from service.workers import WARM_MODULES, warm_imports

warm_imports(WARM_MODULES)
