"""The 200 Hz control loop, in a process of its own, and the web process's handle on it.

Each tick, on absolute deadlines (no drift)::

    newest driver input → safety gate → filter (off | learned | smoother)
    → GaitController.step → backend.send_joint_targets → backend.step

No I/O on the tick: commands arrive on a ``multiprocessing`` queue drained without blocking,
and every 4 ticks (50 Hz) one batch (the newest state, the 4 per-tick rows, events) goes out
on another. Model files are turned into ONNX bytes in the web process and into a session on
a loader thread in the loop process (`loop_process.py`); a switch is warmed and crossfaded by :class:`~.filters.ActiveFilter`.

Why a process: ``shared/notes/loop-and-viser.md`` measured 90.8 ms p99 period error with
the viser scene in the same process and 0.21 ms with the loop in its own.

Example::

    >>> handle = LoopHandle(Settings())
    >>> handle.start()                       # spawns the process, waits for its first state
    >>> handle.send_input("c1", 0, 0.5, 0.0, True, 0.0)
    >>> handle.latest["robot"]["x"]
    >>> handle.stop()
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

from .loop_process import BATCH_TICKS, DT, ROW_FIELDS, loop_main
from .settings import Settings

log = logging.getLogger("quadteleop.loop")

__all__ = ["BATCH_TICKS", "DT", "ROW_FIELDS", "LoopError", "LoopHandle", "model_onnx_bytes",
           "pin_web_process"]


def model_onnx_bytes(path: str | Path) -> bytes:
    """A filter model file as ONNX bytes (``.onnx`` read, ``.pt`` exported; heavy: not on a tick)."""
    path = Path(path)
    if path.suffix == ".onnx":
        return path.read_bytes()
    from quadteleop.filter.export import onnx_bytes
    from quadteleop.filter.model_io import load_model

    net, arch, _cfg, card = load_model(path)
    return onnx_bytes(net, arch, card)


def pin_web_process() -> None:
    """Keep the web process (uvicorn, viser, the reader thread) off the loop's CPU: every
    thread now, and those made later inherit it. The training job shares that CPU at nice 10."""
    import os

    n = os.cpu_count() or 1
    if n < 2:
        return
    cpus = set(range(1, n))
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), cpus)
    except (AttributeError, OSError):
        pass


class LoopError(RuntimeError):
    """The loop process could not start."""


class LoopHandle:
    """Starts, feeds and reads the control-loop process (see the module docstring)."""

    def __init__(self, settings: Settings, model_version: str = "default",
                 model_path: str | Path | None = None) -> None:
        self.settings = settings
        self.model_version = model_version
        self.model_path = Path(model_path) if model_path else settings.model_path
        self.latest: dict | None = None
        self.restarts = 0
        self.last_model_error: str | None = None
        self._subs: list[Callable[[dict], None]] = []
        self._proc = None
        self._reader: threading.Thread | None = None
        self._running = False
        self._ready = threading.Event()
        self._fatal: str | None = None
        self._mp = mp.get_context("spawn")
        self._model_blob: bytes | None = None
        self._busy = False  # a training job runs (kept for a restarted loop process)

    def subscribe(self, fn: Callable[[dict], None]) -> None:
        """``fn(batch)`` for every batch (on the reader thread; keep it quick)."""
        self._subs.append(fn)

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def _cfg(self) -> dict:
        return {"backend": self.settings.backend, "gait": self.settings.gait,
                "filter_mode": self.settings.filter_mode, "watchdog_s": self.settings.watchdog_s,
                "model_onnx": self._model_blob, "model_version": self.model_version,
                "nice": self.settings.loop_nice, "wait": self.settings.loop_wait_mode,
                "busy": self._busy}

    def start(self, timeout_s: float = 120.0) -> None:
        if self._model_blob is None:
            self._model_blob = model_onnx_bytes(self.model_path)
        self._running = True
        self._spawn()
        self._reader = threading.Thread(target=self._read, daemon=True, name="loop-reader")
        self._reader.start()
        if not self._ready.wait(timeout_s):
            self.stop()
            raise LoopError(f"the control loop did not start within {timeout_s} s")
        if self._fatal:
            self.stop()
            raise LoopError(f"the control loop could not start: {self._fatal}")

    def _spawn(self) -> None:
        ctx = self._mp
        self._inq, self._outq, self._stop = ctx.Queue(), ctx.Queue(), ctx.Event()
        self._proc = ctx.Process(target=loop_main, args=(self._cfg(), self._inq, self._outq,
                                                         self._stop), daemon=True,
                                 name="quadteleop-loop")
        self._proc.start()

    def _read(self) -> None:
        while self._running:
            try:
                batch = self._outq.get(timeout=0.5)
            except queue.Empty:
                if self._running and not self.alive:
                    self._respawn()
                continue
            except (EOFError, OSError):
                if self._running:
                    time.sleep(0.1)
                continue
            if "fatal" in batch:
                self._fatal = batch["fatal"]
                self._ready.set()
                return
            self.latest = batch["state"]
            self._ready.set()
            for fn in self._subs:
                try:
                    fn(batch)
                except Exception:
                    log.exception("loop subscriber failed")

    def _respawn(self) -> None:
        """The loop process died (it should not): start a new one, robot standing, e-stopped."""
        log.error("the control loop process died (exit %s); restarting it",
                  self._proc.exitcode if self._proc else None)
        self.restarts += 1
        self._spawn()
        self._put(("estop", "loop restart"))

    def _put(self, msg: tuple) -> None:
        if self._proc is not None:
            self._inq.put(msg)

    # -- commands ----------------------------------------------------------------------------
    def send_input(self, client_id: str, seq: int, v: float, r: float, deadman: bool,
                   client_time: float) -> None:
        self._put(("input", client_id, seq, v, r, deadman, client_time, time.monotonic()))

    def control(self, action: str, **kw) -> None:
        """``estop`` (by), ``clear``, ``reset``, ``driver`` (client_id), ``filter`` (mode),
        ``model`` (path, version), ``replay`` (commands, label, filter), ``replay_stop``,
        ``reset_stats``, ``busy`` (busy: a job runs)."""
        if action == "estop":
            self._put(("estop", kw.get("by")))
        elif action == "driver":
            self._put(("driver", kw.get("client_id")))
        elif action == "filter":
            self._put(("filter", kw["mode"]))
        elif action == "model":
            threading.Thread(target=self._load_model, args=(kw["path"], kw["version"]),
                             daemon=True).start()
        elif action == "replay":
            self._put(("replay", kw["commands"], kw.get("label", ""), kw.get("filter")))
        elif action == "busy":
            self._busy = bool(kw["busy"])
            self._put(("busy", self._busy))
        elif action in ("clear", "reset", "replay_stop", "reset_stats"):
            self._put((action,))
        else:
            raise ValueError(f"unknown loop action {action!r}")

    def _load_model(self, path: str | Path, version: str) -> None:
        try:
            blob = model_onnx_bytes(path)
        except Exception as exc:
            self.last_model_error = f"{version}: {exc}"
            log.error("model %s not loaded: %s", version, exc)
            return
        self._model_blob, self.model_version = blob, version
        self._put(("model", blob, version))

    def stop(self) -> None:
        self._running = False
        if self._proc is not None:
            self._stop.set()
            self._proc.join(5)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(2)
        if self._reader is not None:
            self._reader.join(2)
