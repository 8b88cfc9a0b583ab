"""The trajectory objective J: one simulated rollout of a cell's Bézier weights → a cost.

Rollout (:class:`RolloutSpec`): pybullet backend reset, ``stand_seconds`` = 0.5 s of
standing, then ``walk_seconds`` = 3.2 s at the cell's constant command (v̂, r̂), through the
same :func:`quadteleop.sim.walk.run_walk` and :class:`~quadteleop.gait.controller.GaitController`
that ``quadteleop walk`` uses, with the stride/turn calibration of the base library
(``models/gait/unit.json``) held fixed. The first ``skip_seconds`` = 2 s of walking (the
start-up transient; ``quadteleop walk`` also measures from 2 s on) do not count; the remaining
T = 240 control steps (5 ms, 1.2 s = 3 trot cycles) do.

Paper's cost (section II-C), reported as ``j_paper``::

    J_paper = Σ_t ( E_t + 0.1 |φ_t| + 0.05 |ψ_t| )

E_t the motor energy Σ|ω τ| Δt of control step t (J), φ roll and ψ pitch (rad).

The cost ARS minimises (``j``) differs in three documented ways:

* **tilt weight** ``tilt_gain`` (default 500) and pitch weight 0.2 (paper 0.05): E_t is
  ≈ 0.15–0.3 J per step while 0.1|φ| ≈ 0.001, so J_paper is in effect energy alone and does
  not buy the rocking reduction the paper reports. The tilt terms are multiplied by
  ``tilt_gain`` so that they weigh as much as the energy, and pitch, the harder of the two to
  reduce, weighs twice roll (see docs/gaitlearn.md for the comparison runs);
* **tilt about the mean**: |φ_t − φ̄| and |ψ_t − ψ̄| (φ̄, ψ̄ the means over the counted steps)
  when ``about_mean`` is True (default): rocking is the oscillation, a constant lean of the
  body is not (``about_mean=False`` gives the paper's absolute angles);
* **guards** the paper's cost lacks: a speed guard, ``speed_penalty · T · excess`` where
  ``excess = max(0, |v_meas − v_cmd| / |v_cmd| − speed_margin)`` (margin 0.15, inside the 25 %
  the issue allows), so that a shape which stalls or overshoots cannot win; and a fall
  penalty, ``fall_penalty · T · (2 − survived fraction)``, worse than any walking rollout.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from quadteleop.gait.commands import to_physical
from quadteleop.gait.controller import GaitController
from quadteleop.gait.library import GRID_R, GRID_V, N_WEIGHTS, TrajectoryLibrary
from quadteleop.robot.params import LEG_NAMES
from quadteleop.sim.walk import WalkTrace, run_walk

N_LEGS = len(LEG_NAMES)


@dataclass(frozen=True)
class RolloutSpec:
    """How one rollout is run and scored (times in s, weights dimensionless)."""

    stand_seconds: float = 0.5
    walk_seconds: float = 3.2
    skip_seconds: float = 2.0
    roll_weight: float = 0.1
    pitch_weight: float = 0.2
    tilt_gain: float = 500.0
    about_mean: bool = True
    speed_margin: float = 0.15
    speed_penalty: float = 10.0
    fall_penalty: float = 5.0

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RolloutSpec:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


#: The paper's cost as printed (tilt gain 1, pitch weight 0.05, absolute angles), with the guards.
PAPER_SPEC = RolloutSpec(pitch_weight=0.05, tilt_gain=1.0, about_mean=False)


def cell_library(weights: np.ndarray, meta: dict) -> TrajectoryLibrary:
    """A library whose every cell holds the (4, 6) ``weights``, with ``meta``'s gains."""
    w = np.broadcast_to(
        np.asarray(weights, dtype=float), (len(GRID_V), len(GRID_R), N_LEGS, N_WEIGHTS)
    )
    keep = {k: meta[k] for k in ("stride_gain", "turn_gain") if k in meta}
    return TrajectoryLibrary(w.copy(), meta={"name": "candidate", **keep})


def score_trace(tr: WalkTrace, v: float, r: float, spec: RolloutSpec, fell: bool) -> dict:
    """Cost and measurements of a rollout's walking trace (see the module docstring)."""
    dt = 0.005
    n_walk = round(spec.walk_seconds / dt)
    k0 = round(spec.skip_seconds / dt)
    t_count = n_walk - k0
    cmd = to_physical(v, r).speed_mps
    n = len(tr.t)
    seg = slice(k0, n)
    roll = np.asarray(tr.roll[seg])
    pitch = np.asarray(tr.pitch[seg])
    energy = np.asarray(tr.energy[seg])
    if fell or len(roll) < 10:
        survived = max(0, n - k0) / t_count
        j = spec.fall_penalty * t_count * (2.0 - min(1.0, survived))
        nan = float("nan")
        return {
            "j": float(j),
            "j_paper": nan,
            "energy": nan,
            "roll_amplitude": nan,
            "pitch_amplitude": nan,
            "speed": nan,
            "speed_cmd": cmd,
            "speed_error": nan,
            "fell": True,
        }
    j_paper = float(
        np.sum(energy + spec.roll_weight * np.abs(roll) + spec.pitch_weight * np.abs(pitch))
    )
    roll_d = roll - roll.mean() if spec.about_mean else roll
    pitch_d = pitch - pitch.mean() if spec.about_mean else pitch
    tilt = float(np.sum(spec.roll_weight * np.abs(roll_d) + spec.pitch_weight * np.abs(pitch_d)))
    speed = float(np.mean(tr.forward[seg]))
    err = abs(speed - cmd) / abs(cmd) if cmd != 0 else 0.0
    excess = max(0.0, err - spec.speed_margin)
    j = float(np.sum(energy)) + spec.tilt_gain * tilt + spec.speed_penalty * t_count * excess
    return {
        "j": j,
        "j_paper": j_paper,
        "energy": float(np.sum(energy)),
        "roll_amplitude": float(np.ptp(roll) / 2),
        "pitch_amplitude": float(np.ptp(pitch) / 2),
        "speed": speed,
        "speed_cmd": cmd,
        "speed_error": float(err),
        "fell": False,
    }


def rollout(
    weights: np.ndarray,
    v: float,
    r: float,
    spec: RolloutSpec,
    meta: dict,
    backend=None,
    trace: WalkTrace | None = None,
) -> dict:
    """Run one rollout of (4, 6) Bézier ``weights`` at cell (v̂, r̂); return :func:`score_trace`.

    ``weights=None`` runs the elliptic baseline instead (for reference costs).

    Example::

        >>> out = rollout(np.ones((4, 6)), 0.556, 0.111, RolloutSpec(), unit.meta)
        >>> out["j"], out["roll_amplitude"]
    """
    ctl = (
        GaitController("elliptic")
        if weights is None
        else GaitController(cell_library(weights, meta))
    )
    tr = trace if trace is not None else WalkTrace()
    out = run_walk(
        v,
        r,
        spec.walk_seconds,
        backend=backend,
        stand_seconds=spec.stand_seconds,
        controller=ctl,
        trace=tr,
    )
    return score_trace(tr, v, r, spec, out["fell"])
