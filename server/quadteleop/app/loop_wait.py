"""How the control loop waits for a tick's deadline: by sleeping, or by polling the clock.

See docs/architecture.md, "Waiting for the deadline (``serve --loop-wait``)".

Example::

    >>> w = Waiter()
    >>> reached = w.wait(time.monotonic() + 0.005, spin=True)
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

#: how the loop waits for its next deadline: ``sleep`` (the CPU idles between ticks), ``spin``
#: (it polls the clock, yielding, so CPU 0 never goes idle; see :class:`Waiter`), or
#: ``auto``: spin while a training job runs (it keeps CPU 1 busy), sleep otherwise
WAIT_MODES = ("auto", "sleep", "spin")


class Waiter:
    """Waits for a tick's deadline (``clock`` seconds); :meth:`wait` returns when it was reached.

    ``spin`` polls instead of sleeping. On a virtual machine an idle vCPU halts, and the host
    must schedule it again to deliver the timer: with the other core busy, that wake-up was
    measured at up to 20 ms (docs/architecture.md, "Waiting for the deadline"). A polling
    loop never halts its vCPU. Between polls ``os.sched_yield`` hands the GIL and the CPU to
    anyone ready (the queue's feeder thread, a kernel worker)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.polled = False  # the last wait polled (False: it slept)

    def wait(self, deadline: float, spin: bool) -> float:
        clock = self.clock
        now = clock()
        self.polled = spin
        if spin:
            while now < deadline:
                os.sched_yield()
                now = clock()
        elif now < deadline:
            time.sleep(deadline - now)
            now = clock()
        return now
