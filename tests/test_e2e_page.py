"""The dashboard in real headless Chromium against a real ``quadteleop serve`` (issue 16).

One server for the module (the pybullet loop, viser, the learned filter); every test opens its
own browser context and leaves nobody driving, no e-stop and the filter on ``learned``. Robot
motion is read from the server's ``/api/status`` (its own state), not from the page.

Run: ``.venv/bin/pytest -m e2e tests/test_e2e_page.py`` (and ``-m benchmark`` for frame times).
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from pathlib import Path

import httpx
import pytest
from PIL import Image
from playwright.sync_api import Error as PlaywrightError

from e2e_support import (
    CHROMIUM_ARGS,
    PageLog,
    ServerProbe,
    frame_intervals,
    launch_chromium,
    open_dashboard,
    percentile,
    require_chromium,
    reset_server,
    take_control,
)
from live import LiveServer

REPO = Path(__file__).resolve().parents[1]
#: the README's screenshot: written there only when QUADTELEOP_SCREENSHOT=1 (so that `make test`
#: leaves the git tree clean); otherwise under the test's temp dir
README_SCREENSHOT = REPO / "docs" / "img" / "dashboard.png"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    require_chromium()
    srv = LiveServer(tmp_path_factory.mktemp("e2e-page"), "--filter", "learned")
    srv.start()
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser(server):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        yield b
        b.close()


@pytest.fixture
def probe(server):
    reset_server(server)
    yield ServerProbe(server)
    reset_server(server)


def wait_viser_canvas(page, timeout_ms: float = 60_000) -> None:
    """Wait until the viser iframe has a canvas of real size (its client connected and drew)."""
    page.wait_for_function(
        "document.getElementById('viser').contentWindow && quadteleop.viser().url", timeout=10_000)
    url = page.evaluate("quadteleop.viser().url")
    deadline = time.monotonic() + timeout_ms / 1000
    while time.monotonic() < deadline:
        frame = next((f for f in page.frames if f.url.startswith(url)), None)
        if frame is not None:
            try:
                frame.wait_for_function(
                    "[...document.querySelectorAll('canvas')].some(c => c.width > 100"
                    " && c.height > 100)", timeout=max(1000, (deadline - time.monotonic()) * 1000))
                return
            except PlaywrightError:
                pass  # the frame navigated (reloaded): look it up again
        page.wait_for_timeout(200)
    raise AssertionError("the viser iframe drew no canvas")


def drag_stick(page, dy_px: float, dx_px: float = 0.0) -> None:
    """Press the joystick's centre and drag it by (dx, dy) px (negative dy = up)."""
    box = page.locator("#stick").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + dx_px, cy + dy_px, steps=6)


def x_of(st: dict) -> float:
    return st["robot"]["x"]


def assert_stopped(probe: ServerProbe, what: str) -> dict:
    """The raw command is zero, the filtered one has decayed, and x no longer advances."""
    # (the docstring's "decayed" was not checked: a sway of the gait could take the speed below
    # 0.05 m/s while the learned filter was still ramping v down, and x then moved 3.1 cm)
    st = probe.wait_for(lambda s: s.get("filter") is not None and s["robot"]["forward_speed"] < 0.05
                        and s["safety"]["deadman"] is False and s["raw"]["v"] == 0.0
                        and abs(s["filtered"]["v"]) < 0.02, timeout_s=8, what=what)
    x0 = x_of(st)
    time.sleep(0.6)
    x1 = x_of(probe.status())
    assert abs(x1 - x0) < 0.03, f"{what}: x still moved {x1 - x0:+.3f} m in 0.6 s"
    return st


