"""The corridor-planner REST service: FastAPI resources over maps, plans, missions, vehicles,
flights and replays; jobs run in a local process pool or on Ray; SQLite keeps everything.

``service.app.create_app(settings)`` builds the ASGI app; ``corridor serve`` runs it."""
__version__ = "0.1.0"
