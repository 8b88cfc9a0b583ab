"""The objects every router shares, reached through ``Depends(get_ctx)``.

Example::

    @router.get("/api/thing")
    def thing(ctx: Annotated[AppContext, Depends(get_ctx)]) -> dict:
        return {"driver": ctx.hub.driver}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from fastapi import HTTPException, Request

from .settings import Settings


@dataclass
class AppContext:
    """What the app holds while it runs (built in the lifespan of :func:`create_app`)."""

    settings: Settings
    loop: Any = None  # app.loop.LoopHandle
    hub: Any = None  # app.hub.Hub
    scene: Any = None  # app.scene.RobotScene or None
    #: services added by later features (recorder, models, jobs, …), by name
    services: dict[str, Any] = field(default_factory=dict)


def get_ctx(request: Request) -> AppContext:
    """The app's context (a FastAPI dependency)."""
    return request.app.state.ctx


def client_id_of(request: Request) -> str | None:
    """The WebSocket client a REST call speaks for: header ``X-Client-Id`` (or ``?client_id=``)."""
    return request.headers.get("x-client-id") or request.query_params.get("client_id")


def require_driver(request: Request) -> str:
    """The caller's client id if that client drives; 403 otherwise (a FastAPI dependency)."""
    ctx = get_ctx(request)
    cid = client_id_of(request)
    if cid is None or cid != ctx.hub.driver:
        raise HTTPException(
            status_code=403,
            detail="only the driver may do this: take control first and send your client id "
            "(from the welcome message) in the X-Client-Id header",
        )
    return cid
