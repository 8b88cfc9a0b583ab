"""The learned filter against the classic smoother at several rate limits (a Pareto study).

One smoother setting is one point on a trade-off: faster limits reach the target sooner and
rock the body more. The fair question for "at least as stable and faster" is therefore: at the
rate limits where the smoother becomes as stable as the learned filter, how long does it take
to reach the target? :func:`smoother_sweep` runs the suite once for the learned filter and once
per ``scale`` of the smoother's rate limits (``RateLimiter`` defaults × scale) and reports per
setting the mean peak roll and pitch over all cases, the falls, and the mean time to 90 % of
the target speed over the cases with a moving target (to_max, reversal).
"""

from __future__ import annotations

import numpy as np

from .runner import run_suite

DEFAULT_SCALES = (1.0, 0.7, 0.5, 0.35, 0.25)


def _summary(results: dict, source: str) -> dict:
    runs = [x for x in results["runs"] if x["source"] == source]
    moving = [x for x in runs if tuple(x["case"]["target"]) != (0.0, 0.0)]
    times = [x["metrics"]["time_to_target_s"] for x in moving]
    reached = [t for t in times if t is not None]
    return {
        "runs": len(runs),
        "falls": sum(bool(x["metrics"]["fell"]) for x in runs),
        "peak_roll_rad": float(np.mean([x["metrics"]["peak_roll_rad"] for x in runs])),
        "peak_pitch_rad": float(np.mean([x["metrics"]["peak_pitch_rad"] for x in runs])),
        "time_to_target_s": float(np.mean(reached)) if reached else None,
        "never_reached": len(times) - len(reached),
    }


def smoother_sweep(
    scales=DEFAULT_SCALES, suite: str = "paper", workers: int | None = None, progress=None
) -> dict:
    """Learned filter once, the smoother at each rate-limit scale; see the module docstring.

    ``matched``: the fastest smoother setting at least as stable as the learned filter (mean
    peak roll and pitch no larger, no more falls), or None if no setting is.
    """
    scales = [float(k) for k in scales]
    if not scales or min(scales) <= 0:
        raise ValueError("smoother scales must be positive numbers")
    learned = _summary(run_suite(suite, ["learned"], workers=workers, progress=progress),
                       "learned")
    rows = []
    for k in scales:
        res = run_suite(suite, ["smoother"], workers=workers, progress=progress, smoother_scale=k)
        rows.append({"scale": k, **_summary(res, "smoother")})
    stable = [
        r for r in rows
        if r["peak_roll_rad"] <= learned["peak_roll_rad"]
        and r["peak_pitch_rad"] <= learned["peak_pitch_rad"]
        and r["falls"] <= learned["falls"]
    ]
    matched = max(stable, key=lambda r: r["scale"]) if stable else None
    faster = None
    if matched is not None and matched["time_to_target_s"] is not None:
        faster = bool(learned["time_to_target_s"] < matched["time_to_target_s"])
    return {"suite": suite, "learned": learned, "smoother": rows, "matched": matched,
            "learned_faster_than_matched": faster}


def sweep_markdown(out: dict) -> str:
    def fmt(t):
        return "never" if t is None else f"{t:.2f}"

    lines = [
        "| source | rate-limit scale | falls | peak roll (rad) | peak pitch (rad) "
        "| time to 90 % target (s) | never reached |",
        "|:---|---:|---:|---:|---:|---:|---:|",
    ]
    lr = out["learned"]
    lines.append(f"| learned | – | {lr['falls']} | {lr['peak_roll_rad']:.3f} | "
                 f"{lr['peak_pitch_rad']:.3f} | {fmt(lr['time_to_target_s'])} | "
                 f"{lr['never_reached']} |")
    for r in out["smoother"]:
        lines.append(f"| smoother | {r['scale']:g} | {r['falls']} | {r['peak_roll_rad']:.3f} | "
                     f"{r['peak_pitch_rad']:.3f} | {fmt(r['time_to_target_s'])} | "
                     f"{r['never_reached']} |")
    m = out["matched"]
    if m is None:
        lines.append("\nNo smoother setting tried is as stable as the learned filter.")
    else:
        verdict = "faster" if out["learned_faster_than_matched"] else "not faster"
        lines.append(
            f"\nFastest smoother as stable as the learned filter: scale {m['scale']:g}, "
            f"{fmt(m['time_to_target_s'])} s to the target against the learned filter's "
            f"{fmt(lr['time_to_target_s'])} s: the learned filter is {verdict}."
        )
    return "\n".join(lines)
