"""Timing statistics of the control loop: rate, period error, overruns. Nothing is hidden.

*Period error* of a tick: how late it started against its absolute deadline (ms).
*Overrun*: a tick whose work ended after the next tick's deadline. *Late > 5 ms*: ticks that
started more than one whole period late (the last few are kept with their monotonic time, so a
benchmark can set them beside what the machine did then). Percentiles are given over the last 10 s (a ring
buffer) and since the start (a 10 µs histogram up to 100 ms; beyond that counts as 100 ms).

Example::

    >>> s = LoopStats()
    >>> s.tick_start(0.0, 0.0001); s.tick_end(0.003, 0.005)
    >>> s.summary()["overruns"]
    0
"""

from __future__ import annotations

import numpy as np

WINDOW_TICKS = 2000  # 10 s at 200 Hz
HIST_BIN_MS = 0.01
HIST_BINS = 10000  # 0 .. 100 ms
#: the last late ticks kept as ``[monotonic time (s), period error (ms), polled (1) or slept
#: (0) before it]``, newest last
LATE_KEPT = 16


class LoopStats:
    def __init__(self) -> None:
        self._start = 0.0
        self.reset()

    def watch_gc(self) -> None:
        """Time this process's garbage collections (the longest is in the summary)."""
        import gc
        import time

        def cb(phase: str, info: dict) -> None:
            if phase == "start":
                self._gc_t0 = time.perf_counter()
            elif self._gc_t0 is not None:
                ms = (time.perf_counter() - self._gc_t0) * 1000.0
                self.gc_max_ms = max(self.gc_max_ms, ms)
                self._gc_t0 = None

        self._gc_t0: float | None = None
        gc.callbacks.append(cb)

    def reset(self) -> None:
        self.gc_max_ms = 0.0
        self.ticks = 0
        self.overruns = 0
        self.late_5ms = 0
        self.resyncs = 0
        self.max_ms = 0.0
        self.work_max_ms = 0.0
        self.late_recent: list[list[float]] = []
        self._err = np.zeros(WINDOW_TICKS)
        self._starts = np.zeros(WINDOW_TICKS)
        self._hist = np.zeros(HIST_BINS, dtype=np.int64)
        self._cached: dict | None = None

    def tick_start(self, now: float, error_s: float, polled: bool = False) -> None:
        ms = max(0.0, error_s * 1000.0)
        i = self.ticks % WINDOW_TICKS
        self._err[i] = ms
        self._starts[i] = now
        self._hist[min(HIST_BINS - 1, int(ms / HIST_BIN_MS))] += 1
        if ms > self.max_ms:
            self.max_ms = ms
        if ms > 5.0:
            self.late_5ms += 1
            self.late_recent = [*self.late_recent[1 - LATE_KEPT:],
                                [round(now, 4), round(ms, 2), int(polled)]]
        self.ticks += 1
        self._start = now
        self._cached = None if self.ticks % 40 == 0 else self._cached

    def tick_end(self, end: float, next_deadline: float) -> None:
        if end > next_deadline:
            self.overruns += 1
        work = (end - self._start) * 1000.0
        if work > self.work_max_ms:
            self.work_max_ms = work

    def _hist_pct(self, q: float) -> float:
        total = int(self._hist.sum())
        if total == 0:
            return 0.0
        k = int(np.searchsorted(np.cumsum(self._hist), q * total))
        return (k + 1) * HIST_BIN_MS

    def summary(self) -> dict:
        """The figures the state and ``/api/status`` carry (recomputed 5 times a second)."""
        if self._cached is not None:
            c = dict(self._cached)
            c.update(ticks=self.ticks, overruns=self.overruns, late_5ms=self.late_5ms,
                     max_period_error_ms=round(self.max_ms, 3),
                     work_max_ms=round(self.work_max_ms, 3), gc_max_ms=round(self.gc_max_ms, 3),
                     late_recent=self.late_recent)
            return c
        n = min(self.ticks, WINDOW_TICKS)
        if n >= 2:
            err = self._err[:n]
            p50, p99 = np.percentile(err, [50, 99])
            starts = self._starts[:n]
            span = float(starts.max() - starts.min())
            hz = (n - 1) / span if span > 0 else 0.0
        else:
            p50 = p99 = hz = 0.0
        self._cached = {
            "hz": round(float(hz), 2),
            "p50_period_error_ms": round(float(p50), 3),
            "p99_period_error_ms": round(float(p99), 3),
            "max_period_error_ms": round(self.max_ms, 3),
            "overruns": self.overruns,
            "late_5ms": self.late_5ms,
            "resyncs": self.resyncs,
            "ticks": self.ticks,
            "work_max_ms": round(self.work_max_ms, 3),
            "gc_max_ms": round(self.gc_max_ms, 3),
            "late_recent": self.late_recent,
            "since_start": {"p50_period_error_ms": round(self._hist_pct(0.5), 3),
                            "p99_period_error_ms": round(self._hist_pct(0.99), 3)},
        }
        return dict(self._cached)
