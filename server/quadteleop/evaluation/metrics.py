"""Per-run stability and responsiveness metrics (definitions in docs/evaluation.md).

All measured from the manoeuvre's event ``t_event_s`` to the end of the run (the lead-in is
left out, except for the fall, which counts whenever it happens):

* ``fell`` / ``fall_time_s``: the backend's fall rule (|roll| or |pitch| > 0.6 rad, or base
  below 0.12 m); time since the event (negative: during the lead-in).
* ``peak_roll_rad`` / ``peak_pitch_rad``: max |roll| / |pitch|; ``rms_roll_rad`` /
  ``rms_pitch_rad``: RMS about zero.
* ``peak_torque_nm``: max |τ| over the 12 motors (applied, after the 7 N m limit);
  ``torque_saturation``: fraction of ticks with any motor at the limit.
* ``peak_accel_mps2``: max norm of the base's linear acceleration (world), from the velocity
  difference over one tick, averaged over :data:`ACCEL_SMOOTH_S` (4 ticks) to drop
  single-tick contact spikes.
* ``slip_m``: total sliding distance of the feet in stance (horizontal speed of the contact
  point of a foot that was on the ground this tick and the one before × dt, summed over
  feet; the touch-down tick is left out, the hooked Bézier swing lands moving backwards).
* ``time_to_target_s``: seconds from the (last) event until the body reaches the manoeuvre's target
  (see :func:`time_to_target`); ``None`` if it never does.
* ``cmd_distance``: mean Euclidean distance, in normalised units, between the command that
  reached the gait controller and the expert's command (when the case has an expert).
"""

from __future__ import annotations

import numpy as np

from quadteleop.gait.controller import GAIT_FREQUENCY

#: Centred moving-average window for speeds and yaw rates: one trot cycle (s).
SPEED_SMOOTH_S = 1.0 / GAIT_FREQUENCY
#: Averaging window of the body acceleration (s).
ACCEL_SMOOTH_S = 0.02
#: Fraction of the target speed that counts as "reached"; halt: below (1 - this) of the start.
REACH_FRACTION = 0.9


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (edges: over the samples that exist)."""
    x = np.asarray(x, dtype=float)
    if n <= 1 or x.size == 0:
        return x.copy()
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(x.size)
    lo = np.clip(idx - n // 2, 0, x.size)
    hi = np.clip(idx - n // 2 + n, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _first(mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def time_to_target(
    manoeuvre: str,
    t: np.ndarray,
    forward: np.ndarray,
    yaw_rate: np.ndarray,
    ref_speed: float,
    ref_yaw_rate: float,
    start_speed: float,
) -> float | None:
    """Seconds from ``t[0]`` (the event) until the body reaches the manoeuvre's target.

    ``forward`` / ``yaw_rate`` are already smoothed (m/s, rad/s z-up); ``ref_speed`` /
    ``ref_yaw_rate`` are what the gait attains in steady state on the target command.

    * ``to_max`` and ``mixture``: forward speed ≥ 90 % of ``ref_speed``;
    * ``reversal``: forward speed ≥ 90 % of ``ref_speed`` *and* the yaw rate turned to
      the new side at ≥ 90 % of ``ref_yaw_rate`` (both at the same time);
    * ``halt``: forward speed within 10 % of ``start_speed`` of zero.
    """
    f = REACH_FRACTION
    if manoeuvre == "halt":
        k = _first(np.abs(forward) <= (1.0 - f) * abs(start_speed))
    elif manoeuvre == "reversal":
        ok_v = forward * np.sign(ref_speed) >= f * abs(ref_speed)
        ok_w = yaw_rate * np.sign(ref_yaw_rate) >= f * abs(ref_yaw_rate)
        k = _first(ok_v & ok_w)
    else:
        if abs(ref_speed) < 1e-6:
            return None
        k = _first(forward * np.sign(ref_speed) >= f * abs(ref_speed))
    return None if k is None else float(t[k] - t[0])


def run_metrics(series: dict, case_info: dict, ref: dict | None, dt: float) -> dict:
    """Metrics of one run from its per-tick ``series`` (see :mod:`.runner`).

    Measured from the event on; a run that fell before the event (in the lead-in) is
    measured from its fall, so its peaks show the fall instead of being empty.
    """
    t = np.asarray(series["t"])
    k0 = int(round(case_info["t_event_s"] / dt))
    fall = series["fall_index"]
    s = slice(k0 if fall is None else min(k0, fall), None)
    roll = np.abs(np.asarray(series["roll"])[s])
    pitch = np.abs(np.asarray(series["pitch"])[s])
    fwd = moving_average(series["forward"], int(round(SPEED_SMOOTH_S / dt)))
    yaw = moving_average(series["yaw_rate"], int(round(SPEED_SMOOTH_S / dt)))
    vel = np.asarray(series["lin_vel"])
    acc = np.linalg.norm(np.diff(vel, axis=0), axis=1) / dt if len(vel) > 1 else np.zeros(1)
    acc = moving_average(np.concatenate([[0.0], acc]), int(round(ACCEL_SMOOTH_S / dt)))
    tau = np.asarray(series["peak_torque"])
    out = {
        "fell": series["fall_index"] is not None,
        "fall_time_s": (
            None if series["fall_index"] is None else float((series["fall_index"] - k0) * dt)
        ),
        "peak_roll_rad": float(roll.max()) if roll.size else float("nan"),
        "peak_pitch_rad": float(pitch.max()) if pitch.size else float("nan"),
        "rms_roll_rad": float(np.sqrt(np.mean(roll**2))) if roll.size else float("nan"),
        "rms_pitch_rad": float(np.sqrt(np.mean(pitch**2))) if pitch.size else float("nan"),
        "peak_torque_nm": float(tau[s].max()) if tau[s].size else float("nan"),
        "torque_saturation": float(np.mean(np.asarray(series["saturated"])[s])),
        "peak_accel_mps2": float(acc[s].max()) if acc[s].size else float("nan"),
        "slip_m": float(np.sum(np.asarray(series["slip"])[s]) * dt),
        "time_to_target_s": None,
        "cmd_distance": None,
    }
    if ref is not None and not out["fell"]:
        # measured from the last stick move (a mixture has several; the paper's cases one)
        k1 = int(round(case_info.get("t_last_event_s", case_info["t_event_s"]) / dt))
        raw_fwd = np.asarray(series["forward"])
        n_cyc = int(round(SPEED_SMOOTH_S / dt))
        start_speed = float(np.mean(raw_fwd[max(0, k1 - n_cyc) : k1])) if k1 > 0 else 0.0
        kind = case_info["manoeuvre"]
        if kind == "mixture":
            kind = "halt" if tuple(case_info["target"]) == (0.0, 0.0) else "to_max"
        out["time_to_target_s"] = time_to_target(
            kind,
            t[k1:],
            fwd[k1:],
            yaw[k1:],
            ref["forward_speed"],
            ref["yaw_rate"],
            start_speed,
        )
    if series.get("expert_cmd") is not None:
        d = np.asarray(series["cmd_out"])[s] - np.asarray(series["expert_cmd"])[s]
        out["cmd_distance"] = float(np.mean(np.linalg.norm(d, axis=1)))
    return out
