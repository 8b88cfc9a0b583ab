"""The trajectory objective J: one simulated rollout of a cell's Bézier weights → a cost.

Rollout (:class:`RolloutSpec`): pybullet backend reset, ``stand_seconds`` = 0.5 s of
standing, then ``walk_seconds`` = 4.5 s at the cell's constant command (v̂, r̂), through the
same :func:`quadteleop.sim.walk.run_walk` and :class:`~quadteleop.gait.controller.GaitController`
that ``quadteleop walk`` uses, with the stride/turn calibration of the base library
(``models/gait/unit.json``) held fixed. The first ``skip_seconds`` = 2 s of walking (the
start-up transient; ``quadteleop walk`` also measures from 2 s on) do not count; the remaining
T = 500 control steps (5 ms, 2.5 s = 6 trot cycles) do.

Paper's cost (section II-C), reported as ``j_paper``::

    J_paper = Σ_t ( E_t + 0.1 |φ_t| + 0.05 |ψ_t| )

E_t the motor energy Σ|ω τ| Δt of control step t (J), φ roll and ψ pitch (rad).

The cost ARS minimises (``j``) is chosen by ``RolloutSpec.objective``:

* ``"relative"`` (default): the paper's three terms, each measured against the elliptic
  gait in the same cell and rollout (``ref``, the elliptic rollout's measurements)::

      J = T · ( 0.5 E/E_ell + 1.0 A_φ/A_φ,ell + 1.0 A_ψ/A_ψ,ell ) + guards

  A the rocking amplitude (half the peak-to-peak of roll or pitch over the counted steps),
  E the energy summed over them. Why not the paper's weights: E_t is ≈ 0.15–0.3 J per step
  while 0.1|φ| ≈ 0.001, so J_paper is in effect energy alone and does not buy the rocking
  reduction the paper reports; and the library is judged by the amplitude against the
  elliptic gait, cell by cell, so that is what each term measures. Normalising per cell
  gives slow cells, where the elliptic gait hardly rocks, the same say as fast ones.
* ``"tilt"`` (the previous default, kept for comparison): energy plus ``tilt_gain`` (500) ×
  (0.1 |φ_t − φ̄| + 0.2 |ψ_t − ψ̄|) summed over a 1.2 s count (``about_mean``: rocking is
  the oscillation, a constant lean is not).
* ``"paper"``: :data:`PAPER_SPEC`, the cost as printed (tilt gain 1, pitch weight 0.05,
  absolute angles), with the guards.

Guards the paper's cost lacks, in every objective: a speed guard,
``speed_penalty · T · excess`` where ``excess = max(0, |v_meas − v_cmd| / |v_cmd| −
speed_margin)`` (margin 0.15, inside the 25 % the issue allows), so that a shape which stalls
or overshoots cannot win, plus an optional wall past ``speed_wall`` = 0.20 (``wall_penalty``,
0 by default; 100 makes it ten times steeper than the soft term: it brings every cell within
20 %, at a price in rocking, docs/gaitlearn.md); and a fall penalty, ``fall_penalty · T · (2 − survived fraction)``,
worse than any walk near the commanded speed (a stalled walk, or a slow one against the
wall, can cost more: docs/gaitlearn.md).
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


OBJECTIVES = ("relative", "tilt", "paper")
#: Floor (rad) of the elliptic amplitudes a relative cost divides by.
MIN_REF_AMPLITUDE = 1e-3


@dataclass(frozen=True)
class RolloutSpec:
    """How one rollout is run and scored (times in s, weights dimensionless)."""

    stand_seconds: float = 0.5
    walk_seconds: float = 4.5
    skip_seconds: float = 2.0
    #: "relative" (default), "tilt" or "paper"; see the module docstring
    objective: str = "relative"
    energy_weight: float = 0.5
    roll_weight: float = 0.1
    pitch_weight: float = 0.2
    tilt_gain: float = 500.0
    about_mean: bool = True
    speed_margin: float = 0.15
    #: weights of the amplitude ratios in the "relative" objective
    roll_weight_rel: float = 1.0
    pitch_weight_rel: float = 1.0
    #: per counted step and unit of speed error past the margin
    speed_penalty: float = 10.0
    #: an optional steep wall on top of the margin: ``wall_penalty`` per counted step and unit
    #: of speed error past ``speed_wall`` (0.20, 5 points inside the 25 % the library is judged
    #: by); off by default (``learn-gaits --speed-wall-penalty 100`` turns it on)
    speed_wall: float = 0.20
    wall_penalty: float = 0.0
    fall_penalty: float = 5.0

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if not 0 <= self.skip_seconds < self.walk_seconds:
            raise ValueError("need 0 <= skip_seconds < walk_seconds")
        if not 0 <= self.speed_margin <= self.speed_wall:
            raise ValueError("need 0 <= speed_margin <= speed_wall")
        if not self.wall_penalty >= 0:
            raise ValueError(f"the speed wall penalty must be a number >= 0, got {self.wall_penalty}")

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> RolloutSpec:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


#: The paper's cost as printed (tilt gain 1, pitch weight 0.05, absolute angles), with the guards.
PAPER_SPEC = RolloutSpec(
    walk_seconds=3.2,
    objective="paper",
    pitch_weight=0.05,
    tilt_gain=1.0,
    about_mean=False,
    speed_penalty=10.0,
)
#: The previous default: energy plus 500 × the tilt about its mean, 1.2 s counted.
TILT_SPEC = RolloutSpec(walk_seconds=3.2, objective="tilt", speed_penalty=10.0)


def cell_library(weights: np.ndarray, meta: dict) -> TrajectoryLibrary:
    """A library whose every cell holds the (4, 6) ``weights``, with ``meta``'s gains."""
    w = np.broadcast_to(
        np.asarray(weights, dtype=float), (len(GRID_V), len(GRID_R), N_LEGS, N_WEIGHTS)
    )
    keep = {k: meta[k] for k in ("stride_gain", "turn_gain") if k in meta}
    return TrajectoryLibrary(w.copy(), meta={"name": "candidate", **keep})


