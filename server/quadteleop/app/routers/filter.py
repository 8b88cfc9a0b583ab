"""``POST /api/filter``: switch the command filter (the driver's, like the WebSocket message)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends
from pydantic import BaseModel, ConfigDict

from ..context import AppContext, get_ctx, require_driver

router = APIRouter(prefix="/api", tags=["filter"])


class FilterRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mode: Literal["off", "learned", "smoother"]


class FilterReply(BaseModel):
    mode: str
    previous: str | None
    model: str | None


@router.post("/filter", response_model=FilterReply)
def set_filter(body: FilterRequest, ctx: Annotated[AppContext, Depends(get_ctx)],
               _driver: Annotated[str, Depends(require_driver)]) -> FilterReply:
    """Switch between ``off``, ``learned`` and ``smoother`` (warm, crossfaded over 0.2 s).

    Driver only: send your client id (from the welcome message) as ``X-Client-Id``.
    """
    st = ctx.loop.latest or {}
    prev = (st.get("filter") or {}).get("mode")
    ctx.loop.control("filter", mode=body.mode)
    return FilterReply(mode=body.mode, previous=prev, model=(st.get("filter") or {}).get("model"))
