# corridor-planner service image (Debian 12 + Python 3.11, like the machines the README targets).
# Build from the repository root:  docker build -f docker/Dockerfile -t corridor-planner .
# Not built here (no Docker engine; see docker/README.md). The install steps are scripts/setup.sh's
# without the venv and the test extras: the same RUNTIME_PACKAGES, then a non-editable
# `pip install .` (scenes and the operator page are package data); tests/test_deploy_docker.py
# checks that the two agree.
FROM python:3.11-slim-bookworm

# open3d's wheel links against libusb, libgomp and libGL (scripts/setup.sh: RUNTIME_PACKAGES)
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libusb-1.0-0 libgomp1 libgl1 libglib2.0-0 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 corridor
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY mapping ./mapping
COPY planner ./planner
COPY flight ./flight
COPY service ./service
COPY cli ./cli
COPY missions/scenes ./missions/scenes
RUN pip install --no-cache-dir ".[ray]" \
 && rm -rf /src/build
# the store lives in /data, owned by the service user (a new named volume takes this ownership)
RUN mkdir -p /data/cache && chown -R corridor:corridor /data
WORKDIR /data
USER corridor

# data (SQLite store, uploaded maps, flights) and the scene cache live in the volume
ENV CORRIDOR_DATA_DIR=/data \
    CORRIDOR_CACHE_DIR=/data/cache \
    CORRIDOR_HOST=0.0.0.0 \
    CORRIDOR_PORT=8000 \
    MPLBACKEND=Agg
VOLUME ["/data"]
EXPOSE 8000
# start-period: the first start builds the three scene maps (about a minute on 2 cores)
HEALTHCHECK --interval=15s --timeout=5s --start-period=180s --retries=3 CMD \
  python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4).status != 200)"
ENTRYPOINT ["corridor", "serve"]
