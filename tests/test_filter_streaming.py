"""Streaming inference, the CommandFilter protocol, classic smoothers, ``filter apply``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from quadteleop.cli import main
from quadteleop.demos import Take, make_manoeuvre, read_command_csv, write_command_csv
from quadteleop.filter import (
    CommandFilter,
    LowPassFilter,
    PassThrough,
    RateLimiter,
    StreamingFilter,
    full_window_outputs,
    load_filter,
    run_filter,
)
from quadteleop.filter.export import export_onnx
from quadteleop.filter.model_io import save_model
from quadteleop.filter.networks import build_network

torch.set_num_threads(1)  # tests share 2 cores with other jobs


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    torch.manual_seed(0)
    net = build_network("proposed").eval()
    return save_model(net, "proposed", {}, {}, tmp_path_factory.mktemp("m") / "m.pt")


def _commands():
    a = make_manoeuvre("reversal", v=0.8, r=1.0, duration_s=2.0, t_event_s=0.5).novice
    b = make_manoeuvre("halt", v=-0.6, r=0.4, duration_s=1.5, t_event_s=0.3).novice
    noise = np.random.default_rng(0).normal(0, 0.05, (300, 2))
    return np.clip(np.concatenate([a.as_array(), b.as_array(), noise]), -1, 1)


@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_streaming_equals_full_window(model_path, backend):
    from quadteleop.filter.model_io import load_model

    net = load_model(model_path)[0]
    cmds = _commands()
    ref = full_window_outputs(net, cmds)
    f = StreamingFilter.from_file(model_path, backend=backend)
    got = run_filter(f, cmds)
    assert np.abs(got - ref).max() <= 1e-6
    # reset restarts from the padded window
    np.testing.assert_allclose(run_filter(f, cmds[:50]), ref[:50], atol=1e-6)


def test_streaming_from_onnx_file(model_path, tmp_path):
    onnx_path = export_onnx(model_path, tmp_path / "m.onnx")
    cmds = _commands()[:400]
    a = run_filter(StreamingFilter.from_file(onnx_path), cmds)
    b = run_filter(StreamingFilter.from_file(model_path, backend="torch"), cmds)
    assert np.abs(a - b).max() <= 1e-5


def test_streaming_rejects_non_finite_and_clamps(tmp_path):
    f = load_filter("off")
    assert f.step(2.0, -3.0) == (1.0, -1.0)
    net = build_network("linear")
    with torch.no_grad():
        net.linear.weight.zero_()
        net.linear.bias.copy_(torch.tensor([5.0, -5.0]))
    p = save_model(net, "linear", {}, {}, tmp_path / "lin.pt")
    s = StreamingFilter.from_file(p)
    assert s.step(0.0, 0.0) == (1.0, -1.0)
    for filt in (s, LowPassFilter(0.1), RateLimiter(), PassThrough()):
        with pytest.raises(ValueError, match="non-finite"):
            filt.step(math.nan, 0.0)
        with pytest.raises(ValueError, match="non-finite"):
            filt.step(0.0, math.inf)


def test_all_filters_follow_the_protocol(model_path):
    for f in (
        StreamingFilter.from_file(model_path),
        LowPassFilter(0.2),
        RateLimiter(),
        load_filter("off"),
        load_filter("lowpass:0.1"),
        load_filter("ratelimit"),
    ):
        assert isinstance(f, CommandFilter)
        out = f.step(0.5, -0.5)
        assert isinstance(out, tuple) and len(out) == 2 and all(isinstance(x, float) for x in out)
        f.reset()


def test_lowpass_step_response():
    f = LowPassFilter(tau_s=0.1)
    assert f.step(0.0, 0.0) == (0.0, 0.0)
    for _ in range(20):  # 0.1 s = one time constant
        v, r = f.step(1.0, -1.0)
    assert v == pytest.approx(1 - math.exp(-1), abs=1e-9) and r == pytest.approx(-v)


def test_rate_limiter_limits_accel_and_decel():
    f = RateLimiter(max_accel=(1.0, 2.0), max_decel=(4.0, 4.0))
    f.step(0.0, 0.0)
    for _ in range(100):  # 0.5 s
        v, r = f.step(1.0, 1.0)
    assert v == pytest.approx(0.5) and r == pytest.approx(1.0)
    for _ in range(20):  # 0.1 s at 4 /s
        v, _r = f.step(0.0, 1.0)
    assert v == pytest.approx(0.1)
    g = RateLimiter(max_velocity=(0.5, 1.0))
    assert g.step(1.0, 0.0) == (0.5, 0.0)


def test_rate_limiter_synchronised_keeps_direction():
    f = RateLimiter(max_accel=(1.0, 4.0), synchronise=True)
    f.step(0.0, 0.0)
    v, r = f.step(1.0, 1.0)
    assert v == pytest.approx(r)  # both slowed to the slowest channel


def test_cli_apply_same_rows_and_times(model_path, tmp_path):
    take = Take(np.linspace(0, 1, 300), np.linspace(1, -1, 300), t0=12.345)
    inp = write_command_csv(take, tmp_path / "in.csv")
    out = tmp_path / "out.csv"
    assert main(["filter", "apply", "--model", str(model_path), str(inp), "-o", str(out)]) == 0
    got = read_command_csv(out)
    np.testing.assert_allclose(got.t, take.t, atol=1e-9)
    ref = run_filter(StreamingFilter.from_file(model_path), take.as_array())
    np.testing.assert_allclose(got.as_array(), ref, atol=1e-8)


def test_cli_apply_with_corrupt_model_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    inp = write_command_csv(np.zeros((5, 2)), tmp_path / "in.csv")
    assert (
        main(["filter", "apply", "--model", str(bad), str(inp), "-o", str(tmp_path / "o.csv")]) == 2
    )
    assert "not a readable quadteleop filter model" in capsys.readouterr().err


def test_cli_export_checks_onnx(model_path, tmp_path, capsys):
    out = tmp_path / "e.onnx"
    assert main(["filter", "export", "--model", str(model_path), "-o", str(out)]) == 0
    assert out.is_file() and "max |diff|" in capsys.readouterr().out


def test_shipped_default_model_loads_and_matches_its_onnx():
    from quadteleop.filter import DEFAULT_MODEL

    if not DEFAULT_MODEL.is_file():
        pytest.skip("no shipped model")
    f = load_filter("default")
    assert f.card["data"]["synthetic"] is True
    pair = make_manoeuvre("reversal", v=0.8, r=1.0, duration_s=2.0, t_event_s=0.5)
    cmds = pair.novice
    a = run_filter(f, cmds.as_array())
    b = run_filter(StreamingFilter.from_file(DEFAULT_MODEL.with_suffix(".onnx")), cmds.as_array())
    assert np.abs(a - b).max() <= 1e-5
    # the learned v dip on a reversal: as deep as the expert's, within 0.03
    assert float(pair.expert.v.min()) < 0.79
    assert a[:, 0].min() == pytest.approx(float(pair.expert.v.min()), abs=0.03)
