"""Fake loop rows for the teaching tests: batches shaped like the control loop's (200 Hz rows)."""

from __future__ import annotations

import numpy as np

from quadteleop.app.loop import ROW_FIELDS

DT = 0.005


def rows_for(cmd: np.ndarray, t0: float = 10.0) -> list[tuple]:
    """Rows (tuples in ROW_FIELDS order) whose raw input is ``cmd`` (N, 2), from loop time t0."""
    out = []
    for i, (v, r) in enumerate(np.asarray(cmd, dtype=float)):
        row = dict.fromkeys(ROW_FIELDS, 0.0)
        row.update(t=t0 + i * DT, seq=i, raw_v=v, raw_r=r, filt_v=0.9 * v, filt_r=0.9 * r,
                   roll=0.01 * np.sin(i / 20), estop=False, watchdog=False, deadman=True,
                   fell=False)
        out.append(tuple(row[k] for k in ROW_FIELDS))
    return out


def feed(store, rows: list[tuple], events: list[dict] | None = None) -> None:
    """Hand rows to a store in loop-sized batches of 4."""
    for k in range(0, len(rows), 4):
        store.on_batch({"rows": rows[k:k + 4], "events": events if k == 0 and events else [],
                        "state": {}})


def record(store, cmd: np.ndarray, role: str, label: str = "", t0: float = 10.0,
           guided: str | None = None, go_t: float | None = None) -> dict:
    """A whole take through the store's recorder; returns its metadata."""
    cue = None if go_t is None else {"manoeuvre": guided, "go_t": go_t}
    store.start(role, label, guided=guided, cue=cue)
    feed(store, rows_for(cmd, t0))
    return store.stop()
