"""Augmented Random Search (Mania, Guy and Recht 2018), version V1-t, minimising a cost.

The "policy" here is a constant parameter vector θ (the log Bézier weights of one cell), so
there is no state to normalise and V2-t reduces to V1-t. One iteration:

1. draw N directions δ_k ~ N(0, I);
2. evaluate the cost J at θ + ν δ_k and θ − ν δ_k (2N rollouts, run in parallel);
3. keep the b directions with the best (lowest) min(J⁺_k, J⁻_k);
4. θ ← θ − α / (b σ_J) Σ_top (J⁺_k − J⁻_k) δ_k, σ_J the standard deviation of the 2b costs
   kept (reward = −J, so this is ARS's ascent step on the reward).

Every evaluated point has a cost from a deterministic simulation, so the optimiser also keeps
the best point seen (``best_theta``); the learner ships that one.

Example::

    >>> opt = ARS(ARSConfig(), theta0=np.zeros(16), j0=cost(np.zeros(16)))
    >>> for it in range(10):
    ...     opt.step(lambda thetas: [cost(t) for t in thetas], np.random.default_rng(it))
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class ARSConfig:
    """Hyper-parameters: N directions, top b, step α, exploration noise ν (units of θ)."""

    n_directions: int = 4
    top_b: int = 2
    step: float = 0.15
    noise: float = 0.2

    def __post_init__(self) -> None:
        if not 1 <= self.top_b <= self.n_directions:
            raise ValueError("need 1 <= top_b <= n_directions")
        if self.step <= 0 or self.noise <= 0:
            raise ValueError("step and noise must be positive")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class ARS:
    """ARS state for one problem; serialisable with :meth:`to_dict` for checkpoints."""

    config: ARSConfig
    theta0: np.ndarray
    j0: float
    theta: np.ndarray = field(init=False)
    best_theta: np.ndarray = field(init=False)
    best_j: float = field(init=False)
    iteration: int = 0
    history: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.theta0 = np.asarray(self.theta0, dtype=float).copy()
        self.theta = self.theta0.copy()
        self.best_theta = self.theta0.copy()
        self.best_j = float(self.j0)

    def directions(self, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal((self.config.n_directions, self.theta.size))

    def step(
        self, evaluate: Callable[[Sequence[np.ndarray]], Sequence[float]], rng: np.random.Generator
    ) -> dict:
        """One ARS iteration; ``evaluate`` maps a list of θ to their costs J."""
        cfg = self.config
        deltas = self.directions(rng)
        points = []
        for d in deltas:
            points.append(self.theta + cfg.noise * d)
            points.append(self.theta - cfg.noise * d)
        costs = np.asarray(evaluate(points), dtype=float)
        j_plus, j_minus = costs[0::2], costs[1::2]
        for p, c in zip(points, costs):
            if np.isfinite(c) and c < self.best_j:
                self.best_j, self.best_theta = float(c), p.copy()
        order = np.argsort(np.minimum(j_plus, j_minus))[: cfg.top_b]
        kept = np.concatenate([j_plus[order], j_minus[order]])
        sigma = float(np.std(kept))
        if sigma < 1e-12:
            sigma = 1.0
        grad = ((j_plus[order] - j_minus[order])[:, None] * deltas[order]).sum(axis=0)
        self.theta = self.theta - cfg.step / (cfg.top_b * sigma) * grad
        self.iteration += 1
        rec = {
            "iteration": self.iteration,
            "j_min": float(costs.min()),
            "j_mean": float(costs.mean()),
            "best_j": self.best_j,
            "sigma": sigma,
        }
        self.history.append(rec)
        return rec

    def to_dict(self) -> dict:
        return {
            "config": self.config.as_dict(),
            "theta0": self.theta0.tolist(),
            "j0": self.j0,
            "theta": self.theta.tolist(),
            "best_theta": self.best_theta.tolist(),
            "best_j": self.best_j,
            "iteration": self.iteration,
            "history": self.history,
        }

    @classmethod
    def from_dict(cls, d: dict) -> ARS:
        opt = cls(ARSConfig(**d["config"]), np.asarray(d["theta0"]), float(d["j0"]))
        opt.theta = np.asarray(d["theta"], dtype=float)
        opt.best_theta = np.asarray(d["best_theta"], dtype=float)
        opt.best_j = float(d["best_j"])
        opt.iteration = int(d["iteration"])
        opt.history = list(d["history"])
        return opt
