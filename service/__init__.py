"""The corridor-planner REST service: FastAPI resources over maps, plans, missions, vehicles,
flights and replays; jobs run in a local process pool or on Ray; SQLite keeps everything.

``service.app.create_app(settings)`` builds the ASGI app; ``corridor serve`` runs it."""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("corridor-planner")   # one version source: pyproject.toml
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
