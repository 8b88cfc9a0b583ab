"""The safety gate, tick by tick: deadman, watchdog, e-stop, fall, link, re-arm."""

from quadteleop.app.safety import SafetyGate


def driving_gate() -> SafetyGate:
    g = SafetyGate(0.3)
    g.set_driver(True)
    g.on_input(1.0, 0.2, True, now=0.0)
    return g


def test_follows_the_driver_with_the_deadman_held():
    g = driving_gate()
    out = g.command(now=0.1)
    assert out.raw == (1.0, 0.2) and not out.hard_stop and out.reason is None


def test_no_driver_no_motion():
    g = SafetyGate(0.3)
    g.on_input(1.0, 0.0, True, now=0.0)
    assert g.command(0.01).raw == (0.0, 0.0)


def test_deadman_release_zeroes_raw_at_once():
    g = driving_gate()
    g.on_input(1.0, 0.2, False, now=0.05)
    out = g.command(0.055)
    assert out.raw == (0.0, 0.0) and not out.hard_stop and out.reason == "deadman released"


def test_watchdog_after_300_ms_of_silence_and_cleared_by_the_next_input():
    g = driving_gate()
    assert g.command(0.29).raw == (1.0, 0.2)
    out = g.command(0.31)
    assert out.raw == (0.0, 0.0) and g.watchdog and "watchdog" in out.reason
    g.on_input(0.5, 0.0, True, now=0.4)
    assert not g.watchdog and g.command(0.41).raw == (0.5, 0.0)


def test_estop_hard_stops_until_clear_then_needs_a_fresh_deadman_press():
    g = driving_gate()
    g.trigger_estop("c-x")
    out = g.command(0.01)
    assert out.hard_stop and out.raw == (0.0, 0.0) and "e-stop" in out.reason
    g.on_input(1.0, 0.0, True, now=0.02)  # still held
    assert g.command(0.03).hard_stop
    assert g.clear_estop()
    g.on_input(1.0, 0.0, True, now=0.04)  # held through the clear: no motion yet
    assert g.command(0.05).raw == (0.0, 0.0) and g.rearm
    g.on_input(0.0, 0.0, False, now=0.06)
    g.on_input(1.0, 0.0, True, now=0.07)
    assert g.command(0.08).raw == (1.0, 0.0) and not g.rearm


def test_fall_holds_until_reset():
    g = driving_gate()
    g.on_fall()
    assert g.command(0.01).hard_stop
    g.on_reset()
    g.on_input(0.0, 0.0, False, now=0.02)
    g.on_input(1.0, 0.0, True, now=0.03)
    assert g.command(0.04).raw == (1.0, 0.0)


def test_lost_link_stops_and_the_return_needs_a_deadman_press():
    g = driving_gate()
    g.on_link(False, "no state for 100 ms")
    out = g.command(0.01)
    assert out.hard_stop and "link lost" in out.reason
    g.on_link(True)
    g.on_input(1.0, 0.0, True, now=0.02)
    assert g.command(0.03).raw == (0.0, 0.0)
    g.on_input(1.0, 0.0, False, now=0.04)
    g.on_input(1.0, 0.0, True, now=0.05)
    assert g.command(0.06).raw == (1.0, 0.0)


def test_a_new_driver_starts_from_nothing():
    g = driving_gate()
    g.set_driver(True)
    assert g.command(0.01).raw == (0.0, 0.0)
