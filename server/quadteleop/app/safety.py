"""The safety gate: what the operator's newest input may do to the robot on this tick.

Pure logic, no clock of its own (the loop passes ``now``, s, monotonic), so it is tested
tick by tick. Rules, in order of precedence:

* **e-stop** (any client): raw = filtered = 0 at once, filter bypassed and reset, standing pose;
  held until ``clear``.
* **fall**: the same, until ``reset`` stands the robot up.
* **lost link** (bridge backends): the same while the link is down.
* **re-arm**: after a clear, a reset or a link that came back, the robot does not move until
  the deadman has been released and pressed again (an operator still holding it when the
  robot comes back must not be surprised by motion).
* **no driver**, **deadman released**, **watchdog** (no input from the driver for
  ``watchdog_s``): raw = 0; the filter still runs, so the robot stops as an expert would.

Example::

    >>> gate = SafetyGate(0.3)
    >>> gate.set_driver(True)
    >>> gate.on_input(1.0, 0.0, True, now=0.0)
    >>> gate.command(now=0.01).raw
    (1.0, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GateOutput:
    raw: tuple[float, float]  # the command after the gate (normalised)
    hard_stop: bool  # bypass and reset the filter, send the standing pose
    reason: str | None  # why the robot does not follow the operator, or None


class SafetyGate:
    """Deadman, watchdog, e-stop, fall and link rules over the driver's newest input."""

    def __init__(self, watchdog_s: float = 0.3) -> None:
        self.watchdog_s = float(watchdog_s)
        self.estop = False
        self.estop_by: str | None = None
        self.fell = False
        self.link_ok = True
        self.link_reason: str | None = None
        self.has_driver = False
        self.watchdog = False
        self.deadman = False
        self._cmd = (0.0, 0.0)
        self._last_input: float | None = None
        #: after clear / reset / link return: waiting for a deadman release, then a press
        self.rearm = False
        self._seen_release = False

    # -- events ---------------------------------------------------------------------------
    def set_driver(self, present: bool) -> None:
        """A driver took control (True) or there is none (False); the last input is forgotten."""
        self.has_driver = present
        self._last_input = None
        self.deadman = False
        self._cmd = (0.0, 0.0)

    def on_input(self, v: float, r: float, deadman: bool, now: float) -> None:
        """The driver's newest valid input (already validated: finite, in range)."""
        self._last_input = now
        self.watchdog = False
        self.deadman = bool(deadman)
        self._cmd = (float(v), float(r))
        if self.rearm:
            if not deadman:
                self._seen_release = True
            elif self._seen_release:
                self.rearm = False

    def trigger_estop(self, by: str | None = None) -> None:
        self.estop, self.estop_by = True, by

    def clear_estop(self) -> bool:
        """Clear the e-stop; returns whether one was set. The robot then waits for a re-arm."""
        was = self.estop
        if was:
            self.estop, self.estop_by = False, None
            self._arm()
        return was

    def on_fall(self) -> None:
        self.fell = True

    def on_reset(self) -> None:
        """The robot was stood up again."""
        self.fell = False
        self._arm()

    def on_link(self, ok: bool, reason: str | None = None) -> None:
        if ok and not self.link_ok:
            self._arm()
        self.link_ok, self.link_reason = ok, (None if ok else reason or "link lost")

    def _arm(self) -> None:
        self.rearm, self._seen_release = True, not self.deadman

    # -- per tick ---------------------------------------------------------------------------
    def command(self, now: float) -> GateOutput:
        """The raw command for this tick, and whether motion is hard-stopped."""
        if self._last_input is not None and now - self._last_input > self.watchdog_s:
            self.watchdog = True
        zero = (0.0, 0.0)
        if self.estop:
            who = f" by {self.estop_by}" if self.estop_by else ""
            return GateOutput(zero, True, f"e-stop{who}: the driver must send 'clear'")
        if self.fell:
            return GateOutput(zero, True, "the robot fell: send 'reset' to stand it up")
        if not self.link_ok:
            return GateOutput(zero, True, f"link lost: {self.link_reason}")
        if not self.has_driver:
            return GateOutput(zero, False, "no driver: send 'take' to drive")
        if self._last_input is None:
            return GateOutput(zero, False, "waiting for the driver's input")
        if self.watchdog:
            silent = now - self._last_input
            return GateOutput(zero, False,
                              f"watchdog: no input from the driver for {silent * 1000:.0f} ms")
        if not self.deadman:
            return GateOutput(zero, False, "deadman released")
        if self.rearm:
            return GateOutput(zero, False, "release and press the deadman again to move")
        return GateOutput(self._cmd, False, None)
