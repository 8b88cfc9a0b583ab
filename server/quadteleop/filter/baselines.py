"""Classic command smoothers, with the same step/reset protocol as the learned filter.

* :class:`PassThrough` -- the filter "off";
* :class:`LowPassFilter` -- first-order low-pass, time constant ``tau_s``;
* :class:`RateLimiter` -- velocity and acceleration limits per channel in the
  manner of nav2's ``velocity_smoother``: the command is clamped to
  ``max_velocity``, and its rate of change to ``max_accel`` while its magnitude
  grows and ``max_decel`` while it shrinks or changes sign (normalised units per
  second); optionally both channels are slowed together so the (v, r) direction
  is kept (nav2's ``scale_velocities``).

The least-squares FIR "standard filter" of the paper is a trained model
(``arch="linear"`` in :func:`quadteleop.filter.train_filter`).

All run at 200 Hz (``dt_s = 0.005``); the first command after construction or
``reset()`` starts the state at that command.
"""

from __future__ import annotations

import math

from ..demos.formats import DT_S


def _check(v: float, r: float) -> None:
    if not (math.isfinite(v) and math.isfinite(r)):
        raise ValueError(f"non-finite command (v={v!r}, r={r!r}); commands must be finite")


def _clamp(x: float) -> float:
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


class PassThrough:
    """No filtering (outputs clamped to [-1, 1])."""

    def step(self, v: float, r: float) -> tuple[float, float]:
        _check(v, r)
        return _clamp(float(v)), _clamp(float(r))

    def reset(self) -> None:
        pass


class LowPassFilter:
    """First-order low-pass ``y += a (x - y)``, ``a = 1 - exp(-dt/tau)``, per channel."""

    def __init__(self, tau_s: float = 0.2, dt_s: float = DT_S) -> None:
        if not tau_s > 0:
            raise ValueError("tau_s must be positive")
        self.tau_s = float(tau_s)
        self.alpha = 1.0 - math.exp(-dt_s / self.tau_s)
        self._y: list[float] | None = None

    def reset(self) -> None:
        self._y = None

    def step(self, v: float, r: float) -> tuple[float, float]:
        _check(v, r)
        if self._y is None:
            self._y = [float(v), float(r)]
        else:
            a = self.alpha
            self._y[0] += a * (v - self._y[0])
            self._y[1] += a * (r - self._y[1])
        return _clamp(self._y[0]), _clamp(self._y[1])


class RateLimiter:
    """nav2-style velocity smoother on (v, r): value and rate limits per channel.

    ``max_velocity``: bound on |command|; ``max_accel``: bound on the rate while
    |command| grows (units/s); ``max_decel``: bound on the rate while it shrinks or
    changes sign (units/s); ``synchronise``: scale both channels' steps by the
    same factor so the direction of (v, r) changes is kept.
    """

    def __init__(
        self,
        max_velocity: tuple[float, float] = (1.0, 1.0),
        max_accel: tuple[float, float] = (1.25, 4.0),
        max_decel: tuple[float, float] = (2.5, 4.0),
        synchronise: bool = False,
        dt_s: float = DT_S,
    ) -> None:
        for name, val in (
            ("max_velocity", max_velocity),
            ("max_accel", max_accel),
            ("max_decel", max_decel),
        ):
            if len(val) != 2 or min(val) <= 0:
                raise ValueError(f"{name} must be two positive numbers")
        self.max_velocity = tuple(float(x) for x in max_velocity)
        self.max_accel = tuple(float(x) for x in max_accel)
        self.max_decel = tuple(float(x) for x in max_decel)
        self.synchronise = synchronise
        self.dt_s = dt_s
        self._y: list[float] | None = None

    def reset(self) -> None:
        self._y = None

    def step(self, v: float, r: float) -> tuple[float, float]:
        _check(v, r)
        target = [max(-m, min(m, float(x))) for x, m in zip((v, r), self.max_velocity)]
        if self._y is None:
            self._y = target
            return _clamp(target[0]), _clamp(target[1])
        steps, limits = [], []
        for i in range(2):
            cur, tgt = self._y[i], target[i]
            grows = abs(tgt) >= abs(cur) and cur * tgt >= 0.0
            lim = (self.max_accel[i] if grows else self.max_decel[i]) * self.dt_s
            steps.append(tgt - cur)
            limits.append(lim)
        if self.synchronise:
            eta = 1.0
            for d, lim in zip(steps, limits):
                if abs(d) > lim:
                    eta = min(eta, lim / abs(d))
            steps = [d * eta for d in steps]
        else:
            steps = [max(-lim, min(lim, d)) for d, lim in zip(steps, limits)]
        self._y = [self._y[0] + steps[0], self._y[1] + steps[1]]
        return _clamp(self._y[0]), _clamp(self._y[1])
