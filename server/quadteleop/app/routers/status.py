"""``GET /api/status``: the loop's statistics, the backend, the filter, the driver, the clients."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException
from pydantic import BaseModel

from quadteleop import __version__

from ..context import AppContext, get_ctx

router = APIRouter(prefix="/api", tags=["status"])


class Status(BaseModel):
    version: str
    backend: str
    loop: dict[str, Any]
    loop_alive: bool
    loop_restarts: int
    loop_pid: int | None = None
    filter: dict[str, Any]
    driver: str | None
    clients: list[dict[str, Any]]
    safety: dict[str, Any]
    robot: dict[str, Any]
    viser_port: int | None
    link: dict[str, Any] | None = None
    model_error: str | None = None
    #: the command of the newest state: raw (after the safety gate) and filtered
    raw: dict[str, float] | None = None
    filtered: dict[str, float] | None = None


@router.get("/status", response_model=Status)
def status(ctx: Annotated[AppContext, Depends(get_ctx)]) -> Status:
    st = ctx.loop.latest or {}
    hub = ctx.hub.status()
    safety = st.get("safety") or {}
    return Status(
        version=__version__,
        backend=ctx.settings.backend,
        loop=st.get("loop") or {},
        loop_alive=ctx.loop.alive,
        loop_restarts=ctx.loop.restarts,
        loop_pid=ctx.loop.pid,
        filter=st.get("filter") or {},
        driver=hub["driver"],
        clients=hub["clients"],
        safety=safety,
        robot=st.get("robot") or {},
        viser_port=ctx.scene.port if ctx.scene is not None else None,
        link=safety.get("link"),
        model_error=ctx.loop.last_model_error,
        raw=st.get("raw"),
        filtered=st.get("filtered"),
    )


@router.get("/scene")
def scene(ctx: Annotated[AppContext, Depends(get_ctx)]) -> dict[str, Any]:
    """The viser scene as the server holds it: the robot base's pose, read back from its
    handle, and the scene's update cost."""
    if ctx.scene is None:
        raise HTTPException(status_code=404, detail="the viser scene is off (--no-viser)")
    return {"base_position": [float(x) for x in ctx.scene.base_position()],
            "stats": ctx.scene.stats, "port": ctx.scene.port}


@router.post("/status/reset-stats")
def reset_stats(ctx: Annotated[AppContext, Depends(get_ctx)]) -> dict[str, str]:
    """Start the loop's timing statistics afresh (benchmarks measure a window this way)."""
    ctx.loop.control("reset_stats")
    return {"ok": "statistics reset at the next tick"}
