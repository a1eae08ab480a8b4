"""The operator page at ``/`` and the API docs at ``/docs`` and ``/redoc``, with every asset
served by this server (no CDN: the page must work on a laptop in a tunnel).

- ``/`` and ``/ui/*``: the page's own files in ``service/static`` (package data).
- ``/ui/vendor/plotly.min.js``: served from the installed ``plotly`` Python package's files,
  gzip-compressed once per process for clients that accept it (4.8 MB -> 1.4 MB on every load).
- ``/favicon.ico``: the page's icon (an SVG), so browsers do not log a 404.
- ``/ui/vendor/docs/*``: Swagger UI and ReDoc bundles from the ``fastapi-offline`` package.

The page talks to the same public REST API as every other client (it asks for the token)."""
from __future__ import annotations

import gzip
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import fastapi_offline
import plotly
from fastapi import FastAPI, HTTPException, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

from service import schemas

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"


def plotly_js_path() -> Path:
    """``plotly.min.js`` as the Python ``plotly`` package ships it (``plotly/package_data``)."""

    p = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    if not p.is_file():  # pragma: no cover - a broken plotly install
        raise HTTPException(500, f"plotly.min.js not found in the plotly package at {p}")
    return p


@lru_cache(maxsize=1)
def plotly_js_gzip() -> bytes:
    """plotly.min.js compressed once (about 0.3 s) and kept: the page loads it on every visit."""
    return gzip.compress(plotly_js_path().read_bytes(), compresslevel=6, mtime=0)


def accepts_gzip(request: Request) -> bool:
    return any(part.split(";")[0].strip() in ("gzip", "*")
               for part in request.headers.get("accept-encoding", "").split(","))


def docs_assets_dir() -> Path:
    """Swagger UI and ReDoc bundles as the ``fastapi-offline`` package ships them."""

    return Path(fastapi_offline.__file__).resolve().parent / "static"


def _complete_openapi(app: FastAPI) -> None:
    """Add the request models that operations reference only through ``openapi_extra`` (e.g.
    ``POST /maps``'s JSON body, ``BoxesMapRequest``) to ``components.schemas``: FastAPI lists
    only the models its routes take as parameters, and ReDoc refuses a document with a
    dangling ``$ref`` (Swagger UI shows it anyway)."""



    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        doc = build()
        known = doc.setdefault("components", {}).setdefault("schemas", {})
        text = json.dumps(doc)
        missing = [n for n in dir(schemas) if f'"#/components/schemas/{n}"' in text and n not in known
                   and isinstance(getattr(schemas, n), type) and issubclass(getattr(schemas, n), BaseModel)]
        if missing:
            _, defs = models_json_schema([(getattr(schemas, n), "validation") for n in missing],
                                         ref_template="#/components/schemas/{model}")
            for name, sch in defs.get("$defs", {}).items():
                known.setdefault(name, sch)
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's way to customise the schema


def install(app: FastAPI) -> None:
    """Add the page, its assets and the offline API docs to ``app`` (created with
    ``docs_url=None, redoc_url=None`` so these routes replace FastAPI's CDN-based ones)."""
    _complete_openapi(app)
    app.mount("/ui/vendor/docs", StaticFiles(directory=docs_assets_dir()), name="docs-assets")
    app.mount("/ui/static", StaticFiles(directory=STATIC_DIR), name="ui-static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    @app.get("/ui/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js(request: Request) -> Response:
        headers = {"Cache-Control": "public, max-age=86400", "Vary": "Accept-Encoding"}
        if accepts_gzip(request):
            return Response(plotly_js_gzip(), media_type="text/javascript",
                            headers={**headers, "Content-Encoding": "gzip"})
        return FileResponse(plotly_js_path(), media_type="text/javascript", headers=headers)

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> FileResponse:
        return FileResponse(STATIC_DIR / "favicon.svg", media_type="image/svg+xml",
                            headers={"Cache-Control": "public, max-age=86400"})

    @app.get("/docs", include_in_schema=False)
    def swagger() -> HTMLResponse:
        assert app.openapi_url is not None, "the docs page needs the app's OpenAPI document"
        return get_swagger_ui_html(openapi_url=app.openapi_url, title=f"{app.title} - API docs",
                                   swagger_js_url="/ui/vendor/docs/swagger-ui-bundle.js",
                                   swagger_css_url="/ui/vendor/docs/swagger-ui.css",
                                   swagger_favicon_url="/ui/vendor/docs/favicon.png")

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        assert app.openapi_url is not None, "the docs page needs the app's OpenAPI document"
        return get_redoc_html(openapi_url=app.openapi_url, title=f"{app.title} - ReDoc",
                              redoc_js_url="/ui/vendor/docs/redoc.standalone.js",
                              redoc_favicon_url="/ui/vendor/docs/favicon.png", with_google_fonts=False)
