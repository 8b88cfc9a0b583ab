"""The take store and recorder, with a fake row source (no server, no loop)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from quadteleop.app.takes import FLUSH_S, TakeBusy, TakeNotFound, TakeStore
from quadteleop.app.teach_io import LabelError
from quadteleop.demos.formats import read_command_csv
from teach_fakes import feed, record, rows_for


def _cmd(n: int = 600) -> np.ndarray:
    t = np.arange(n) * 0.005
    return np.stack([np.clip(t - 1.0, 0, 1), 0.5 * np.sin(t)], axis=1)


def test_take_round_trip(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    cmd = _cmd()
    events = [{"t": 10.0, "kind": "estop", "reason": "test"}]
    store.start("novice", "first try", state={"filter": {"mode": "learned", "model": "default"}})
    assert store.recording["role"] == "novice"
    feed(store, rows_for(cmd), events)
    meta = store.stop()
    assert store.recording is None
    assert meta["status"] == "complete" and meta["samples"] == cmd.shape[0]
    assert meta["filter"] == {"mode": "learned", "model": "default"}
    assert meta["summary"]["events"] == 1
    assert [m["id"] for m in store.list()] == [meta["id"]]
    take = read_command_csv(store.command_csv(meta["id"]))
    np.testing.assert_allclose(take.as_array(), cmd, atol=1e-8)
    cols = store.rows(meta["id"])
    np.testing.assert_allclose(cols["filt_v"], 0.9 * cmd[:, 0], atol=1e-8)
    assert not (tmp_path / "takes" / ".recording" / meta["id"]).exists()


def test_rows_reach_disk_while_recording(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    meta = store.start("expert", "")
    feed(store, rows_for(_cmd(100)))
    rows_file = tmp_path / "takes" / ".recording" / meta["id"] / "rows.csv"
    deadline = time.monotonic() + 10 * FLUSH_S
    while time.monotonic() < deadline and rows_file.read_text().count("\n") < 101:
        time.sleep(0.02)
    assert rows_file.read_text().count("\n") == 101  # header + every row, before stop
    store.stop()


def test_one_take_at_a_time_and_stop_without_take(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    with pytest.raises(TakeBusy):
        store.stop()
    store.start("novice", "a")
    with pytest.raises(TakeBusy):
        store.start("expert", "b")
    store.stop()


def test_start_rows_before_start_t_are_dropped(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    store.start("novice", "", start_t=11.0)
    feed(store, rows_for(_cmd(400), t0=10.0))  # 10.0 .. 11.995
    meta = store.stop()
    assert meta["samples"] == 200 and abs(meta["t_start"] - 11.0) < 1e-6


def test_labels_are_sanitised_or_refused(tmp_path: Path) -> None:
    root = tmp_path / "data" / "takes"
    store = TakeStore(root)
    stored = {}
    for label in ["../x", "a/b", "nul\x00here", "déjà vu ходьба 🚀", "  two   spaces\n"]:
        stored[label] = record(store, _cmd(50), "novice", label)["label"]
    assert stored["../x"] == "../x" and stored["a/b"] == "a/b"
    assert stored["nul\x00here"] == "nulhere"
    assert stored["déjà vu ходьба 🚀"] == "déjà vu ходьба 🚀"
    assert stored["  two   spaces\n"] == "two spaces"
    with pytest.raises(LabelError):
        store.start("novice", "x" * 300)
    # every file is inside the take folders, and no name comes from a label
    for p in tmp_path.rglob("*"):
        assert root in p.parents or p in (root, root.parent), p
        assert ".." not in p.name and "x" * 20 not in p.name
    names = {p.name for p in root.iterdir()}
    assert names == {".recording", *(m["id"] for m in store.list())}


def test_bad_ids_are_not_found(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    (tmp_path / "secret").write_text("x")
    for bad in ["../secret", "a/b", "t-x\x00", "", "..", "t-20261215-000000-zzzzzz"]:
        with pytest.raises(TakeNotFound):
            store.get(bad)
        with pytest.raises(TakeNotFound):
            store.delete(bad)


def test_update_and_delete(tmp_path: Path) -> None:
    store = TakeStore(tmp_path / "takes")
    meta = record(store, _cmd(50), "novice", "old")
    new = store.update(meta["id"], label="halt", role="expert")
    assert (new["label"], new["role"], new["manoeuvre"]) == ("halt", "expert", "halt")
    assert store.get(meta["id"])["role"] == "expert"
    with pytest.raises(ValueError):
        store.update(meta["id"], role="teacher")
    store.delete(meta["id"])
    assert store.list() == []


_CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
    import numpy as np
    from teach_fakes import rows_for
    from quadteleop.app.takes import TakeStore
    store = TakeStore(__import__("pathlib").Path({root!r}))
    store.start("novice", "cut off", guided="halt", cue={{"manoeuvre": "halt", "go_t": 11.0}})
    rows = rows_for(np.zeros((200 * 60, 2)), t0=10.0)
    t0 = time.monotonic()
    for k in range(0, len(rows), 4):           # 50 batches a second, in real time
        while time.monotonic() < t0 + k * 0.005:
            time.sleep(0.001)
        store.on_batch({{"rows": rows[k:k + 4], "events": []}})
        print(rows[k + 3][0], flush=True)
""")


def test_kill_9_during_a_take_is_recovered(tmp_path: Path) -> None:
    root = tmp_path / "takes"
    code = _CHILD.format(tests=str(Path(__file__).parent), root=str(root))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    last = None
    while True:
        line = proc.stdout.readline()
        last = float(line)
        if last >= 12.5:  # 2.5 s of rows handed over
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(5)
    store = TakeStore(root)
    assert store.list() == []
    assert len(store.recover()) == 1
    (meta,) = store.list()
    assert meta["status"] == "interrupted" and meta["guided"] == "halt"
    cols = store.rows(meta["id"])
    assert cols["t"][-1] >= last - 1.0  # misses at most 1 s
    assert meta["cue"]["index"] == 200  # go at 11.0 s, first row at 10.0 s
    assert read_command_csv(store.command_csv(meta["id"])).v.size == cols["t"].size
    assert json.loads((root / meta["id"] / "meta.json").read_text())["status"] == "interrupted"
    assert not any((root / ".recording").iterdir())
