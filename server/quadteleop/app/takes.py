"""Takes: what the operator did, recorded at 200 Hz as it happens, and the store that keeps them.

A take is one folder under ``<data>/takes/``; while it records it lives in
``<data>/takes/.recording/<id>/`` and on stop the whole folder is renamed into place::

    takes/<id>/meta.json      id, role, label, guided, cue, status, samples, summary …
    takes/<id>/rows.csv       one row per control tick: the columns of loop.ROW_FIELDS
    takes/<id>/events.jsonl   safety and control events ({"t", "kind", "reason"} per line)
    takes/<id>/command.csv    the raw operator input as the project's command CSV ``t,v,r``

Writing: the loop's reader thread only appends rows to an in-memory list
(:meth:`TakeStore.on_batch`); a writer thread of the take appends them to ``rows.csv`` and
flushes (and fsyncs) every :data:`FLUSH_S` seconds. Stop writes ``command.csv`` and
``meta.json`` atomically (temporary file + ``os.replace``) and then renames the folder, so a
listed take is always whole. A server killed mid-take leaves its folder in ``.recording/``:
:meth:`TakeStore.recover` (at the next start) keeps every whole row written, marks the take
``interrupted`` and moves it into place; it misses at most the last flush interval plus the
loop's 20 ms batch.

Example::

    >>> store = TakeStore(Path("/tmp/data/takes"))
    >>> meta = store.start("novice", "first try")
    >>> store.on_batch(batch)                    # from the loop's reader thread
    >>> store.stop()["samples"]
"""

from __future__ import annotations

import json
import math
import os
import shutil
import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quadteleop.demos.formats import DT_S, ROLES, write_command_csv
from quadteleop.fileio import atomic_write_json

from .loop import ROW_FIELDS
from .teach_io import child, fsync_dir, is_id, new_id, now_iso, sanitise_label

#: the writer thread's flush interval (s): a crash loses at most this plus one batch
FLUSH_S = 0.25
MANOEUVRES = ("to_max", "halt", "reversal")
META, ROWS, EVENTS, COMMANDS = "meta.json", "rows.csv", "events.jsonl", "command.csv"


class TakeNotFound(KeyError):
    """No take with that id."""


class TakeBusy(RuntimeError):
    """The request conflicts with the take being recorded (or no take is recording)."""


def _cell(x: object) -> str:
    if isinstance(x, bool | np.bool_):
        return "1" if x else "0"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return f"{float(x):.9g}"


class _Recording:
    """One take being written: an in-memory list (appended by the reader thread) and a writer
    thread that moves it to disk every :data:`FLUSH_S`."""

    def __init__(self, folder: Path, meta: dict, fields: Sequence[str],
                 start_t: float | None, end_t: float | None = None) -> None:
        self.folder, self.meta, self.fields = folder, meta, tuple(fields)
        self.start_t, self.end_t = start_t, end_t
        self._ti = self.fields.index("t")
        self._lock = threading.Lock()
        self._rows: list[tuple] = []
        self._events: list[dict] = []
        self.samples = 0
        self.first_t: float | None = None
        self.last_t: float | None = None
        folder.mkdir(parents=True)
        atomic_write_json(folder / META, meta)
        self._fh = open(folder / ROWS, "w", encoding="utf-8", newline="")  # noqa: SIM115
        self._fh.write(",".join(self.fields) + "\n")
        self._ev = open(folder / EVENTS, "w", encoding="utf-8")  # noqa: SIM115
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name=f"take-{meta['id']}")
        self._thread.start()

    def append(self, rows: Sequence[tuple], events: Sequence[dict]) -> None:
        """Called on the loop's reader thread: keep the rows in [start_t, end_t), nothing else."""
        lo = -math.inf if self.start_t is None else self.start_t - 1e-9
        hi = math.inf if self.end_t is None else self.end_t - 1e-9
        if lo > -math.inf or hi < math.inf:
            rows = [r for r in rows if lo <= r[self._ti] < hi]
            events = [e for e in events if lo <= e.get("t", 0.0) < hi]
        if not rows and not events:
            return
        with self._lock:
            self._rows.extend(rows)
            self._events.extend(events)

    def _drain(self) -> None:
        with self._lock:
            rows, self._rows = self._rows, []
            events, self._events = self._events, []
        if rows:
            self._fh.write("".join(",".join(_cell(x) for x in r) + "\n" for r in rows))
            self.samples += len(rows)
            if self.first_t is None:
                self.first_t = float(rows[0][self._ti])
            self.last_t = float(rows[-1][self._ti])
        for e in events:
            self._ev.write(json.dumps(e, default=str) + "\n")
        if rows or events:
            self._fh.flush()
            self._ev.flush()
            os.fsync(self._fh.fileno())

    def _run(self) -> None:
        while not self._stop.wait(FLUSH_S):
            self._drain()

    def close(self) -> None:
        """Stop the writer and write what is left."""
        self._stop.set()
        self._thread.join(5)
        self._drain()
        self._fh.close()
        self._ev.close()

    @property
    def elapsed_s(self) -> float:
        with self._lock:
            newest = self._rows[-1][self._ti] if self._rows else self.last_t
            first = self.first_t if self.first_t is not None else (
                self._rows[0][self._ti] if self._rows else None)
        return 0.0 if newest is None or first is None else float(newest - first) + DT_S


