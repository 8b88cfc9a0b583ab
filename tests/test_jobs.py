"""The training job process: a version at the end, cancel, a killed job, the held-out rule."""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

import pytest

from quadteleop.app.jobs import HELD_OUT_SYNTHETIC, JobBusy, JobManager, split_pairs
from quadteleop.app.pairs import PairStore
from quadteleop.app.registry import Registry
from quadteleop.app.settings import MODELS_DIR, SYNTHETIC_DIR, Settings
from quadteleop.app.takes import TakeStore


def _seed_pairs(root: Path, stems: list[str]) -> list[str]:
    """Copy synthetic pairs into a pair store under server-style ids."""
    root.mkdir(parents=True, exist_ok=True)
    ids = []
    for k, stem in enumerate(stems):
        pid = f"p-20261215-000000-{k:06x}"
        shutil.copy(SYNTHETIC_DIR / f"{stem}.csv", root / f"{pid}.csv")
        shutil.copy(SYNTHETIC_DIR / f"{stem}.csv.json", root / f"{pid}.csv.json")
        ids.append(pid)
    return ids


@pytest.fixture()
def manager(tmp_path: Path):
    data = tmp_path / "data"
    _seed_pairs(data / "pairs", ["pair_000_to_max", "pair_001_halt", "pair_002_reversal"])
    registry = Registry(data / "models", MODELS_DIR / "filter" / "default.pt")
    pairs = PairStore(data / "pairs", TakeStore(data / "takes"))
    activated: list[str] = []
    jm = JobManager(Settings(data_dir=data), registry, pairs, activate=activated.append,
                    tiny_suite=False)
    jm.activated = activated
    yield jm
    jm.shutdown()


def _wait(jm: JobManager, jid: str, cond, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = jm.get(jid)
        if cond(job):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job did not get there: {jm.get(jid)}")


def test_split_pairs_holds_out_synthetic_and_every_fifth_of_many() -> None:
    few = [(f"p{k}", Path(f"/x/p{k}.csv")) for k in range(3)]
    train, held = split_pairs(few, include_synthetic=False, synthetic_dir=SYNTHETIC_DIR)
    assert [n for n, _ in train] == ["p0", "p1", "p2"]
    assert [n.split("/")[1] for n, _ in held] == list(HELD_OUT_SYNTHETIC)
    train, held = split_pairs(few, include_synthetic=True, synthetic_dir=SYNTHETIC_DIR)
    assert len(train) == 3 + 12 and not {n for n, _ in train} & {n for n, _ in held}
    five = [(f"p{k:02d}", Path(f"/x/p{k}.csv")) for k in range(5)]
    train, held = split_pairs(five, include_synthetic=False, synthetic_dir=SYNTHETIC_DIR)
    assert [n for n, _ in held][0] == "p04" and len(train) == 4
    many = [(f"p{k:02d}", Path(f"/x/p{k}.csv")) for k in range(10)]
    train, held = split_pairs(many, include_synthetic=False, synthetic_dir=SYNTHETIC_DIR)
    assert {"p04", "p09"} <= {n for n, _ in held} and len(train) == 8


@pytest.mark.slow
def test_a_short_job_makes_a_version_with_its_card(manager: JobManager, tmp_path: Path) -> None:
    jid = manager.start("all", include_synthetic=False, max_epochs=2, activate="if_better")
    with pytest.raises(JobBusy):
        manager.start("all")
    seen = []
    job = _wait(manager, jid, lambda j: seen.append(j["epoch"]) or j["state"] != "running")
    assert job["state"] == "done", job
    assert 1 in seen and job["progress"] == 1.0 and job["epoch"] == 2
    card = manager.registry.get(job["version"])
    assert card["parent"] == "default" and card["epochs_run"] == 2
    assert {p["id"] for p in card["pairs"]} == {p["id"] for p in manager.pairs.list()}
    assert card["val_mse"]["new"] > 0 and card["val_mse"]["active"] > 0
    assert card["val_mse"]["on"] == "held-out synthetic pairs"  # fewer than 5 user pairs
    assert card["val_mse"]["by_set"]["synthetic"]["pairs"] == 4
    # the default was trained on the held-out synthetic pairs, and the card says so
    assert sorted(card["val_mse"]["active_trained_on_held_out"]) == sorted(HELD_OUT_SYNTHETIC)
    assert job["activated"] == (card["val_mse"]["new"] < card["val_mse"]["active"])
    assert list((tmp_path / "data" / "models" / ".tmp").iterdir()) == []


@pytest.mark.slow
def test_cancel_stops_within_two_seconds_and_makes_no_version(manager: JobManager,
                                                               tmp_path: Path) -> None:
    jid = manager.start("all", include_synthetic=True, max_epochs=200)
    _wait(manager, jid, lambda j: j["epoch"] >= 1)
    t0 = time.monotonic()
    job = manager.cancel(jid)
    assert time.monotonic() - t0 <= 2.0
    assert job["state"] == "cancelled" and manager.state_field()["state"] == "cancelled"
    assert [v["version"] for v in manager.registry.versions()] == ["default"]
    assert list((tmp_path / "data" / "models").rglob("*.pt")) == []


@pytest.mark.slow
def test_a_killed_job_leaves_no_model(manager: JobManager, tmp_path: Path) -> None:
    jid = manager.start("all", include_synthetic=True, max_epochs=200)
    _wait(manager, jid, lambda j: j["epoch"] >= 1)
    os.kill(manager._run["proc"].pid, signal.SIGKILL)
    job = _wait(manager, jid, lambda j: j["state"] != "running", timeout=10)
    assert job["state"] == "failed" and "exit code" in job["error"]
    assert [v["version"] for v in manager.registry.versions()] == ["default"]
    assert list((tmp_path / "data" / "models").rglob("*.pt")) == []
