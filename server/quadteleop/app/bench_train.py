"""Benchmark ``quadteleop bench serve-train``: the loop's timing while a filter is retrained.

It starts a real ``quadteleop serve`` (viser on unless ``viser=False``) on a temporary data
directory seeded with the first ``n_pairs`` synthetic pairs (the same six files as
``quadteleop bench filter-retrain``), drives it from a WebSocket at 100 Hz with a slowly
varying command, and measures the loop's own statistics (``/api/status``, reset at the start
of each window) in two windows:

* ``baseline``: driving, no job (``baseline_s`` seconds);
* ``training``: driving while ``POST /api/train`` retrains on those pairs with the library's
  stopping rule (``max_epochs`` null) and then runs the held-out comparison and the tiny suite.

Then, with the server stopped, it times :func:`~quadteleop.filter.train.train_filter` on the
same files in this process, as ``bench filter-retrain`` does: the retrain time without the
loop next to the job's own training time (the card's ``train_time_s``).

Targets (issue 14): p99 period error <= 1 ms and no tick later than 5 ms while training.

Example::

    >>> out = serve_train(n_pairs=6)
    >>> out["training"]["p99_period_error_ms"], out["retrain_s"]
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import httpx

from .bench import client_off_loop_cpu, machine_timer_baseline
from .bench_probe import StallProbe, attribute
from .jobs import USER_HOLDOUT_MIN
from .live import LiveServer
from .settings import SYNTHETIC_DIR


def seed_pairs(pairs_dir: Path, files: list[Path]) -> list[str]:
    """Copy pair CSVs (and side-cars) into a server's pair folder under server-style ids."""
    pairs_dir.mkdir(parents=True, exist_ok=True)
    ids = []
    for k, f in enumerate(files):
        pid = f"p-20260101-000000-{k:06x}"
        shutil.copy(f, pairs_dir / f"{pid}.csv")
        side = Path(str(f) + ".json")
        if side.is_file():
            shutil.copy(side, pairs_dir / f"{pid}.csv.json")
        ids.append(pid)
    return ids


async def _drive_until(url: str, stop: asyncio.Event) -> int:
    """Take control and send inputs at 100 Hz until ``stop``; returns the inputs sent."""
    import websockets

    async with websockets.connect(url, max_size=1 << 24) as ws:
        await ws.recv()  # welcome
        await ws.send(json.dumps({"type": "control", "action": "take", "force": True}))

        async def drain() -> None:
            async for _ in ws:
                pass

        reader = asyncio.create_task(drain())
        t0, seq = time.monotonic(), 0
        while not stop.is_set():
            seq += 1
            t = time.monotonic() - t0
            await ws.send(json.dumps({
                "type": "input", "seq": seq, "v": 0.5 + 0.3 * math.sin(2 * math.pi * t / 8.0),
                "r": 0.3 * math.sin(2 * math.pi * t / 11.0), "deadman": True,
                "client_time": time.monotonic() * 1000.0}))
            await asyncio.sleep(max(0.0, t0 + seq / 100.0 - time.monotonic()))
        await ws.send(json.dumps({"type": "input", "seq": seq + 1, "v": 0.0, "r": 0.0,
                                  "deadman": False, "client_time": 0.0}))
        reader.cancel()
        return seq


def _stats(srv: LiveServer, seconds: float) -> dict:
    st = httpx.get(srv.url + "/api/status", timeout=10).json()["loop"]
    return {"seconds": round(seconds, 1), "ticks": st["ticks"],
            "hz": round(st["ticks"] / max(seconds, 1e-9), 2),
            "p50_period_error_ms": st["since_start"]["p50_period_error_ms"],
            "p99_period_error_ms": st["since_start"]["p99_period_error_ms"],
            "max_period_error_ms": st["max_period_error_ms"],
            "late_5ms": st["late_5ms"], "overruns": st["overruns"],
            "work_max_ms": st.get("work_max_ms"), "gc_max_ms": st.get("gc_max_ms"),
            "late_recent": st.get("late_recent", []), "wait": st.get("wait")}


def _window(srv: LiveServer, until) -> tuple[dict, object]:
    """Drive while ``until()`` (polled twice a second, in a thread) returns None; the loop's
    statistics over that window and the last value of ``until``."""
    async def go():
        stop = asyncio.Event()
        driver = asyncio.create_task(_drive_until(srv.ws_url, stop))
        await asyncio.sleep(0.5)  # the driver has control
        httpx.post(srv.url + "/api/status/reset-stats", timeout=10)
        await asyncio.sleep(0.05)
        t0 = time.monotonic()
        result = None
        while result is None:
            await asyncio.sleep(0.5)
            result = await asyncio.to_thread(until, time.monotonic() - t0)
        seconds = time.monotonic() - t0
        stats = await asyncio.to_thread(_stats, srv, seconds)
        stop.set()
        await driver
        return stats, result

    return asyncio.run(go())


def _pin_threads(pid: int, cpus: set[int]) -> None:
    """Set the CPU affinity of every thread of a process (Linux; best effort)."""
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except OSError:
            pass