def read_rows(folder: Path) -> dict[str, np.ndarray]:
    """The whole rows of a take folder's ``rows.csv`` as columns (a cut-off last line is dropped)."""
    text = (folder / ROWS).read_text(encoding="utf-8", errors="replace")
    lines = text.split("\n")
    header = lines[0].split(",") if lines[0] else list(ROW_FIELDS)
    # the last element is "" after a final newline, or a line cut off by a crash: drop it
    body = lines[1:-1]
    out: list[list[float]] = []
    for ln in body:
        cells = ln.split(",")
        if len(cells) != len(header):
            break
        try:
            out.append([float(c) for c in cells])
        except ValueError:
            break
    arr = np.asarray(out, dtype=np.float64).reshape(-1, len(header))
    return {name: arr[:, i] for i, name in enumerate(header)}


def summarise_rows(cols: dict[str, np.ndarray], events: int) -> dict:
    """A take's summary: samples, duration (s), peaks of the input and the body, falls, e-stops."""
    n = int(cols["t"].size)

    def peak(name: str) -> float:
        a = cols.get(name)
        return float(np.max(np.abs(a))) if a is not None and a.size else 0.0

    return {
        "samples": n,
        "duration_s": round(n * DT_S, 3),
        "t_start": float(cols["t"][0]) if n else None,
        "t_end": float(cols["t"][-1]) if n else None,
        "peak_raw_v": peak("raw_v"), "peak_raw_r": peak("raw_r"),
        "peak_roll_rad": peak("roll"), "peak_pitch_rad": peak("pitch"),
        "fell": bool(n and np.any(cols.get("fell", np.zeros(1)) > 0.5)),
        "estop_ticks": int(np.sum(cols.get("estop", np.zeros(0)) > 0.5)),
        "events": events,
    }


