# corridor-planner service image: Debian 12 + Python 3.11, like the machines the README targets.
#
#   Docker Hub reachable:   docker build -f docker/Dockerfile -t corridor-planner .
#                           (BASE python:3.11-slim-bookworm, wheels from PyPI)
#   no Docker Hub / PyPI:   docker/build-offline.sh service
#                           (BASE a debootstrapped Debian 12, wheels from a host wheelhouse served
#                           on 127.0.0.1 to a --network host build; see docker/README.md)
#
# The install steps are scripts/setup.sh's without the test extras: the same RUNTIME_PACKAGES,
# then a non-editable install of the project into a virtual environment (scenes and the operator
# page are package data). tests/test_deploy_docker.py checks that the two agree;
# tests/test_docker_image.py builds and runs the image (the `docker` test group).
ARG BASE=python:3.11-slim-bookworm

FROM ${BASE}
# open3d's wheel links against libusb, libgomp, libGL and libEGL (scripts/setup.sh: RUNTIME_PACKAGES).
# Only the missing ones are installed, so a base that carries them (the offline base image)
# needs no Debian mirror during the build.
RUN missing=""; \
    for p in libusb-1.0-0 libgomp1 libgl1 libegl1 libglib2.0-0; do \
      dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"; \
    done; \
    if [ -n "$missing" ]; then \
      apt-get update \
      && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $missing \
      && rm -rf /var/lib/apt/lists/*; \
    fi

# The dependencies, then the project, into /opt/corridor. Two layers so that a change to the
# source re-runs only the second (seconds), not the install of ~2 GB of wheels; one stage (no
# copy of the venv between stages: that doubled the build time on 2 cores).
# PIP_*: empty for PyPI. The offline build passes PIP_NO_INDEX=1 and
# PIP_FIND_LINKS=http://127.0.0.1:PORT/ (a wheelhouse the host serves on loopback), so nothing but
# that folder is reachable to pip, and no wheel is copied into the image.
ARG PIP_NO_INDEX=
ARG PIP_FIND_LINKS=
WORKDIR /src
COPY pyproject.toml ./
RUN python3 -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
print('\n'.join(p['dependencies'] + p['optional-dependencies']['ray']))" > /tmp/requirements.txt \
 && python3 -m venv /opt/corridor \
 && PIP_NO_INDEX="${PIP_NO_INDEX}" PIP_FIND_LINKS="${PIP_FIND_LINKS}" PIP_DISABLE_PIP_VERSION_CHECK=1 \
    /opt/corridor/bin/pip install --no-cache-dir -r /tmp/requirements.txt "setuptools>=77" wheel \
 && rm /tmp/requirements.txt
COPY setup.py README.md LICENSE ./
COPY mapping ./mapping
COPY planner ./planner
COPY flight ./flight
COPY service ./service
COPY cli ./cli
COPY missions/scenes ./missions/scenes
# the source (a few MB) stays in this COPY layer's history but not in the container's files
RUN PIP_NO_INDEX=1 /opt/corridor/bin/pip install --no-cache-dir --no-deps --no-build-isolation ".[ray]" \
 && /opt/corridor/bin/python -c "import mapping.scenes, service.app, ray" \
 && cd / && rm -rf /src
ENV PATH=/opt/corridor/bin:$PATH
WORKDIR /
RUN useradd --create-home --uid 1000 corridor
# The planner's numba kernels compiled once, here, into a cache the service user owns
# (planner/precompile.py): numba keeps a cache only in a folder it can write, and the installed
# sources' __pycache__ are root's, so without this every container compiled them again in its
# first plan, in each worker (~26 CPU-s each). A host whose CPU differs from the build's misses
# the cache and compiles into the same folder once.
ENV NUMBA_CACHE_DIR=/opt/corridor/numba-cache
RUN python -m planner.precompile && chown -R corridor:corridor /opt/corridor/numba-cache
# the store lives in /data, owned by the service user (a new named volume takes this ownership)
RUN mkdir -p /data/cache && chown -R corridor:corridor /data
WORKDIR /data
USER corridor

# data (SQLite store, uploaded maps, flights) and the scene cache live in the volume
ENV CORRIDOR_DATA_DIR=/data \
    CORRIDOR_CACHE_DIR=/data/cache \
    CORRIDOR_HOST=0.0.0.0 \
    CORRIDOR_PORT=8000 \
    MPLBACKEND=Agg \
    LANG=C.UTF-8
VOLUME ["/data"]
EXPOSE 8000
# start-period: the first start builds the three scene maps (about a minute on 2 cores)
HEALTHCHECK --interval=15s --timeout=5s --start-period=180s --retries=3 CMD \
  python -c "import os,urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:%s/health' % os.environ.get('CORRIDOR_PORT', '8000'), timeout=4).status != 200)"
ENTRYPOINT ["corridor", "serve"]
