"""Takes, pairs and their two CSV interchange formats.

A *take* is a series of normalised commands (v̂, r̂) in [-1, 1] sampled at 200 Hz
(dt = 0.005 s) with metadata: role (``novice`` | ``expert``), manoeuvre label,
source (``human`` | ``synthetic``) and creation time (ISO 8601, UTC).

A *pair* is a novice take and an expert take of the same manoeuvre, aligned in
time sample by sample.

Formats (stable, read and written by other tools)::

    pair CSV     t,novice_v,novice_r,expert_v,expert_r
    command CSV  t,v,r

``t`` is in seconds, strictly increasing with a constant step of 0.005 s (any
start time is accepted; writers start at 0). Values must be finite and within
[-1, 1] (a tolerance of 1e-6 is accepted and clipped). Metadata travels in an
optional JSON side-car ``<file>.json`` next to the CSV; readers never require it.

Example::

    >>> pair = read_pair_csv("recordings/synthetic/pair_000.csv")
    >>> pair.novice.v.shape == pair.expert.v.shape
    True
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Sample rate of every take (Hz) and its step (s).
SAMPLE_RATE_HZ = 200
DT_S = 1.0 / SAMPLE_RATE_HZ

PAIR_HEADER = ("t", "novice_v", "novice_r", "expert_v", "expert_r")
COMMAND_HEADER = ("t", "v", "r")
ROLES = ("novice", "expert")
SOURCES = ("human", "synthetic")
_TOL = 1e-6


class FormatError(ValueError):
    """A take, pair or CSV file does not follow the documented format."""


def _now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def _check_series(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise FormatError(f"{name}: expected a 1-D series, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        i = int(np.flatnonzero(~np.isfinite(x))[0])
        raise FormatError(f"{name}: non-finite value at sample {i}")
    if x.size and np.max(np.abs(x)) > 1.0 + _TOL:
        i = int(np.argmax(np.abs(x)))
        raise FormatError(f"{name}: value {x[i]:.6g} at sample {i} is outside [-1, 1]")
    return np.clip(x, -1.0, 1.0)


@dataclass
class Take:
    """One operator's commands (v̂, r̂), normalised to [-1, 1], at 200 Hz.

    ``v`` is the heading velocity (positive forward), ``r`` the turning radius
    command (positive turns right). ``t0`` is the time of the first sample (s).
    """

    v: np.ndarray
    r: np.ndarray
    role: str = "novice"
    manoeuvre: str = "unknown"
    source: str = "synthetic"
    created: str = field(default_factory=_now_iso)
    t0: float = 0.0

    def __post_init__(self) -> None:
        self.v = _check_series("v", self.v)
        self.r = _check_series("r", self.r)
        if self.v.shape != self.r.shape:
            raise FormatError(f"v and r differ in length ({self.v.size} vs {self.r.size})")
        if self.v.size == 0:
            raise FormatError("a take needs at least one sample")
        if self.role not in ROLES:
            raise FormatError(f"role must be one of {ROLES}, got {self.role!r}")
        if self.source not in SOURCES:
            raise FormatError(f"source must be one of {SOURCES}, got {self.source!r}")

    def __len__(self) -> int:
        return int(self.v.size)

    @property
    def t(self) -> np.ndarray:
        """Sample times (s)."""
        return self.t0 + DT_S * np.arange(len(self))

    def as_array(self) -> np.ndarray:
        """Commands as an array of shape (N, 2): columns v, r."""
        return np.stack([self.v, self.r], axis=1)

    def metadata(self) -> dict:
        return {
            "role": self.role,
            "manoeuvre": self.manoeuvre,
            "source": self.source,
            "created": self.created,
        }


@dataclass
class Pair:
    """A novice take and an expert take of the same manoeuvre, aligned in time."""

    novice: Take
    expert: Take

    def __post_init__(self) -> None:
        if len(self.novice) != len(self.expert):
            raise FormatError(
                f"novice and expert takes differ in length ({len(self.novice)} vs "
                f"{len(self.expert)}); a pair must be aligned sample by sample"
            )
        if self.novice.role != "novice" or self.expert.role != "expert":
            raise FormatError("a pair needs a novice take and an expert take, in that order")

    def __len__(self) -> int:
        return len(self.novice)

    @property
    def manoeuvre(self) -> str:
        return self.novice.manoeuvre

    @property
    def source(self) -> str:
        return self.novice.source

    @property
    def t(self) -> np.ndarray:
        return self.novice.t

    @classmethod
    def from_arrays(
        cls,
        novice: np.ndarray,
        expert: np.ndarray,
        manoeuvre: str = "unknown",
        source: str = "synthetic",
        t0: float = 0.0,
    ) -> Pair:
        """Build a pair from two (N, 2) arrays of (v, r)."""
        novice = np.asarray(novice, dtype=np.float64)
        expert = np.asarray(expert, dtype=np.float64)
        created = _now_iso()
        return cls(
            Take(novice[:, 0], novice[:, 1], "novice", manoeuvre, source, created, t0),
            Take(expert[:, 0], expert[:, 1], "expert", manoeuvre, source, created, t0),
        )


def _read_rows(path: Path, header: tuple[str, ...]) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such CSV file: {path}")
    with path.open(newline="") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise FormatError(f"{path}: empty file, expected header {','.join(header)}")
    got = tuple(c.strip() for c in next(csv.reader([lines[0]])))
    if got != header:
        raise FormatError(f"{path}: header is {','.join(got)!r}, expected {','.join(header)!r}")
    rows = []
    for lineno, row in enumerate(csv.reader(lines[1:]), start=2):
        if len(row) != len(header):
            raise FormatError(f"{path}: row {lineno} has {len(row)} fields, expected {len(header)}")
        try:
            vals = [float(c) for c in row]
        except ValueError as exc:
            raise FormatError(f"{path}: row {lineno}: {exc}") from None
        if not all(math.isfinite(x) for x in vals):
            raise FormatError(f"{path}: row {lineno} has a non-finite value")
        rows.append(vals)
    if not rows:
        raise FormatError(f"{path}: no data rows")
    data = np.asarray(rows, dtype=np.float64)
    t = data[:, 0]
    if t.size > 1:
        steps = np.diff(t)
        bad = np.flatnonzero(np.abs(steps - DT_S) > 1e-4)
        if bad.size:
            i = int(bad[0])
            raise FormatError(
                f"{path}: time step {steps[i]:.6g} s between rows {i + 2} and {i + 3}; "
                f"expected a constant {DT_S} s (200 Hz)"
            )
    return data


def _read_sidecar(path: Path) -> dict:
    side = Path(str(path) + ".json")
    if side.is_file():
        try:
            return json.loads(side.read_text())
        except json.JSONDecodeError as exc:
            raise FormatError(f"{side}: invalid JSON metadata: {exc}") from None
    return {}


def _fmt(x: float) -> str:
    return f"{x:.9g}"


def read_pair_csv(path: str | Path) -> Pair:
    """Read a pair CSV (header ``t,novice_v,novice_r,expert_v,expert_r``)."""
    path = Path(path)
    data = _read_rows(path, PAIR_HEADER)
    meta = _read_sidecar(path)
    manoeuvre = str(meta.get("manoeuvre", path.stem))
    source = str(meta.get("source", "human"))
    created = str(meta.get("created", _now_iso()))
    t0 = float(data[0, 0])
    try:
        return Pair(
            Take(data[:, 1], data[:, 2], "novice", manoeuvre, source, created, t0),
            Take(data[:, 3], data[:, 4], "expert", manoeuvre, source, created, t0),
        )
    except FormatError as exc:
        raise FormatError(f"{path}: {exc}") from None


def write_pair_csv(pair: Pair, path: str | Path, sidecar: bool = True) -> Path:
    """Write a pair CSV (times from 0) and, by default, its JSON metadata side-car."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = DT_S * np.arange(len(pair))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(PAIR_HEADER)
        for i in range(len(pair)):
            w.writerow(
                [
                    _fmt(round(t[i], 6)),
                    _fmt(pair.novice.v[i]),
                    _fmt(pair.novice.r[i]),
                    _fmt(pair.expert.v[i]),
                    _fmt(pair.expert.r[i]),
                ]
            )
    if sidecar:
        meta = {
            "manoeuvre": pair.manoeuvre,
            "source": pair.source,
            "created": pair.novice.created,
            "sample_rate_hz": SAMPLE_RATE_HZ,
            "samples": len(pair),
        }
        Path(str(path) + ".json").write_text(json.dumps(meta, indent=2) + "\n")
    return path


