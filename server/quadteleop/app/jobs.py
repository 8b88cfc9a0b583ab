"""The training job: one at a time, in a spawned process that yields to the control loop.

The job process (:func:`job_main`) lowers its priority (``os.nice(settings.train_nice)``),
runs torch on one thread and, on a machine with two or more CPUs, pins itself to CPU 1 (the
loop process is pinned to CPU 0). It then:

1. ``loading``: reads the pairs (:func:`split_pairs` says which are trained on and which are
   held out);
2. ``training``: :func:`quadteleop.filter.train.train_filter` with a progress callback that
   reports every epoch and returns False once a cancel was asked;
3. ``saving``: writes the model to a temporary file in ``<data>/models/.tmp`` and validates it
   (:func:`~.registry.validate_model_file`);
4. ``comparing``: validation MSE of the new and of the active model on the held-out pairs;
5. ``evaluating``: the evaluation's tiny suite in the simulator (falls, peak roll and pitch).

Only then does the web process rename the file into place as a new version
(:meth:`~.registry.Registry.commit`). A job killed at any point leaves at most a file in
``.tmp``, which is never listed and is removed at the next start.

Progress reaches the web process on a ``multiprocessing`` queue read by a thread there; the
state's ``job`` field is :meth:`JobManager.state_field`. Cancel sets an event the callback
reads after each epoch and, if the process has not ended 1 s later, terminates it: a
cancelled job ends within 2 s and never produces a version.

Held-out pairs: with 5 or more user pairs selected, every fifth of them (in id order) is held
out; the synthetic pairs ``pair_012``-``pair_015`` (one of each kind) are never trained on by
a job and are always held out too. The comparison (``val_mse.new`` / ``.active``, and
``"if_better"``) is made on the held-out *user* pairs when there are any: neither model was
trained on them. With fewer than 5 user pairs it falls back to the synthetic four, on which
the shipped default was trained (in-sample for it; the card says so). Both figures are in
the card (``val_mse.by_set``).

Example::

    >>> jobs = JobManager(settings, registry, pairs, activate=lambda v: ...)
    >>> job = jobs.start({"pairs": "all", "include_synthetic": True, "max_epochs": 5,
    ...                   "activate": "manual"})
    >>> jobs.get(job)["state"]
    'running'
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

from .teach_io import is_id, new_id, now_iso

log = logging.getLogger("quadteleop.jobs")

#: the synthetic pairs held out of every job (file stems under recordings/synthetic)
HELD_OUT_SYNTHETIC = ("pair_012_to_max", "pair_013_halt", "pair_014_reversal",
                      "pair_015_mixture")
#: user pairs from which every fifth is held out
USER_HOLDOUT_MIN = 5
#: wait after a cancel request before the job process is terminated (s)
CANCEL_GRACE_S = 1.0
#: how long a finished job stays in the state's ``job`` field (s)
SHOW_FINISHED_S = 60.0
#: the library's epoch budget when a request gives none
DEFAULT_EPOCHS = 100
#: estimate of the end phases (save, compare, tiny suite) for the ETA (s)
END_PHASES_S = 8.0


class JobBusy(RuntimeError):
    """A job is already running."""


class JobNotFound(KeyError):
    """No job with that id."""


def split_pairs(user: list[tuple[str, Path]], include_synthetic: bool,
                synthetic_dir: Path) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
    """(trained, held out) lists of (name, file); see the module docstring for the rule."""
    held, train = [], []
    for k, item in enumerate(sorted(user)):
        (held if len(user) >= USER_HOLDOUT_MIN and k % 5 == 4 else train).append(item)
    for p in sorted(Path(synthetic_dir).glob("pair_*.csv")):
        item = (f"synthetic/{p.stem}", p)
        if p.stem in HELD_OUT_SYNTHETIC:
            held.append(item)
        elif include_synthetic:
            train.append(item)
    return train, held


def _limit_resources(nice: int) -> None:
    """Yield to the loop: nice, one torch thread, CPU 1 when there are two or more.

    (``SCHED_IDLE`` was measured too: on a shared 2-core machine it made training 4x slower
    and did not lower the loop's period error; docs/recording.md.)"""
    try:
        os.nice(nice)
    except OSError:
        pass
    try:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) >= 2:
            os.sched_setaffinity(0, {1 if 1 in cpus else cpus[-1]})
    except (AttributeError, OSError):
        pass
    import torch

    torch.set_num_threads(1)


