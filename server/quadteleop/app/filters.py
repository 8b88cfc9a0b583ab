"""The loop's command filter: one registry of modes, switches and model swaps between ticks.

Modes (:data:`MODES`): ``off`` (:class:`PassThrough`), ``smoother`` (the nav2-style
:class:`RateLimiter` with its defaults) and ``learned`` (a :class:`StreamingFilter` on the
active model). A new filter never jumps in cold: it is first warmed with the last 1.25 s of
raw input (amortised, :data:`WARM_PER_TICK` extra steps per tick, so no tick does 250 network
runs), then the output crossfades from the old filter to the new over :data:`FADE_S`.

Example::

    >>> af = ActiveFilter("off")
    >>> af.step(0.5, 0.0)
    (0.5, 0.0)
    >>> af.request("smoother")
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from quadteleop.filter import PassThrough, RateLimiter, StreamingFilter
from quadteleop.filter.bank import WINDOW

DT = 0.005
#: extra warm-up steps of a pending filter per tick (amortises the 250-sample warm-up)
WARM_PER_TICK = 25
#: crossfade from the old filter's output to the new one's (s)
FADE_S = 0.2

#: mode → (factory(learned_runner), note); the learned factory needs a loaded model
MODES: dict[str, tuple[Callable[..., object], str]] = {
    "off": (lambda model: PassThrough(), "no filter: the raw command goes to the gait"),
    "smoother": (lambda model: RateLimiter(),
                 "nav2-style rate limiter: accel 1.25 (v) / 4.0 (r) per s, decel 2.5 / 4.0"),
    "learned": (lambda model: model() if model is not None else None,
                "the learned filter bank weighted by the CNN (the paper's filter)"),
}


class ActiveFilter:
    """The filter the loop runs, with warm, crossfaded switches.

    ``learned_factory`` builds a fresh :class:`StreamingFilter` of the active model (or is
    None until a model is loaded).
    """

    def __init__(self, mode: str = "off", learned_factory: Callable[[], StreamingFilter] | None = None,
                 model_version: str | None = None) -> None:
        self._factory = learned_factory
        self.model_version = model_version
        self.history: deque[tuple[float, float]] = deque(maxlen=WINDOW)
        self.mode = "off"
        self.current = PassThrough()
        self._pending: tuple | None = None
        self._fade_from: object | None = None
        self._fade_left = 0
        self._fade_n = max(1, round(FADE_S / DT))
        if mode != "off":
            new = self._make(mode)
            if new is None:
                raise ValueError(f"filter mode {mode!r} needs a model")
            self.current, self.mode = new, mode

    def _make(self, mode: str, factory=None):
        if mode not in MODES:
            raise ValueError(f"unknown filter mode {mode!r}: {', '.join(MODES)}")
        return MODES[mode][0](factory or self._factory)

    @property
    def switching(self) -> bool:
        return self._pending is not None or self._fade_left > 0

    def request(self, mode: str, learned_factory=None, model_version: str | None = None) -> None:
        """Switch to ``mode`` (and, for ``learned``, a new model) over the next ticks."""
        factory = learned_factory or self._factory
        new = self._make(mode, factory)
        if new is None:
            raise ValueError("no learned model is loaded")
        new.reset()
        backlog = deque(self.history)
        self._pending = (mode, new, backlog, model_version, factory)

    def set_model(self, learned_factory: Callable[[], StreamingFilter], version: str) -> None:
        """A new learned model: swapped in (warm, crossfaded) if ``learned`` runs, else kept."""
        if self.mode == "learned" or (self._pending and self._pending[0] == "learned"):
            self.request("learned", learned_factory, version)
        else:
            self._factory, self.model_version = learned_factory, version

    def reset(self) -> None:
        """Forget everything (e-stop, fall, reset): the current filter starts afresh, cold."""
        self.current.reset()
        self.history.clear()
        self._fade_from, self._fade_left = None, 0
        if self._pending is not None:  # a pending switch completes at once, cold
            mode, new, _backlog, version, factory = self._pending
            self._adopt(mode, new, version, factory)

    def _adopt(self, mode, new, version, factory) -> None:
        self.current, self.mode = new, mode
        if mode == "learned":
            self._factory = factory
            if version is not None:
                self.model_version = version
        self._pending = None

    def step(self, v: float, r: float) -> tuple[float, float]:
        """One tick: the filtered command for the raw (v, r)."""
        self.history.append((v, r))
        out = self.current.step(v, r)
        if self._pending is not None:
            mode, new, backlog, version, factory = self._pending
            backlog.append((v, r))
            for _ in range(min(WARM_PER_TICK, len(backlog))):
                bv, br = backlog.popleft()
                new_out = new.step(bv, br)
            if not backlog:  # caught up with the live input: fade over to it
                self._fade_from = self.current
                self._fade_left = self._fade_n
                self._adopt(mode, new, version, factory)
                return self._blend(out, new_out)
            return out
        if self._fade_left > 0:
            old = self._fade_from.step(v, r)
            return self._blend(old, out)
        return out

    def _blend(self, old: tuple[float, float], new: tuple[float, float]) -> tuple[float, float]:
        a = self._fade_left / self._fade_n  # weight of the old filter
        self._fade_left -= 1
        if self._fade_left <= 0:
            self._fade_from = None
        return (a * old[0] + (1 - a) * new[0], a * old[1] + (1 - a) * new[1])
