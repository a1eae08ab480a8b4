# The service, optionally with a Ray cluster and a PX4 SITL vehicle.
#   docker compose -f docker/compose.yaml up --build                  # service only (built-in sim vehicle)
#   docker compose -f docker/compose.yaml --profile ray up --build    # planning jobs on a Ray cluster
#   docker compose -f docker/compose.yaml --profile px4 up --build    # plus a PX4 SITL vehicle "px4"
# Set CORRIDOR_API_TOKEN in the environment (or an .env file) first; the service refuses
# state-changing requests without it. Written carefully but not run here (no Docker engine in CI).
name: corridor-planner

services:
  api:
    build: { context: .., dockerfile: docker/Dockerfile }
    image: corridor-planner:latest
    ports: ["8000:8000"]
    volumes: ["corridor-data:/data"]
    environment:
      CORRIDOR_API_TOKEN: ${CORRIDOR_API_TOKEN:?set CORRIDOR_API_TOKEN}
      CORRIDOR_WORKERS: ${CORRIDOR_WORKERS:-2}
      # vehicles the API may fly (JSON, pydantic-settings); "px4" listens for the SITL's API link
      CORRIDOR_VEHICLES: >-
        [{"name": "sim", "kind": "sim", "description": "built-in SITL vehicle"},
         {"name": "px4", "kind": "mavlink", "url": "udpin://0.0.0.0:14540", "description": "PX4 SITL container"}]
    restart: unless-stopped
    stop_grace_period: 10s

  # --profile ray: the API submits plans to this cluster (corridor serve --backend ray)
  ray-head:
    profiles: ["ray"]
    image: corridor-planner:latest
    entrypoint: ["ray", "start", "--head", "--block", "--port=6379", "--ray-client-server-port=10001",
                 "--dashboard-host=0.0.0.0", "--num-cpus=${RAY_HEAD_CPUS:-2}"]
    shm_size: 2gb
    ports: ["8265:8265"]
    volumes: ["corridor-data:/data"]  # the lower-bound task reads the map file by path
  ray-worker:
    profiles: ["ray"]
    image: corridor-planner:latest
    entrypoint: ["ray", "start", "--address=ray-head:6379", "--block"]
    shm_size: 2gb
    volumes: ["corridor-data:/data"]
    depends_on: [ray-head]
    deploy: { replicas: 2 }
  api-ray:
    profiles: ["ray"]
    image: corridor-planner:latest
    command: ["--backend", "ray", "--ray-address", "ray://ray-head:10001"]
    ports: ["8001:8000"]
    volumes: ["corridor-data:/data"]
    environment:
      CORRIDOR_API_TOKEN: ${CORRIDOR_API_TOKEN:?set CORRIDOR_API_TOKEN}
    depends_on: [ray-head]

  # --profile px4: headless PX4 SITL (Gazebo) sending its MAVLink API link (14540) to the api
  # container; the image's argument is the host to send to. Pin the tag you validated against.
  px4-sitl:
    profiles: ["px4"]
    image: jonasvautherin/px4-gazebo-headless:1.14.3
    command: ["api"]
    depends_on: [api]

volumes:
  corridor-data:
