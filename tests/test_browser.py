"""The dashboard, the space editor and the desktop client in a real headless Chromium.

Chromium is Debian's (``make test`` installs it where missing); Playwright drives it
through ``executable_path``, so nothing downloads a browser. Set FAIRWALK_SCREENSHOTS to
a folder to keep a screenshot of each page.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import Browser, Page, ViewportSize, sync_playwright

from clients.sim_client.bot import Bot
from tests.live_server import LiveServer, live_server
from tests.wsclient import http

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SHOTS = os.environ.get("FAIRWALK_SCREENSHOTS")
VIEWPORT: ViewportSize = {"width": 640, "height": 480}


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    assert CHROMIUM, "chromium is missing: `make test` installs Debian's chromium"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[LiveServer]:
    with live_server(tmp_path) as s:
        yield s


def open_page(browser: Browser, url: str) -> tuple[Page, list[str]]:
    page = browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    return page, errors


def shot(page: Page, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / f"{name}.png"))


SQUARE = {"boundary": [[0, 0], [4, 0], [4, 4], [0, 4]]}


def make_space(base: str, w: float, d: float) -> str:
    status, body = http(
        "POST",
        f"{base}/v1/spaces",
        {"name": f"{w} x {d} m", "boundary": [[0, 0], [w, 0], [w, d], [0, d]]},
    )
    assert status == 201, body
    return str(body["id"])


def run_bots(base: str, room: str, spaces: list[str], seconds: float) -> Callable[[], None]:
    """Bots play in a thread for at most ``seconds``; call the result to stop them."""
    bots = [Bot(base, room, sp, name=f"bot{i}", rate=60, seed=i) for i, sp in enumerate(spaces)]

    async def play() -> None:
        await asyncio.gather(*(b.run(seconds) for b in bots))

    thread = threading.Thread(target=lambda: asyncio.run(play()), daemon=True)
    thread.start()

    def stop() -> None:
        for b in bots:
            b.stop()
        thread.join(5)
        assert not thread.is_alive()

    return stop


def test_dashboard_lists_a_room_and_its_reset_count_rises(
    browser: Browser, server: LiveServer
) -> None:
    base = server.http
    spaces = [make_space(base, 2.2, 2.2), make_space(base, 6, 4)]
    room = http("POST", f"{base}/v1/rooms", {"max_players": 2})[1]["id"]
    stop_bots = run_bots(base, room, spaces, 14.0)
    page, errors = open_page(browser, f"{base}/?room={room}")
    page.wait_for_selector(f"tr[data-room-id='{room}']", timeout=10_000)
    page.wait_for_selector(
        "#panel-" + http("GET", f"{base}/v1/rooms/{room}")[1]["players"][0]["player_id"],
        timeout=10_000,
    )
    first = int(page.inner_text("#reset-count"))
    page.wait_for_function(
        f"() => Number(document.getElementById('reset-count').textContent) > {first}",
        timeout=12_000,
    )
    page.select_option("#heat", "escapability")
    page.wait_for_timeout(500)
    shot(page, "dashboard")
    listed = page.inner_text(f"tr[data-room-id='{room}'] td.resets")
    assert listed.isdigit()
    stop_bots()
    assert errors == []


def test_dashboard_watches_with_the_read_key_in_its_address(
    browser: Browser, tmp_path: Path
) -> None:
    writer, reader = "w" * 20, "r" * 20
    keys = (f"server:{writer}", f"read:{reader}")
    with live_server(tmp_path, api_keys=keys) as keyed:
        base = keyed.http
        auth = {"Authorization": f"Bearer {writer}"}
        space = http("POST", f"{base}/v1/spaces", SQUARE, auth)[1]["id"]
        room = http("POST", f"{base}/v1/rooms", {}, auth)[1]["id"]
        seat = http("POST", f"{base}/v1/rooms/{room}/seats", {"name": "a", "space_id": space}, auth)
        assert seat[0] == 201
        page, errors = open_page(browser, f"{base}/?room={room}&key={reader}")
        page.wait_for_selector(f"tr[data-room-id='{room}']", timeout=10_000)
        page.wait_for_function("() => window.dashboard.snapshots > 0", timeout=10_000)
        assert errors == []
        # Without a key the page says why it shows nothing, instead of going quiet.
        page, _ = open_page(browser, f"{base}/?room={room}")
        page.wait_for_function(
            "() => document.getElementById('rooms-status').textContent.includes('API key')"
        )
        page.wait_for_function(
            "() => document.getElementById('reset-open').textContent.includes('not watching')"
        )


def test_editor_rejects_a_bowtie_with_the_servers_message_and_saves_a_room(
    browser: Browser, server: LiveServer
) -> None:
    page, errors = open_page(browser, f"{server.http}/spaces/new")
    page.fill("#layout", '{"boundary": [[0, 0], [4, 4], [4, 0], [0, 4]], "obstacles": []}')
    page.click("#validate")
    page.wait_for_function("() => document.getElementById('error').textContent.length > 0")
    assert "self-intersecting" in page.inner_text("#error")
    page.click("#save")
    page.wait_for_function(
        "() => document.getElementById('error').textContent.includes('self-intersecting')"
    )
    room = {
        "boundary": [[0, 0], [6, 0], [6, 4], [0, 4]],
        "obstacles": [[[2, 1], [3, 1], [3, 2], [2, 2]]],
    }
    page.fill("#layout", json.dumps(room))
    page.click("#validate")
    page.wait_for_function(
        "() => document.getElementById('status').textContent.startsWith('Valid')"
    )
    shot(page, "editor")
    page.click("#save")
    page.wait_for_function(
        "() => document.getElementById('status').textContent.startsWith('Saved as sp_')"
    )
    saved = page.get_attribute("#status", "data-space-id")
    status, body = http("GET", f"{server.http}/v1/spaces/{saved}")
    assert status == 200 and len(body["obstacles"]) == 1
    # A WebXR floor outline, pasted as the runtime gives it, centred on the origin.
    floor = {"bounds_geometry": [{"x": -2, "z": -1.5}, {"x": 2, "z": -1.5}, {"x": 2, "z": 1.5}]}
    page.fill("#layout", json.dumps(floor))
    page.click("#validate")
    page.wait_for_function(
        "() => document.getElementById('status').textContent.startsWith('Valid')"
    )
    x0, y0, x1, y1 = page.evaluate("window.editor.extent")
    assert x0 <= -2 and y0 <= -1.5 and x1 >= 2 and y1 >= 1.5  # in view, not clipped
    assert errors == []
    # A layout the server's schema refuses (a 422, not a verdict) shows its message too.
    page.fill("#layout", '{"boundary": [[0, 0], [4, 0], [4, 4], [0, 4, 1]]}')
    for button in ("#validate", "#save"):
        page.evaluate("document.getElementById('error').textContent = ''")
        page.click(button)
        page.wait_for_function("() => document.getElementById('error').textContent.length > 0")
        assert "boundary.3" in page.inner_text("#error"), button
    assert all("status of 422" in e for e in errors), errors  # the browser's own notes


def test_joining_a_room_that_does_not_exist_shows_the_error(
    browser: Browser, server: LiveServer
) -> None:
    page, errors = open_page(browser, f"{server.http}/play?room=rm_nowhere&name=web")
    page.click("#join")
    page.wait_for_function("() => document.getElementById('error').textContent.length > 0")
    assert "rm_nowhere" in page.inner_text("#error")
    page.wait_for_timeout(200)
    # Shown on the page, no uncaught rejection; the browser itself logs the 404.
    assert [e for e in errors if "Failed to load resource" not in e] == []


def test_desktop_client_walks_into_a_wall_turns_and_resumes(
    browser: Browser, server: LiveServer
) -> None:
    base = server.http
    space = make_space(base, 4, 4)
    room = http("POST", f"{base}/v1/rooms", {"max_players": 2})[1]["id"]
    page, errors = open_page(browser, f"{base}/play?room={room}&space={space}&name=web")
    page.click("#join")
    page.wait_for_function(
        "() => document.getElementById('status').textContent.startsWith('Joined')"
    )
    page.keyboard.down("ArrowUp")
    page.wait_for_selector("#reset-prompt.visible", timeout=10_000)
    page.keyboard.up("ArrowUp")
    shot(page, "play")
    state: dict[str, Any] = page.evaluate("window.fairwalk")
    assert state["phase"] == "resetting" and state["resets"] == 1
    assert state.get("segment", 0) >= 1  # walking at a target started a segment: gains came
    page.keyboard.down("ArrowLeft")
    # Stop turning once facing the reset heading: turning on, a player standing within the
    # buffer could face the wall again and be due another reset.
    page.wait_for_function("() => window.fairwalk.phase !== 'resetting'", timeout=10_000)
    page.keyboard.up("ArrowLeft")
    page.wait_for_function("() => window.fairwalk.resumes >= 1", timeout=10_000)
    assert not page.is_visible("#reset-prompt")
    snap = http("GET", f"{base}/v1/rooms/{room}")[1]
    assert snap["common_resets"] == 1
    assert page.evaluate("window.fairwalk.errors") == []
    assert errors == []


def test_the_player_page_shows_the_other_players_in_the_shared_world(
    browser: Browser, server: LiveServer
) -> None:
    """A headset in the same room (a websockets client here) appears in the page's
    shared-world view at its virtual position, interpolated from the world snapshots."""
    base = server.http
    space = make_space(base, 5, 5)
    room = http("POST", f"{base}/v1/rooms", {"max_players": 2})[1]["id"]
    page, errors = open_page(browser, f"{base}/play?room={room}&space={space}&name=web")
    page.click("#join")
    page.wait_for_function(
        "() => document.getElementById('status').textContent.startsWith('Joined')"
    )
    seat = http("POST", f"{base}/v1/rooms/{room}/seats", {"name": "headset", "space_id": space})[1]
    stop = threading.Event()

    async def headset() -> None:
        import websockets

        async with websockets.connect(seat["ws_url"], open_timeout=5) as ws:
            hello = {"type": "hello", "protocol": 1, "seat_token": seat["seat_token"]}
            await ws.send(json.dumps(hello))
            seq = 0
            while not stop.is_set():
                seq += 1
                phys = {"x": 2.5, "y": 2.5, "heading": 0.0}
                virt = {"x": 3.0, "y": -2.0, "heading": 1.0}
                pose = {"type": "pose", "seq": seq, "t": 0, "physical": phys, "virtual": virt}
                await ws.send(json.dumps(pose))
                await asyncio.sleep(1 / 30)

    thread = threading.Thread(target=lambda: asyncio.run(headset()), daemon=True)
    thread.start()
    try:
        page.wait_for_function(
            "() => (window.fairwalk.others || []).some((o) => o.name === 'headset')", timeout=10_000
        )
        shown = page.evaluate("window.fairwalk.others")
        [other] = [o for o in shown if o["name"] == "headset"]
        assert abs(other["x"] - 3.0) < 1e-6 and abs(other["y"] + 2.0) < 1e-6
        assert "headset" in page.inner_text("#others")
        shot(page, "play-world")
    finally:
        stop.set()
        thread.join(timeout=5)
    assert errors == []


def test_the_api_docs_render_offline(browser: Browser, server: LiveServer) -> None:
    """Swagger UI and ReDoc come from the package: no script, style or data request leaves
    the machine (ReDoc's footer asks a CDN for its logo, an image it can do without)."""
    page = browser.new_page()
    outside: list[str] = []
    local = (server.http, "data:", "blob:")
    page.on(
        "request",
        lambda r: (
            outside.append(r.url)
            if not r.url.startswith(local) and r.resource_type != "image"
            else None
        ),
    )
    page.goto(f"{server.http}/docs")
    page.wait_for_selector(".opblock-tag", timeout=10_000)  # Swagger UI drew the API
    assert "rooms" in page.inner_text("body").lower()
    page.goto(f"{server.http}/redoc")
    page.wait_for_selector("h1", timeout=10_000)
    assert "FairWalk" in page.inner_text("h1")
    assert outside == []
    page.close()


IWER = Path(__file__).resolve().parent.parent / "clients/web/node_modules/iwer/build/iwer.min.js"
# Before the page's scripts: IWER's emulated Quest 3 replaces Chromium's navigator.xr, and
# the bounded-floor space gets a floor outline (IWER has none yet), a 4 m square.
XR_SETUP = """
const device = new IWER.XRDevice(IWER.metaQuest3);
device.installRuntime({ forceInstall: true });
device.position.set(0, 1.6, 0);
window.xrDevice = device;
const requestSpace = XRSession.prototype.requestReferenceSpace;
XRSession.prototype.requestReferenceSpace = async function (type) {
  const space = await requestSpace.call(this, type);
  if (type === "bounded-floor") {
    const corners = [[-2, -2], [2, -2], [2, 2], [-2, 2]];
    space.boundsGeometry = corners.map(([x, z]) => new DOMPointReadOnly(x, 0, z, 1));
  }
  return space;
};
"""


def face(page: Page, heading: float) -> None:
    """Turn the emulated headset to FairWalk ``heading`` (yaw about +y of heading - pi/2)."""
    half = (heading - math.pi / 2) / 2
    page.evaluate(f"window.xrDevice.quaternion.set(0, {math.sin(half)}, 0, {math.cos(half)})")


def test_the_webxr_path_with_an_emulated_headset(browser: Browser, server: LiveServer) -> None:
    """IWER's emulated headset in real Chromium: the bounded floor becomes the player's
    space, poses stream from XR frames, a wall brings a reset, turning finishes it."""
    assert IWER.exists(), "clients/web/node_modules is missing: `make test` runs npm ci there"
    base = server.http
    room = http("POST", f"{base}/v1/rooms", {"max_players": 1})[1]["id"]
    page = browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.add_init_script(path=str(IWER))
    page.add_init_script(XR_SETUP)
    page.goto(f"{base}/play?room={room}&name=xr")
    page.wait_for_selector("#enter-vr:not([hidden])", timeout=10_000)
    face(page, 0.0)  # toward +x
    page.click("#enter-vr")
    page.wait_for_function(
        "() => window.fairwalk.xr && window.fairwalk.frames > 10", timeout=10_000
    )
    snap = http("GET", f"{base}/v1/rooms/{room}")[1]
    space = http("GET", f"{base}/v1/spaces/{snap['players'][0]['space_id']}")[1]
    assert space["area"] == 16.0  # the floor outline, uploaded as the player's space
    x = 0.0
    while not page.evaluate("window.fairwalk.resets") and x < 2.0:
        x += 0.02  # 1 m/s toward the wall at x = 2
        page.evaluate(f"window.xrDevice.position.set({x}, 1.6, 0)")
        page.wait_for_timeout(20)
    assert page.evaluate("window.fairwalk.resets") == 1, f"no reset by x = {x:.2f}"
    target = page.evaluate("window.fairwalk.reset_heading")
    for i in range(1, 21):  # turn to it over a second, as a person would
        face(page, target * i / 20)
        page.wait_for_timeout(50)
    page.wait_for_function("() => window.fairwalk.resumes >= 1", timeout=10_000)
    assert http("GET", f"{base}/v1/rooms/{room}")[1]["common_resets"] == 1
    assert errors == [] and page.evaluate("window.fairwalk.errors") == []
    page.close()