def job_main(spec: dict, out_q, cancel) -> None:
    """The job process's body (spawned). Sends dicts with a ``kind`` on ``out_q``."""
    def send(kind: str, **kw) -> None:
        out_q.put({"kind": kind, "t": time.time(), **kw})

    try:
        _limit_resources(spec["nice"])
        send("phase", phase="loading")
        from quadteleop.demos.formats import read_pair_csv
        from quadteleop.filter.model_io import load_model, save_model
        from quadteleop.filter.train import evaluate, train_filter

        from .registry import validate_model_file

        train_files = [Path(p) for _, p in spec["train"]]
        sets = {"user": [read_pair_csv(p) for n, p in spec["held_out"]
                         if not n.startswith("synthetic/")],
                "synthetic": [read_pair_csv(p) for n, p in spec["held_out"]
                              if n.startswith("synthetic/")]}
        send("phase", phase="training")

        def progress(epoch: int, n: int, tl: float, vl: float) -> bool:
            send("epoch", epoch=epoch, max_epochs=n, train_loss=tl, val_loss=vl)
            return not cancel.is_set()

        res = train_filter(train_files, epochs=spec["max_epochs"], seed=spec.get("seed", 0),
                           progress=progress, threads=1)
        if res.cancelled or cancel.is_set():
            send("cancelled")
            return
        send("phase", phase="saving")
        tmp = Path(spec["tmp_path"])
        save_model(res.model, res.arch, res.config, res.card, tmp)
        validate_model_file(tmp)
        send("phase", phase="comparing")
        active_net = load_model(spec["active_path"])[0]
        by_set = {k: {"pairs": len(v), "new": evaluate(res.model, v),
                      "active": evaluate(active_net, v)} for k, v in sets.items() if v}
        main = by_set.get("user") or by_set.get("synthetic") or {}
        val_new, val_active = main.get("new"), main.get("active")
        send("phase", phase="evaluating")
        tiny = run_tiny_suite(tmp, lambda d, n: send("suite", done=d, total=n)) \
            if spec.get("tiny_suite", True) else None
        send("done", tmp=str(tmp), card=res.card, val_mse_new=val_new,
             val_mse_active=val_active, val_mse_by_set=by_set,
             val_on="user" if "user" in by_set else "synthetic", tiny_suite=tiny)
    except Exception as exc:  # reported to the web process; the job ends
        send("failed", error=f"{type(exc).__name__}: {exc}"[:400])


def run_tiny_suite(model: Path, progress: Callable[[int, int], None] | None = None) -> dict:
    """The evaluation's tiny suite with the learned filter ``model``: falls, peak roll/pitch."""
    from quadteleop.evaluation import run_suite

    res = run_suite("tiny", ["learned"], model=str(model), workers=1, progress=progress)
    runs = [{"case": x["case"]["name"], "fell": bool(x["metrics"]["fell"]),
             "peak_roll_rad": x["metrics"]["peak_roll_rad"],
             "peak_pitch_rad": x["metrics"]["peak_pitch_rad"]} for x in res["runs"]]
    return {"falls": sum(r["fell"] for r in runs),
            "peak_roll_rad": max(r["peak_roll_rad"] for r in runs),
            "peak_pitch_rad": max(r["peak_pitch_rad"] for r in runs), "runs": runs}


def _trained_on(card: dict) -> set[str]:
    """File stems a model's card says it was trained on."""
    inner = card.get("model_card", card)
    return {Path(str(p.get("file", ""))).stem for p in (inner.get("data") or {}).get("pairs", [])}