@pytest.mark.e2e
def test_page_loads_without_console_errors_and_viser_renders(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        wait_viser_canvas(page)
        # it renders: the view is not one flat colour (the grid and the robot are drawn)
        png = page.locator("#viser").screenshot()
        colours = Image.open(io.BytesIO(png)).convert("RGB").getcolors(maxcolors=1_000_000)
        assert colours is not None and len(colours) > 50, "the 3-D view looks blank"
        box = page.locator("#viser").bounding_box()
        assert box["width"] >= 600 and box["height"] >= 400, f"viser view too small: {box}"
        # the libraries come from the app itself, nothing from elsewhere
        assert log.hosts <= {"127.0.0.1"}, log.hosts
        for path in ("/vendor/nipplejs.js", "/vendor/uplot.js", "/vendor/uplot.css"):
            assert httpx.get(server.url + path).status_code == 200, path
        page.wait_for_function("quadteleop.counts().draws > 10")
        assert page.locator("#st-conn").inner_text() == "connected"
        assert page.locator("#st-loop").inner_text().endswith("Hz")
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_static_files_refuse_node_modules_and_parent_paths(server):
    ok = httpx.get(server.url + "/static/src/main.js")
    assert ok.status_code == 200 and "javascript" in ok.headers["content-type"]
    for bad in ("/static/../pyproject.toml", "/static/%2e%2e/pyproject.toml",
                "/static/src/%2e%2e/%2e%2e/pyproject.toml", "/static/node_modules/uplot/package.json",
                "/static/..%2fpyproject.toml", "/static/.hidden", "/vendor/other.js"):
        with httpx.Client() as c:
            r = c.send(c.build_request("GET", server.url + bad), follow_redirects=False)
        assert r.status_code == 404, (bad, r.status_code, r.text[:100])


@pytest.mark.e2e
def test_mouse_drag_drives_forward_release_stops_space_estops(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        take_control(page)
        x0 = x_of(probe.status())
        drag_stick(page, dy_px=-200)  # beyond the rim: full forward
        st = probe.wait_for(lambda s: x_of(s) > x0 + 0.15, timeout_s=15,
                            what="the robot to walk 15 cm forward")
        assert st["robot"]["forward_speed"] > 0.05
        assert page.evaluate("quadteleop.input()")["v"] > 0.9
        assert abs(page.evaluate("quadteleop.input()")["r"]) < 0.05
        # a still thumb keeps streaming: the watchdog never trips while the stick is held
        page.wait_for_timeout(1000)
        st = probe.status()
        assert st["safety"]["watchdog"] is False and x_of(st) > x0 + 0.2
        gaps = page.evaluate("quadteleop.inputGaps()")
        assert 10.0 <= percentile(gaps["recent"], 0.5) <= 20.0, gaps  # 50-100 Hz
        page.mouse.up()
        assert_stopped(probe, "the robot to stop after the stick was released")

        drag_stick(page, dy_px=-200)
        probe.wait_for(lambda s: s["robot"]["forward_speed"] > 0.05, timeout_s=10,
                       what="walking again")
        page.keyboard.press("Space")
        page.locator("#bn-estop").wait_for(state="visible", timeout=5000)
        st = probe.wait_for(lambda s: s["safety"]["estop"], timeout_s=3, what="the e-stop")
        state = page.evaluate("quadteleop.state()")
        assert state["safety"]["estop"] is True
        assert state["raw"] == {"v": 0.0, "r": 0.0} or (state["raw"]["v"] == 0
                                                        and state["raw"]["r"] == 0)
        assert state["filtered"]["v"] == 0 and state["filtered"]["r"] == 0
        page.mouse.up()
        page.click("#btn-clear")
        page.locator("#bn-estop").wait_for(state="hidden", timeout=5000)
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_keyboard_alone_drives(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        page.locator("body").focus()
        for _ in range(40):  # Tab through the page to the "Take control" button
            page.keyboard.press("Tab")
            if page.evaluate("document.activeElement && document.activeElement.id") == "btn-take":
                break
        else:
            raise AssertionError("Tab never reached the Take control button")
        outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
        assert outline != "none", "the focused button shows no focus ring"
        page.keyboard.press("Enter")
        page.wait_for_function("quadteleop.role() === 'driver'", timeout=10_000)
        x0 = x_of(probe.status())
        page.keyboard.down("w")
        probe.wait_for(lambda s: x_of(s) > x0 + 0.1, timeout_s=15, what="W to walk forward")
        page.keyboard.down("d")  # r > 0 turns right: yaw decreases (z up)
        probe.wait_for(lambda s: s["robot"]["yaw_rate"] < -0.05, timeout_s=10,
                       what="W+D to turn right (negative yaw rate)")
        assert page.evaluate("quadteleop.input()")["r"] > 0
        page.keyboard.up("d")
        page.keyboard.up("w")
        assert_stopped(probe, "the robot to stop after the keys were released")
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_touch_on_a_tablet_viewport_drives_the_joystick(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url, viewport=(1024, 768), has_touch=True)
    try:
        # the layout fits: no scrolling, the stick, the e-stop and the panels on screen
        dims = page.evaluate("[document.documentElement.scrollWidth,"
                             " document.documentElement.scrollHeight]")
        assert dims[0] <= 1024 and dims[1] <= 768, dims
        for sel in ("#stick", "#btn-estop", "#btn-take", "#tab-train", "#plot-rp", "#viser"):
            box = page.locator(sel).bounding_box()
            assert box and box["x"] >= 0 and box["y"] >= 0, sel
            assert box["x"] + box["width"] <= 1024 and box["y"] + box["height"] <= 768, (sel, box)
        page.locator("#btn-take").tap()
        page.wait_for_function("quadteleop.role() === 'driver'", timeout=10_000)
        box = page.locator("#stick").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        cdp = ctx.new_cdp_session(page)

        def touch(kind: str, x: float, y: float) -> None:
            pts = [] if kind == "touchEnd" else [{"x": x, "y": y, "id": 1}]
            cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": pts})

        x0 = x_of(probe.status())
        touch("touchStart", cx, cy)
        for k in range(1, 7):
            touch("touchMove", cx, cy - 25 * k)
        probe.wait_for(lambda s: x_of(s) > x0 + 0.1, timeout_s=15, what="a touch drag to walk")
        assert page.evaluate("quadteleop.input()")["source"] == "joystick"
        touch("touchEnd", cx, cy - 150)
        assert_stopped(probe, "the robot to stop after the finger lifted")
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_learned_filter_shapes_a_step_in_the_plot_data(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        take_control(page)
        assert page.evaluate("quadteleop.state().filter.mode") == "learned"
        page.locator("body").click(position={"x": 5, "y": 5})
        page.keyboard.down("Shift")
        page.keyboard.down("w")  # a step from 0 to 1
        page.wait_for_function(
            "(() => { const d = quadteleop.plotData().v;"
            " const i = d.raw_v.findIndex(v => v > 0.99);"
            " return i >= 0 && d.t[d.t.length - 1] - d.t[i] > 2.0; })()", timeout=15_000)
        page.keyboard.up("w")
        page.keyboard.up("Shift")
        d = page.evaluate("quadteleop.plotData().v")
        assert len(d["t"]) == len(d["raw_v"]) == len(d["filt_v"]) > 100
        i = next(k for k, v in enumerate(d["raw_v"]) if v > 0.99)
        window = range(i, min(len(d["t"]), i + 50))  # the first second after the step
        gap = max(d["raw_v"][k] - d["filt_v"][k] for k in window)
        assert gap > 0.1, f"the filtered trace follows the raw step too closely ({gap:.3f})"
        assert d["raw_v"][i - 1] < 0.5  # it was a step in the plot's data, not a ramp in
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_memory_after_30000_state_messages(server, browser, probe):
    """30 000 states fed through the page's own handler at high speed (not 10 min at 50 Hz)."""
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        page.evaluate("quadteleop.test.stop()")  # fed states only from here on
        page.evaluate("quadteleop.test.showViser(false)")
        cdp = ctx.new_cdp_session(page)
        template = page.evaluate("quadteleop.state()")

        def heap_mb() -> float:
            cdp.send("HeapProfiler.collectGarbage")
            cdp.send("HeapProfiler.collectGarbage")
            return cdp.send("Runtime.getHeapUsage")["usedSize"] / 2**20

        feed = """async ([tmpl, n0, count]) => {
            const s = JSON.parse(tmpl);
            for (let i = n0; i < n0 + count; i++) {
              s.t = 1000 + i * 0.02; s.raw.v = Math.sin(i / 40); s.filtered.v = Math.sin(i / 45);
              s.robot.roll = 0.02 * Math.sin(i / 7); s.echo = {seq: i, client_time: performance.now()};
              s.recording = (i % 1000 < 500) ? {id: "t" + (i % 7), role: "novice", elapsed_s: i / 50} : null;
              quadteleop.test.feed(JSON.stringify(s));
              if (i % 250 === 0) await new Promise(r => requestAnimationFrame(r));
            }
        }"""
        tmpl = json.dumps(template)
        page.evaluate(feed, [tmpl, 0, 2000])  # warm-up: buffers full, JIT done
        before = heap_mb()
        page.evaluate(feed, [tmpl, 2000, 30_000])
        after = heap_mb()
        counts = page.evaluate("quadteleop.counts()")
        assert counts["state"] >= 32_000
        assert page.evaluate("quadteleop.bufferRows()") == 600  # bounded: 12 s at 50 Hz
        print(f"\nheap before {before:.2f} MB, after 30 000 states {after:.2f} MB, "
              f"growth {after - before:+.2f} MB; plot draws {counts['draws']}")
        assert after - before <= 20.0
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_screenshot_of_the_dashboard_while_driving(server, browser, probe, tmp_path):
    SCREENSHOT = (README_SCREENSHOT if os.environ.get("QUADTELEOP_SCREENSHOT") == "1"
                  else tmp_path / "dashboard.png")
    ctx, page, log = open_dashboard(browser, server.url, viewport=(1440, 900))
    try:
        wait_viser_canvas(page)
        take_control(page)
        assert page.evaluate("quadteleop.state().filter.mode") == "learned"
        drag_stick(page, dy_px=-15, dx_px=-30)  # slow, turning left: (v, r) ~ (0.25, -0.5)
        page.wait_for_timeout(3000)
        box = page.locator("#stick").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx + 40, cy - 200, steps=2)  # a step to full speed turning right
        probe.wait_for(lambda s: s["robot"]["forward_speed"] > 0.1, timeout_s=10,
                       what="walking for the screenshot")
        page.wait_for_timeout(2000)
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOT), full_page=True)
        page.mouse.up()
        assert SCREENSHOT.stat().st_size > 50_000
        assert log.errors == [], log.errors
    finally:
        ctx.close()


TEACH_ENDPOINTS = ("POST /api/takes/start", "POST /api/takes/stop", "GET /api/takes",
                   "POST /api/pairs", "GET /api/pairs", "POST /api/train",
                   "GET /api/train/{job}", "GET /api/models",
                   "POST /api/models/{version}/activate")


def _route(endpoint: str) -> str:
    """``METHOD /a/{x}/b`` with every path parameter written ``{}`` (names may differ)."""
    method, path = endpoint.split(" ", 1)
    return method + " " + "/".join("{}" if p.startswith("{") else p for p in path.split("/"))


def _missing_teach(probe: ServerProbe) -> list[str]:
    have = {_route(e) for e in probe.endpoints()}
    return [e for e in TEACH_ENDPOINTS if _route(e) not in have]


def _record_guided(page, role: str, manoeuvre: str, drive) -> None:
    page.click("#tab-record")
    page.select_option("#rec-role", role)
    page.select_option("#rec-guided", manoeuvre)
    page.fill("#rec-label", f"e2e {role} {manoeuvre}")
    page.click("#rec-start")
    page.locator("#cue").wait_for(state="visible", timeout=10_000)
    page.wait_for_function("document.getElementById('cue-count').textContent === 'GO'"
                           " || document.getElementById('cue').dataset.phase === 'go'",
                           timeout=20_000)
    drive()
    page.wait_for_function("!quadteleop.state().recording", timeout=40_000)


@pytest.mark.e2e
@pytest.mark.slow
def test_whole_flow_record_pair_retrain_activate(server, browser, probe):
    missing = _missing_teach(probe)
    if missing:
        pytest.skip("issue 14's endpoints are not in the server yet: " + ", ".join(missing))
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        take_control(page)
        box = page.locator("#stick").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2

        def novice() -> None:  # to_max's target is (v, r) = (1, 1): an abrupt jump with the keys
            page.keyboard.down("Shift")
            page.keyboard.down("w")
            page.keyboard.down("d")
            page.wait_for_timeout(2500)
            page.keyboard.up("d")
            page.keyboard.up("w")
            page.keyboard.up("Shift")

        def expert() -> None:  # a smooth push up and to the right with the stick
            page.mouse.move(cx, cy)
            page.mouse.down()
            page.mouse.move(cx + 140, cy - 140, steps=40)
            page.wait_for_timeout(2000)
            page.mouse.up()

        page.locator("body").click(position={"x": 5, "y": 5})
        _record_guided(page, "novice", "to_max", novice)
        _record_guided(page, "expert", "to_max", expert)

        page.click("#tab-takes")
        page.wait_for_function("document.querySelectorAll('#takes-list li[data-take]').length >= 2")
        page.select_option("#takes-replay-filter", "off")  # replay a take with the filter off
        page.locator("#takes-list li[data-take] button", has_text="Replay").first.click()
        page.locator("#st-replay").wait_for(state="visible", timeout=10_000)
        page.wait_for_function("quadteleop.state().filter.mode === 'off'", timeout=5000)
        assert page.locator("#pair-novice option").count() >= 1
        assert page.locator("#pair-expert option").count() >= 1
        page.click("#pair-make")
        page.wait_for_function("document.querySelectorAll('#pairs-list li[data-pair]').length >= 1",
                               timeout=15_000)

        page.click("#tab-train")
        page.fill("#train-epochs", "1")  # one epoch: the job still saves, compares, evaluates
        page.click("#train-start")
        deadline = time.monotonic() + 300
        while page.locator("#train-pct").inner_text() != "100 %":
            msg = page.locator("#train-msg").inner_text()
            assert "failed" not in msg and "Could not" not in msg, msg
            assert time.monotonic() < deadline, (
                f"training stuck at {page.locator('#train-pct').inner_text()}: "
                f"{page.locator('#train-phase').inner_text()} {msg}")
            page.wait_for_timeout(500)
        page.locator("#train-result").wait_for(state="visible", timeout=30_000)
        version = page.locator("#res-version").inner_text()
        assert version and version != "–"
        assert math.isfinite(float(page.locator("#res-new").inner_text().replace("−", "-")))
        assert "falls" in page.locator("#res-suite").inner_text()
        job = page.evaluate("quadteleop.state().job")
        assert job["version"] == version and job["progress"] == 1
        page.click("#train-activate-btn")
        page.wait_for_function(f"document.getElementById('st-model').textContent === {version!r}",
                               timeout=20_000)
        assert log.errors == [], log.errors
    finally:
        ctx.close()


def _measure_frames(page, shown: bool) -> dict:
    """Frame intervals and input gaps over 8 s, the 3-D view shown or hidden."""
    page.evaluate(f"quadteleop.test.showViser({str(shown).lower()})")
    if shown:
        wait_viser_canvas(page)
        page.wait_for_timeout(5000)  # shader compilation and the first frames
    else:
        page.wait_for_timeout(1000)
    draws0 = page.evaluate("quadteleop.counts().draws")
    n0 = page.evaluate("quadteleop.inputGaps().count")
    iv = frame_intervals(page, 8.0)
    draws = page.evaluate("quadteleop.counts().draws") - draws0
    gaps = page.evaluate("quadteleop.inputGaps()")
    recent = gaps["recent"][-min(len(gaps["recent"]), gaps["count"] - n0):]
    return {"p50": percentile(iv, 0.5), "p95": percentile(iv, 0.95), "fps": len(iv) / 8.0,
            "draws": draws / 8.0, "gap99": percentile(recent, 0.99),
            "gapmax": max(recent) if recent else float("nan")}


def _report(name: str, r: dict) -> None:
    print(f"\n{name}: frame p50 {r['p50']:.1f} ms, p95 {r['p95']:.1f} ms, {r['fps']:.0f} frames/s, "
          f"{r['draws']:.0f} plot draws/s; input gap p99 {r['gap99']:.1f} ms, "
          f"max {r['gapmax']:.1f} ms")


@pytest.mark.benchmark
@pytest.mark.e2e
def test_frame_time_p95_while_streaming_and_plotting(server, browser, probe):
    """Streaming (the stick held) and plotting, with the 3-D view hidden, then shown; then shown
    once more in a browser without site isolation (viser in the page's renderer process)."""
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        wait_viser_canvas(page)
        take_control(page)
        drag_stick(page, dy_px=-60, dx_px=20)
        hidden = _measure_frames(page, False)
        shown = _measure_frames(page, True)
        page.mouse.up()
        _report("3-D view hidden", hidden)
        _report("3-D view shown", shown)
        assert hidden["p95"] <= 33.0, hidden
        assert log.errors == [], log.errors
    finally:
        ctx.close()

    # for comparison: the viser iframe in the page's own renderer process (site isolation off,
    # so the Origin-Agent-Cluster header cannot give it a process of its own)
    shared = browser.browser_type.launch(executable_path=require_chromium(),
                                         args=[*CHROMIUM_ARGS, "--disable-site-isolation-trials"])
    try:
        ctx, page, log = open_dashboard(shared, server.url)
        take_control(page, timeout_ms=60_000)
        wait_viser_canvas(page, timeout_ms=120_000)
        drag_stick(page, dy_px=-60, dx_px=20)
        same_process = _measure_frames(page, True)
        page.mouse.up()
        _report("3-D view shown, viser in the page's process (site isolation off)", same_process)
        ctx.close()
    finally:
        shared.close()


@pytest.mark.e2e
def test_losing_focus_sends_one_release_and_stops_the_stream(server, browser, probe):
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        take_control(page)
        page.locator("body").click(position={"x": 5, "y": 5})
        page.keyboard.down("w")
        probe.wait_for(lambda s: s["robot"]["forward_speed"] > 0.05 and s["safety"]["deadman"],
                       timeout_s=15, what="W to walk")
        page.evaluate("window.dispatchEvent(new Event('blur'))")  # what the browser fires
        st = probe.wait_for(lambda s: s["safety"]["deadman"] is False, timeout_s=3,
                            what="the release input after the blur")
        assert st["safety"]["watchdog"] is False  # a release message, not silence, stopped it
        sent = page.evaluate("quadteleop.counts().inputsSent")
        page.wait_for_timeout(500)
        assert page.evaluate("quadteleop.counts().inputsSent") == sent  # and then silence
        assert_stopped(probe, "the robot to stop after the window lost focus")
        page.keyboard.up("w")
        assert log.errors == [], log.errors
    finally:
        ctx.close()


FAKE_GAMEPAD = """
window.__pad = {connected: true, index: 0, id: "e2e pad (STANDARD GAMEPAD)", mapping: "standard",
  axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
window.__padPlugged = true;
navigator.getGamepads = () => [window.__padPlugged ? window.__pad : null, null, null, null];
"""


@pytest.mark.e2e
def test_gamepad_drives_with_the_deadman_and_stops_on_disconnect(server, browser, probe):
    """The Gamepad API itself is emulated (no pad in CI): navigator.getGamepads() is replaced."""
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    ctx.add_init_script(FAKE_GAMEPAD)
    page = ctx.new_page()
    try:
        page.goto(server.url + "/?testhook=1")
        page.wait_for_function("window.quadteleop && quadteleop.counts().state > 5")
        take_control(page)
        page.evaluate("__pad.axes[1] = -1.0")  # stick full up, deadman not held: nothing
        page.wait_for_timeout(300)
        assert page.evaluate("quadteleop.input()")["deadman"] is False
        page.evaluate("__pad.axes[1] = -0.05; __pad.buttons[5] = {pressed: true, value: 1}")
        page.wait_for_timeout(200)
        inp = page.evaluate("quadteleop.input()")
        assert inp["source"] == "gamepad" and inp["v"] == 0  # inside the deadzone
        x0 = x_of(probe.status())
        page.evaluate("__pad.axes[1] = -1.0")
        probe.wait_for(lambda s: x_of(s) > x0 + 0.1, timeout_s=15, what="the pad to walk forward")
        assert page.evaluate("quadteleop.input()")["v"] > 0.95
        page.evaluate("window.__padPlugged = false")  # unplugged while held
        assert_stopped(probe, "the robot to stop after the pad disconnected")
        assert page.evaluate("quadteleop.input()")["deadman"] is False
    finally:
        ctx.close()


@pytest.mark.e2e
@pytest.mark.slow
def test_reconnects_with_backoff_and_reloads_the_viser_view(tmp_path, browser):
    srv = LiveServer(tmp_path / "srv", "--filter", "learned")
    srv.start()
    try:
        ctx, page, log = open_dashboard(browser, srv.url)
        wait_viser_canvas(page)
        loads = page.evaluate("quadteleop.counts().viserLoads")
        srv.kill()  # kill -9: the socket drops without a close frame
        page.locator("#bn-link").wait_for(state="visible", timeout=10_000)
        page.wait_for_function("quadteleop.connection().attempt >= 2", timeout=20_000)
        # between two attempts the status bar counts down to the next one (it reads
        # "connecting…" while an attempt is under way)
        page.wait_for_function(
            "document.querySelector('#st-conn').textContent.includes('retry in')",
            timeout=10_000)
        srv.start()  # the same ports again
        page.wait_for_function("quadteleop.counts().welcomes >= 2", timeout=30_000)
        page.locator("#bn-link").wait_for(state="hidden", timeout=10_000)
        assert page.evaluate("quadteleop.counts().viserLoads") > loads
        wait_viser_canvas(page)
        assert page.locator("#st-conn").inner_text() == "connected"
        ctx.close()
    finally:
        srv.stop()


@pytest.mark.e2e
def test_a_token_reaches_the_socket_and_the_rest_calls(tmp_path, browser):
    srv = LiveServer(tmp_path / "srv", "--filter", "learned", token="e2e-secret", viser=False)
    srv.start()
    try:
        assert httpx.get(srv.url + "/api/status").status_code == 401
        ctx = browser.new_context()
        page = ctx.new_page()
        log = PageLog(page)
        page.goto(srv.url + "/?token=e2e-secret")
        page.wait_for_function("window.quadteleop && quadteleop.counts().state > 5",
                               timeout=30_000)
        take_control(page)
        page.click("#tab-models")  # GET /api/models with the bearer header
        page.wait_for_function("document.querySelectorAll('#models-list li').length >= 1",
                               timeout=10_000)
        assert page.locator("#models-msg").inner_text() == ""
        assert log.errors == [], log.errors
        ctx.close()
    finally:
        srv.stop()


@pytest.mark.e2e
def test_banners_follow_the_safety_state(server, browser, probe):
    """Watchdog, fall and lost-link banners from states fed through the page's handler (the
    sim cannot be made to fall or lose its link on cue); the e-stop one is driven for real above."""
    ctx, page, log = open_dashboard(browser, server.url)
    try:
        page.evaluate("quadteleop.test.stop()")
        tmpl = json.dumps(page.evaluate("quadteleop.state()"))
        feed = """([tmpl, patch]) => {
            const s = JSON.parse(tmpl); s.t += 1 + Math.random();
            s.driver = quadteleop.clientId(); s.role = "driver";
            Object.assign(s.safety, patch.safety ?? {}); Object.assign(s.robot, patch.robot ?? {});
            quadteleop.test.feed(JSON.stringify(s));
        }"""
        ids = ("#bn-watchdog", "#bn-fall", "#bn-link", "#bn-estop")

        def shown() -> set[str]:
            # the page renders on animation frames: after two, the fed state is on screen
            page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
            return {i for i in ids if page.locator(i).is_visible()}

        # the page's own socket is closed now: the lost-link banner says so
        page.locator("#bn-link").wait_for(state="visible", timeout=5000)
        assert "server" in page.locator("#bn-link-reason").inner_text()
        page.evaluate("quadteleop.test.connected(true)")
        page.evaluate(feed, [tmpl, {"safety": {"watchdog": True, "deadman": False}}])
        assert shown() == set()  # idle: the watchdog always counts, no banner
        page.evaluate(feed, [tmpl, {"safety": {"watchdog": True, "deadman": True}}])
        assert shown() == {"#bn-watchdog"}  # the stream stopped under a held deadman
        page.evaluate(feed, [tmpl, {"safety": {"watchdog": False}, "robot": {"fell": True}}])
        assert shown() == {"#bn-fall"} and page.locator("#btn-reset").is_visible()
        page.evaluate(feed, [tmpl, {"safety": {"link": {"ok": False, "reason": "no packets"}},
                                    "robot": {"fell": False}}])
        assert shown() == {"#bn-link"}
        assert "robot: no packets" in page.locator("#bn-link-reason").inner_text()
        assert log.errors == [], log.errors
    finally:
        ctx.close()


@pytest.mark.e2e
def test_take_over_shows_who_drives_on_both_pages(server, browser, probe):
    ctx1, one, log1 = open_dashboard(browser, server.url)
    ctx2, two, log2 = open_dashboard(browser, server.url)
    try:
        take_control(one)
        cid = one.evaluate("quadteleop.clientId()")
        two.wait_for_function(f"document.getElementById('st-driver').textContent === {cid!r}")
        assert two.locator("#st-role").inner_text() == "VIEWER"
        assert two.locator("#btn-take").inner_text() == "Take over"
        two.click("#btn-take")  # forced: the first page is told
        two.wait_for_function("quadteleop.role() === 'driver'")
        one.wait_for_function("quadteleop.role() === 'viewer'")
        assert one.locator("#st-role").inner_text() == "VIEWER"
        one.locator("#bn-toast").wait_for(state="visible")
        assert "Driver" in one.locator("#bn-toast").inner_text()
        assert log1.errors == [] and log2.errors == [], (log1.errors, log2.errors)
    finally:
        ctx1.close()
        ctx2.close()
