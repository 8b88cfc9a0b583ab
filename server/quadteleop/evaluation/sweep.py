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


def _as_stable(a: dict, b: dict) -> bool:
    """``a`` no less stable than ``b``: no more falls, mean peak roll and pitch no higher."""
    return (
        a["falls"] <= b["falls"]
        and a["peak_roll_rad"] <= b["peak_roll_rad"]
        and a["peak_pitch_rad"] <= b["peak_pitch_rad"]
    )


def _fmt_time(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f}"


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
    stable = [r for r in rows if _as_stable(r, learned)]
    matched = max(stable, key=lambda r: r["scale"]) if stable else None
    faster = None
    if matched is not None and matched["time_to_target_s"] is not None:
        faster = bool(learned["time_to_target_s"] < matched["time_to_target_s"])
    return {"suite": suite, "learned": learned, "smoother": rows, "matched": matched,
            "learned_faster_than_matched": faster}


def _stability_cells(s: dict, digits: int) -> str:
    """Table cells: falls | mean peak roll | mean peak pitch | time to the target."""
    return (
        f"{s['falls']} | {s['peak_roll_rad']:.{digits}f} | {s['peak_pitch_rad']:.{digits}f} | "
        f"{_fmt_time(s['time_to_target_s'])}"
    )


def sweep_markdown(out: dict) -> str:
    fmt = _fmt_time
    lines = [
        "| source | rate-limit scale | falls | peak roll (rad) | peak pitch (rad) "
        "| time to 90 % target (s) | never reached |",
        "|:---|---:|---:|---:|---:|---:|---:|",
    ]
    lr = out["learned"]
    lines.append(f"| learned | – | {_stability_cells(lr, 3)} | {lr['never_reached']} |")
    for r in out["smoother"]:
        lines.append(
            f"| smoother | {r['scale']:g} | {_stability_cells(r, 3)} | {r['never_reached']} |"
        )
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


#: Styles compared by :func:`expert_style_sweep` by default: the shipped one (empty: the
#: ``ExpertStyle`` defaults), the two earlier defaults, and variants of the shipped one.
DEFAULT_EXPERT_STYLES: tuple[dict, ...] = (
    {},
    {"v_rise_s": 0.8, "r_ramp_s": 1.2, "dip_s": 1.0, "dip_depth": 0.3},
    {"v_rise_s": 0.8, "r_ramp_s": 0.5, "dip_s": 0.6, "dip_depth": 0.6},
    {"dip_depth": 0.0},
    {"r_ramp_s": 0.3, "dip_s": 0.3},
    {"r_ramp_s": 0.5, "dip_s": 0.4},
    {"v_rise_s": 0.5},
    {"v_rise_s": 0.7},
)


def parse_style(text: str) -> dict:
    """``"FIELD=NUMBER,FIELD=NUMBER"`` → ``{FIELD: NUMBER}`` (fields are checked when used)."""
    style = {}
    for kv in text.split(","):
        key, sep, val = kv.partition("=")
        try:
            if not sep:
                raise ValueError
            style[key.strip()] = float(val)
        except ValueError:
            raise ValueError(f"an expert style is FIELD=NUMBER,...; got {kv!r}") from None
    return style


def parse_styles(text: str) -> list[dict]:
    """``"FIELD=V,FIELD=V;...;default"`` → a list of style overrides (``default``: none)."""
    items = [item.strip() for item in text.split(";") if item.strip()]
    if not items:
        raise ValueError("no expert style given")
    return [{} if item == "default" else parse_style(item) for item in items]


def expert_style_sweep(
    styles=DEFAULT_EXPERT_STYLES, suite: str = "paper", workers: int | None = None, progress=None
) -> dict:
    """The scripted expert alone, once per style, against the default smoother.

    This is how the shipped ``ExpertStyle`` was chosen: the filter copies its expert, so
    the expert decides whether the filter can be both as stable as the smoother and faster.
    Per style: the :func:`_summary` figures plus ``beats_smoother`` (no more falls, mean peak
    roll and pitch no higher, no more cases that never reach the target, and a lower mean
    time to it than the smoother's; the mean covers only the cases that got there, so a
    style that never gets there in some case cannot win on the others).
    """
    from dataclasses import asdict

    from .runner import expert_style_from

    styles = [dict(s) for s in styles]
    parsed = [expert_style_from(st) for st in styles]  # every style checked before any run
    smoother = _summary(run_suite(suite, ["smoother"], workers=workers, progress=progress),
                        "smoother")
    rows = []
    for st, style in zip(styles, parsed, strict=True):
        res = run_suite(suite, ["expert"], workers=workers, progress=progress,
                        expert_style=st or None)
        s = _summary(res, "expert")
        t, t_ref = s["time_to_target_s"], smoother["time_to_target_s"]
        beats = (
            _as_stable(s, smoother)
            and s["never_reached"] <= smoother["never_reached"]
            and None not in (t, t_ref)
            and t < t_ref
        )
        rows.append({"override": st, "style": asdict(style), **s,
                     "beats_smoother": bool(beats)})
    return {"suite": suite, "smoother": smoother, "experts": rows}


def expert_sweep_markdown(out: dict) -> str:
    lines = [
        "| source | v_rise_s | v_tau_s | r_ramp_s | dip_s | dip_depth | falls | peak roll (rad) "
        "| peak pitch (rad) | time to 90 % target (s) | beats smoother |",
        "|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    s = out["smoother"]
    lines.append(f"| smoother (defaults) | – | – | – | – | – | {_stability_cells(s, 4)} | – |")
    for r in out["experts"]:
        st = r["style"]
        name = "expert (shipped)" if not r["override"] else "expert"
        lines.append(
            f"| {name} | {st['v_rise_s']:g} | {st['v_tau_s']:g} | {st['r_ramp_s']:g} | "
            f"{st['dip_s']:g} | {st['dip_depth']:g} | {_stability_cells(r, 4)} | "
            f"{'yes' if r['beats_smoother'] else 'no'} |"
        )
    return "\n".join(lines)