def counted_steps(spec: RolloutSpec, dt: float = 0.005) -> int:
    """T: the number of control steps a rollout's cost counts."""
    return round(spec.walk_seconds / dt) - round(spec.skip_seconds / dt)


def _speed_guard(speed_error: float, spec: RolloutSpec) -> float:
    soft = spec.speed_penalty * max(0.0, speed_error - spec.speed_margin)
    wall = spec.wall_penalty * max(0.0, speed_error - spec.speed_wall)
    return counted_steps(spec) * (soft + wall)


def cost_against(result: dict, ref: dict, spec: RolloutSpec) -> float:
    """``j`` of a rollout ``result`` (a :func:`score_trace` dict) given the elliptic ``ref``.

    For the ``"relative"`` objective this is where ``j`` is computed (the learner runs the
    elliptic rollout first, then scores every candidate against it); a fall keeps its fall
    penalty; the other objectives need no reference and return ``result["j"]`` unchanged.
    """
    if spec.objective != "relative" or result["fell"]:
        return float(result["j"])

    def ratio(key: str, floor: float) -> float:
        base = ref.get(key)
        if base is None or not np.isfinite(base):
            raise ValueError(f"the elliptic reference has no finite {key!r} (did it fall?)")
        return result[key] / max(base, floor)

    core = (
        spec.energy_weight * ratio("energy", 1e-6)
        + spec.roll_weight_rel * ratio("roll_amplitude", MIN_REF_AMPLITUDE)
        + spec.pitch_weight_rel * ratio("pitch_amplitude", MIN_REF_AMPLITUDE)
    )
    return float(counted_steps(spec) * core) + _speed_guard(result["speed_error"], spec)


def score_trace(
    tr: WalkTrace, v: float, r: float, spec: RolloutSpec, fell: bool, ref: dict | None = None
) -> dict:
    """Cost and measurements of a rollout's walking trace (see the module docstring).

    ``ref``: the elliptic rollout's measurements in the same cell, needed by the
    ``"relative"`` objective; without it (the elliptic rollout itself) ``j`` is NaN.
    """
    k0 = round(spec.skip_seconds / 0.005)
    t_count = counted_steps(spec)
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
    out = {
        "j": float(np.sum(energy)) + spec.tilt_gain * tilt + _speed_guard(err, spec),
        "j_paper": j_paper,
        "energy": float(np.sum(energy)),
        "roll_amplitude": float(np.ptp(roll) / 2),
        "pitch_amplitude": float(np.ptp(pitch) / 2),
        "speed": speed,
        "speed_cmd": cmd,
        "speed_error": float(err),
        "fell": False,
    }
    if spec.objective == "relative":
        out["j"] = float("nan") if ref is None else cost_against(out, ref, spec)
    return out


def rollout(
    weights: np.ndarray,
    v: float,
    r: float,
    spec: RolloutSpec,
    meta: dict,
    backend=None,
    trace: WalkTrace | None = None,
    ref: dict | None = None,
) -> dict:
    """Run one rollout of (4, 6) Bézier ``weights`` at cell (v̂, r̂); return :func:`score_trace`.

    ``weights=None`` runs the elliptic baseline instead (for reference costs); ``ref`` is the
    elliptic rollout's result, which the ``"relative"`` objective measures against.

    Example::

        >>> ell = rollout(None, 0.556, 0.111, RolloutSpec(), unit.meta)
        >>> out = rollout(np.ones((4, 6)), 0.556, 0.111, RolloutSpec(), unit.meta, ref=ell)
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
    return score_trace(tr, v, r, spec, out["fell"], ref)
