"""Takes, pairs, CSV formats and the scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

from quadteleop.cli import main
from quadteleop.demos import (
    DT_S,
    ExpertStyle,
    FormatError,
    Pair,
    Take,
    make_manoeuvre,
    read_command_csv,
    read_pair_csv,
    synth_pairs,
    write_command_csv,
    write_pair_csv,
)
from quadteleop.demos.augment import augment_pair


def test_pair_csv_roundtrip(tmp_path):
    pair = make_manoeuvre("reversal", v=0.7, r=-0.9)
    f = write_pair_csv(pair, tmp_path / "p.csv")
    assert f.read_text().splitlines()[0] == "t,novice_v,novice_r,expert_v,expert_r"
    back = read_pair_csv(f)
    assert back.manoeuvre == "reversal" and back.source == "synthetic"
    np.testing.assert_allclose(back.novice.as_array(), pair.novice.as_array(), atol=1e-8)
    np.testing.assert_allclose(back.expert.as_array(), pair.expert.as_array(), atol=1e-8)


def test_pair_csv_without_sidecar_is_human(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("t,novice_v,novice_r,expert_v,expert_r\n0,0,0,0,0\n0.005,1,0,0.5,0\n")
    p = read_pair_csv(f)
    assert len(p) == 2 and p.source == "human"


def test_command_csv_roundtrip_keeps_times(tmp_path):
    take = Take(np.array([0.1, 0.2, -0.3]), np.array([0.0, 1.0, -1.0]), t0=2.5)
    f = write_command_csv(take, tmp_path / "c.csv")
    assert f.read_text().splitlines()[0] == "t,v,r"
    back = read_command_csv(f)
    np.testing.assert_allclose(back.t, [2.5, 2.505, 2.51])
    np.testing.assert_allclose(back.v, take.v)


@pytest.mark.parametrize(
    "text, msg",
    [
        ("a,b,c\n0,0,0\n", "header"),
        ("t,v,r\n", "no data"),
        ("t,v,r\n0,0,0\n0.01,0,0\n", "time step"),
        ("t,v,r\n0,nan,0\n", "non-finite"),
        ("t,v,r\n0,1.5,0\n", "outside"),
        ("t,v,r\n0,0\n", "fields"),
        ("t,v,r\n0,zero,0\n", "row 2"),
    ],
)
def test_command_csv_rejects_bad_files(tmp_path, text, msg):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(FormatError, match=msg):
        read_command_csv(f)


def test_pair_requires_alignment():
    with pytest.raises(FormatError, match="aligned"):
        Pair(Take(np.zeros(3), np.zeros(3)), Take(np.zeros(4), np.zeros(4), role="expert"))


def _at(pair, t_s):
    return pair.expert.as_array()[int(round(t_s / DT_S))]


def test_to_max_sets_r_at_once_and_raises_v_gradually():
    p = make_manoeuvre("to_max", v=1.0, r=1.0, t_event_s=1.0, rise_s=0.0)
    v, r = _at(p, 1.1)
    assert r == pytest.approx(1.0) and 0.05 < v < 0.3
    assert _at(p, 2.5)[0] == pytest.approx(1.0)


def test_halt_lowers_v_exponentially_and_r_gradually():
    p = make_manoeuvre("halt", v=1.0, r=1.0, t_event_s=1.0, rise_s=0.0)
    style = ExpertStyle()
    v1, r1 = _at(p, 1.0 + style.v_tau_s)
    assert v1 == pytest.approx(np.exp(-1.0), abs=0.05)  # one time constant
    assert r1 == pytest.approx(1.0 - style.v_tau_s / style.r_ramp_s, abs=0.05)  # linear ramp
    assert abs(_at(p, 3.0)).max() < 1e-3


def test_reversal_dips_v_while_r_crosses():
    p = make_manoeuvre("reversal", v=0.8, r=1.0, t_event_s=1.0, rise_s=0.0)
    e = p.expert.as_array()
    i = int(np.argmin(e[:, 0]))
    depth = ExpertStyle().dip_depth
    assert e[i, 0] == pytest.approx(0.8 * (1 - depth), abs=0.02) and abs(e[i, 1]) < 0.3
    assert _at(p, 3.0) == pytest.approx([0.8, -1.0])


def test_expert_is_scale_and_sign_equivariant():
    a = make_manoeuvre("reversal", v=1.0, r=1.0)
    b = make_manoeuvre("reversal", v=-0.5, r=-0.4)
    np.testing.assert_allclose(b.expert.v, -0.5 * a.expert.v, atol=1e-9)
    np.testing.assert_allclose(b.expert.r, -0.4 * a.expert.r, atol=1e-9)


def test_synth_is_deterministic_and_marked_synthetic():
    a, b = synth_pairs(5, seed=3), synth_pairs(5, seed=3)
    assert [p.manoeuvre for p in a] == ["to_max", "halt", "reversal", "mixture", "to_max"]
    for p, q in zip(a, b, strict=True):
        assert p.source == "synthetic"
        np.testing.assert_array_equal(p.expert.as_array(), q.expert.as_array())
    assert not np.array_equal(synth_pairs(5, seed=4)[0].novice.v, a[0].novice.v)


def test_unknown_manoeuvre():
    with pytest.raises(ValueError, match="unknown manoeuvre"):
        make_manoeuvre("backflip")


def test_augment_delays_and_scales():
    p = make_manoeuvre("halt", v=1.0, r=1.0, t_event_s=1.0)
    q = augment_pair(p, delay_s=0.5, scale_v=-0.5, scale_r=0.5)
    assert len(q) == len(p)
    np.testing.assert_allclose(q.expert.v[100:], -0.5 * p.expert.v[:-100])


def test_cli_synth(tmp_path):
    assert main(["demos", "synth", "--out", str(tmp_path), "--n", "3", "--seed", "1"]) == 0
    files = sorted(tmp_path.glob("*.csv"))
    assert len(files) == 3
    assert read_pair_csv(files[0]).source == "synthetic"
    assert (tmp_path / "synthetic.json").is_file()
