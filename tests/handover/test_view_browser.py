"""``handover view`` in a real browser: headless Chromium draws the arm, and the time slider
moves it.

The test starts ``handover view`` on a short recorded episode (127.0.0.1, a free port), opens
the page in Debian's Chromium (software WebGL), waits for the scene, and checks the pixels
where the arm's links project (from the viewer's own camera and the episode's joints) against
the background; then it clicks the slider near its end and checks that the picture changed
and the arm is drawn where the joints at the slider's new time put it. Set
``HANDOVER_VIEW_SCREENSHOT=docs/view.png`` to keep the second screenshot (the README's).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

pytest.importorskip("viser", reason="the viewer needs the 'view' extra (pip install viser)")

from headless_chromium import HeadlessChromium, find_chromium  # noqa: E402

from handover.record.reader import read_episode  # noqa: E402
from handover.view.arm_shapes import ArmKinematics  # noqa: E402
from handover.view.playback import LogPlayback  # noqa: E402
from handover.view.scene import (  # noqa: E402
    CAMERA_FOV_RAD,
    CAMERA_LOOK_AT_M,
    CAMERA_POSITION_M,
)

WIDTH, HEIGHT = 1000, 720
#: How long the page may take to connect and draw (software WebGL on a busy machine) [s].
DRAW_TIMEOUT_S = 90.0
#: A pixel differs from the background by more than this (sum of |RGB| differences).
COLOR_STEP = 45


@pytest.fixture(scope="module")
def chromium() -> str:
    path = find_chromium()
    if path is None:
        pytest.skip(
            "no Chromium: install Debian's chromium package (apt-get install -y chromium; "
            "make test does when it runs as root with apt)"
        )
    return path


@pytest.fixture(scope="module")
def viewer_url(short_handover_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``handover view`` on the short episode, on a free port of 127.0.0.1."""
    err = tmp_path_factory.mktemp("view") / "stderr.txt"
    command = [sys.executable, "-m", "handover", "view", str(short_handover_log), "--port", "0"]
    with err.open("w") as fh:
        process = subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=fh, stdin=subprocess.DEVNULL
        )
    try:
        deadline = time.monotonic() + 60.0
        match = None
        while match is None and time.monotonic() < deadline and process.poll() is None:
            match = re.search(r"at (http://127\.0\.0\.1:\d+)", err.read_text())
            time.sleep(0.1)
        assert match is not None, err.read_text()
        yield match.group(1)
    finally:
        process.terminate()
        process.wait(timeout=30.0)


def _project(points_m: np.ndarray) -> np.ndarray:
    """Pixel coordinates (x right, y down) of base-frame points in the viewer's initial
    camera (viser's perspective camera: vertical field of view, up +z, the full page)."""
    eye, target = np.array(CAMERA_POSITION_M), np.array(CAMERA_LOOK_AT_M)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = points_m - eye
    x, y, z = d @ right, d @ up, d @ forward
    tan = np.tan(CAMERA_FOV_RAD / 2)
    return np.column_stack(
        [(x / (z * tan * WIDTH / HEIGHT) + 1) / 2 * WIDTH, (1 - y / (z * tan)) / 2 * HEIGHT]
    )


def _link_midpoints(q_rad: tuple[float, ...]) -> np.ndarray:
    """The middle of each link's cylinder (between consecutive joint frames), base frame."""
    origins = [np.zeros(3)] + [
        np.array(p.translation) for p in ArmKinematics().link_poses(np.array(q_rad))
    ]
    return np.array([(origins[i] + origins[i + 1]) / 2 for i in range(6)])


