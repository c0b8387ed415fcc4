"""Viewer: the viser server starts on a loopback port, poses frames, and a headless browser
shows a non-blank 3D canvas (floor, objects, body)."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from hoigen.io.viewer import build_viewer


WINDOW = (1280, 720)
# The 3D view without viser's GUI panel (right) and notifications (top-left), in pixels.
CANVAS_BOX = (slice(160, 660), slice(330, 920))
MIN_CANVAS_STD = 8.0  # an empty (uniform) canvas has ~0
MIN_CANVAS_COLOURS = 200
BROWSER_TIMEOUT_S = 90
POLL_S = 1.0


@pytest.fixture(scope="module")
def app(tmp_path_factory, run_builder):
    run_dir = run_builder(tmp_path_factory.mktemp("run"), seconds=2.0, tracked=True)
    viewer = build_viewer(run_dir, port=0, host="127.0.0.1")
    viewer.playing = False  # a still scene for the screenshot
    yield viewer
    viewer.close()


def test_frames_and_sources(app):
    assert app.url.startswith("http://127.0.0.1:") and app.port > 0
    assert app.num_frames == 60
    app.show_frame(45)  # hands hold the box from frame 30 on, and it is lifted
    assert "left hand: **contact**" in app.contact_text
    assert app.object_position("box")[2] > 0.1
    app.show_frame(0)
    assert "left hand: **contact**" not in app.contact_text
    assert app.object_position("box")[2] == pytest.approx(0.0, abs=1e-6)
    app.source = "tracked"
    assert app.source == "tracked"
    app.source = "kinematic"


def test_browser_shows_the_scene(app, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.fail("chromium is not installed; install it (Debian: `apt-get install -y chromium`) "
                    "to run the viewer test.")
    app.show_frame(0)
    # Poll screenshots over the DevTools protocol until the 3D canvas is drawn (software WebGL on
    # shared CPUs takes a few seconds); `--screenshot --virtual-time-budget` hangs now and then.
    canvas, colours = None, 0
    with contextlib.closing(_screenshots(chromium, app.url, tmp_path / "profile")) as shots:
        for image in shots:
            assert image.shape[:2] == (WINDOW[1], WINDOW[0])
            canvas = image[CANVAS_BOX]
            colours = len(np.unique(canvas.reshape(-1, 3), axis=0))
            if canvas.std() > MIN_CANVAS_STD and colours > MIN_CANVAS_COLOURS:
                iio.imwrite(tmp_path / "viewer.png", image)
                return
    assert canvas is not None, f"chromium showed nothing of {app.url} within {BROWSER_TIMEOUT_S} s"
    iio.imwrite(tmp_path / "viewer.png", image)
    pytest.fail(f"the viewer's 3D canvas looks blank in {tmp_path / 'viewer.png'} "
                f"(std {canvas.std():.1f}, {colours} colours)")


def _screenshots(chromium: str, url: str, profile: Path) -> Iterator[np.ndarray]:
    """Open `url` in headless chromium and yield a (H, W, 3) screenshot every POLL_S seconds
    until BROWSER_TIMEOUT_S; the browser's process group is killed afterwards."""
    from websockets.sync.client import connect

    cmd = [
        chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--remote-debugging-port=0", url,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + BROWSER_TIMEOUT_S
    try:
        port_file = profile / "DevToolsActivePort"  # chromium writes its debugging port here
        while not (port_file.is_file() and port_file.read_text().strip()):
            if time.monotonic() > deadline or proc.poll() is not None:
                return
            time.sleep(POLL_S / 4)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            page = next(t for t in json.load(r) if t["type"] == "page")
        with connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10) as ws:
            calls = iter(range(1, 1_000_000))

            def call(method: str, **params) -> dict:
                n = next(calls)
                ws.send(json.dumps({"id": n, "method": method, "params": params}))
                while True:
                    msg = json.loads(ws.recv(timeout=max(deadline - time.monotonic(), 1.0)))
                    if msg.get("id") == n:
                        return msg.get("result", {})

            call("Emulation.setDeviceMetricsOverride", width=WINDOW[0], height=WINDOW[1],
                 deviceScaleFactor=1, mobile=False)
            while time.monotonic() < deadline:
                time.sleep(POLL_S)
                png = base64.b64decode(call("Page.captureScreenshot", format="png")["data"])
                yield iio.imread(png)[..., :3]
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
