"""Teaching the filter from the server: the glue between the app and the take, pair, model and
job stores (issue 14). ``app/main.py`` calls :func:`install`, :func:`initial_model`,
:func:`startup` and :func:`shutdown`.

The data directory (``--data``, default ``$QUADTELEOP_DATA`` or
``~/.local/share/quadteleop``, outside the git tree)::

    <data>/takes/    one folder per take (app/takes.py); .recording/ while one records
    <data>/pairs/    pair CSVs and their side-cars (app/pairs.py)
    <data>/models/   model versions, active.json, .tmp/ (app/registry.py)

Services put on ``ctx.services``: ``takes`` (TakeStore), ``guided`` (GuidedRecorder),
``pairs`` (PairStore), ``registry`` (Registry), ``jobs`` (JobManager).

Example::

    >>> version, path = initial_model(settings)      # before the loop starts
    >>> install(app, ctx)                            # routers
    >>> await startup(ctx)                           # after the loop and the hub are up
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from fastapi import FastAPI

from .context import AppContext
from .registry import Registry, VersionNotFound
from .settings import MODELS_DIR, Settings

log = logging.getLogger("quadteleop.teach")

#: how long an activation waits for the loop to report the new model (s)
ACTIVATE_TIMEOUT_S = 15.0


def _registry(settings: Settings) -> Registry:
    return Registry(Path(settings.data_dir) / "models", MODELS_DIR / "filter" / "default.pt")


def initial_model(settings: Settings) -> tuple[str, Path]:
    """The active version and its model file (``("default", models/filter/default.pt)`` if
    none was activated, or its file is gone)."""
    reg = _registry(settings)
    version = reg.active
    return version, reg.path(version)


def install(app: FastAPI, ctx: AppContext) -> None:
    """Add the routers of takes, pairs, training, replay and models."""
    from .routers import models, pairs, takes, train

    for mod in (takes, pairs, train, models):
        app.include_router(mod.router)


class ActivationError(RuntimeError):
    """The loop did not take the model; the active version is unchanged."""


def activate_version(ctx: AppContext, version: str,
                     timeout_s: float = ACTIVATE_TIMEOUT_S) -> dict:
    """Swap ``version`` into the loop, wait until its state names it, then persist it.

    Blocking (call it from a thread). Raises :class:`VersionNotFound`, or
    :class:`ActivationError` when the loop refuses the file or does not report the model in
    time.
    """
    reg: Registry = ctx.services["registry"]
    path = reg.path(version)  # validated when it was added; the loop reports a failure
    previous = reg.active
    err_before = ctx.loop.last_model_error
    ctx.loop.control("model", path=str(path), version=version)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        st = ctx.loop.latest or {}
        if (st.get("filter") or {}).get("model") == version:
            reg.set_active(version)
            return {"version": version, "previous": previous, "active": True,
                    "t": st.get("t")}
        if ctx.loop.last_model_error not in (None, err_before):
            raise ActivationError(f"the loop refused {version}: {ctx.loop.last_model_error}")
        time.sleep(0.02)
    raise ActivationError(f"the loop did not report model {version} within {timeout_s} s; "
                          f"the active version stays {previous}")


async def startup(ctx: AppContext) -> None:
    """Recover cut-off takes, clean half-written models, subscribe the recorder, add the
    state's ``recording`` and ``job`` fields."""
    from .guided import GuidedRecorder
    from .jobs import JobManager
    from .pairs import PairStore
    from .takes import TakeStore

    data = Path(ctx.settings.data_dir)
    takes = TakeStore(data / "takes")
    recovered = takes.recover()
    if recovered:
        log.warning("recovered %d take(s) cut off by a crash: %s", len(recovered),
                    ", ".join(recovered))
    reg = _registry(ctx.settings)
    reg.clean_tmp()
    pairs = PairStore(data / "pairs", takes)

    def auto_activate(version: str) -> None:
        activate_version(ctx, version)

    jobs = JobManager(ctx.settings, reg, pairs, activate=auto_activate,
                      on_busy=lambda busy: ctx.loop.control("busy", busy=busy))
    ctx.services.update(takes=takes, guided=GuidedRecorder(ctx, takes), pairs=pairs,
                        registry=reg, jobs=jobs, recovered_takes=recovered)
    ctx.loop.subscribe(takes.on_batch)
    ctx.hub.add_state_field("recording", lambda: takes.recording)
    ctx.hub.add_state_field("job", jobs.state_field)


async def shutdown(ctx: AppContext) -> None:
    """Finish a take being recorded and cancel a running job."""
    import asyncio

    from .takes import TakeBusy

    guided = ctx.services.get("guided")
    if guided is not None and ctx.services["takes"].recording is not None:
        try:
            await guided.stop("server shut down")
        except TakeBusy:
            pass
    jobs = ctx.services.get("jobs")
    if jobs is not None:
        await asyncio.to_thread(jobs.shutdown)


__all__ = ["ActivationError", "VersionNotFound", "activate_version", "initial_model",
           "install", "shutdown", "startup"]
