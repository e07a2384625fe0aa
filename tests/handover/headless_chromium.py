"""Headless Chromium driven over the Chrome DevTools protocol, for the viewer's browser test.

Debian's ``chromium`` package (``apt-get install -y chromium``; ``make test`` installs it when
it is missing and apt is there), with software WebGL (SwiftShader through ANGLE): no GPU, no
display, no browser download. The protocol runs over one websocket (the ``websockets``
package, a dependency of viser), in the flat session mode: a few commands, nothing else.
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from PIL import Image
from websockets.sync.client import connect

#: Flags for a root user in a container without a GPU or display.
FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--mute-audio",
)


def find_chromium() -> str | None:
    """The Chromium executable, if one is installed."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


class HeadlessChromium:
    """One headless browser with one page of ``width`` x ``height`` CSS pixels."""

    def __init__(self, executable: str, width: int = 960, height: int = 640) -> None:
        self._profile = tempfile.mkdtemp(prefix="viewer-chromium-")
        # Its log goes to a file: a pipe nobody reads would fill and stall the browser.
        self._log = Path(self._profile) / "stderr.log"
        log = self._log.open("w")
        self._process = subprocess.Popen(
            [
                executable,
                *FLAGS,
                f"--user-data-dir={self._profile}",
                "--remote-debugging-port=0",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
        log.close()
        try:
            url = self._devtools_url(timeout_s=30.0)
            self._ws = connect(url, max_size=64 * 2**20, open_timeout=30.0)
            self._ids = itertools.count(1)
            target = self._call("Target.createTarget", url="about:blank")["targetId"]
            self._session = self._call("Target.attachToTarget", targetId=target, flatten=True)[
                "sessionId"
            ]
            self.page(
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
            self.page("Page.enable")
        except BaseException:
            self.close()
            raise

    def _devtools_url(self, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self._process.poll() is None:
            match = re.search(r"DevTools listening on (ws://\S+)", self._log.read_text())
            if match:  # Chromium prints its endpoint on stderr
                return match.group(1)
            time.sleep(0.05)
        raise RuntimeError(f"chromium did not open its DevTools endpoint: {self.log_tail()}")

    def log_tail(self, n: int = 5) -> str:
        """The browser's last log lines (for a failure's message)."""
        try:
            return " | ".join(self._log.read_text().splitlines()[-n:])
        except OSError:
            return ""

    def _call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        message_id = next(self._ids)
        message: dict[str, Any] = {"id": message_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self._ws.send(json.dumps(message))
        while True:  # events of the page arrive in between; only the answer counts
            reply = json.loads(self._ws.recv(timeout=60.0))
            if reply.get("id") == message_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply.get("result", {}))

    def page(self, method: str, **params: Any) -> dict[str, Any]:
        """A DevTools command to the page."""
        return self._call(method, self._session, **params)

    def navigate(self, url: str) -> None:
        self.page("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        result = self.page("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def screenshot(self) -> Image.Image:
        data = self.page("Page.captureScreenshot", format="png")["data"]
        return Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")

    def click(self, x: float, y: float) -> None:
        """A left click at page coordinates (CSS pixels)."""
        for kind in ("mousePressed", "mouseReleased"):
            self.page("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def close(self) -> None:
        ws = getattr(self, "_ws", None)
        if ws is not None:
            ws.close()
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        for _ in range(10):  # the browser's helper processes may still write a moment
            shutil.rmtree(self._profile, ignore_errors=True)
            if not Path(self._profile).exists():
                break
            time.sleep(0.2)

    def __enter__(self) -> HeadlessChromium:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def save(image: Image.Image, path: Path) -> None:
    image.save(path, format="PNG", optimize=True)
