"""Takes: ``POST /api/takes/start`` and ``/stop`` (driver only), list, read, CSV, edit, delete.

Example::

    POST /api/takes/start {"role": "novice", "label": "first try", "guided": "halt"}
         -> {"id": "t-20261215-103000-3fa9c1", "guided": "halt", "cue": {"go_t": 12.3, …}}
    POST /api/takes/stop -> the take's metadata (status, samples, summary, cue …)
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field

from ..context import AppContext, get_ctx, require_driver
from .teach_errors import http_errors

router = APIRouter(prefix="/api", tags=["takes"])
Ctx = Annotated[AppContext, Depends(get_ctx)]
Driver = Annotated[str, Depends(require_driver)]
#: labels are sanitised and limited to 100 characters; bodies longer than this are refused early
Label = Annotated[str, Field(max_length=1000)]


class TakeStart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: Literal["novice", "expert"]
    label: Label = ""
    #: a guided manoeuvre (countdown and cue over the WebSocket), or null for a free take
    guided: Literal["to_max", "halt", "reversal"] | None = None


class TakeStarted(BaseModel):
    id: str
    guided: str | None
    cue: dict[str, Any] | None


class TakeMeta(BaseModel):
    """A take's metadata (``summary`` once it is finished)."""

    model_config = ConfigDict(extra="allow")
    id: str
    role: str
    label: str
    guided: str | None
    manoeuvre: str
    status: Literal["recording", "complete", "interrupted"]
    created: str
    cue: dict[str, Any] | None = None
    samples: int | None = None
    duration_s: float | None = None
    summary: dict[str, Any] | None = None


class TakePatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    label: Label | None = None
    role: Literal["novice", "expert"] | None = None


@router.post("/takes/start", response_model=TakeStarted)
async def start_take(body: TakeStart, ctx: Ctx, _driver: Driver) -> TakeStarted:
    """Start recording (driver only). A guided take counts down 3 s, records from 1 s before
    "go" and ends 4 s after it (docs/recording.md)."""
    with http_errors():
        meta = await ctx.services["guided"].start(body.role, body.label, body.guided)
    return TakeStarted(id=meta["id"], guided=meta["guided"], cue=meta["cue"])


@router.post("/takes/stop", response_model=TakeMeta)
async def stop_take(ctx: Ctx, _driver: Driver) -> dict:
    """Stop the take being recorded (driver only); returns its metadata."""
    with http_errors():
        return await ctx.services["guided"].stop()


@router.get("/takes", response_model=list[TakeMeta])
def list_takes(ctx: Ctx) -> list[dict]:
    """Every finished (or recovered) take, oldest first."""
    return ctx.services["takes"].list()


@router.get("/takes/{take_id}", response_model=TakeMeta)
def get_take(take_id: str, ctx: Ctx) -> dict:
    with http_errors():
        return ctx.services["takes"].get(take_id)


@router.get("/takes/{take_id}/csv")
def take_csv(take_id: str, ctx: Ctx) -> FileResponse:
    """The raw operator input as the project's command CSV ``t,v,r`` (200 Hz, t from 0)."""
    with http_errors():
        path = ctx.services["takes"].command_csv(take_id)
    return FileResponse(path, media_type="text/csv", filename=f"{take_id}.csv")


@router.get("/takes/{take_id}/rows")
def take_rows(take_id: str, ctx: Ctx) -> FileResponse:
    """Every recorded column at 200 Hz as CSV: t (loop time, s), seq, raw and filtered
    (v, r), pose, speeds and the safety flags (the columns of the take's ``fields``)."""
    with http_errors():
        path = ctx.services["takes"].rows_csv(take_id)
    return FileResponse(path, media_type="text/csv", filename=f"{take_id}-rows.csv")


@router.get("/takes/{take_id}/events")
def take_events(take_id: str, ctx: Ctx) -> list[dict[str, Any]]:
    """The take's safety and control events (``{"t", "kind", "reason", …}``)."""
    with http_errors():
        return ctx.services["takes"].events(take_id)


@router.patch("/takes/{take_id}", response_model=TakeMeta)
def patch_take(take_id: str, body: TakePatch, ctx: Ctx) -> dict:
    """Rename (``label``) or change the ``role`` of a take."""
    with http_errors():
        return ctx.services["takes"].update(take_id, label=body.label, role=body.role)


@router.delete("/takes/{take_id}")
def delete_take(take_id: str, ctx: Ctx) -> dict:
    with http_errors():
        ctx.services["takes"].delete(take_id)
    return {"deleted": take_id}
