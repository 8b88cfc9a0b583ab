"""Issue 14 for real: a uvicorn server, a WebSocket "human" and a REST client.

Guided takes of each manoeuvre, pairs, a retrain whose card lists them, an activation without
a jump; kill -9 during a take (and a job); bad models; bad names; cancel within 2 s.
"""

from __future__ import annotations

import asyncio
import csv
import io
import math
import os
import signal
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from live import LiveServer
from quadteleop.app.guided import AFTER_S, CUES, PRE_S
from quadteleop.app.registry import MAX_UPLOAD_BYTES
from quadteleop.app.settings import MODELS_DIR
from quadteleop.demos.expert import expert_response, novice_steps
from quadteleop.demos.formats import DT_S, read_command_csv
from wsclient import Driver

pytestmark = pytest.mark.e2e
DEFAULT_PT = MODELS_DIR / "filter" / "default.pt"


class Human(Driver):
    """The test's operator: streams ``script(loop_t) -> (v, r)`` at 100 Hz, deadman held."""

    def __init__(self, url: str) -> None:
        super().__init__(url)
        self.script = lambda t: (0.0, 0.0)
        self._streamer: asyncio.Task | None = None

    async def start_streaming(self) -> None:
        self._streamer = asyncio.create_task(self._stream())

    async def _stream(self) -> None:
        t0, k = time.monotonic(), 0
        while True:
            t = self.states[-1][1]["t"] if self.states else 0.0
            v, r = self.script(t)
            await self.input(float(v), float(r), True)
            k += 1
            await asyncio.sleep(max(0.0, t0 + k / 100.0 - time.monotonic()))

    async def close(self) -> None:
        if self._streamer is not None:
            self._streamer.cancel()
        await super().close()

    def cues(self, take: str | None = None) -> list[dict]:
        return [m for m in self.others if m.get("type") == "cue"
                and (take is None or m.get("take") == take)]

    async def wait_cue(self, take: str, phase: str, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for c in self.cues(take):
                if c["phase"] == phase:
                    return c
            await asyncio.sleep(0.02)
        raise TimeoutError(f"no {phase} cue for {take}: {self.cues(take)}")


def guided_script(role: str, manoeuvre: str, go_t: float):
    """The novice steps to the target at "go"; the expert answers like the scripted expert."""
    start, target = CUES[manoeuvre]
    n = int(round((PRE_S + AFTER_S + 2.0) / DT_S))
    nov = novice_steps([(PRE_S, *target)], n, start=start, rise_s=0.02)
    cmd = nov if role == "novice" else expert_response(nov)
    t0 = go_t - PRE_S

    def script(t: float) -> tuple[float, float]:
        if t < t0:
            return start
        return tuple(cmd[min(n - 1, int(round((t - t0) / DT_S)))])

    return script


def rows_of(text: str) -> dict[str, np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    data = np.asarray([[float(c) for c in r] for r in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(rows[0])}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("teach") / "data", viser=False) as srv:
        yield srv


def api(srv: LiveServer, client_id: str | None = None) -> httpx.AsyncClient:
    headers = {"X-Client-Id": client_id} if client_id else {}
    return httpx.AsyncClient(base_url=srv.url, headers=headers, timeout=30)


@pytest.mark.slow
def test_whole_flow_guided_takes_pairs_retrain_activate(server: LiveServer) -> None:
    async def flow() -> None:
        async with Human(server.ws_url) as h, api(server) as rest:
            await h.take()
            await h.reset_robot()
            rest.headers["X-Client-Id"] = h.client_id
            await h.start_streaming()
            pairs = {}
            for m in ("to_max", "halt", "reversal"):
                ids = {}
                for role in ("novice", "expert"):
                    h.script = lambda t, s=CUES[m][0]: s
                    r = await rest.post("/api/takes/start",
                                        json={"role": role, "label": f"{m} {role}", "guided": m})
                    assert r.status_code == 200, r.text
                    tid, cue = r.json()["id"], r.json()["cue"]
                    h.script = guided_script(role, m, cue["go_t"])
                    await h.wait_cue(tid, "done", 20)
                    phases = [c["phase"] for c in h.cues(tid)]
                    assert phases[0] == "countdown" and "go" in phases and phases[-1] == "done"
                    assert {c["go_t"] for c in h.cues(tid)} == {cue["go_t"]}
                    meta = (await rest.get(f"/api/takes/{tid}")).json()
                    assert meta["status"] == "complete" and meta["guided"] == m
                    assert abs(meta["cue"]["index"] - PRE_S / DT_S) <= 1
                    assert abs(meta["samples"] - (PRE_S + AFTER_S) / DT_S) <= 1
                    ids[role] = tid
                r = await rest.post("/api/pairs", json={"novice": ids["novice"],
                                                        "expert": ids["expert"],
                                                        "offset_s": None})
                assert r.status_code == 200, r.text
                assert r.json()["alignment"]["method"] == "cue" and r.json()["manoeuvre"] == m
                pairs[m] = r.json()["id"]
            csv_text = (await rest.get(f"/api/pairs/{pairs['halt']}/csv")).text
            assert csv_text.startswith("t,novice_v,novice_r,expert_v,expert_r")

            # a short retrain on those pairs; progress arrives in the state's job field
            h.script = lambda t: (0.3, 0.0)
            r = await rest.post("/api/train", json={"pairs": list(pairs.values()),
                                                    "include_synthetic": False,
                                                    "max_epochs": 3, "activate": "manual"})
            assert r.status_code == 200, r.text
            job = r.json()["job"]
            n0 = len(h.states)
            done = await h.wait_for(lambda s: (s.get("job") or {}).get("id") == job
                                    and s["job"]["state"] != "running", 600, n0)
            assert done["job"]["state"] == "done", done["job"]
            running = [(t, s["job"]) for t, s in h.states[n0:]
                       if (s.get("job") or {}).get("state") == "running"]
            assert {j["phase"] for _, j in running} >= {"training", "evaluating"}
            gaps = np.diff([t for t, _ in running])
            assert gaps.max() < 1.0  # the job's progress reaches the client at 1 Hz or more
            epochs = [j["epoch"] for _, j in running]
            assert epochs == sorted(epochs) and max(epochs) == 3
            assert all(j["eta_s"] is None or j["eta_s"] >= 0 for _, j in running)
            version = done["job"]["version"]
            card = (await rest.get(f"/api/models/{version}")).json()
            assert {p["id"] for p in card["pairs"]} == set(pairs.values())
            assert card["epochs_run"] == 3 and card["parent"] == "default"
            assert card["val_mse"]["new"] > 0 and card["val_mse"]["active"] > 0
            assert card["tiny_suite"]["falls"] >= 0 and card["tiny_suite"]["peak_roll_rad"] > 0

            # activation in the middle of a take: the operator speeds up, then the model swaps
            h.script = lambda t: (0.3, 0.2)
            await asyncio.sleep(1.5)
            tid = (await rest.post("/api/takes/start",
                                   json={"role": "expert", "label": "swap"})).json()["id"]
            await asyncio.sleep(1.0)
            h.script = lambda t: (0.9, 0.2)  # the filter ramps v up over about 0.6 s
            await asyncio.sleep(0.3)
            r = await rest.post(f"/api/models/{version}/activate")
            assert r.status_code == 200, r.text
            n = len(h.states)
            nxt = await h.wait_for(lambda s: True, 2, n)
            assert nxt["filter"]["model"] == version
            await asyncio.sleep(1.5)
            await rest.post("/api/takes/stop")
            rows = rows_of((await rest.get(f"/api/takes/{tid}/rows")).text)
            events = (await rest.get(f"/api/takes/{tid}/events")).json()
            t_sw = next(e["t"] for e in events if e["kind"] == "model")
            dv = np.abs(np.diff(rows["filt_v"]))
            t = rows["t"][1:]
            before = dv[(t >= t_sw - 1.0) & (t < t_sw)].max()
            after = dv[(t >= t_sw) & (t < t_sw + 1.0)].max()
            print(f"largest tick-to-tick change of filtered v: {before:.5f} in the second "
                  f"before the swap, {after:.5f} in the second after")
            k = int(np.argmax(np.where((t >= t_sw) & (t < t_sw + 1.0), dv, 0.0)))
            near = {c: rows[c][k - 3:k + 4].tolist() for c in
                    ("t", "seq", "raw_v", "filt_v", "watchdog", "deadman", "estop")}
            assert after <= before, (t_sw, events, near)
            models = (await rest.get("/api/models")).json()
            assert models["active"] == version
            # a rollback is an activation of an older version
            r = await rest.post("/api/models/default/activate")
            assert r.status_code == 200 and r.json()["previous"] == version

    asyncio.run(flow())


def test_bad_models_are_refused_and_the_active_one_stays(server: LiveServer,
                                                         tmp_path: Path) -> None:
    from quadteleop.filter.model_io import save_model
    from quadteleop.filter.networks import build_network, full_config

    good = DEFAULT_PT.read_bytes()
    net = build_network("proposed", **full_config("proposed", channels=8))
    wrong = save_model(net, "proposed", full_config("proposed"), {}, tmp_path / "w.pt")
    cases = {"corrupt": (b"\x00garbage" * 4000, 422), "truncated": (good[:100_000], 422),
             "wrong_arch": (wrong.read_bytes(), 422),
             "oversized": (b"\0" * (MAX_UPLOAD_BYTES + 10), 413)}
    base = httpx.get(server.url + "/api/models").json()
    state_model = httpx.get(server.url + "/api/status").json()["filter"]["model"]
    for name, (data, code) in cases.items():
        r = httpx.post(server.url + "/api/models", content=data, timeout=30,
                       headers={"Content-Type": "application/octet-stream"})
        assert r.status_code == code, (name, r.text)
        assert r.json()["detail"], name
        print(f"{name}: {r.status_code} {r.json()['detail'][:110]}")
    assert httpx.get(server.url + "/api/models").json() == base
    assert httpx.get(server.url + "/api/status").json()["filter"]["model"] == state_model


def test_bad_names_are_stored_safely_or_refused(server: LiveServer) -> None:
    async def go() -> None:
        async with Driver(server.ws_url) as d, api(server) as rest:
            await d.take()
            rest.headers["X-Client-Id"] = d.client_id
            before = sorted(p.name for p in server.data_dir.parent.iterdir())
            stored = {}
            for label in ["../x", "a/b", "nul\x00byte", "đi bộ 🚀 ходьба", "x" * 300]:
                r = await rest.post("/api/takes/start", json={"role": "novice", "label": label})
                if label == "x" * 300:
                    assert r.status_code == 422 and "too long" in r.text
                    continue
                assert r.status_code == 200, r.text
                await asyncio.sleep(0.1)
                stored[label] = (await rest.post("/api/takes/stop")).json()
            assert stored["../x"]["label"] == "../x" and stored["a/b"]["label"] == "a/b"
            assert stored["nul\x00byte"]["label"] == "nulbyte"
            assert stored["đi bộ 🚀 ходьба"]["label"] == "đi bộ 🚀 ходьба"
            tid = stored["a/b"]["id"]
            r = await rest.patch(f"/api/takes/{tid}", json={"label": "../../etc/passwd\x00"})
            assert r.status_code == 200 and r.json()["label"] == "../../etc/passwd"
            r = await rest.patch(f"/api/takes/{tid}", json={"label": "y" * 300})
            assert r.status_code == 422
            for bad in ["..%2F..%2Fx", "%2e%2e", "a%00b", "..", "t-" + "9" * 300]:
                for path in (f"/api/takes/{bad}", f"/api/takes/{bad}/csv",
                             f"/api/pairs/{bad}/csv", f"/api/models/{bad}",
                             f"/api/train/{bad}"):
                    assert (await rest.get(path)).status_code == 404, path
            r = await rest.post("/api/pairs", json={"novice": "../x", "expert": tid})
            assert r.status_code == 404
            r = await rest.post("/api/models?label=../x%00", content=DEFAULT_PT.read_bytes())
            assert r.status_code == 201 and r.json()["label"] == "../x"
            assert (await rest.post("/api/models/..%2Fv1/activate")).status_code == 404
            # nothing outside the data directory; no name there made from a label
            assert sorted(p.name for p in server.data_dir.parent.iterdir()) == before
            for p in server.data_dir.rglob("*"):
                assert p.resolve().is_relative_to(server.data_dir.resolve())
                assert "passwd" not in p.name and p.name not in ("x", "b")

    asyncio.run(go())


@pytest.mark.slow
def test_cancel_stops_within_two_seconds(server: LiveServer) -> None:
    async def go() -> None:
        async with Driver(server.ws_url) as d, api(server) as rest:
            r = await rest.post("/api/train", json={"pairs": "all", "include_synthetic": True,
                                                    "max_epochs": 200, "activate": "if_better"})
            assert r.status_code == 200, r.text
            job = r.json()["job"]
            await d.wait_for(lambda s: (s.get("job") or {}).get("id") == job
                             and s["job"]["epoch"] >= 1, 120)
            versions = (await rest.get("/api/models")).json()["versions"]
            t0 = time.monotonic()
            r = await rest.delete(f"/api/train/{job}")
            took = time.monotonic() - t0
            assert r.status_code == 200 and r.json()["state"] == "cancelled"
            n = len(d.states)
            st = await d.wait_for(lambda s: True, 2, n)
            print(f"cancel took {took:.2f} s; state job: {st['job']}")
            assert took <= 2.0
            assert st["job"]["state"] == "cancelled"
            assert (await rest.get("/api/models")).json()["versions"] == versions

    asyncio.run(go())


@pytest.mark.slow
def test_a_killed_job_leaves_no_model(server: LiveServer) -> None:
    r = httpx.post(server.url + "/api/train", json={"pairs": "all", "include_synthetic": True,
                                                    "max_epochs": 200})
    job = r.json()["job"]
    deadline = time.monotonic() + 120
    while httpx.get(f"{server.url}/api/train/{job}").json()["epoch"] < 1:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    before = httpx.get(server.url + "/api/models").json()
    os.kill(httpx.get(f"{server.url}/api/train/{job}").json()["pid"], signal.SIGKILL)
    while (rec := httpx.get(f"{server.url}/api/train/{job}").json())["state"] == "running":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert rec["state"] == "failed" and "exit code" in rec["error"]
    assert httpx.get(server.url + "/api/models").json() == before
    assert list((server.data_dir / "models" / ".tmp").iterdir()) == []


@pytest.mark.slow
def test_kill_9_during_a_take_and_a_job_then_restart(tmp_path: Path) -> None:
    data = tmp_path / "data"

    async def record_then_die(srv: LiveServer) -> float:
        async with Human(srv.ws_url) as h, api(srv) as rest:
            await h.take()
            rest.headers["X-Client-Id"] = h.client_id
            h.script = lambda t: (0.5 + 0.3 * math.sin(t), 0.2)
            await h.start_streaming()
            r = await rest.post("/api/takes/start", json={"role": "novice", "label": "cut"})
            assert r.status_code == 200, r.text
            r = await rest.post("/api/train", json={"pairs": "all", "include_synthetic": True,
                                                    "max_epochs": 200})
            assert r.status_code == 200, r.text
            await h.wait_for(lambda s: (s.get("job") or {}).get("epoch", 0) >= 1, 120)
            await asyncio.sleep(0.5)
            t_seen = h.state["t"]
            srv.kill()
            return t_seen

    srv = LiveServer(data, viser=False).start()
    try:
        t_seen = asyncio.run(record_then_die(srv))
    finally:
        srv.stop()
    with LiveServer(data, viser=False) as srv2:
        (meta,) = httpx.get(srv2.url + "/api/takes").json()
        assert meta["status"] == "interrupted" and meta["label"] == "cut"
        rows = rows_of(httpx.get(f"{srv2.url}/api/takes/{meta['id']}/rows").text)
        missing = t_seen - rows["t"][-1]
        print(f"interrupted take: {rows['t'].size} rows, missing {missing:.3f} s")
        assert missing <= 1.0
        p = tmp_path / "cut.csv"
        p.write_text(httpx.get(f"{srv2.url}/api/takes/{meta['id']}/csv").text)
        assert read_command_csv(p).v.size == rows["t"].size
        models = httpx.get(srv2.url + "/api/models").json()
        assert [v["version"] for v in models["versions"]] == ["default"]
        assert list((data / "models").rglob("*.pt")) == []


def test_replay_plays_a_take_and_an_estop_stops_it(server: LiveServer) -> None:
    async def go() -> None:
        async with Human(server.ws_url) as h, api(server) as rest:
            await h.take()
            await h.reset_robot()
            rest.headers["X-Client-Id"] = h.client_id
            h.script = lambda t: (0.4 + 0.3 * math.sin(3 * t), -0.2)
            await h.start_streaming()
            tid = (await rest.post("/api/takes/start",
                                   json={"role": "novice", "label": "to replay"})).json()["id"]
            await asyncio.sleep(3.0)
            await rest.post("/api/takes/stop")
            h._streamer.cancel()
            await h.input(0.0, 0.0, False)
            bad = await rest.post("/api/replay", json={"take": tid, "filter": "fast"})
            assert bad.status_code == 422
            viewer = await rest.post("/api/replay", json={"take": tid, "filter": "off"},
                                     headers={"X-Client-Id": "someone-else"})
            assert viewer.status_code == 403
            r = await rest.post("/api/replay", json={"take": tid, "filter": "off"})
            assert r.status_code == 200, r.text
            n = len(h.states)
            st = await h.wait_for(lambda s: s.get("replay") and s["replay"]["i"] > 100, 5, n)
            assert st["replay"]["label"] == tid and st["filter"]["mode"] == "off"
            assert abs(st["raw"]["r"] + 0.2) < 1e-6 and st["raw"]["v"] > 0.05
            await h.control("estop")
            st = await h.wait_for(lambda s: s["safety"]["estop"], 2, len(h.states))
            after = await h.wait_for(lambda s: True, 2, len(h.states))
            assert after["replay"] is None and after["raw"]["v"] == 0.0
            r = await rest.post("/api/replay", json={"take": tid, "filter": "off"})
            assert r.status_code == 409 and "e-stop" in r.text
            await h.control("clear")
            await rest.post("/api/filter", json={"mode": "learned"})

    asyncio.run(go())