def read_command_csv(path: str | Path) -> Take:
    """Read a command CSV (header ``t,v,r``) as a novice take; keeps the file's t0."""
    path = Path(path)
    data = _read_rows(path, COMMAND_HEADER)
    meta = _read_sidecar(path)
    try:
        return Take(
            data[:, 1],
            data[:, 2],
            role=str(meta.get("role", "novice")),
            manoeuvre=str(meta.get("manoeuvre", path.stem)),
            source=str(meta.get("source", "human")),
            created=str(meta.get("created", _now_iso())),
            t0=float(data[0, 0]),
        )
    except FormatError as exc:
        raise FormatError(f"{path}: {exc}") from None


def write_command_csv(
    take: Take | np.ndarray, path: str | Path, t: np.ndarray | None = None
) -> Path:
    """Write a command CSV. ``take`` is a Take or an (N, 2) array; ``t`` overrides times."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(take, Take):
        arr = take.as_array()
        times = take.t if t is None else np.asarray(t, dtype=np.float64)
    else:
        arr = np.asarray(take, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise FormatError(f"expected an (N, 2) array of (v, r), got shape {arr.shape}")
        times = DT_S * np.arange(arr.shape[0]) if t is None else np.asarray(t, dtype=np.float64)
    if times.shape[0] != arr.shape[0]:
        raise FormatError("times and commands differ in length")
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COMMAND_HEADER)
        for i in range(arr.shape[0]):
            w.writerow([_fmt(round(float(times[i]), 6)), _fmt(arr[i, 0]), _fmt(arr[i, 1])])
    return path


def collect_pair_files(items: list[str | Path]) -> list[Path]:
    """Expand directories (their ``*.csv``, sorted) and files into a list of pair CSV paths."""
    out: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            out.extend(sorted(q for q in p.glob("*.csv")))
        elif p.is_file():
            out.append(p)
        else:
            raise FileNotFoundError(f"no such pair file or directory: {p}")
    if not out:
        raise FileNotFoundError(f"no pair CSV files found in {', '.join(map(str, items))}")
    return out
