# corridor-planner service image (Debian 12 + Python 3.11, like the machines the README targets).
# Build from the repository root:  docker build -f docker/Dockerfile -t corridor-planner .
# Not built in CI (no Docker engine there); the same steps as scripts/setup.sh, without the venv.
FROM python:3.11-slim-bookworm

# open3d's wheel links against libusb, libgomp and libGL (scripts/setup.sh installs the same)
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libusb-1.0-0 libgomp1 libgl1 libglib2.0-0 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 corridor
WORKDIR /app
COPY pyproject.toml README.md ./
COPY mapping ./mapping
COPY planner ./planner
COPY flight ./flight
COPY service ./service
COPY cli ./cli
COPY missions/scenes ./missions/scenes
RUN pip install --no-cache-dir . \
 && chown -R corridor /app
USER corridor

# data (SQLite store, uploaded maps, flights) and the scene cache live in volumes
ENV CORRIDOR_DATA_DIR=/data \
    CORRIDOR_CACHE_DIR=/data/cache \
    CORRIDOR_HOST=0.0.0.0 \
    CORRIDOR_PORT=8000 \
    MPLBACKEND=Agg
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=120s CMD \
  python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/health').status != 200)"
ENTRYPOINT ["corridor", "serve"]