def serve_train(n_pairs: int = 6, baseline_s: float = 15.0, viser: bool = True,
                max_epochs: int | None = None, timeout_s: float = 1800.0,
                loop_nice: int | None = None, env: dict | None = None,
                pin_web: bool = False, loop_wait: str = "auto") -> dict:
    """Run the benchmark (see the module docstring); returns a JSON-able dict.

    ``loop_nice``: an experiment, set the loop process's nice value (negative needs root);
    ``env``: extra environment variables of the server (and so of its job process);
    ``pin_web``: an experiment, pin every thread of the web process (and this client) to the
    last CPU, leaving CPU 0 to the loop; ``loop_wait``: the server's ``--loop-wait``."""
    from quadteleop.demos.formats import collect_pair_files
    from quadteleop.filter.train import train_filter

    every = collect_pair_files([SYNTHETIC_DIR])
    files = every[:n_pairs]
    # a job holds out every fifth user pair: put a spare pair at each of those places, so the
    # job trains on exactly the files bench filter-retrain uses
    seeded, spare, k = list(files), iter(every[n_pairs:]), USER_HOLDOUT_MIN - 1
    while len(seeded) >= USER_HOLDOUT_MIN and k < len(seeded):
        seeded.insert(k, next(spare))
        k += 5
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        ids = seed_pairs(data / "pairs", seeded)
        args = ["--loop-wait", loop_wait, *([] if viser else ["--no-viser"])]
        with LiveServer(data, *args, env=env) as srv:
            time.sleep(2.0)
            status = httpx.get(srv.url + "/api/status", timeout=10).json()
            if loop_nice is not None and status.get("loop_pid"):
                os.setpriority(os.PRIO_PROCESS, int(status["loop_pid"]), loop_nice)
            if pin_web:  # (the server pins its web process itself, see app.loop)
                _pin_threads(srv.proc.pid, {max(os.sched_getaffinity(0))})
            client_off_loop_cpu()
            probe = StallProbe(int(status["loop_pid"])).start() if status.get("loop_pid") else None
            baseline, _ = _window(srv, lambda s: True if s >= baseline_s else None)
            job_box: dict = {}

            def job_done(seconds: float):
                if "id" not in job_box:
                    r = httpx.post(srv.url + "/api/train", timeout=30, json={
                        "pairs": ids, "include_synthetic": False, "max_epochs": max_epochs,
                        "activate": "manual"})
                    r.raise_for_status()
                    job_box["id"], job_box["t0"] = r.json()["job"], time.monotonic()
                    return None
                rec = httpx.get(f"{srv.url}/api/train/{job_box['id']}", timeout=10).json()
                loop = httpx.get(srv.url + "/api/status", timeout=10).json()["loop"]
                by_phase = job_box.setdefault("late_by_phase", {})
                late = loop["late_5ms"] - job_box.get("late_seen", 0)
                job_box["late_seen"] = loop["late_5ms"]
                by_phase[rec["phase"]] = by_phase.get(rec["phase"], 0) + late
                if rec["state"] != "running" or seconds > timeout_s:
                    job_box["wall_s"] = time.monotonic() - job_box["t0"]
                    return rec
                return None

            training, rec = _window(srv, job_done)
            if probe is not None:
                probe.stop()
            stalls = (attribute(probe, training.pop("late_recent"),
                                spinning=training.get("wait") == "spin") if probe else None)
            baseline.pop("late_recent", None)
            card = (httpx.get(f"{srv.url}/api/models/{rec['version']}", timeout=10).json()
                    if rec.get("version") else {})
    machine = machine_timer_baseline(baseline_s)
    # the same trivial loop waiting as the server's loop did, as long as the training window,
    # its late ticks set beside the same probe: what the machine alone does meanwhile
    spin_probe = StallProbe(os.getpid()).start()
    machine_spin = machine_timer_baseline(training["seconds"], spin=True)
    spin_probe.stop()
    machine_spin["late_ticks"] = attribute(spin_probe, machine_spin.pop("late"))
    t0 = time.perf_counter()
    alone = train_filter(files, arch="proposed", seed=0, threads=1)
    retrain_alone_s = time.perf_counter() - t0
    ok = (training["p99_period_error_ms"] <= 1.0 and training["late_5ms"] == 0)
    ok_but_machine = (training["p99_period_error_ms"] <= 1.0 and stalls is not None
                      and stalls["loop_own"] == 0)
    return {
        "benchmark": "serve-train", "pairs": [f.name for f in files], "viser": viser,
        "loop_wait": loop_wait, "loop_nice": loop_nice, "env": env or {}, "pin_web": pin_web, "loadavg_1min_end": round(os.getloadavg()[0], 2),
        "machine_baseline": machine, "machine_baseline_spin": machine_spin,
        "baseline_driving": baseline, "training": training,
        "late_5ms_per_minute": {"machine_trivial_loop": machine["late_5ms_per_minute"],
                                "machine_trivial_loop_spin": machine_spin["late_5ms_per_minute"],
                                "server_while_training": round(
                                    training["late_5ms"] * 60.0 / max(training["seconds"], 1e-9),
                                    1)},
        "job": {"state": rec["state"], "version": rec.get("version"),
                "epochs": card.get("epochs_run"), "best_epoch": card.get("best_epoch"),
                "train_time_s": card.get("train_time_s"),
                "trained_on": [Path(p["file"]).name for p in card.get("pairs", [])],
                "held_out": [p["id"] for p in card.get("held_out", [])],
                "job_wall_s": round(job_box.get("wall_s", float("nan")), 1),
                "late_5ms_by_phase": job_box.get("late_by_phase"),
                "val_mse": card.get("val_mse"), "tiny_suite": card.get("tiny_suite")},
        "late_ticks_while_training": stalls,
        "retrain_without_loop": {"seconds": round(retrain_alone_s, 1),
                                 "epochs": len(alone.train_losses),
                                 "best_epoch": alone.best_epoch},
        "target": "while training: loop p99 period error <= 1 ms and no tick late > 5 ms",
        "target_met": ok,
        "target_met_but_for_machine_stalls": ok_but_machine,
    }
