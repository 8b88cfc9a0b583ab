"""Pairing takes: by cue, by movement onset, with a manual offset; trim, pad and refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadteleop.app.pairs import (
    MIN_PAIR_S,
    ONSET_THRESHOLD,
    PAD_MAX_S,
    PairError,
    PairNotFound,
    PairStore,
    onset_index,
)
from quadteleop.app.takes import TakeStore
from quadteleop.demos.expert import expert_response
from quadteleop.demos.formats import read_pair_csv
from teach_fakes import record


def _step(n: int, at: int, start=(0.0, 0.0), target=(1.0, 1.0)) -> np.ndarray:
    out = np.tile(np.asarray(start, float), (n, 1))
    out[at:] = target
    return out


@pytest.fixture()
def stores(tmp_path: Path) -> tuple[TakeStore, PairStore]:
    takes = TakeStore(tmp_path / "takes")
    return takes, PairStore(tmp_path / "pairs", takes)


def test_guided_takes_pair_by_cue(stores) -> None:
    takes, pairs = stores
    # novice: 1.0 s of pre-roll, go at sample 200; expert: 0.6 s of pre-roll (go at 120)
    nov = _step(1000, 200)
    exp = expert_response(_step(900, 120))
    a = record(takes, nov, "novice", "", t0=20.0, guided="to_max", go_t=21.0)
    b = record(takes, exp, "expert", "", t0=50.0, guided="to_max", go_t=50.6)
    meta = pairs.create(a["id"], b["id"])
    assert meta["alignment"]["method"] == "cue" and meta["manoeuvre"] == "to_max"
    pair = read_pair_csv(pairs.csv_path(meta["id"]))
    # the common pre-roll is the expert's 0.6 s; both steps start at the same sample
    assert onset_index(pair.novice.as_array()) == 120
    assert np.argmax(pair.expert.v > 1e-6) == 120
    # the novice's end (880 samples after its go); the expert (780 after go) held for 20
    assert len(pair) == meta["samples"] == 120 + 800
    assert meta["alignment"]["expert_padded_samples"] == 20
    assert pair.source == "human"
    assert [m["id"] for m in pairs.list()] == [meta["id"]]


def test_free_takes_pair_by_onset_and_offset(stores) -> None:
    takes, pairs = stores
    nov = _step(800, 300, target=(0.8, -0.4))
    exp = expert_response(_step(800, 100, target=(0.8, -0.4)))
    a = record(takes, nov, "novice", "walk")
    b = record(takes, exp, "expert", "walk")
    meta = pairs.create(a["id"], b["id"])
    al = meta["alignment"]
    assert al["method"] == "onset" and al["onset_threshold"] == ONSET_THRESHOLD
    pair = read_pair_csv(pairs.csv_path(meta["id"]))
    on_n = onset_index(pair.novice.as_array())
    assert on_n == 100  # 300 - 200 samples of novice pre-roll trimmed to the expert's
    assert pair.expert.v[on_n - 1] == 0.0 and pair.expert.v[on_n + 5] > 0.0
    # +0.1 s delays the expert by 20 samples
    late = read_pair_csv(pairs.csv_path(pairs.create(a["id"], b["id"], offset_s=0.1)["id"]))
    on_l = onset_index(late.novice.as_array())
    assert late.expert.v[on_l + 19] == 0.0 and late.expert.v[on_l + 21] > 0.0


def test_the_shorter_take_is_padded_up_to_the_limit(stores) -> None:
    takes, pairs = stores
    nov = _step(1400, 200)
    exp = _step(600, 200)  # ends 4 s earlier than the novice
    meta = pairs.create(record(takes, nov, "novice", "m")["id"],
                        record(takes, exp, "expert", "m")["id"])
    pad = int(round(PAD_MAX_S / 0.005))
    assert meta["samples"] == 600 + pad
    assert meta["alignment"]["expert_padded_samples"] == pad
    pair = read_pair_csv(pairs.csv_path(meta["id"]))
    assert np.all(pair.expert.v[600:] == 1.0)  # held at its last command


def test_refusals(stores) -> None:
    takes, pairs = stores
    nov = record(takes, _step(600, 200), "novice", "to_max")
    exp = record(takes, _step(600, 200), "expert", "halt")
    with pytest.raises(PairError) as err:
        pairs.create(nov["id"], exp["id"])
    assert err.value.status == 409 and "force" in str(err.value)
    forced = pairs.create(nov["id"], exp["id"], force=True)
    assert forced["forced"] and forced["manoeuvre"] == "to_max+halt"
    with pytest.raises(PairError, match="novice take and an expert"):
        pairs.create(exp["id"], nov["id"], force=True)
    still = record(takes, np.zeros((600, 2)), "expert", "to_max")
    with pytest.raises(PairError, match="onset"):
        pairs.create(nov["id"], still["id"])
    assert pairs.create(nov["id"], still["id"], offset_s=0.0)["alignment"]["method"] == "start"
    short = record(takes, _step(150, 50), "expert", "to_max")
    with pytest.raises(PairError, match=f"at least {MIN_PAIR_S}"):
        pairs.create(record(takes, _step(150, 50), "novice", "to_max")["id"], short["id"])


def test_sidecar_and_delete(stores) -> None:
    takes, pairs = stores
    meta = pairs.create(record(takes, _step(600, 200), "novice", "x")["id"],
                        record(takes, _step(600, 250), "expert", "x")["id"])
    side = json.loads(Path(str(pairs.csv_path(meta["id"])) + ".json").read_text())
    assert side["novice"] == meta["novice"] and side["samples"] == meta["samples"]
    assert [i for i, _ in pairs.select("all")] == [meta["id"]]
    pairs.delete(meta["id"])
    assert pairs.list() == []
    for bad in [meta["id"], "../takes", "p-1/../../x"]:
        with pytest.raises(PairNotFound):
            pairs.get(bad)
