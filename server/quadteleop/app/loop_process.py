"""The control-loop process: what runs in the spawned child, 200 Hz on absolute deadlines.

Each tick::

    newest driver input → safety gate → filter (off | learned | smoother)
    → GaitController.step → backend.send_joint_targets → backend.step

No I/O on the tick: commands arrive on a ``multiprocessing`` queue drained without blocking,
and every 4 ticks (50 Hz) one batch (the newest state, the 4 per-tick rows, events) goes out
on another. The web process's side is :class:`quadteleop.app.loop.LoopHandle`.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections.abc import Callable

from .loop_stats import LoopStats
from .loop_wait import Waiter

log = logging.getLogger("quadteleop.loop")

DT = 0.005
BATCH_TICKS = 4
#: per-tick row, as recorded (issue 14) — order of the tuples in ``batch["rows"]``
ROW_FIELDS = ("t", "seq", "raw_v", "raw_r", "filt_v", "filt_r", "x", "y", "yaw", "roll", "pitch",
              "forward_speed", "yaw_rate", "estop", "watchdog", "deadman", "fell")
#: a deadline this far behind (s) is given up: the loop re-synchronises rather than bursting.
#: After a stall (a paused virtual machine, measured up to 60 ms) the missed ticks are not
#: made up in a burst: their commands would reach the robot late and all at once.
RESYNC_S = 0.02
#: how often (ticks) the loop checks that the web process that started it is still there
PARENT_CHECK_TICKS = 20
#: unpaced ticks before the clock starts (standing; the statistics start after them)
WARM_TICKS = 50
def _make_backend(spec: str):
    try:
        from quadteleop.bridge import make_backend
    except ImportError:
        make_backend = None
    if make_backend is not None:
        return make_backend(spec)
    if spec != "sim":
        raise ValueError(f"unknown backend {spec!r}")
    from quadteleop.sim import PybulletBackend

    return PybulletBackend()


def _pin(cpu: int) -> None:
    """Pin this process to ``cpu`` on a machine with two or more CPUs (the loop owns CPU 0)."""
    try:
        if (os.cpu_count() or 1) >= 2:
            os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError):
        pass


def _raise_priority(nice: int) -> int | None:
    """Lower the loop's nice value (allowed to root or with CAP_SYS_NICE); else leave it."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        return nice
    except (AttributeError, OSError):
        return None