def _background(image: np.ndarray) -> np.ndarray:
    """The page's clear colour: the commonest colour of the top rows left of the panel."""
    strip = image[:40, : WIDTH // 2].reshape(-1, 3)
    colors, counts = np.unique(strip, axis=0, return_counts=True)
    return colors[np.argmax(counts)].astype(int)


def _drawn(image: np.ndarray, pixels: np.ndarray, panel_left: float) -> list[bool]:
    """For each pixel position left of the panel: do most pixels around it differ from the
    background?"""
    background = _background(image)
    out = []
    for x, y in pixels:
        if not (4 <= x < panel_left - 4 and 4 <= y < HEIGHT - 4):
            continue
        patch = image[int(y) - 3 : int(y) + 4, int(x) - 3 : int(x) + 4].astype(int)
        differs = np.abs(patch - background).sum(axis=2) > COLOR_STEP
        out.append(bool(differs.mean() > 0.5))
    return out


def _rgb(browser: HeadlessChromium) -> np.ndarray:
    return np.asarray(browser.screenshot(), dtype=np.uint8)


_SLIDER = "document.querySelector('.mantine-Slider-root')"


def _rect(browser: HeadlessChromium, expression: str) -> dict[str, float]:
    value = browser.evaluate(
        f"(() => {{ const r = ({expression}).getBoundingClientRect();"
        " return JSON.stringify({x: r.x, y: r.y, w: r.width, h: r.height}); })()"
    )
    return dict(json.loads(value))


def _shown_time(browser: HeadlessChromium) -> float | None:
    match = re.search(r"t = (\d+\.\d+) s", str(browser.evaluate("document.body.innerText")))
    return float(match.group(1)) if match else None


def _wait(condition: object, what: str, timeout_s: float = DRAW_TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_page_draws_the_arm_and_the_slider_moves_it(
    chromium: str, viewer_url: str, short_handover_log: Path
) -> None:
    playback = LogPlayback(read_episode(short_handover_log))
    with HeadlessChromium(chromium, WIDTH, HEIGHT) as browser:
        browser.navigate(viewer_url)
        _wait(lambda: browser.evaluate(f"!!{_SLIDER}"), "the viewer's panel")
        # Software WebGL makes viser show a notice over the scene: close it.
        browser.evaluate(
            "document.querySelectorAll('[class*=mantine-Notification] button')"
            ".forEach(b => b.click())"
        )
        panel_left = _rect(browser, f"{_SLIDER}.closest('.mantine-ScrollArea-root')")["x"]
        assert panel_left > WIDTH / 2

        start = _project(_link_midpoints(playback.frame_at(0.0).q_rad))
        first: list[np.ndarray] = []

        def arm_drawn() -> bool:
            first[:] = [_rgb(browser)]
            drawn = _drawn(first[0], start, panel_left)
            return len(drawn) >= 4 and all(drawn)

        _wait(arm_drawn, "the arm's links at t = 0")

        slider = _rect(browser, _SLIDER)
        # Near the end: the release (the gate's verdict, the person's hand, the forces).
        browser.click(slider["x"] + 0.92 * slider["w"], slider["y"] + slider["h"] / 2)
        _wait(lambda: (_shown_time(browser) or 0.0) > 0.8 * playback.duration_s, "the seek")
        t_s = _shown_time(browser)
        assert t_s is not None
        end = _project(_link_midpoints(playback.frame_at(t_s).q_rad))
        assert np.abs(end - start).max() > 20  # the arm moved on screen
        second: list[np.ndarray] = []

        def arm_moved() -> bool:
            second[:] = [_rgb(browser)]
            drawn = _drawn(second[0], end, panel_left)
            return len(drawn) >= 4 and all(drawn)

        _wait(arm_moved, f"the arm's links at t = {t_s:.3f} s")
        scene = slice(0, int(panel_left) - 4)
        changed = np.abs(first[0][:, scene].astype(int) - second[0][:, scene]).sum(axis=2) > 30
        assert changed.mean() > 0.005, "the picture did not change"
        keep = os.environ.get("HANDOVER_VIEW_SCREENSHOT")
        if keep:
            Image.fromarray(second[0]).save(keep, format="PNG", optimize=True)
