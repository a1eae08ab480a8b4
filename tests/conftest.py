"""Shared test set-up: a per-run cache for the generated scene maps, so tests never depend on a
user's ~/.cache and the three scenes are built once per run."""
import os
import tempfile

os.environ.setdefault("CORRIDOR_CACHE_DIR", os.path.join(tempfile.gettempdir(), "corridor-test-cache"))
os.environ.setdefault("MPLBACKEND", "Agg")
