"""Summary tables, the claim checks and the report files (Markdown, JSON, PNG).

* :func:`summarise` -- one row per source (and per manoeuvre): falls, mean peak roll and
  pitch, RMS, torques, body acceleration, foot slip, time to target, distance to the expert;
* :func:`check_claims` -- the issue's "must show" comparisons, figure by figure;
* :func:`write_report` -- ``report.md``, ``results.json`` and ``fig_*.png`` in a directory.

Example::

    >>> table = summarise(results)
    >>> print(table.markdown())
    >>> write_report(results, "reports/eval")
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Columns of the summary: (key, header, format)
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("source", "source", "{}"),
    ("runs", "runs", "{:d}"),
    ("falls", "falls", "{:d}"),
    ("peak_roll_rad", "peak roll (rad)", "{:.3f}"),
    ("peak_pitch_rad", "peak pitch (rad)", "{:.3f}"),
    ("worst_peak_roll_rad", "worst roll (rad)", "{:.3f}"),
    ("worst_peak_pitch_rad", "worst pitch (rad)", "{:.3f}"),
    ("rms_roll_rad", "RMS roll (rad)", "{:.3f}"),
    ("rms_pitch_rad", "RMS pitch (rad)", "{:.3f}"),
    ("peak_torque_nm", "peak torque (N m)", "{:.2f}"),
    ("torque_saturation", "torque at limit (% ticks)", "{:.1%}"),
    ("peak_accel_mps2", "peak accel (m/s²)", "{:.1f}"),
    ("slip_m", "foot slip (m)", "{:.2f}"),
    ("time_to_target_s", "time to target (s)", "{:.2f}"),
    ("cmd_distance", "dist. to expert cmd", "{:.3f}"),
)
_MEAN_KEYS = (
    "peak_roll_rad",
    "peak_pitch_rad",
    "rms_roll_rad",
    "rms_pitch_rad",
    "peak_torque_nm",
    "torque_saturation",
    "peak_accel_mps2",
    "slip_m",
    "time_to_target_s",
    "cmd_distance",
)


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.mean(vals)) if vals else None


@dataclass
class SummaryTable:
    """Rows of per-source means (every value a mean over the runs, ``falls`` a count,
    ``worst_*`` the largest peak of any run).

    ``time_to_target_s`` is the mean over the runs that reached the target; ``unreached``
    counts the others (falls included).
    """

    rows: list[dict]
    title: str = ""
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        head = "| " + " | ".join(h for _, h, _ in COLUMNS) + " |"
        sep = "|" + "|".join(":---" if k == "source" else "---:" for k, _, _ in COLUMNS) + "|"
        lines = [head, sep]
        for row in self.rows:
            cells = []
            for key, _, fmt in COLUMNS:
                val = row.get(key)
                cell = "–" if val is None else fmt.format(val)
                if key == "time_to_target_s" and row.get("unreached"):
                    cell += f" ({row['unreached']} never)"
                cells.append(cell)
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"title": self.title, "rows": self.rows, "notes": self.notes}


def _rows(runs: list[dict], sources: list[str]) -> list[dict]:
    rows = []
    for s in sources:
        rs = [x["metrics"] for x in runs if x["source"] == s]
        if not rs:
            continue
        row = {"source": s, "runs": len(rs), "falls": sum(bool(m["fell"]) for m in rs)}
        for k in _MEAN_KEYS:
            row[k] = _mean(m[k] for m in rs)
        row["unreached"] = sum(m["time_to_target_s"] is None for m in rs)
        row["worst_peak_roll_rad"] = max(m["peak_roll_rad"] for m in rs)
        row["worst_peak_pitch_rad"] = max(m["peak_pitch_rad"] for m in rs)
        rows.append(row)
    return rows


def summarise(results: dict, manoeuvre: str | None = None) -> SummaryTable:
    """Per-source summary of :func:`~quadteleop.evaluation.run_suite` results.

    ``manoeuvre``: restrict to one manoeuvre (``to_max`` | ``halt`` | ``reversal`` | ...).
    """
    runs = results["runs"]
    if manoeuvre is not None:
        runs = [x for x in runs if x["case"]["manoeuvre"] == manoeuvre]
    meta = results["meta"]
    title = (
        f"suite {meta['suite']}"
        + (f", {manoeuvre}" if manoeuvre else "")
        + f" ({len({x['case']['name'] for x in runs})} cases, gait {meta['gait']})"
    )
    return SummaryTable(_rows(runs, list(meta["sources"])), title)


def _by_case(runs: list[dict]) -> dict[str, dict[str, dict]]:
    out: dict[str, dict[str, dict]] = {}
    for x in runs:
        out.setdefault(x["case"]["name"], {})[x["source"]] = x
    return out


def check_claims(results: dict, manoeuvre: str | None = None) -> list[dict]:
    """The issue's claims, each ``{"claim", "measured", "target", "met", "detail"}``.

    Reductions compare means over the suite's cases of the per-run peak; time ratios
    compare, over the cases where both sources reached the target, the mean times: the
    "90 % of target speed" claims over the cases with a moving target (to_max, reversal,
    mixtures ending in motion), the halts reported separately for information
    (``met: None``). ``manoeuvre``: the same over one manoeuvre's cases only.
    """
    runs = results["runs"]
    if manoeuvre is not None:
        runs = [x for x in runs if x["case"]["manoeuvre"] == manoeuvre]
    by_case = _by_case(runs)
    srcs = set(results["meta"]["sources"])
    claims: list[dict] = []

    def pairs(a: str, b: str, key: str, speed_up: bool | None = None) -> list[tuple[float, float]]:
        """(a, b) values of ``key`` per case; ``speed_up``: only cases with a moving target
        (True), only halts (False), all (None)."""
        out = []
        for per in by_case.values():
            if a in per and b in per:
                moving = tuple(per[a]["case"]["target"]) != (0.0, 0.0)
                if speed_up is not None and moving != speed_up:
                    continue
                va, vb = per[a]["metrics"][key], per[b]["metrics"][key]
                if va is not None and vb is not None and math.isfinite(va) and math.isfinite(vb):
                    out.append((va, vb))
        return out

    def never(a: str, speed_up: bool) -> int:
        return sum(
            1
            for per in by_case.values()
            if a in per
            and (tuple(per[a]["case"]["target"]) != (0.0, 0.0)) == speed_up
            and per[a]["metrics"]["time_to_target_s"] is None
        )

    if "learned" in srcs:
        falls = [x for x in runs if x["source"] == "learned" and x["metrics"]["fell"]]
        claims.append(
            {
                "claim": "learned filter: no fall",
                "measured": len(falls),
                "target": 0,
                "met": not falls,
                "detail": ", ".join(x["case"]["name"] for x in falls) or "no falls",
            }
        )
    for src, info in (("learned", False), ("smoother", True), ("expert", True)):
        if not {src, "raw"} <= srcs:
            continue
        for key, label in (("peak_roll_rad", "peak roll"), ("peak_pitch_rad", "peak pitch")):
            p = pairs(src, "raw", key)
            if p:
                la, ra = np.mean([a for a, _ in p]), np.mean([b for _, b in p])
                red = 1.0 - la / ra if ra > 0 else 0.0
                per_case = [1.0 - a / b for a, b in p if b > 0] or [float("nan")]
                claims.append(
                    {
                        "claim": f"{src} vs raw: {label} cut"
                        + (" (info)" if info else " by ≥ 40 %"),
                        "measured": float(red),
                        "target": "(no target)" if info else 0.40,
                        "met": None if info else bool(red >= 0.40),
                        "detail": f"mean {label} {la:.3f} vs {ra:.3f} rad over {len(p)} cases; "
                        f"per case from {min(per_case):+.0%} to {max(per_case):+.0%}",
                    }
                )
    if {"learned", "raw"} <= srcs:
        for key, label in (("peak_roll_rad", "roll"), ("peak_pitch_rad", "pitch")):
            wl = max(x["metrics"][key] for x in runs if x["source"] == "learned")
            wr = max(x["metrics"][key] for x in runs if x["source"] == "raw")
            claims.append(
                {
                    "claim": f"learned vs raw: worst-case peak {label} cut (info)",
                    "measured": float(1.0 - wl / wr) if wr > 0 else 0.0,
                    "target": "(no target)",
                    "met": None,
                    "detail": f"largest peak {label} of any run {wl:.3f} vs {wr:.3f} rad",
                }
            )
    if {"learned", "expert"} <= srcs:
        for speed_up, label, limit in (
            (True, "90 % of target speed", 1.5),
            (False, "halt settled (info)", None),
        ):
            p = pairs("learned", "expert", "time_to_target_s", speed_up)
            n_un = never("learned", speed_up)
            if not p and not n_un:
                continue
            la = float(np.mean([x for x, _ in p])) if p else float("nan")
            ea = float(np.mean([y for _, y in p])) if p else float("nan")
            ratios = [x / y for x, y in p if y > 0] or [float("nan")]
            claims.append(
                {
                    "claim": f"learned: time to {label}"
                    + (f" ≤ {limit} × expert's" if limit else " vs expert's"),
                    "measured": la / ea if p else float("nan"),
                    "target": limit if limit else "(no target)",
                    "met": bool(p and la / ea <= limit and n_un == 0) if limit else None,
                    "detail": f"mean {la:.2f} s vs {ea:.2f} s over {len(p)} cases; per-case ratio "
                    f"{min(ratios):.2f}-{max(ratios):.2f}; learned never got there in "
                    f"{n_un} cases",
                }
            )
    if {"learned", "smoother"} <= srcs:
        fl = sum(x["metrics"]["fell"] for x in runs if x["source"] == "learned")
        fs = sum(x["metrics"]["fell"] for x in runs if x["source"] == "smoother")
        pr = pairs("learned", "smoother", "peak_roll_rad")
        pp = pairs("learned", "smoother", "peak_pitch_rad")
        lr, sr = np.mean([a for a, _ in pr]), np.mean([b for _, b in pr])
        lp, sp = np.mean([a for a, _ in pp]), np.mean([b for _, b in pp])
        claims.append(
            {
                "claim": "learned vs smoother: at least as stable",
                "measured": {"falls": [fl, fs], "peak_roll": [lr, sr], "peak_pitch": [lp, sp]},
                "target": "falls, mean peak roll and mean peak pitch ≤ smoother's",
                "met": bool(fl <= fs and lr <= sr and lp <= sp),
                "detail": f"falls {fl} vs {fs}; mean peak roll {lr:.3f} vs {sr:.3f} rad; "
                f"mean peak pitch {lp:.3f} vs {sp:.3f} rad",
            }
        )
        for speed_up, label, decide in (
            (True, "faster to 90 % of target speed", True),
            (False, "faster to settle a halt (info)", False),
        ):
            pt = pairs("learned", "smoother", "time_to_target_s", speed_up)
            if not pt:
                continue
            lt = float(np.mean([x for x, _ in pt]))
            st = float(np.mean([y for _, y in pt]))
            n_l, n_s = never("learned", speed_up), never("smoother", speed_up)
            claims.append(
                {
                    "claim": f"learned vs smoother: {label}",
                    "measured": [lt, st],
                    "target": "learned mean time < smoother's" if decide else "(no target)",
                    "met": bool(lt < st and n_l <= n_s) if decide else None,
                    "detail": f"mean {lt:.2f} s vs {st:.2f} s over {len(pt)} cases both reached; "
                    f"never reached: learned {n_l}, smoother {n_s}",
                }
            )
    return claims


def claims_markdown(claims: list[dict]) -> str:
    lines = ["| claim | measured | target | met | detail |", "|:---|---:|:---|:---:|:---|"]
    for c in claims:
        m = c["measured"]
        if isinstance(m, float):
            m = f"{m:.0%}" if " cut" in c["claim"] else f"{m:.2f}"
        elif isinstance(m, list) and len(m) == 2:
            m = f"{m[0]:.2f} vs {m[1]:.2f} s"
        elif not isinstance(m, (int, str)):
            m = "see detail"
        t = c["target"]
        if isinstance(t, float):
            t = f"≥ {t:.0%}" if " cut" in c["claim"] else f"≤ {t}"
        met = "–" if c["met"] is None else ("yes" if c["met"] else "**no**")
        lines.append(f"| {c['claim']} | {m} | {t} | {met} | {c['detail']} |")
    return "\n".join(lines)


def per_case_markdown(results: dict) -> str:
    """One line per (case, source): fell, peaks, time to target."""
    lines = [
        "| case | source | fell (t s) | peak roll | peak pitch | RMS roll | RMS pitch | "
        "peak τ (N m) | peak acc (m/s²) | slip (m) | t target (s) | dist. expert |",
        "|:---|:---|:---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for x in results["runs"]:
        m = x["metrics"]
        fell = f"yes ({m['fall_time_s']:.2f})" if m["fell"] else "no"
        tt = "never" if m["time_to_target_s"] is None else f"{m['time_to_target_s']:.2f}"
        cd = "–" if m["cmd_distance"] is None else f"{m['cmd_distance']:.3f}"
        lines.append(
            f"| {x['case']['name']} | {x['source']} | {fell} | {m['peak_roll_rad']:.3f} | "
            f"{m['peak_pitch_rad']:.3f} | {m['rms_roll_rad']:.3f} | {m['rms_pitch_rad']:.3f} | "
            f"{m['peak_torque_nm']:.2f} | {m['peak_accel_mps2']:.1f} | {m['slip_m']:.2f} | "
            f"{tt} | {cd} |"
        )
    return "\n".join(lines)


def to_json(results: dict, series: bool = False) -> dict:
    """JSON-able results (per-tick series left out unless ``series``)."""
    runs = []
    for x in results["runs"]:
        y = {k: v for k, v in x.items() if k != "series"}
        if series:
            y["series"] = x["series"]
        runs.append(y)
    out = {
        "meta": results["meta"],
        "references": results["references"],
        "runs": runs,
        "summary": summarise(results).to_dict(),
        "claims": check_claims(results),
    }
    mans = sorted({x["case"]["manoeuvre"] for x in results["runs"]})
    out["summary_by_manoeuvre"] = {m: summarise(results, m).to_dict() for m in mans}
    out["claims_by_manoeuvre"] = {m: check_claims(results, m) for m in mans}
    return out


_COLOURS = {
    "raw": "tab:red",
    "learned": "tab:green",
    "smoother": "tab:blue",
    "lowpass": "tab:purple",
    "expert": "k",
}


def plot_case(results: dict, case_name: str, path: str | Path) -> Path:
    """Fig. 3-style plot of one case: v̂, r̂ (top) and roll, pitch (bottom) per source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [x for x in results["runs"] if x["case"]["name"] == case_name]
    if not runs:
        raise ValueError(f"no runs for case {case_name!r}")
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    t_ev = runs[0]["case"]["t_event_s"]
    for x in runs:
        s = x["series"]
        t = np.asarray(s["t"]) - t_ev
        c = np.asarray(s["cmd_out"])
        col = _COLOURS.get(x["source"], None)
        lab = x["source"] + (" (fell)" if x["metrics"]["fell"] else "")
        ax[0, 0].plot(t, c[:, 0], color=col, label=lab, lw=1.4)
        ax[0, 1].plot(t, c[:, 1], color=col, label=lab, lw=1.4)
        ax[1, 0].plot(t, s["roll"], color=col, label=lab, lw=1.0)
        ax[1, 1].plot(t, s["pitch"], color=col, label=lab, lw=1.0)
    for a, yl in zip(ax.flat, ("v̂ into the gait", "r̂ into the gait", "roll (rad)", "pitch (rad)")):
        a.set_ylabel(yl)
        a.axvline(0.0, color="0.6", lw=0.8, ls=":")
        a.grid(alpha=0.3)
    for a in ax[1]:
        a.set_xlabel("time since the manoeuvre's event (s)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"{case_name} (gait {results['meta']['gait']})")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_peaks(results: dict, path: str | Path) -> Path:
    """Bar chart: mean peak |roll| and |pitch| per manoeuvre and source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sources = list(results["meta"]["sources"])
    mans = sorted({x["case"]["manoeuvre"] for x in results["runs"]})
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    w = 0.8 / max(1, len(sources))
    for j, key in enumerate(("peak_roll_rad", "peak_pitch_rad")):
        for i, s in enumerate(sources):
            vals = [
                _mean(
                    x["metrics"][key]
                    for x in results["runs"]
                    if x["source"] == s and x["case"]["manoeuvre"] == m
                )
                or 0.0
                for m in mans
            ]
            ax[j].bar(np.arange(len(mans)) + i * w, vals, w, label=s, color=_COLOURS.get(s))
        ax[j].set_xticks(np.arange(len(mans)) + w * (len(sources) - 1) / 2, mans)
        ax[j].set_ylabel(f"mean {key.split('_')[1]} peak (rad)")
        ax[j].grid(alpha=0.3, axis="y")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def representative_cases(results: dict) -> list[str]:
    """Per manoeuvre, the case with the largest raw peak roll (else the first case)."""
    out = []
    for m in sorted({x["case"]["manoeuvre"] for x in results["runs"]}):
        rs = [x for x in results["runs"] if x["case"]["manoeuvre"] == m]
        raw = [x for x in rs if x["source"] == "raw"]
        pick = max(raw, key=lambda x: x["metrics"]["peak_roll_rad"]) if raw else rs[0]
        out.append(pick["case"]["name"])
    return out


def report_markdown(results: dict, command: str | None = None, figures: list[str] = ()) -> str:
    meta = results["meta"]
    lines = [f"# Stability evaluation: {meta['suite']} suite", ""]
    if command:
        lines += ["Produced by:", "", f"    {command}", ""]
    filt = meta.get("filter") or {}
    lines += [
        f"- gait: `{meta['gait']}`; cases: {meta['cases']}; runs: {meta['runs']}; "
        f"workers: {meta['workers']}; wall time: {meta['wall_s']:.0f} s",
    ]
    if meta.get("sim"):
        lines.append(f"- **simulator changed for a sensitivity study**: {meta['sim']}")
    if meta.get("case_filter"):
        lines.append(f"- cases matching `{meta['case_filter']}` only")
    if meta.get("expert_style"):
        lines.append(f"- **scripted expert's style changed for a study**: {meta['expert_style']}")
    if filt:
        lines.append(
            f"- learned filter: `{filt.get('model')}` (arch {filt.get('arch')}"
            + (f", trained {filt['date']}" if filt.get("date") else "")
            + ")"
        )
    for s, note in meta["source_notes"].items():
        lines.append(f"- `{s}`: {note}")
    lines += ["", "## Summary (means over runs)", "", summarise(results).markdown(), ""]
    lines += ["## Claims", "", claims_markdown(check_claims(results)), ""]
    for m in sorted({x["case"]["manoeuvre"] for x in results["runs"]}):
        lines += [
            f"### {m}",
            "",
            summarise(results, m).markdown(),
            "",
            claims_markdown(check_claims(results, m)),
            "",
        ]
    lines += [
        "## Reference speeds (steady walk on the target command)",
        "",
        "| v̂ | r̂ | forward (m/s) | yaw rate (rad/s) | fell |",
        "|---:|---:|---:|---:|:---:|",
    ]
    for r in results["references"]:
        lines.append(
            f"| {r['v']:+.2f} | {r['r']:+.2f} | {r['forward_speed']:.3f} | "
            f"{r['yaw_rate']:+.3f} | {'yes' if r['fell'] else 'no'} |"
        )
    lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    lines += ["## Every run", "", per_case_markdown(results), ""]
    return "\n".join(lines)


def write_report(results: dict, out_dir: str | Path, command: str | None = None) -> dict:
    """Write ``report.md``, ``results.json``, ``summary.md`` and PNG figures; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = []
    figs.append(plot_peaks(results, out / "fig_peaks.png").name)
    for name in representative_cases(results):
        figs.append(plot_case(results, name, out / f"fig_{name}.png").name)
    for old in out.glob("fig_*.png"):  # figures of an earlier report in the same folder
        if old.name not in figs:
            old.unlink()
    md = report_markdown(results, command, figs)
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "summary.md").write_text(summarise(results).markdown() + "\n", encoding="utf-8")
    data = to_json(results)
    if command:
        data["meta"] = {**data["meta"], "command": command}
    (out / "results.json").write_text(json.dumps(data, indent=1, default=float), encoding="utf-8")
    return {
        "report": str(out / "report.md"),
        "json": str(out / "results.json"),
        "figures": [str(out / f) for f in figs],
    }
