"""``corridor serve``: the REST service (FastAPI under uvicorn) with its embedded defaults:
SQLite in the data folder, a local process pool (one worker per core), vehicle ``sim``."""
from __future__ import annotations

import argparse
import os
import secrets
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the mission-planning REST service",
                       description="Run the REST service. Flags override CORRIDOR_* environment variables "
                                   "(CORRIDOR_DATA_DIR, CORRIDOR_WORKERS, CORRIDOR_API_TOKEN, ...).")
    p.add_argument("--host", default=None, help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default 8000; 0 picks a free one)")
    p.add_argument("--data-dir", default=None, metavar="DIR", help="store, maps and flight files (default ./corridor-data)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="planning worker processes (default: one per core)")
    p.add_argument("--backend", choices=["local", "ray"], default=None, help="where jobs run (default local)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster to join ('auto', 'ray://head:10001'); default: start a local Ray")
    p.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])
    p.set_defaults(func=serve_cmd)


def build_settings(args: argparse.Namespace):
    from service.settings import Settings

    overrides = {k: v for k, v in {"host": args.host, "port": args.port, "data_dir": args.data_dir,
                                   "workers": args.workers, "backend": args.backend,
                                   "ray_address": args.ray_address}.items() if v is not None}
    settings = Settings(**overrides)
    generated = False
    if not settings.api_token:
        settings.api_token = secrets.token_urlsafe(24)
        generated = True
    return settings, generated


def serve_cmd(args: argparse.Namespace) -> int:
    import socket

    import uvicorn
    from pydantic import ValidationError

    try:
        settings, generated = build_settings(args)
    except ValidationError as exc:
        from cli.common import fail

        return fail("invalid setting: " + "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()))
    settings.data_dir = settings.data_dir.resolve()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    # bind first so --port 0 can print the port it got, and a busy port fails before start-up
    sock = socket.socket(socket.AF_INET6 if ":" in settings.host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((settings.host, settings.port))
    except OSError as exc:
        from cli.common import fail

        return fail(f"cannot listen on {settings.host}:{settings.port} ({exc.strerror})")
    settings.port = sock.getsockname()[1]
    os.environ["CORRIDOR_API_TOKEN"] = settings.api_token  # for Ray workers / child processes
    from service.app import create_app

    app = create_app(settings)
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    base = f"http://{host}:{settings.port}"
    tok = settings.api_token
    sys.stdout.write(
        f"corridor serve: {base}  (backend {settings.backend}, {settings.workers} worker(s), data {settings.data_dir})\n"
        f"  API docs     {base}/docs   (OpenAPI {base}/openapi.json)\n"
        + (f"  API token    {tok}   (generated; set CORRIDOR_API_TOKEN to keep one)\n" if generated
           else "  API token    from CORRIDOR_API_TOKEN (not printed)\n") +
        f"  try          curl -s -X POST {base}/plans -H \"Authorization: Bearer {tok if generated else '$CORRIDOR_API_TOKEN'}\" "
        f"-H 'Content-Type: application/json' -d '{{\"map_id\": \"scene1\"}}'\n"
        f"               curl -s -H 'Authorization: Bearer ...' {base}/plans/<id>\n")
    sys.stdout.flush()
    from service.server import uvicorn_config

    config = uvicorn_config(app, settings, log_level=args.log_level, access_log=args.log_level == "debug")
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:  # uvicorn re-raises the Ctrl-C it handled: a clean stop
        pass
    return 0
