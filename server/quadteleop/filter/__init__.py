"""The learned command filter (paper sections III-IV) and its baselines.

Protocol -- every command filter (learned or classic) is a ``CommandFilter``::

    class CommandFilter(Protocol):
        def step(self, v: float, r: float) -> tuple[float, float]: ...
        def reset(self) -> None: ...

``step`` takes the operator's command (v̂, r̂), normalised to [-1, 1] (v > 0
forward, r > 0 turns right), once per control tick at 200 Hz (dt = 0.005 s), and
returns the filtered (v, r), clamped to [-1, 1]. It does no I/O. A non-finite
input raises ``ValueError``. ``reset()`` forgets the history; the next command
then counts as having been held for the whole window (start-up padding).

Implementations: :class:`StreamingFilter` (a trained model, ``.pt`` or
``.onnx``), :class:`LowPassFilter`, :class:`RateLimiter` (nav2-style),
:class:`PassThrough`. :func:`load_filter` builds any of them from a path or name.

Training: :func:`train_filter` (the dashboard's retrain button and
``quadteleop filter train`` call it).

Example::

    >>> from quadteleop.filter import load_filter
    >>> f = load_filter("default")          # models/filter/default.pt
    >>> f.step(1.0, 0.0)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol, runtime_checkable

from .bank import MA_WINDOWS, N_BANK, SCALES, WINDOW, IncrementalBank, bank_matrix, bank_outputs
from .baselines import LowPassFilter, PassThrough, RateLimiter
from .model_io import ModelFileError
from .streaming import StreamingFilter, full_window_outputs, run_filter
from .train import TrainResult, evaluate, train_filter

#: The shipped default model (repository ``models/filter/``).
DEFAULT_MODEL = Path(__file__).resolve().parents[3] / "models" / "filter" / "default.pt"


@runtime_checkable
class CommandFilter(Protocol):
    """Anything with ``step(v, r) -> (v, r)`` and ``reset()`` (see the module docstring)."""

    def step(self, v: float, r: float) -> tuple[float, float]: ...

    def reset(self) -> None: ...


def load_filter(path_or_name: str | os.PathLike, backend: str = "auto") -> CommandFilter:
    """A command filter from a model path or a name.

    Names: ``"off"`` / ``"none"`` (pass-through), ``"lowpass"`` or ``"lowpass:TAU_S"``,
    ``"ratelimit"`` (nav2-style defaults), ``"default"`` / ``"learned"`` (the shipped
    model, or ``$QUADTELEOP_FILTER_MODEL``). Anything else is a ``.pt``/``.onnx`` path.
    """
    name = str(path_or_name)
    key = name.lower()
    if key in ("off", "none", "passthrough"):
        return PassThrough()
    if key == "lowpass" or key.startswith("lowpass:"):
        tau = float(key.split(":", 1)[1]) if ":" in key else 0.2
        return LowPassFilter(tau)
    if key in ("ratelimit", "rate_limiter", "ratelimiter"):
        return RateLimiter()
    if key in ("default", "learned"):
        path = Path(os.environ.get("QUADTELEOP_FILTER_MODEL", DEFAULT_MODEL))
        return StreamingFilter.from_file(path, backend=backend)
    return StreamingFilter.from_file(Path(name), backend=backend)


__all__ = [
    "DEFAULT_MODEL",
    "MA_WINDOWS",
    "N_BANK",
    "SCALES",
    "WINDOW",
    "CommandFilter",
    "IncrementalBank",
    "LowPassFilter",
    "ModelFileError",
    "PassThrough",
    "RateLimiter",
    "StreamingFilter",
    "TrainResult",
    "bank_matrix",
    "bank_outputs",
    "evaluate",
    "full_window_outputs",
    "load_filter",
    "run_filter",
    "train_filter",
]
