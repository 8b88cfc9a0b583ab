"""The FastAPI app, built by a factory so that tests start it under a real uvicorn.

Example::

    >>> app = create_app(Settings(port=8000, viser_port=8080))
    >>> # uvicorn.run(app, host="127.0.0.1", port=8000)
"""

from __future__ import annotations

import asyncio
import importlib
import logging
from contextlib import asynccontextmanager
from types import ModuleType

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from quadteleop import __version__

from .auth import COOKIE, token_ok
from .context import AppContext
from .hub import Hub
from .loop import LoopHandle, pin_web_process
from .settings import Settings

log = logging.getLogger("quadteleop.app")


def _optional(name: str) -> ModuleType | None:
    """A feature module that may not be there (its own missing import is not hidden)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and name.startswith(exc.name):
            return None
        raise


def create_app(settings: Settings) -> FastAPI:
    """The app: REST under ``/api``, the WebSocket ``/ws``, the page at ``/``, OpenAPI at ``/docs``.

    The control loop, the hub and the viser scene start with the app's lifespan.
    """
    settings.check()
    ctx = AppContext(settings=settings)
    teach = _optional("quadteleop.app.teach")
    scene_mod = _optional("quadteleop.app.scene") if settings.viser else None

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        version, path = ("default", settings.model_path)
        if teach is not None and settings.model is None:
            version, path = teach.initial_model(settings)
        ctx.loop = LoopHandle(settings, model_version=version, model_path=path)
        await asyncio.to_thread(ctx.loop.start)
        if settings.pin_web:
            pin_web_process()
        if scene_mod is not None:
            ctx.scene = scene_mod.RobotScene(host=settings.host, port=settings.viser_port,
                                             gait=settings.gait, rate_hz=settings.scene_hz)
            await asyncio.to_thread(ctx.scene.start)
            scene = ctx.scene
            ctx.loop.subscribe(lambda batch: scene.push(batch["state"]))
        info = {"version": __version__, "backend": settings.backend,
                "viser_port": ctx.scene.port if ctx.scene is not None else None}
        ctx.hub = Hub(ctx.loop, settings, asyncio.get_running_loop(), server_info=info)
        ctx.loop.subscribe(ctx.hub.on_batch)
        if teach is not None:
            await teach.startup(ctx)
        try:
            yield
        finally:
            if teach is not None:
                try:
                    await teach.shutdown(ctx)
                except Exception:
                    log.exception("shutdown of the recorder/jobs failed")
            await ctx.hub.close()
            if ctx.scene is not None:
                await asyncio.to_thread(ctx.scene.stop)
            await asyncio.to_thread(ctx.loop.stop)

    app = FastAPI(title="quadteleop", version=__version__, lifespan=lifespan,
                  description="Teleoperation of the Stoch 2 quadruped with a learned command "
                  "filter. WebSocket protocol: docs/protocol.md.")
    app.state.ctx = ctx

    @app.middleware("http")
    async def require_token(request: Request, call_next):
        if not token_ok(request, settings.token):
            return JSONResponse({"detail": "missing or wrong token: send Authorization: "
                                 "Bearer <token> (or ?token=)"}, status_code=401,
                                headers={"WWW-Authenticate": "Bearer"})
        response = await call_next(request)
        if settings.token and request.query_params.get("token") and request.url.path == "/":
            response.set_cookie(COOKIE, settings.token, httponly=True, samesite="strict")
        return response

    from .routers import filter as filter_router
    from .routers import status as status_router
    from .ws import router as ws_router

    app.include_router(status_router.router)
    app.include_router(filter_router.router)
    app.include_router(ws_router)
    if teach is not None:
        teach.install(app, ctx)
    page = _optional("quadteleop.app.routers.page")
    if page is not None:
        app.include_router(page.router)
    return app
