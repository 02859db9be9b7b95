"""Headless Chromium for tests, driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``).

:class:`DevTools` starts the browser with the flags the project uses everywhere (SwiftShader WebGL, no
sandbox, no background networking); :class:`Page` opens one tab on a URL, waits for the replay page's
``window.spacebedView.ready`` and keeps what the tab did: network requests, security messages, exceptions.
"""

from __future__ import annotations

import base64
import io
import json
import os
import select
import subprocess
import time
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--disable-gpu",
                  "--no-first-run", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync")
WIDTH, HEIGHT = 1200, 800
"""The page's size in CSS px (device scale 1, so also in screenshot pixels)."""
READY_TIMEOUT_S = 20.0


class DevTools:
    """Headless Chromium driven over the DevTools protocol on a pipe (NUL-separated JSON on fds 3 and 4)."""

    def __init__(self, executable: str, profile: Path) -> None:
        to_browser, self._commands = os.pipe()
        self._replies, from_browser = os.pipe()
        args = [executable, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe",
                f"--window-size={WIDTH},{HEIGHT}", "about:blank"]
        # bash puts the pipe ends on fds 3 and 4 (dash takes single-digit fd numbers only); to_browser < from_browser.
        self._process = subprocess.Popen(["bash", "-c", f'exec "$0" "$@" 3<&{to_browser} 4>&{from_browser}', *args],
                                         pass_fds=(to_browser, from_browser), stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL)
        os.close(to_browser)
        os.close(from_browser)
        self._buffer, self._id = b"", 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None,
             timeout_s: float = 30.0) -> dict[str, Any]:
        """Send one command; its result (RuntimeError on a protocol error), events kept in :attr:`events`."""
        self._id += 1
        message: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session is not None:
            message["sessionId"] = session
        os.write(self._commands, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    result: dict[str, Any] = reply["result"]
                    return result
                self.events.append(reply)
            ready, _, _ = select.select([self._replies], [], [], max(deadline - time.monotonic(), 0.0))
            if not ready:
                raise TimeoutError(f"{method}: no reply from Chromium in {timeout_s} s")
            chunk = os.read(self._replies, 1 << 20)
            if not chunk:
                raise EOFError(f"{method}: Chromium closed the DevTools pipe")
            self._buffer += chunk

    def close(self) -> None:
        self._process.terminate()
        self._process.wait(timeout=10)
        os.close(self._commands)
        os.close(self._replies)


class Page:
    """One browser tab, with the network requests, security messages and exceptions it produced."""

    def __init__(self, browser: DevTools, url: str) -> None:
        self.browser, self._first_event = browser, len(browser.events)
        self.target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = browser.send("Target.attachToTarget", {"targetId": self.target, "flatten": True})["sessionId"]
        for domain in ("Network", "Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        self.send("Emulation.setDeviceMetricsOverride", {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1,
                                                         "mobile": False})
        started = time.monotonic()
        self.send("Page.navigate", {"url": url})
        while not self.evaluate("!!(window.spacebedView && (spacebedView.ready || spacebedView.error))"):
            if time.monotonic() - started > READY_TIMEOUT_S:
                raise TimeoutError(f"{url}: the view did not become ready in {READY_TIMEOUT_S} s")
            time.sleep(0.02)
        self.open_s = time.monotonic() - started
        self.page_open_ms = float(self.evaluate("spacebedView.openMs || -1"))

    def send(self, method: str, params: dict[str, Any] | None = None) -> dict[str, Any]:
        return self.browser.send(method, params, self.session)

    def close(self) -> None:
        """Close the tab (a tab left behind in the background would get no animation frames)."""
        self.browser.send("Target.closeTarget", {"targetId": self.target})

    def __enter__(self) -> Page:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def evaluate(self, expression: str) -> Any:
        reply = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in reply:
            raise RuntimeError(f"{expression}: {reply['exceptionDetails']}")
        return reply["result"].get("value")

    def screenshot(self) -> np.ndarray:
        """The page after two animation frames, RGBA (HEIGHT, WIDTH, 4) in [0, 1]."""
        self.evaluate("new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)))")
        png = base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"})["data"])
        image: np.ndarray = matplotlib.image.imread(io.BytesIO(png))
        return image

    def _events(self, method: str) -> list[dict[str, Any]]:
        return [e["params"] for e in self.browser.events[self._first_event:]
                if e.get("method") == method and e.get("sessionId") == self.session]

    def requests(self) -> list[str]:
        """URLs the page asked for, other than its own file and inline data (data:, blob:)."""
        own = self.evaluate("location.href.split('#')[0]")
        urls = [e["request"]["url"] for e in self._events("Network.requestWillBeSent")]
        return [u for u in urls if u.split("#")[0] != own and not u.startswith(("data:", "blob:"))]

    def problems(self) -> list[str]:
        """Exceptions thrown and security (Content-Security-Policy) messages."""
        thrown = [str(e["exceptionDetails"]) for e in self._events("Runtime.exceptionThrown")]
        security = [e["entry"]["text"] for e in self._events("Log.entryAdded") if e["entry"]["source"] == "security"]
        return thrown + security