class JobManager:
    """Starts, watches and cancels training jobs (one at a time) for the web process.

    ``activate(version)`` is called (on the watcher thread) when a job asked for
    ``"if_better"`` and its validation MSE beat the active model's. ``on_busy(True)`` is
    called when a job starts and ``on_busy(False)`` when it ends (the loop then waits for
    its deadlines by polling, see ``loop_wait.WAIT_MODES``).
    """

    def __init__(self, settings, registry, pairs, activate: Callable[[str], None] | None = None,
                 synthetic_dir: Path | None = None, tiny_suite: bool = True,
                 on_busy: Callable[[bool], None] | None = None) -> None:
        from .settings import SYNTHETIC_DIR

        self.settings, self.registry, self.pairs = settings, registry, pairs
        self.activate = activate
        self.synthetic_dir = Path(synthetic_dir or SYNTHETIC_DIR)
        self.tiny_suite = tiny_suite
        self.on_busy = on_busy or (lambda busy: None)
        self._mp = mp.get_context("spawn")
        self._jobs: dict[str, dict] = {}
        self._last: str | None = None
        self._run: dict | None = None  # {"id", "proc", "cancel", "queue", "tmp"}
        self._lock = threading.Lock()

    # -- requests ----------------------------------------------------------------------------
    def start(self, pairs: list[str] | str = "all", include_synthetic: bool = True,
              max_epochs: int | None = None, activate: str = "manual", seed: int = 0) -> str:
        """Start a job; returns its id. Raises JobBusy, PairNotFound or ValueError."""
        with self._lock:
            if self._run is not None:
                raise JobBusy(f"job {self._run['id']} is running: cancel it or wait")
            user = self.pairs.select(pairs)
            train, held = split_pairs(user, include_synthetic, self.synthetic_dir)
            if not train:
                raise ValueError("no pairs to train on: pair some takes, or set "
                                 "include_synthetic to true")
            parent = self.registry.active
            epochs = int(max_epochs or DEFAULT_EPOCHS)
            jid = new_id("j")
            tmp = self.registry.tmp_path(jid)
            spec = {"train": [(n, str(p)) for n, p in train],
                    "held_out": [(n, str(p)) for n, p in held], "max_epochs": epochs,
                    "seed": seed, "nice": int(self.settings.train_nice), "tmp_path": str(tmp),
                    "active_path": str(self.registry.path(parent)),
                    "tiny_suite": self.tiny_suite}
            job = {"id": jid, "state": "running", "phase": "starting", "epoch": 0,
                   "max_epochs": epochs, "train_loss": None, "val_loss": None, "eta_s": None,
                   "progress": 0.0, "started": now_iso(), "ended": None, "version": None,
                   "activated": False, "error": None, "parent": parent,
                   "request": {"pairs": pairs, "include_synthetic": include_synthetic,
                               "max_epochs": max_epochs, "activate": activate},
                   "pairs": [n for n, _ in train], "held_out": [n for n, _ in held],
                   "result": None, "_t0": time.monotonic(), "_epoch_t": [],
                   "_end_t": None, "_files": {n: str(p) for n, p in train + held}}
            q, cancel = self._mp.Queue(), self._mp.Event()
            proc = self._mp.Process(target=job_main, args=(spec, q, cancel), daemon=True,
                                    name="quadteleop-train")
            proc.start()
            self.on_busy(True)
            job["pid"] = proc.pid
            self._jobs[jid], self._last = job, jid
            self._run = {"id": jid, "proc": proc, "cancel": cancel, "queue": q, "tmp": tmp}
        threading.Thread(target=self._watch, args=(self._run,), daemon=True,
                         name=f"job-{jid}").start()
        return jid

    def get(self, job_id: str) -> dict:
        """A job's public record (no internal fields)."""
        job = self._jobs.get(job_id) if is_id(job_id, "j") else None
        if job is None:
            raise JobNotFound(job_id)
        return {k: v for k, v in job.items() if not k.startswith("_")}

    def cancel(self, job_id: str) -> dict:
        """Cancel a running job: it ends within ``CANCEL_GRACE_S`` + 1 s; returns its record."""
        self.get(job_id)
        with self._lock:
            run = self._run if self._run and self._run["id"] == job_id else None
        if run is None:
            return self.get(job_id)
        job = self._jobs[job_id]
        job["phase"] = "cancelling"
        run["cancel"].set()
        proc = run["proc"]
        proc.join(CANCEL_GRACE_S)
        if proc.is_alive():
            proc.terminate()
            proc.join(0.5)
        if proc.is_alive():
            proc.kill()
            proc.join(0.5)
        self._finish(run, "cancelled")
        return self.get(job_id)

    def shutdown(self) -> None:
        """Cancel a running job (server stop)."""
        run = self._run
        if run is not None:
            self.cancel(run["id"])

    def state_field(self) -> dict | None:
        """The state's ``job`` field: the running job, or the last one for a minute after."""
        job = self._jobs.get(self._last) if self._last else None
        if job is None:
            return None
        if job["_end_t"] is not None and time.monotonic() - job["_end_t"] > SHOW_FINISHED_S:
            return None
        return {k: job[k] for k in ("id", "state", "phase", "epoch", "max_epochs", "train_loss",
                                    "val_loss", "eta_s", "progress", "version", "error")}

    # -- the watcher thread ------------------------------------------------------------------
    def _finish(self, run: dict, state: str, **fields) -> bool:
        """End a job once (the first caller wins); removes its temporary files."""
        with self._lock:
            job = self._jobs[run["id"]]
            if job["state"] != "running":
                return False
            job.update(state=state, ended=now_iso(), _end_t=time.monotonic(), eta_s=0.0,
                       **fields)
            if state == "done":
                job["progress"], job["phase"] = 1.0, "done"
            else:
                job["phase"] = state
            if self._run is run:
                self._run = None
        self.on_busy(False)
        tmp = Path(run["tmp"])
        tmp.unlink(missing_ok=True)
        Path(str(tmp) + ".json").unlink(missing_ok=True)
        return True

    def _watch(self, run: dict) -> None:
        job, q, proc = self._jobs[run["id"]], run["queue"], run["proc"]
        while job["state"] == "running":
            try:
                msg = q.get(timeout=0.2)
            except queue.Empty:
                if not proc.is_alive() and job["state"] == "running":
                    time.sleep(0.3)  # a last message may still be in the pipe
                    if q.empty():
                        self._finish(run, "failed", error="the training process ended "
                                     f"(exit code {proc.exitcode}) without a result")
                continue
            except (EOFError, OSError):
                break
            try:
                self._handle(run, job, msg)
            except Exception as exc:
                log.exception("job %s: handling %s failed", run["id"], msg.get("kind"))
                self._finish(run, "failed", error=f"{type(exc).__name__}: {exc}"[:400])
        proc.join(2)

    def _handle(self, run: dict, job: dict, msg: dict) -> None:
        kind = msg["kind"]
        if kind == "phase":
            job["phase"] = msg["phase"]
            job["progress"] = max(job["progress"], {"saving": 0.86, "comparing": 0.88,
                                                    "evaluating": 0.9}.get(msg["phase"], 0.0))
        elif kind == "epoch":
            now = time.monotonic()
            job["_epoch_t"].append(now)
            ts = [job["_t0"], *job["_epoch_t"]][-6:]
            per = (ts[-1] - ts[0]) / max(1, len(ts) - 1)
            left = msg["max_epochs"] - msg["epoch"]
            job.update(epoch=msg["epoch"], max_epochs=msg["max_epochs"],
                       train_loss=msg["train_loss"], val_loss=msg["val_loss"],
                       eta_s=round(per * left + END_PHASES_S, 1),
                       progress=round(0.85 * msg["epoch"] / msg["max_epochs"], 4))
        elif kind == "suite":
            job["progress"] = round(0.9 + 0.1 * msg["done"] / max(1, msg["total"]), 4)
            job["eta_s"] = None
        elif kind == "cancelled":
            self._finish(run, "cancelled")
        elif kind == "failed":
            self._finish(run, "failed", error=msg["error"])
        elif kind == "done":
            self._commit(run, job, msg)

    def _commit(self, run: dict, job: dict, msg: dict) -> None:
        from .registry import _finite

        parent = job["parent"]
        held_names = job["held_out"]
        in_sample = sorted(_trained_on(self.registry.card(parent))
                           & {Path(job["_files"][n]).stem for n in held_names})
        train_card = msg["card"]
        card = {**train_card, "source": "trained", "created": now_iso(), "parent": parent,
                "job": job["id"],
                "pairs": [{"id": n, "file": job["_files"][n]} for n in job["pairs"]],
                "held_out": [{"id": n, "file": job["_files"][n]} for n in held_names],
                "val_mse": {"new": msg["val_mse_new"], "active": msg["val_mse_active"],
                            "active_version": parent,
                            "on": f"held-out {msg['val_on']} pairs",
                            "by_set": msg["val_mse_by_set"],
                            "active_trained_on_held_out": in_sample},
                "tiny_suite": msg["tiny_suite"], "request": job["request"]}
        with self._lock:
            if job["state"] != "running":
                return
        version = self.registry.commit(Path(msg["tmp"]), _finite(card))
        better = (msg["val_mse_new"] is not None and msg["val_mse_active"] is not None
                  and msg["val_mse_new"] < msg["val_mse_active"])
        result = {"val_mse_new": msg["val_mse_new"], "val_mse_active": msg["val_mse_active"],
                  "better": better, "tiny_suite": msg["tiny_suite"],
                  "epochs_run": train_card.get("epochs_run")}
        if not self._finish(run, "done", version=version, result=result):
            return  # cancelled meanwhile: the version is kept but not activated
        if job["request"]["activate"] == "if_better" and better and self.activate is not None:
            try:
                self.activate(version)
                job["activated"] = True
            except Exception as exc:
                log.exception("auto-activation of %s failed", version)
                job["error"] = f"activation failed: {exc}"[:400]
