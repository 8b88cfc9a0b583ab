"""Retraining (``POST /api/train``, ``GET``/``DELETE /api/train/{job}``) and replay of a take
(``POST /api/replay``, ``POST /api/replay/stop``).

Example::

    POST /api/train {"pairs": "all", "include_synthetic": true, "max_epochs": null,
                     "activate": "if_better"}                          -> {"job": "j-…"}
    GET  /api/train/j-…   -> {"state": "running", "phase": "training", "epoch": 12, …}
    POST /api/replay {"take": "t-…", "filter": "off"}                   (driver only)
"""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from quadteleop.demos.formats import DT_S

from ..context import AppContext, get_ctx, require_driver
from .teach_errors import http_errors

router = APIRouter(prefix="/api", tags=["train"])
Ctx = Annotated[AppContext, Depends(get_ctx)]
Driver = Annotated[str, Depends(require_driver)]
Id = Annotated[str, Field(min_length=1, max_length=100)]


class TrainRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    #: pair ids, or "all" of the user's pairs
    pairs: Annotated[list[Id], Field(max_length=1000)] | Literal["all"] = "all"
    #: also train on recordings/synthetic (except the four held-out pairs)
    include_synthetic: bool = True
    #: the epoch budget (early stopping may end sooner); null: the library's 100
    max_epochs: Annotated[int, Field(ge=1, le=1000)] | None = None
    #: "if_better": activate when its held-out validation MSE beats the active model's
    activate: Literal["manual", "if_better"] = "manual"


class TrainStarted(BaseModel):
    job: str


class JobRecord(BaseModel):
    model_config = ConfigDict(extra="allow")
    id: str
    state: Literal["running", "done", "failed", "cancelled"]
    phase: str
    epoch: int
    max_epochs: int
    train_loss: float | None
    val_loss: float | None
    eta_s: float | None
    progress: float
    version: str | None
    activated: bool
    error: str | None
    parent: str
    pairs: list[str]
    held_out: list[str]
    result: dict[str, Any] | None


@router.post("/train", response_model=TrainStarted)
def start_training(body: TrainRequest, ctx: Ctx) -> TrainStarted:
    """Start a training job (one at a time: 409 while one runs)."""
    with http_errors():
        job = ctx.services["jobs"].start(body.pairs, include_synthetic=body.include_synthetic,
                                         max_epochs=body.max_epochs, activate=body.activate)
    return TrainStarted(job=job)


@router.get("/train/{job_id}", response_model=JobRecord)
def get_job(job_id: str, ctx: Ctx) -> dict:
    with http_errors():
        return ctx.services["jobs"].get(job_id)


@router.delete("/train/{job_id}", response_model=JobRecord)
async def cancel_job(job_id: str, ctx: Ctx) -> dict:
    """Cancel a running job: it ends within 2 s and makes no version."""
    with http_errors():
        return await asyncio.to_thread(ctx.services["jobs"].cancel, job_id)


class ReplayRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    take: Id
    filter: Literal["off", "learned", "smoother"]


class ReplayStarted(BaseModel):
    take: str
    filter: str
    samples: int
    duration_s: float


@router.post("/replay", response_model=ReplayStarted)
def replay(body: ReplayRequest, ctx: Ctx, _driver: Driver) -> ReplayStarted:
    """Play a take's raw input into the loop as the driver (driver only), through ``filter``.

    Safety still applies: an e-stop, a fall or the driver's release ends it.
    """
    with http_errors():
        cmd = ctx.services["takes"].commands(body.take)
    if cmd.shape[0] == 0:
        raise HTTPException(422, f"take {body.take} has no samples to replay")
    safety = (ctx.loop.latest or {}).get("safety") or {}
    if safety.get("estop"):
        raise HTTPException(409, "the e-stop is on: clear it before a replay")
    ctx.loop.control("replay", commands=cmd.astype(float), label=body.take, filter=body.filter)
    return ReplayStarted(take=body.take, filter=body.filter, samples=int(cmd.shape[0]),
                         duration_s=round(cmd.shape[0] * DT_S, 3))


@router.post("/replay/stop")
def replay_stop(ctx: Ctx, _driver: Driver) -> dict:
    """Stop a replay (driver only)."""
    ctx.loop.control("replay_stop")
    return {"stopped": True}
