"""Guided manoeuvres: a countdown over the WebSocket, a take from 1 s before "go", an end of its own.

The paper's three manoeuvres, as the evaluation and the scripted expert define them
(``quadteleop.evaluation.suites``, ``quadteleop.demos.expert``), at the paper suite's first
amplitude (v, r) = (1, 1):

=========  ===============  ===============
manoeuvre  start (v, r)     target (v, r)
=========  ===============  ===============
to_max     (0, 0)           (1, 1)
halt       (1, 1)           (0, 0)
reversal   (1, 1)           (1, -1)
=========  ===============  ===============

Timeline of a guided take (loop time, s), announced by ``cue`` messages to every client
(:class:`~.protocol.CueMsg`, ``go_t`` = the loop time of "go")::

    request ── countdown (COUNTDOWN_S = 3 s, one cue a second) ── go ── AFTER_S = 4 s ── done
                          └── recording from go - PRE_S (1 s) ──────────────────────────┘

The operator holds the start command during the countdown and moves to the target at "go".
The take stores its cue (``go_t``, start, target, the timings) and, once finished, the
sample index of "go", by which :mod:`.pairs` lines takes up. A stop before "go" sends
``cancelled``; a stop after it, or the end, sends ``done``.

Example::

    >>> guided = GuidedRecorder(ctx, takes)
    >>> meta = await guided.start("novice", "first to_max", "to_max")
"""

from __future__ import annotations

import asyncio
import logging
import math

from .takes import TakeBusy, TakeStore

log = logging.getLogger("quadteleop.guided")

COUNTDOWN_S = 3.0
PRE_S = 1.0
AFTER_S = 4.0
CUES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "to_max": ((0.0, 0.0), (1.0, 1.0)),
    "halt": ((1.0, 1.0), (0.0, 0.0)),
    "reversal": ((1.0, 1.0), (1.0, -1.0)),
}
_POLL_S = 0.02


def _vr(x: tuple[float, float]) -> dict:
    return {"v": x[0], "r": x[1]}


class GuidedRecorder:
    """Starts and stops takes, free or guided; the guided ones run a cue task on the event loop.

    ``ctx`` needs ``loop.latest`` (the newest state, with ``t``) and ``hub.broadcast``.
    """

    def __init__(self, ctx, takes: TakeStore) -> None:
        self.ctx, self.takes = ctx, takes
        self._task: asyncio.Task | None = None
        self._cue: dict | None = None

    def _now(self) -> float:
        return float((self.ctx.loop.latest or {}).get("t", 0.0))

    def _send(self, phase: str, cue: dict, take: str | None) -> None:
        msg = {"type": "cue", "manoeuvre": cue["manoeuvre"], "phase": phase,
               "go_t": cue["go_t"], "t": self._now(), "target": _vr(cue["target"]),
               "start": _vr(cue["start"]), "take": take}
        try:
            self.ctx.hub.broadcast(msg)
        except Exception:  # a cue that cannot be sent must not stop the take
            log.exception("cue not sent")

    async def start(self, role: str, label: str, guided: str | None) -> dict:
        """Start a take (free when ``guided`` is None); returns its metadata."""
        state = self.ctx.loop.latest or {}
        if guided is None:
            return self.takes.start(role, label, state=state)
        start, target = CUES[guided]
        go_t = self._now() + COUNTDOWN_S
        cue = {"manoeuvre": guided, "go_t": go_t, "start": list(start),
               "target": list(target), "countdown_s": COUNTDOWN_S, "pre_s": PRE_S,
               "after_s": AFTER_S}
        meta = self.takes.start(role, label, guided=guided, cue=cue, start_t=go_t - PRE_S,
                                end_t=go_t + AFTER_S, state=state)
        self._cue = {**cue, "start": start, "target": target, "take": meta["id"]}
        self._task = asyncio.create_task(self._run(self._cue))
        return meta

    async def _run(self, cue: dict) -> None:
        """Countdown cues at whole seconds before "go", then "go", then the end of the take."""
        take = cue["take"]
        last_whole = None
        went = False
        while True:
            now = self._now()
            left = cue["go_t"] - now
            if left > 0:
                whole = math.ceil(left)
                if whole != last_whole:
                    last_whole = whole
                    self._send("countdown", cue, take)
            elif not went:
                went = True
                self._send("go", cue, take)
            elif now >= cue["go_t"] + AFTER_S:
                break
            await asyncio.sleep(_POLL_S)
        self._task = None
        try:
            await asyncio.to_thread(self.takes.stop, "guided take ended")
        except TakeBusy:
            return  # stopped meanwhile
        self._send("done", cue, take)
        self._cue = None

    async def stop(self, reason: str = "stopped") -> dict:
        """Stop the take being recorded (a guided one ends its countdown); returns its meta."""
        cue, task = self._cue, self._task
        if task is not None:
            task.cancel()
            self._task = None
        meta = await asyncio.to_thread(self.takes.stop, reason)
        if cue is not None and cue["take"] == meta["id"]:
            self._send("done" if self._now() >= cue["go_t"] else "cancelled", cue, meta["id"])
            self._cue = None
        return meta