class TakeStore:
    """Takes under ``root`` (``<data>/takes``) and the one being recorded.

    ``start``/``stop`` run on the event loop; :meth:`on_batch` on the loop's reader thread.
    """

    def __init__(self, root: Path, fields: Sequence[str] = ROW_FIELDS) -> None:
        self.root = Path(root)
        self.live = self.root / ".recording"
        self.live.mkdir(parents=True, exist_ok=True)
        self.fields = tuple(fields)
        self._rec: _Recording | None = None
        self._lock = threading.Lock()

    # -- recording ---------------------------------------------------------------------------
    def start(self, role: str, label: str, guided: str | None = None, cue: dict | None = None,
              start_t: float | None = None, state: dict | None = None,
              end_t: float | None = None) -> dict:
        """Begin a take; rows with ``start_t <= t < end_t`` (loop time, s; None: no bound) are
        kept. Returns its metadata."""
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}")
        if guided is not None and guided not in MANOEUVRES:
            raise ValueError(f"guided must be null or one of {MANOEUVRES}")
        label = sanitise_label(label)
        with self._lock:
            if self._rec is not None:
                raise TakeBusy(f"take {self._rec.meta['id']} is recording: stop it first")
            tid = new_id("t")
            flt = (state or {}).get("filter") or {}
            meta = {"id": tid, "role": role, "label": label, "guided": guided,
                    "manoeuvre": guided or label, "status": "recording", "created": now_iso(),
                    "cue": cue, "start_t": start_t, "fields": list(self.fields),
                    "filter": {"mode": flt.get("mode"), "model": flt.get("model")},
                    "sample_rate_hz": int(round(1 / DT_S))}
            self._rec = _Recording(child(self.live, tid), meta, self.fields, start_t, end_t)
            return dict(meta)

    def on_batch(self, batch: dict) -> None:
        """Loop subscriber (reader thread): hand the batch's rows to the take, if one records."""
        rec = self._rec
        if rec is not None:
            rec.append(batch.get("rows") or (), batch.get("events") or ())

    def stop(self, reason: str = "stopped") -> dict:
        """Finish the take being recorded: flush, write its files atomically, move it in place."""
        with self._lock:
            rec, self._rec = self._rec, None
        if rec is None:
            raise TakeBusy("no take is recording")
        rec.close()
        return self._finalise(rec.folder, "complete", reason)

    @property
    def recording(self) -> dict | None:
        """The state's ``recording`` field: ``{id, role, label, guided, elapsed_s}`` or None."""
        rec = self._rec
        if rec is None:
            return None
        m = rec.meta
        return {"id": m["id"], "role": m["role"], "label": m["label"], "guided": m["guided"],
                "elapsed_s": round(rec.elapsed_s, 2)}

    def _finalise(self, folder: Path, status: str, reason: str) -> dict:
        meta = json.loads((folder / META).read_text(encoding="utf-8"))
        cols = read_rows(folder)
        n_events = sum(1 for ln in (folder / EVENTS).read_text(encoding="utf-8").splitlines()
                       if ln.strip()) if (folder / EVENTS).is_file() else 0
        cmd = np.stack([cols.get("raw_v", np.zeros(0)), cols.get("raw_r", np.zeros(0))], axis=1)
        tmp = folder / (".tmp." + COMMANDS)
        write_command_csv(np.clip(cmd, -1.0, 1.0), tmp)  # times from 0, 200 Hz
        os.replace(tmp, folder / COMMANDS)
        summary = summarise_rows(cols, n_events)
        meta.update(status=status, stopped=reason, ended=now_iso(), samples=summary["samples"],
                    duration_s=summary["duration_s"], t_start=summary["t_start"],
                    summary=summary)
        if meta.get("cue") and summary["t_start"] is not None:
            meta["cue"]["index"] = int(round((meta["cue"]["go_t"] - summary["t_start"]) / DT_S))
        atomic_write_json(folder / META, meta)
        os.replace(folder, child(self.root, meta["id"]))
        fsync_dir(self.root)
        return meta

    def recover(self) -> list[str]:
        """Move takes cut off by a crash into place, marked ``interrupted``; returns their ids."""
        done = []
        for folder in sorted(self.live.iterdir()):
            if not (folder.is_dir() and is_id(folder.name, "t") and (folder / META).is_file()):
                shutil.rmtree(folder, ignore_errors=True)
                continue
            if not (folder / ROWS).is_file():
                (folder / ROWS).write_text(",".join(self.fields) + "\n")
            self._finalise(folder, "interrupted", "server stopped while recording")
            done.append(folder.name)
        return done

    # -- reading and editing -----------------------------------------------------------------
    def _folder(self, take_id: str) -> Path:
        if not is_id(take_id, "t"):
            raise TakeNotFound(take_id)
        folder = child(self.root, take_id)
        if not (folder / META).is_file():
            raise TakeNotFound(take_id)
        return folder

    def list(self) -> list[dict]:
        """Every finished take's metadata, oldest first."""
        out = []
        for folder in sorted(self.root.iterdir()):
            if is_id(folder.name, "t") and (folder / META).is_file():
                try:
                    out.append(json.loads((folder / META).read_text(encoding="utf-8")))
                except (OSError, ValueError):
                    continue
        return out

    def get(self, take_id: str) -> dict:
        return json.loads((self._folder(take_id) / META).read_text(encoding="utf-8"))

    def rows(self, take_id: str) -> dict[str, np.ndarray]:
        """All recorded columns of a take (see ``meta["fields"]``)."""
        return read_rows(self._folder(take_id))

    def commands(self, take_id: str) -> np.ndarray:
        """The raw operator input (N, 2): columns v, r, normalised, 200 Hz."""
        cols = self.rows(take_id)
        return np.clip(np.stack([cols["raw_v"], cols["raw_r"]], axis=1), -1.0, 1.0)

    def command_csv(self, take_id: str) -> Path:
        return self._folder(take_id) / COMMANDS

    def rows_csv(self, take_id: str) -> Path:
        """Every recorded column (``rows.csv``, header = ``meta["fields"]``)."""
        return self._folder(take_id) / ROWS

    def events(self, take_id: str) -> list[dict]:
        """The take's safety and control events, oldest first."""
        p = self._folder(take_id) / EVENTS
        out = []
        for ln in (p.read_text(encoding="utf-8").splitlines() if p.is_file() else []):
            try:
                out.append(json.loads(ln))
            except ValueError:
                break  # a line cut off by a crash
        return out

    def update(self, take_id: str, label: str | None = None, role: str | None = None) -> dict:
        """Rename (label) or change the role of a take; returns its metadata."""
        folder = self._folder(take_id)
        meta = json.loads((folder / META).read_text(encoding="utf-8"))
        if label is not None:
            meta["label"] = sanitise_label(label)
            if not meta.get("guided"):
                meta["manoeuvre"] = meta["label"]
        if role is not None:
            if role not in ROLES:
                raise ValueError(f"role must be one of {ROLES}")
            meta["role"] = role
        atomic_write_json(folder / META, meta)
        return meta

    def delete(self, take_id: str) -> None:
        folder = self._folder(take_id)
        shutil.rmtree(folder)
