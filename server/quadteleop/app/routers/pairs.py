"""Pairs: ``POST /api/pairs`` (by cue for guided takes, by movement onset for free ones), list,
read, CSV, delete.

Example::

    POST /api/pairs {"novice": "t-…", "expert": "t-…", "offset_s": null, "force": false}
         -> {"id": "p-…", "manoeuvre": "halt", "samples": 1000, "alignment": {…}}
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field

from ..context import AppContext, get_ctx
from .teach_errors import http_errors

router = APIRouter(prefix="/api", tags=["pairs"])
Ctx = Annotated[AppContext, Depends(get_ctx)]
TakeId = Annotated[str, Field(min_length=1, max_length=100)]


class PairRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    novice: TakeId
    expert: TakeId
    #: s; positive delays the expert against the novice (on top of the cue or onset alignment)
    offset_s: Annotated[float, Field(ge=-10.0, le=10.0, allow_inf_nan=False)] | None = None
    #: pair takes of different manoeuvres anyway
    force: bool = False


class PairMeta(BaseModel):
    model_config = ConfigDict(extra="allow")
    id: str
    manoeuvre: str
    source: str
    samples: int | None = None
    novice: str | None = None
    expert: str | None = None
    alignment: dict[str, Any] | None = None


@router.post("/pairs", response_model=PairMeta)
def create_pair(body: PairRequest, ctx: Ctx) -> dict:
    """Pair a novice take with an expert take (docs/recording.md: alignment, trim and pad).
    Takes of different manoeuvres are refused (409) unless ``force``."""
    with http_errors():
        return ctx.services["pairs"].create(body.novice, body.expert, body.offset_s, body.force)


@router.get("/pairs", response_model=list[PairMeta])
def list_pairs(ctx: Ctx) -> list[dict]:
    return ctx.services["pairs"].list()


@router.get("/pairs/{pair_id}", response_model=PairMeta)
def get_pair(pair_id: str, ctx: Ctx) -> dict:
    with http_errors():
        return ctx.services["pairs"].get(pair_id)


@router.get("/pairs/{pair_id}/csv")
def pair_csv(pair_id: str, ctx: Ctx) -> FileResponse:
    """The pair CSV ``t,novice_v,novice_r,expert_v,expert_r`` (200 Hz, t from 0)."""
    with http_errors():
        path = ctx.services["pairs"].csv_path(pair_id)
    return FileResponse(path, media_type="text/csv", filename=f"{pair_id}.csv")


@router.delete("/pairs/{pair_id}")
def delete_pair(pair_id: str, ctx: Ctx) -> dict:
    with http_errors():
        ctx.services["pairs"].delete(pair_id)
    return {"deleted": pair_id}
