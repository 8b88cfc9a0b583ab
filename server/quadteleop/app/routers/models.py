"""Model versions: list, upload, read, activate (``/api/models``).

Upload: the ``.pt`` file is the request body (``Content-Type: application/octet-stream``),
an optional ``?label=``; at most :data:`~..registry.MAX_UPLOAD_BYTES` (413 beyond), validated
before it is listed (422 with the reason). Activation swaps the model into the loop between two
ticks (warmed and crossfaded) and answers once the loop's state names it.

Example::

    curl --data-binary @my.pt -H 'Content-Type: application/octet-stream' \\
         'http://127.0.0.1:8000/api/models?label=lab'
    curl -X POST http://127.0.0.1:8000/api/models/v3/activate
"""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from pydantic import BaseModel, ConfigDict

from ..context import AppContext, get_ctx
from ..registry import MAX_UPLOAD_BYTES
from .teach_errors import http_errors

router = APIRouter(prefix="/api", tags=["models"])
Ctx = Annotated[AppContext, Depends(get_ctx)]


class VersionInfo(BaseModel):
    model_config = ConfigDict(extra="allow")
    version: str
    source: str | None
    active: bool
    read_only: bool


class ModelList(BaseModel):
    active: str
    versions: list[VersionInfo]


class Activated(BaseModel):
    version: str
    previous: str
    active: bool
    t: float | None = None


@router.get("/models", response_model=ModelList)
def list_models(ctx: Ctx) -> ModelList:
    reg = ctx.services["registry"]
    return ModelList(active=reg.active, versions=reg.versions())


@router.post("/models", response_model=VersionInfo, status_code=201)
async def upload_model(request: Request, ctx: Ctx,
                       label: Annotated[str, Query(max_length=1000)] = "") -> dict[str, Any]:
    """Add a model version from an uploaded ``.pt`` (raw body); refused unless it validates."""
    ctype = request.headers.get("content-type", "")
    if ctype.startswith("multipart/"):
        raise HTTPException(415, "send the .pt file as the raw request body "
                            "(Content-Type: application/octet-stream), not as a form")
    try:
        declared = int(request.headers.get("content-length") or 0)
    except ValueError:
        declared = 0
    if declared > MAX_UPLOAD_BYTES:
        raise HTTPException(413, f"the upload is {declared} bytes; at most {MAX_UPLOAD_BYTES}")
    buf = bytearray()
    async for chunk in request.stream():
        buf += chunk
        if len(buf) > MAX_UPLOAD_BYTES:
            raise HTTPException(413, f"the upload is over {MAX_UPLOAD_BYTES} bytes")
    with http_errors():
        return await asyncio.to_thread(ctx.services["registry"].upload, bytes(buf), label)


@router.get("/models/{version}")
def get_model(version: str, ctx: Ctx) -> dict[str, Any]:
    """A version's card: pairs, epochs, losses, date, parent, held-out MSE, tiny suite."""
    with http_errors():
        return ctx.services["registry"].get(version)


@router.post("/models/{version}/activate", response_model=Activated)
async def activate(version: str, ctx: Ctx) -> dict[str, Any]:
    """Make ``version`` the active model (a rollback is the activation of an older one)."""
    from ..teach import activate_version

    with http_errors():
        return await asyncio.to_thread(activate_version, ctx, version)