# ------------------------------------------------------------------------------------------
class _Loop:
    """Everything the loop process owns. ``run()`` ticks until the stop event is set."""

    def __init__(self, cfg: dict, inq, outq, stop) -> None:
        from quadteleop.filter import StreamingFilter
        from quadteleop.filter.export import OnnxRunner
        from quadteleop.gait.controller import GaitController

        from .filters import ActiveFilter
        from .safety import SafetyGate

        self._Streaming, self._Runner = StreamingFilter, OnnxRunner
        self.inq, self.outq, self.stop = inq, outq, stop
        self.backend = _make_backend(cfg["backend"])
        self.velocity_mode = getattr(self.backend, "mode", "joint") == "velocity"
        self.controller = GaitController(cfg["gait"])
        factory = self._factory(OnnxRunner(cfg["model_onnx"])) if cfg.get("model_onnx") else None
        self.filter = ActiveFilter(cfg["filter_mode"], factory, cfg.get("model_version"))
        self.gate = SafetyGate(cfg["watchdog_s"])
        self.stats = LoopStats()
        self.state = self.backend.reset()
        self.driver: str | None = None
        self.last_seq = -1
        self.echo: tuple[str, int, float] | None = None
        self.seq = -1
        self.rows: list[tuple] = []
        self.events: list[dict] = []
        self.replay: dict | None = None
        self.raw = (0.0, 0.0)
        self.filt = (0.0, 0.0)
        self.reason: str | None = None
        self.link: dict | None = None
        self.wait = cfg.get("wait", "sleep")
        self.busy = bool(cfg.get("busy"))  # a training job runs (told by the web process)
        self._models: queue.Queue = queue.Queue()
        self._ready: queue.Queue = queue.Queue()
        threading.Thread(target=self._loader, daemon=True, name="model-loader").start()

    def _factory(self, runner) -> Callable:
        S = self._Streaming
        return lambda: S(runner.arch, None, runner, "onnx", runner.card)

    def _loader(self) -> None:
        """Off the tick: ONNX bytes → an onnxruntime session (a few ms)."""
        while True:
            blob, version = self._models.get()
            try:
                self._ready.put((self._factory(self._Runner(blob)), version, None))
            except Exception as exc:  # a bad model never reaches the loop
                self._ready.put((None, version, str(exc)))

    def event(self, kind: str, reason: str | None = None, **extra) -> None:
        self.events.append({"t": round(self.state.t, 4), "kind": kind, "reason": reason, **extra})

    # -- commands from the web process --------------------------------------------------------
    def drain(self, now: float) -> None:
        while True:
            try:
                msg = self.inq.get_nowait()
            except queue.Empty:
                return
            except (EOFError, OSError):
                self.stop.set()
                return
            try:
                self.handle(msg, now)
            except Exception as exc:  # a bad command never stops the loop
                self.event("error", f"{msg[0]}: {exc}")

    def handle(self, msg: tuple, now: float) -> None:
        kind = msg[0]
        if kind == "input":
            _, client, seq, v, r, deadman, client_time, t_recv = msg
            if client != self.driver or self.replay is not None:
                return
            if seq <= self.last_seq:
                return  # late or duplicated: only the newest input counts
            if self.gate.estop:
                return  # refused in the web process too; never applied
            self.last_seq = seq
            self.gate.on_input(v, r, deadman, min(now, t_recv))
            self.echo = (client, seq, client_time)
            self.seq = seq
        elif kind == "driver":
            self.driver, self.last_seq = msg[1], -1
            self.gate.set_driver(msg[1] is not None)
            if self.replay is not None and msg[1] is None:
                self._stop_replay("driver released")
            self.event("driver", None, driver=msg[1])
        elif kind == "estop":
            self.gate.trigger_estop(msg[1])
            if self.replay is not None:
                self._stop_replay("e-stop")
            self.event("estop", f"by {msg[1]}")
        elif kind == "clear":
            if self.gate.clear_estop():
                self.event("clear", None)
        elif kind == "reset":
            self.state = self.backend.reset()
            self.controller.reset()
            self.filter.reset()
            self.gate.on_reset()
            self.event("reset", None)
        elif kind == "filter":
            if msg[1] != self.filter.mode:
                self.filter.request(msg[1])
                self.event("filter", msg[1])
        elif kind == "model":
            self._models.put((msg[1], msg[2]))
        elif kind == "replay":
            _, commands, label, mode = msg
            if self.gate.estop:
                return
            before = self.filter.mode
            if mode and mode != self.filter.mode:
                self.filter.request(mode)
            self.replay = {"label": label, "commands": commands, "i": 0, "n": len(commands),
                           "restore": before}
            self.gate.set_driver(True)
            self.event("replay", f"start {label}")
        elif kind == "replay_stop":
            if self.replay is not None:
                self._stop_replay("stopped")
        elif kind == "reset_stats":
            self.stats.reset()
        elif kind == "busy":
            self.busy = bool(msg[1])

    @property
    def spin(self) -> bool:
        """Whether this tick's wait polls (see ``loop_wait.WAIT_MODES``)."""
        if self.wait == "auto":
            return self.busy
        return self.wait == "spin"

    def _stop_replay(self, why: str) -> None:
        label = self.replay["label"] if self.replay else None
        restore = self.replay.get("restore") if self.replay else None
        self.replay = None
        if restore and restore != self.filter.mode:  # the live filter as before the replay
            self.filter.request(restore)
        self.gate.set_driver(self.driver is not None)
        self.event("replay_done", why, label=label)

    # -- one tick ------------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        self.drain(now)
        try:
            factory, version, err = self._ready.get_nowait()
            if factory is None:
                self.event("model_error", err, version=version)
            else:
                self.filter.set_model(factory, version)
                self.event("model", version)
        except queue.Empty:
            pass
        if self.replay is not None:
            rp = self.replay
            if rp["i"] >= rp["n"]:
                self._stop_replay("done")
            else:
                v, r = rp["commands"][rp["i"]]
                rp["i"] += 1
                self.gate.on_input(float(v), float(r), True, now)
        link_fn = getattr(self.backend, "link_status", None)
        if link_fn is not None:
            self.link = link_fn()
            ok = bool(self.link.get("ok", True))
            if ok != self.gate.link_ok:
                self.event("link", None if ok else self.link.get("reason") or "link lost", ok=ok)
            self.gate.on_link(ok, self.link.get("reason"))
        out = self.gate.command(now)
        self.raw, self.reason = out.raw, out.reason
        ctl = self.controller
        if out.hard_stop:
            self.filter.reset()
            ctl.reset()
            self.filt = (0.0, 0.0)
            q = ctl.standing_targets
        else:
            self.filt = self.filter.step(*out.raw)
            q = ctl.step(*self.filt)
        if self.velocity_mode and hasattr(self.backend, "send_velocity"):
            self.backend.send_velocity(*self.filt)
        self.backend.send_joint_targets(q)
        st = self.backend.step()
        self.state = st
        if st.fell and not self.gate.fell:
            self.gate.on_fall()
            self.event("fall", "the robot fell")
        rpy = st.base_rpy
        fwd, _ = st.heading_velocity()
        g = self.gate
        self.rows.append((
            round(st.t, 4), self.seq, self.raw[0], self.raw[1], self.filt[0], self.filt[1],
            float(st.base_pos[0]), float(st.base_pos[1]), float(rpy[2]), float(rpy[0]),
            float(rpy[1]), fwd, float(st.base_ang_vel[2]), g.estop, g.watchdog, g.deadman,
            bool(st.fell)))

    def snapshot(self) -> dict:
        st, g = self.state, self.gate
        rpy = st.base_rpy
        fwd, _ = st.heading_velocity()
        echo = None
        if self.echo is not None:
            echo = {"seq": self.echo[1], "client_time": self.echo[2]}
        rp = self.replay
        return {
            "t": round(st.t, 4),
            "raw": {"v": self.raw[0], "r": self.raw[1]},
            "filtered": {"v": self.filt[0], "r": self.filt[1]},
            "robot": {"x": float(st.base_pos[0]), "y": float(st.base_pos[1]),
                      "yaw": float(rpy[2]), "roll": float(rpy[0]), "pitch": float(rpy[1]),
                      "forward_speed": fwd, "yaw_rate": float(st.base_ang_vel[2]),
                      "fell": bool(st.fell)},
            "safety": {"estop": g.estop, "watchdog": g.watchdog, "deadman": g.deadman,
                       "reason": self.reason, "link": self.link, "rearm": g.rearm},
            "filter": {"mode": self.filter.mode, "model": self.filter.model_version,
                       "switching": self.filter.switching},
            "loop": {**self.stats.summary(), "wait": "spin" if self.spin else "sleep"},
            "replay": None if rp is None else {"label": rp["label"], "i": rp["i"], "n": rp["n"]},
            "echo_client": None if self.echo is None else self.echo[0],
            "echo": echo,
            "joints": [float(x) for x in st.joint_pos],
            "base_pos": [float(x) for x in st.base_pos],
            "base_quat": [float(x) for x in st.base_quat],
        }

    def warm_up(self, ticks: int = WARM_TICKS) -> None:
        """A few unpaced ticks standing still (first network and physics calls are slow);
        the statistics (and the timing of garbage collections) start after them."""
        for _ in range(ticks):
            self.tick(time.monotonic())
        self.rows, self.events = [], []
        self.stats.watch_gc()
        self.stats.reset()

    def run(self) -> None:
        self._ppid = os.getppid()
        self.warm_up()
        clock = time.monotonic
        waiter = Waiter(clock)
        deadline = clock()
        k = 0
        while not self.stop.is_set():
            now = waiter.wait(deadline, self.spin)
            self.stats.tick_start(now, now - deadline, waiter.polled)
            try:
                self.tick(now)
            except Exception as exc:  # keep ticking; the robot holds still on errors
                log.exception("tick failed")
                self.event("error", f"tick: {exc}")
                self.gate.trigger_estop("loop error")
            k += 1
            if k % PARENT_CHECK_TICKS == 0 and os.getppid() != self._ppid:
                # the web process died (kill -9, a crash): nobody can stop or watch this loop,
                # so it ends; a bridged robot's own watchdog then holds it standing
                log.error("the web process is gone: the control loop stops")
                break
            if k % BATCH_TICKS == 0:
                batch = {"state": self.snapshot(), "rows": self.rows, "events": self.events}
                self.rows, self.events = [], []
                self.outq.put(batch)
            deadline += DT
            end = clock()
            self.stats.tick_end(end, deadline)
            if end - deadline > RESYNC_S:
                self.stats.resyncs += 1
                deadline = end
        self.backend.close()


def loop_main(cfg: dict, inq, outq, stop) -> None:
    """The loop process's entry point (spawned)."""
    import sys

    sys.setswitchinterval(0.001)
    _pin(0)
    if cfg.get("nice") is not None:
        _raise_priority(cfg["nice"])
    logging.basicConfig(level=logging.INFO, format="loop: %(message)s")
    try:
        loop = _Loop(cfg, inq, outq, stop)
    except Exception as exc:
        outq.put({"fatal": f"{type(exc).__name__}: {exc}"})
        return
    loop.run()


