"""Service settings: command-line flags of ``corridor serve`` override environment variables
(prefix ``CORRIDOR_``, e.g. ``CORRIDOR_DATA_DIR``, ``CORRIDOR_API_TOKEN``), which override the
embedded defaults (SQLite in ``./corridor-data``, one local worker per core, vehicle ``sim``)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from flight.errors import FlightError
from flight.links import parse_link_url
from mapping.scenes import scene_names


class VehicleConfig(BaseModel):
    """A vehicle the server may fly. ``kind="sim"`` is the built-in MAVLink vehicle, started on
    demand for each flight; ``kind="px4-sitl"`` a fresh PX4 SITL SIH per flight from the
    ``px4_sitl`` build folder (its own instance and ports, so flights on two such vehicles run
    side by side); ``kind="mavlink"`` is an external vehicle reached at ``url``."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,40}$")
    kind: Literal["sim", "px4-sitl", "mavlink"] = "sim"
    url: str = "udp://127.0.0.1:14540"
    description: str = ""

    @field_validator("url")
    @classmethod
    def _mavlink_url(cls, v: str) -> str:
        """A vehicle URL the relay cannot open fails at start-up, naming the accepted forms."""

        try:
            parse_link_url(v)
        except FlightError as exc:
            raise ValueError(str(exc)) from None
        return v


def _default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


def _shipped_scenes() -> list[str]:

    return scene_names()


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="CORRIDOR_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Path("corridor-data")
    workers: int = Field(default_factory=_default_workers, ge=1, le=256)
    backend: Literal["local", "ray"] = "local"
    ray_address: str | None = None  # None: start a local Ray; "auto" or "ray://host:10001" to join
    api_token: str | None = None  # generated (and printed) by ``corridor serve`` when unset
    #: the benchmark scenes offered as maps (CORRIDOR_SCENES='["scene1"]'); default: every shipped
    #: scene (mapping.scenes.scene_names: scene1-3, corridor1km, corridor1km_straight)
    scenes: list[str] = Field(default_factory=_shipped_scenes)
    vehicles: list[VehicleConfig] = [VehicleConfig(name="sim", kind="sim", url="udp://127.0.0.1:14540",
                                                   description="built-in SITL vehicle (flight.sim), started on demand")]
    # limits
    max_upload_bytes: int = Field(64 * 1024 * 1024, ge=1024)
    max_voxels: int = Field(20_000_000, ge=1000)
    max_budget: int = Field(500 * 500 * 50, ge=1)  # population x iterations x waypoints (the paper: 500 x 500 x 25)
    max_inspection_points: int = Field(50, ge=0)
    plan_time_limit_s: float = Field(900.0, gt=0)
    flight_time_limit_s: float = Field(1800.0, gt=0)
    max_queued_jobs: int = Field(1000, ge=1)
    max_json_bytes: int = Field(4 * 1024 * 1024, ge=1024, description="largest JSON request body")
    # the data folder's disk (service.diskspace): a reserve file freed when a write finds the disk
    # full (so deletions still work), and the free space every upload or new map must leave
    disk_reserve_bytes: int = Field(8 * 1024 * 1024, ge=0)
    min_free_bytes: int = Field(32 * 1024 * 1024, ge=0)
    # event streams (GET /plans/{id}/events, /flights/{id}/events): at most this many open per client address, and a
    # stream with nothing new for stream_idle_s is closed (the client reconnects if it still cares)
    max_streams_per_client: int = Field(8, ge=1, le=1000)
    stream_idle_s: float = Field(300.0, gt=0)
    replay_time_limit_s: float = Field(300.0, gt=0, description="longest a POST /replays may parse and score")
    # access: reads need the token too unless opened (a demo on a trusted network)
    public_reads: bool = False
    cors_origins: list[str] = Field(default_factory=list, description="origins a browser page may call from")
    # retention: finished plans, flights and replays older than this many days are deleted (0: keep)
    retention_days: float = Field(0.0, ge=0.0)
    retention_check_s: float = Field(60.0, gt=0.0, description="how often expired jobs are looked for")
    # slow clients (uvicorn): whole request headers within header_timeout_s, no body gap longer
    # than body_timeout_s, idle keep-alive connections closed after keep_alive_s, at most
    # limit_concurrency connections (503 beyond)
    header_timeout_s: float = Field(10.0, gt=0)
    body_timeout_s: float = Field(20.0, gt=0)
    keep_alive_s: int = Field(5, ge=1)
    limit_concurrency: int = Field(200, ge=4)
    # SQLite: NORMAL is durable against a killed process in WAL mode; FULL also against power loss
    sqlite_synchronous: Literal["NORMAL", "FULL"] = "FULL"
    worker_nice: int = Field(10, ge=0, le=19)
    # the built-in SITL vehicle (vehicles of kind "sim"): simulated seconds per wall second,
    # disturbance level (0 off, 1 SIH-like) and seed
    sim_speedup: float = Field(1.0, gt=0.0, le=100.0)
    sim_noise: float = Field(0.0, ge=0.0, le=5.0)
    sim_seed: int = Field(0, ge=0)
    # a PX4 build folder (bin/px4 + etc/, like PX4's build/px4_sitl_default): CORRIDOR_PX4_SITL.
    # When set, a vehicle "px4-sitl" of that kind is offered besides the configured ones.
    px4_sitl: Path | None = None

    def model_post_init(self, __context: Any) -> None:
        if self.px4_sitl is not None and not any(v.kind == "px4-sitl" for v in self.vehicles):
            self.vehicles = [*self.vehicles, VehicleConfig(
                name="px4-sitl", kind="px4-sitl", url="udpin://0.0.0.0:14540",
                description="PX4 SITL SIH (quadrotor X), a fresh instance per flight")]  # no server path

    @field_validator("data_dir")
    @classmethod
    def _expand(cls, v: Path) -> Path:
        return Path(v).expanduser()

    @property
    def db_path(self) -> Path:
        return self.data_dir / "corridor.db"

    def vehicle(self, name: str) -> VehicleConfig | None:
        return next((v for v in self.vehicles if v.name == name), None)
