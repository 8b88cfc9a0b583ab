"""What the machine did when the loop was late: a probe for the benchmarks (Linux only).

A thread samples, 100 times a second, two counters the kernel keeps:

* the loop thread's *run delay* (``/proc/PID/task/PID/schedstat``, ns): time it was ready
  to run but waited because this (guest) kernel ran something else on its CPU;
* CPU 0's *steal* (``/proc/stat``, in 10 ms units): time the host ran something else while
  this virtual CPU had work;

and the probe's own sampling gaps: the probe runs on another CPU, so when it too stopped for
as long as the loop, the whole (virtual) machine was paused.

:func:`attribute` sets each late tick (``loop.late_recent``: monotonic time and period error)
beside the change of both counters around it. It runs in the benchmark's process (kept off
CPU 0), never in the server.

Example::

    >>> probe = StallProbe(loop_pid).start()
    >>> ...  # run the workload
    >>> probe.stop(); attribute(probe, status["loop"]["late_recent"])
"""

from __future__ import annotations

import bisect
import os
import threading
import time

#: a late tick's stall began at most this long before the tick (s) and the counters are read
#: every 10 ms: the window searched around it
SLACK_S = 0.02


def _steal_jiffies(cpu: int) -> int | None:
    try:
        with open("/proc/stat") as f:
            for line in f:
                if line.startswith(f"cpu{cpu} "):
                    return int(line.split()[8])
    except (OSError, IndexError, ValueError):
        return None
    return None


def _schedstat_ns(pid: int) -> tuple[int, int] | None:
    """(time on the CPU, time waiting on the runqueue) of a process's main thread, in ns."""
    try:
        with open(f"/proc/{pid}/task/{pid}/schedstat") as f:
            run, delay = f.read().split()[:2]
            return int(run), int(delay)
    except (OSError, ValueError):
        return None


class StallProbe:
    """Samples ``(monotonic time, CPU steal jiffies, run ns, run delay ns)`` every
    ``period_s``."""

    def __init__(self, loop_pid: int, cpu: int = 0, period_s: float = 0.01) -> None:
        self.pid, self.cpu, self.period_s = loop_pid, cpu, period_s
        self.samples: list[tuple[float, int, int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="stall-probe")
        self.hz = os.sysconf("SC_CLK_TCK")

    def start(self) -> StallProbe:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2)

    def _run(self) -> None:
        while not self._stop.is_set():
            steal, st = _steal_jiffies(self.cpu), _schedstat_ns(self.pid)
            if steal is not None and st is not None:
                self.samples.append((time.monotonic(), steal, *st))
            time.sleep(self.period_s)

    def around(self, t0: float, t1: float) -> dict | None:
        """Between the last sample before ``t0`` and the first after ``t1``: steal (ms), the
        loop thread's run time and run delay (ms), ``lost_ms`` (wall time it neither ran nor
        waited to run: asleep, or its virtual CPU stopped by the host), and the longest gap
        between two samples beyond the sampling period (ms: how long this probe, on another
        CPU, was stopped too). None without samples on both sides."""
        ts = [s[0] for s in self.samples]
        i, j = bisect.bisect_right(ts, t0) - 1, bisect.bisect_left(ts, t1)
        if i < 0 or j >= len(ts):
            return None
        a, b = self.samples[i], self.samples[j]
        gap = max(ts[k + 1] - ts[k] for k in range(i, j))
        wall, run, delay = (b[0] - a[0]) * 1e3, (b[2] - a[2]) / 1e6, (b[3] - a[3]) / 1e6
        return {"steal_ms": round((b[1] - a[1]) * 1000.0 / self.hz, 1),
                "run_ms": round(run, 2), "run_delay_ms": round(delay, 2),
                "lost_ms": round(max(0.0, wall - run - delay), 2),
                "probe_stopped_ms": round(max(0.0, gap - self.period_s) * 1000.0, 1)}


def attribute(probe: StallProbe, late: list[list[float]], spinning: bool = True) -> dict:
    """Each late tick ``[t, ms]`` or ``[t, ms, polled]`` with the counters around it, and a
    verdict, first match (each needs at least half the lateness):

    * ``vm_pause``: the probe on the other CPU stopped as well: the whole machine stopped;
    * ``vcpu_stopped`` (only for a tick whose wait polled, ``polled`` or else ``spinning``:
      a polling loop never sleeps): the loop thread neither ran nor waited in this kernel, so
      its virtual CPU was stopped by the host;
    * ``guest``: the thread waited on the runqueue: another task of this machine had CPU 0;
    * ``host_steal``: CPU 0 had steal time (10 ms units: coarse);
    * ``unexplained``: none of these: the loop's own doing (its work took that long).

    The first three are the machine's; nothing in a process can prevent them.
    """
    ticks = []
    verdicts = {"vm_pause": 0, "vcpu_stopped": 0, "guest": 0, "host_steal": 0,
                "unexplained": 0}
    for tick in late:
        t, ms = tick[0], tick[1]
        polled = bool(tick[2]) if len(tick) > 2 else spinning
        c = probe.around(t - ms / 1000.0 - SLACK_S, t + SLACK_S)
        if c is None:
            verdict = "unexplained"
        elif c["probe_stopped_ms"] >= ms / 2:
            verdict = "vm_pause"
        elif polled and c["lost_ms"] >= ms / 2:
            verdict = "vcpu_stopped"
        elif c["run_delay_ms"] >= ms / 2:
            verdict = "guest"
        elif c["steal_ms"] > 0:
            verdict = "host_steal"
        else:
            verdict = "unexplained"
        verdicts[verdict] += 1
        ticks.append({"t": t, "late_ms": ms, "polled": polled, "verdict": verdict, **(c or {})})
    own = verdicts["unexplained"]
    return {"by_verdict": verdicts, "machine": len(ticks) - own, "loop_own": own,
            "ticks": ticks, "samples": len(probe.samples)}
