"""What ``POST /maps`` receives, parsed and validated before the router sees it:

- ``application/json``: a ``BoxesMapRequest`` (pydantic; non-finite numbers and coordinates
  past 1000 km are 422);
- ``multipart/form-data``: a point-cloud file plus typed form fields (``PointsForm``), streamed
  by Starlette's multipart parser (python-multipart) into a spooled file; the guard middleware
  has already refused a body over ``max_upload_bytes`` while it streamed.

The file goes to ``<data>/uploads`` under a server-made name (the client's name is validated
and kept only for messages), and is removed when the request ends whatever happened."""
from __future__ import annotations

import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from fastapi import HTTPException, Request
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.datastructures import UploadFile

from mapping.loaders import POINT_CLOUD_SUFFIXES
from service.schemas import BoxesMapRequest, Resolution

FORMATS = tuple(sorted(set(POINT_CLOUD_SUFFIXES.values())))
SAFE_FILENAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\- ]{0,119}$")


class PointsForm(BaseModel):
    """The form fields next to the point-cloud file."""

    model_config = ConfigDict(extra="forbid")
    resolution: Resolution = 0.1
    name: str | None = Field(None, min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\- ]+$")
    format: Literal[FORMATS] | None = Field(None, description="overrides the file name's suffix")  # type: ignore[valid-type]  # a Literal of the FORMATS tuple
    dust_filter: bool = Field(True, description="remove isolated points (dust in the air) before voxelising "
                                                "(mapping.loaders.remove_dust); the map says how many")


@dataclass
class PointsUpload:
    path: Path  # the stored upload (server-made name)
    filename: str  # the client's file name (validated), for messages
    fmt: str | None
    name: str
    resolution: float
    dust_filter: bool = True

    def discard(self) -> None:
        self.path.unlink(missing_ok=True)


def _invalid(errors: list[dict[str, Any]]) -> HTTPException:
    return HTTPException(422, errors)


def check_filename(raw: str | None) -> str:
    name = Path(raw or "upload").name
    if not SAFE_FILENAME.match(name):
        raise _invalid([{"loc": ["body", "file"], "msg": "file name must be 1-120 letters, digits, '_', '-', '.' "
                                                          "or spaces (no path, no control characters)",
                         "type": "value_error"}])
    return name


def _store_upload(upload: UploadFile, upload_dir: Path, suffix: str) -> Path:
    """Copy the parsed upload into the data folder under a server-made name; a copy that fails
    (a full disk) leaves no partial file."""
    fh = tempfile.NamedTemporaryFile(dir=upload_dir, suffix=suffix, delete=False)
    try:
        with fh:  # closing flushes: a full disk may show only there
            upload.file.seek(0)
            shutil.copyfileobj(upload.file, fh, 1 << 20)
    except BaseException:
        Path(fh.name).unlink(missing_ok=True)
        raise
    return Path(fh.name)


async def read_map_request(request: Request, upload_dir: Path) -> BoxesMapRequest | PointsUpload:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "application/json":
        try:
            return BoxesMapRequest.model_validate_json(await request.body())
        except ValidationError as exc:
            raise _invalid([{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]} for e in exc.errors()]) from None
    if ctype != "multipart/form-data":
        raise HTTPException(415, f"POST /maps takes multipart/form-data (a point-cloud file) or application/json "
                                 f"(boxes), got content type {ctype or 'none'!r}")
    try:
        form = await request.form(max_files=1, max_fields=8)
    except HTTPException:
        raise
    except Exception as exc:  # malformed multipart
        raise HTTPException(400, f"could not read the multipart form: {exc}") from None
    try:
        upload = form.get("file")
        if not isinstance(upload, UploadFile):
            raise _invalid([{"loc": ["body", "file"], "msg": "a point-cloud file is required in form field 'file'",
                             "type": "missing"}])
        fields = {k: v for k, v in form.items() if k != "file" and isinstance(v, str) and v != ""}
        try:
            f = PointsForm.model_validate(fields)
        except ValidationError as exc:
            raise _invalid([{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]} for e in exc.errors()]) from None
        fname = check_filename(upload.filename)
        suffix = Path(fname).suffix.lower()
        if f.format is None and suffix not in POINT_CLOUD_SUFFIXES:
            raise HTTPException(400, f"file {fname!r}: unknown point-cloud format {suffix or '(no suffix)'}; "
                                     f"use one of {', '.join(sorted(POINT_CLOUD_SUFFIXES))} or send 'format'")
        request.app.state.disk.check_room(upload.size or 0, f"file {fname!r}")  # DiskFull: 507 before writing
        upload_dir.mkdir(parents=True, exist_ok=True)
        path = _store_upload(upload, upload_dir, suffix if suffix in POINT_CLOUD_SUFFIXES else f".{f.format}")
        return PointsUpload(path, fname, f.format, f.name or Path(fname).stem or "upload", f.resolution,
                            f.dust_filter)
    finally:
        await form.close()
