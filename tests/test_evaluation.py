"""Stability evaluation: suites, metrics, the runner on a tiny suite, the report and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadteleop.demos import DT_S
from quadteleop.evaluation import (
    Case,
    get_suite,
    manoeuvre_case,
    paper_suite,
    random_suite,
    run_suite,
    time_to_target,
    tiny_suite,
)
from quadteleop.evaluation.metrics import moving_average
from quadteleop.evaluation.report import check_claims, summarise, write_report
from quadteleop.filter import DEFAULT_MODEL
from quadteleop.sim import PybulletBackend


# -- suites ------------------------------------------------------------------------------------
def test_paper_suite_has_the_three_manoeuvres_at_each_amplitude_and_rate():
    cases = paper_suite()
    assert len(cases) == 30
    assert {c.manoeuvre for c in cases} == {"to_max", "halt", "reversal"}
    assert len({c.name for c in cases}) == len(cases)
    for c in cases:
        assert c.novice.shape == c.expert.shape and c.novice.shape[1] == 2
        assert np.all(np.abs(c.novice) <= 1.0) and np.all(np.abs(c.expert) <= 1.0)
        k = round(c.t_event_s / DT_S)
        # novice and expert agree up to the event (lead-in shared), and sit at the start command
        np.testing.assert_allclose(c.novice[:k], c.expert[:k], atol=1e-9)
        np.testing.assert_allclose(c.novice[k - 1], c.start, atol=1e-9)
        np.testing.assert_allclose(c.novice[-1], c.target, atol=1e-9)
        assert c.novice[0, 0] == 0.0  # every case starts from rest


def test_reversal_case_novice_steps_and_expert_dips():
    c = manoeuvre_case("reversal", 1.0, 1.0, 0.0)
    k = round(c.t_event_s / DT_S)
    assert c.novice[k + 1, 1] == pytest.approx(-1.0)  # the novice flips r at once
    assert c.expert[k + 1, 1] > -0.5  # the expert ramps it
    from quadteleop.demos import ExpertStyle

    depth = ExpertStyle().dip_depth
    assert c.expert[k:, 0].min() == pytest.approx(1.0 - depth, abs=0.02)  # and dips v


def test_random_suite_is_deterministic_per_seed():
    a, b, c = random_suite(3, n=3), random_suite(3, n=3), random_suite(4, n=3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.novice, y.novice)
    assert any(not np.array_equal(x.novice, y.novice) for x, y in zip(a, c, strict=True))
    assert all(x.novice[0, 0] == 0.0 and x.expert is not None for x in a)
    with pytest.raises(ValueError):
        get_suite("nope")


# -- metrics -----------------------------------------------------------------------------------
def test_moving_average_centred():
    x = np.arange(10.0)
    y = moving_average(x, 3)
    assert y[5] == pytest.approx(5.0) and y[0] == pytest.approx(0.5)
    np.testing.assert_array_equal(moving_average(x, 1), x)


def test_time_to_target_definitions():
    t = np.arange(200) * DT_S
    ramp = np.clip(t / 0.5, 0, 1) * 0.4  # reaches 0.36 (90 %) at 0.45 s
    assert time_to_target("to_max", t, ramp, np.zeros_like(t), 0.4, 0.0, 0.0) == pytest.approx(
        0.45, abs=DT_S
    )
    decay = 0.4 * np.exp(-t / 0.2)  # below 10 % at 0.2 ln 10 = 0.46 s
    assert time_to_target("halt", t, decay, np.zeros_like(t), 0.0, 0.0, 0.4) == pytest.approx(
        0.2 * math.log(10), abs=DT_S
    )
    yaw = np.where(t < 0.6, 1.0, -1.0)  # turned over at 0.6 s, speed always there
    assert time_to_target(
        "reversal", t, np.full_like(t, 0.4), yaw, 0.4, -1.0, 0.4
    ) == pytest.approx(0.6, abs=DT_S)
    assert time_to_target("to_max", t, np.zeros_like(t), np.zeros_like(t), 0.4, 0.0, 0.0) is None


# -- runner, summary, report -------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_results():
    return run_suite("tiny", ["raw", "smoother", "expert"], workers=1)


def test_tiny_suite_runs_every_source_and_measures(tiny_results):
    runs = tiny_results["runs"]
    assert len(runs) == len(tiny_suite()) * 3
    assert tiny_results["meta"]["suite"] == "tiny"
    for x in runs:
        m = x["metrics"]
        for key in (
            "peak_roll_rad",
            "peak_pitch_rad",
            "rms_roll_rad",
            "rms_pitch_rad",
            "peak_torque_nm",
            "peak_accel_mps2",
            "slip_m",
        ):
            assert math.isfinite(m[key]) and m[key] >= 0.0, key
        assert m["peak_torque_nm"] <= 7.0 + 1e-9
        assert m["cmd_distance"] is not None
        s = x["series"]
        assert len(s["t"]) == len(s["roll"]) == len(s["cmd_out"])
    expert = [x for x in runs if x["source"] == "expert"]
    assert all(x["metrics"]["cmd_distance"] == pytest.approx(0.0) for x in expert)
    # the filter really sits in the loop: the smoother's output differs from its input
    sm = next(x for x in runs if x["source"] == "smoother")
    assert not np.allclose(sm["series"]["cmd_in"], sm["series"]["cmd_out"])
    assert all(not r["fell"] and r["forward_speed"] > 0.1 for r in tiny_results["references"])


def test_abrupt_raw_command_is_the_unstable_case(tiny_results):
    per = {
        x["source"]: x["metrics"]
        for x in tiny_results["runs"]
        if x["case"]["manoeuvre"] == "to_max"
    }
    assert per["raw"]["peak_roll_rad"] > 2.0 * per["expert"]["peak_roll_rad"]
    assert per["raw"]["time_to_target_s"] is not None
    assert per["expert"]["time_to_target_s"] > per["raw"]["time_to_target_s"]


def test_summary_claims_and_report_files(tiny_results, tmp_path):
    table = summarise(tiny_results)
    assert [r["source"] for r in table.rows] == ["raw", "smoother", "expert"]
    md = table.markdown()
    assert md.count("\n") == 4 and "peak roll" in md
    assert summarise(tiny_results, "to_max").rows[0]["runs"] == 1
    claims = check_claims(tiny_results)
    assert claims and not any("learned" in c["claim"] for c in claims)
    assert all(c["met"] is None for c in claims)  # info rows only without a learned source
    (tmp_path / "fig_stale_case.png").write_bytes(b"from an earlier report")
    (tmp_path / "notes.png").write_bytes(b"not the report's")
    paths = write_report(tiny_results, tmp_path, command="quadteleop eval --suite tiny")
    assert not (tmp_path / "fig_stale_case.png").exists()  # stale figures go
    assert (tmp_path / "notes.png").exists()  # other files stay
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["meta"]["command"] == "quadteleop eval --suite tiny"
    assert "series" not in data["runs"][0]
    assert len(paths["figures"]) == 3
    assert all((tmp_path / p.split("/")[-1]).stat().st_size > 1000 for p in paths["figures"])
    assert "## Claims" in (tmp_path / "report.md").read_text()


def test_unknown_source_and_missing_expert_are_rejected():
    with pytest.raises(ValueError):
        run_suite("tiny", ["bogus"], workers=1)
    c = tiny_suite()[0]
    no_expert = Case(c.name, c.manoeuvre, c.novice, None, c.t_event_s, c.start, c.target)
    with pytest.raises(ValueError):
        run_suite([no_expert], ["expert"], workers=1)


def test_expert_style_study_changes_only_the_expert_series():
    from quadteleop.demos import ExpertStyle

    base = get_suite("tiny")
    slow = get_suite("tiny", style=ExpertStyle(r_ramp_s=0.3, dip_depth=0.6))
    for a, b in zip(base, slow):
        np.testing.assert_array_equal(a.novice, b.novice)
    rev_a, rev_b = base[1], slow[1]  # the reversal
    assert not np.allclose(rev_a.expert, rev_b.expert)
    k = int(round(rev_a.t_event_s / DT_S))
    assert rev_b.expert[k:, 0].min() < rev_a.expert[k:, 0].min()  # the deeper dip
    with pytest.raises(ValueError, match="unknown expert style"):
        run_suite("tiny", ["expert"], workers=1, expert_style={"ramp": 1.0})
    from quadteleop.cli import main

    assert main(["eval", "--suite", "tiny", "--expert-style", "dip_depth"]) == 2


def _short_case() -> Case:
    return manoeuvre_case("to_max", 1.0, 1.0, 0.0, after_event_s=0.6)


def test_process_pool_gives_the_same_numbers_as_in_process():
    one = run_suite([_short_case()], ["raw", "expert"], workers=1)
    two = run_suite([_short_case()], ["raw", "expert"], workers=2)
    for a, b in zip(one["runs"], two["runs"], strict=True):
        assert a["source"] == b["source"]
        assert a["metrics"]["peak_roll_rad"] == pytest.approx(b["metrics"]["peak_roll_rad"])


@pytest.mark.skipif(not DEFAULT_MODEL.is_file(), reason="no shipped learned filter model")
def test_learned_source_runs_the_shipped_model():
    res = run_suite([_short_case()], ["learned"], workers=1)
    x = res["runs"][0]
    assert res["meta"]["filter"]["model"] == "default"
    assert not np.allclose(x["series"]["cmd_in"], x["series"]["cmd_out"])


def test_missing_model_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        run_suite([_short_case()], ["learned"], model=str(tmp_path / "none.pt"), workers=1)


def test_cli_registers_eval_and_bench():
    from quadteleop.cli import build_parser

    p = build_parser()
    a = p.parse_args(["eval", "--suite", "tiny", "--sources", "raw,expert", "--json"])
    assert a.suite == "tiny" and a.sources == "raw,expert" and callable(a.handler)
    b = p.parse_args(["bench", "eval-paper"])
    assert callable(b.handler)


def test_cli_eval_tiny_json(capsys):
    from quadteleop.cli import main

    assert main(["eval", "--suite", "tiny", "--sources", "raw", "--workers", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["meta"]["suite"] == "tiny" and len(data["runs"]) == 2
    assert data["summary"]["rows"][0]["source"] == "raw"


@pytest.mark.slow
@pytest.mark.benchmark
def test_paper_suite_within_five_minutes():
    import time

    t0 = time.perf_counter()
    srcs = ["raw", "smoother", "expert"] + (["learned"] if DEFAULT_MODEL.is_file() else [])
    res = run_suite("paper", srcs)
    assert time.perf_counter() - t0 <= 300.0
    assert res["meta"]["cases"] == 30


def _fake_results() -> dict:
    """Hand-made results: two cases (a to_max and a halt), four sources."""

    def run(case, target, source, roll, pitch, tt, fell=False):
        return {
            "case": {
                "name": case,
                "manoeuvre": case.split("_")[0] if case != "to_max_a" else "to_max",
                "target": target,
            },
            "source": source,
            "metrics": {
                "fell": fell,
                "fall_time_s": None,
                "peak_roll_rad": roll,
                "peak_pitch_rad": pitch,
                "rms_roll_rad": roll / 3,
                "rms_pitch_rad": pitch / 3,
                "peak_torque_nm": 6.0,
                "torque_saturation": 0.0,
                "peak_accel_mps2": 9.0,
                "slip_m": 1.0,
                "time_to_target_s": tt,
                "cmd_distance": 0.0,
            },
        }

    runs = [
        run("to_max_a", [1.0, 1.0], "raw", 0.30, 0.20, 0.3),
        run("to_max_a", [1.0, 1.0], "learned", 0.10, 0.10, 0.9),
        run("to_max_a", [1.0, 1.0], "smoother", 0.12, 0.11, 0.8),
        run("to_max_a", [1.0, 1.0], "expert", 0.10, 0.10, 0.8),
        run("halt_a", [0.0, 0.0], "raw", 0.10, 0.10, 0.4),
        run("halt_a", [0.0, 0.0], "learned", 0.05, 0.05, None),
        run("halt_a", [0.0, 0.0], "smoother", 0.06, 0.06, 0.7),
        run("halt_a", [0.0, 0.0], "expert", 0.05, 0.05, 1.8),
    ]
    return {
        "meta": {
            "suite": "fake",
            "sources": ["raw", "learned", "smoother", "expert"],
            "gait": "bezier",
        },
        "runs": runs,
        "references": [],
    }


def test_claims_arithmetic_on_hand_made_results():
    claims = {c["claim"]: c for c in check_claims(_fake_results())}
    roll = claims["learned vs raw: peak roll cut by ≥ 40 %"]
    assert roll["measured"] == pytest.approx(1 - 0.075 / 0.20) and roll["met"]
    pitch = claims["learned vs raw: peak pitch cut by ≥ 40 %"]
    assert pitch["measured"] == pytest.approx(0.5) and pitch["met"]
    speed = claims["learned: time to 90 % of target speed ≤ 1.5 × expert's"]
    assert speed["measured"] == pytest.approx(0.9 / 0.8) and speed["met"]
    halt = claims["learned: time to halt settled (info) vs expert's"]
    assert halt["met"] is None and "never got there in 1" in halt["detail"]
    assert claims["learned vs smoother: at least as stable"]["met"]
    assert claims["learned vs smoother: faster to 90 % of target speed"]["met"] is False
    assert claims["learned filter: no fall"]["met"]
    only = check_claims(_fake_results(), "to_max")
    assert all("halt" not in c["claim"] for c in only)
    rows = summarise(_fake_results()).rows
    assert rows[1]["source"] == "learned" and rows[1]["unreached"] == 1
    assert rows[1]["time_to_target_s"] == pytest.approx(0.9)


def test_smoother_scale_and_sweep_on_the_tiny_suite():
    from quadteleop.evaluation.runner import make_filter
    from quadteleop.evaluation.sweep import smoother_sweep, sweep_markdown

    half = make_filter("smoother", smoother_scale=0.5)
    full = make_filter("smoother")
    assert half.max_accel == tuple(a / 2 for a in full.max_accel)
    with pytest.raises(ValueError, match="positive"):
        make_filter("smoother", smoother_scale=0.0)
    out = smoother_sweep([1.0, 0.3], suite="tiny", workers=1)
    fast, slow = out["smoother"]
    assert slow["time_to_target_s"] > fast["time_to_target_s"]  # a gentler smoother is slower
    assert out["learned"]["runs"] == fast["runs"] == 2
    assert "learned" in sweep_markdown(out)


def test_expert_style_sweep_on_the_tiny_suite():
    from quadteleop.evaluation.sweep import expert_style_sweep, expert_sweep_markdown, parse_styles

    styles = parse_styles("default; v_rise_s=2.0")
    assert styles == [{}, {"v_rise_s": 2.0}]
    for bad in ("v_rise_s", "v_rise_s=fast", " ; "):
        with pytest.raises(ValueError):
            parse_styles(bad)
    out = expert_style_sweep(styles, suite="tiny", workers=1)
    shipped, slow = out["experts"]
    assert shipped["style"]["v_rise_s"] != 2.0 and slow["style"]["v_rise_s"] == 2.0
    # a 2 s speed-up cannot reach the target sooner than the shipped style, nor beat the smoother:
    # it gets there later, or not at all within the short run (the mean time then covers only
    # the cases that did get there, so a run that never does counts as slower)
    assert shipped["never_reached"] == 0
    assert slow["never_reached"] > 0 or slow["time_to_target_s"] > shipped["time_to_target_s"]
    assert slow["beats_smoother"] is False
    assert out["smoother"]["runs"] == shipped["runs"] == 2
    md = expert_sweep_markdown(out)
    assert "smoother (defaults)" in md and "expert (shipped)" in md
    with pytest.raises(ValueError, match="unknown expert style"):
        expert_style_sweep([{"ramp": 1.0}], suite="tiny", workers=1)


def test_a_fall_in_the_lead_in_is_measured_from_the_fall():
    from quadteleop.evaluation.metrics import run_metrics

    k_fall = 150  # the event is at tick 300; the robot fell at tick 150 and the run stopped
    roll = np.zeros(k_fall + 1)
    roll[-1] = 0.65
    series = {
        "t": list(0.005 * np.arange(1, k_fall + 2)),
        "roll": list(roll), "pitch": list(0.5 * roll),
        "forward": [0.0] * (k_fall + 1), "yaw_rate": [0.0] * (k_fall + 1),
        "lin_vel": [(0.0, 0.0, 0.0)] * (k_fall + 1), "peak_torque": [1.0] * (k_fall + 1),
        "saturated": [False] * (k_fall + 1), "slip": [0.0] * (k_fall + 1),
        "cmd_out": [(0.0, 0.0)] * (k_fall + 1), "expert_cmd": None, "fall_index": k_fall,
    }
    info = {"t_event_s": 300 * 0.005, "manoeuvre": "halt", "target": (0.0, 0.0)}
    m = run_metrics(series, info, None, 0.005)
    assert m["fell"] and m["fall_time_s"] < 0
    assert m["peak_roll_rad"] == pytest.approx(0.65) and m["peak_pitch_rad"] == pytest.approx(0.325)


def test_bad_simulator_option_fails_before_the_pool_starts():
    # a bad option raised in a worker initializer would make the pool respawn workers forever
    with pytest.raises(ValueError, match="friction"):
        run_suite("tiny", ["raw"], workers=2, sim={"friction": 0.0})
    with pytest.raises(ValueError, match="torque_limit"):
        PybulletBackend(torque_limit=-1.0)
