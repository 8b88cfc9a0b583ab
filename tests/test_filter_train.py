"""Training: the library function, the CLI, determinism, cancelling, the linear-filter argument."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from quadteleop.cli import main
from quadteleop.demos import ExpertStyle, make_manoeuvre, write_pair_csv
from quadteleop.filter import evaluate, full_window_outputs, train_filter
from quadteleop.filter.model_io import load_model
from quadteleop.filter.networks import build_network

FAST = dict(windows_per_epoch=512, min_epochs=1)

torch.set_num_threads(1)  # tests share 2 cores with other jobs


@pytest.fixture(scope="module")
def two_pair_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("pairs")
    a = write_pair_csv(
        make_manoeuvre("to_max", v=0.9, r=0.7, duration_s=2.5, t_event_s=0.5), d / "a.csv"
    )
    b = write_pair_csv(
        make_manoeuvre("halt", v=0.8, r=-0.6, duration_s=2.5, t_event_s=0.8), d / "b.csv"
    )
    return [a, b]


def test_cli_train_on_two_pairs_lowers_the_loss(two_pair_files, tmp_path):
    out = tmp_path / "m.pt"
    rc = main(
        [
            "filter",
            "train",
            "--pairs",
            *map(str, two_pair_files),
            "--out",
            str(out),
            "--epochs",
            "6",
            "--seed",
            "0",
        ]
    )
    assert rc == 0 and out.is_file()
    card = json.loads((tmp_path / "m.pt.json").read_text())
    for key in ("arch", "data", "losses", "version", "date", "stopping_rule"):
        assert key in card
    assert card["arch"] == "proposed" and card["data"]["n_pairs"] == 2
    assert card["data"]["pairs"][0]["sha256"]
    net = load_model(out)[0]
    torch.manual_seed(0)
    untrained = build_network("proposed").eval()
    from quadteleop.demos import read_pair_csv

    pairs = [read_pair_csv(f) for f in two_pair_files]
    assert evaluate(net, pairs) < 0.5 * evaluate(untrained, pairs)


def test_training_is_deterministic_for_a_seed(two_pair_files):
    a = train_filter(two_pair_files, epochs=2, seed=3, **FAST)
    b = train_filter(two_pair_files, epochs=2, seed=3, **FAST)
    assert a.train_losses == b.train_losses
    for (k, x), (_, y) in zip(
        a.model.state_dict().items(), b.model.state_dict().items(), strict=True
    ):
        assert torch.equal(x, y), k


def test_progress_callback_and_cancel(two_pair_files, tmp_path):
    seen = []

    def cb(epoch, total, tl, vl):
        seen.append((epoch, total))
        return epoch < 2  # False at epoch 2 -> stop

    res = train_filter(two_pair_files, epochs=50, progress=cb, out=tmp_path / "c.pt", **FAST)
    assert seen == [(1, 50), (2, 50)] and res.cancelled and (tmp_path / "c.pt").is_file()

    def boom(*_):
        raise RuntimeError("user pressed stop")

    with pytest.raises(RuntimeError, match="stop"):
        train_filter(two_pair_files, epochs=5, progress=boom, out=tmp_path / "x.pt", **FAST)
    assert not (tmp_path / "x.pt").exists()


def test_train_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="no training pairs"):
        train_filter([])
    with pytest.raises(ValueError, match="unknown architecture"):
        train_filter([make_manoeuvre("halt")], arch="transformer")
    with pytest.raises(FileNotFoundError):
        train_filter([tmp_path / "nope"])


def test_linear_filter_peaks_on_the_mirrored_reversal_while_the_network_dips():
    """Section V-B: a linear filter fitted on r: +1 -> -1 (with the expert's v dip)
    raises v on r: -1 -> +1; the proposed network dips on both."""
    # a pronounced dip (60 % over 0.6 s, r over 0.5 s) makes the asymmetry plain
    deep = ExpertStyle(r_ramp_s=0.5, dip_s=0.6, dip_depth=0.6)
    fit = make_manoeuvre("reversal", v=0.8, r=1.0, style=deep)
    mirror = make_manoeuvre("reversal", v=0.8, r=-1.0, style=deep)
    assert fit.expert.v.min() < 0.4  # the expert dips

    lin = train_filter([fit], arch="linear").model
    v_fit = full_window_outputs(lin, fit.novice.as_array())[:, 0]
    v_mir = full_window_outputs(lin, mirror.novice.as_array())[:, 0]
    assert v_fit.min() < 0.5  # it copies the dip it was fitted on...
    assert v_mir.max() > 0.95  # ...and peaks on the mirror (up to the clamp at 1)

    net = train_filter(
        [fit], arch="proposed", epochs=25, seed=0, windows_per_epoch=1024, min_epochs=25
    ).model
    n_fit = full_window_outputs(net, fit.novice.as_array())[:, 0]
    n_mir = full_window_outputs(net, mirror.novice.as_array())[:, 0]
    assert n_fit.min() < 0.55 and n_mir.min() < 0.55  # dips on both
    assert n_mir.max() <= 0.8 + 1e-3  # and never peaks
    np.testing.assert_allclose(n_fit, n_mir, atol=1e-5)


@pytest.mark.slow
def test_generalisation_with_five_demonstrations():
    """Fig. 7 in small: proposed <= 2e-4 with 5 demos and >= 10x below the dense baseline."""
    from pathlib import Path

    from quadteleop.filter.cli import generalization_experiment

    shipped = Path(__file__).resolve().parents[1] / "recordings" / "synthetic"
    res = generalization_experiment([shipped], ["proposed", "dense"], [5], log=lambda s: None)
    prop, dense = res["table"]["proposed"]["5"], res["table"]["dense"]["5"]
    assert prop <= 2e-4 and dense >= 10 * prop
    sym = res["symmetry"]
    assert sym["linear"]["v_max_mirror"] > 0.95 and sym["proposed"]["v_min_mirror"] < 0.6
