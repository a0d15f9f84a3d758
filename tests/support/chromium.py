"""Headless Chromium driven over the DevTools protocol, with nothing but the standard library.

No Selenium, no Playwright: a WebSocket client of a few lines (:class:`DevTools`, text frames
only) and :func:`headless_chromium`, which starts Debian's ``chromium`` with a fresh profile and
the flags this machine needs (``/work/.library/env/machines/python.md``: without the
background-networking flags Chromium's connections to Google are refused, many at a time).
Used by the report's browser test (``tests/test_reports.py``) and the dashboard's
(``tests/test_dashboard.py``); CI installs Chromium with ``.ci/setup.d/20-chromium.sh``.
"""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlparse

#: The browser, or None when it is not installed (the tests then skip, or fail under SDTG_REQUIRE_ALL).
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)

#: Flags of every start: headless, as root (no sandbox), no GPU, and no connection of its own.
HEADLESS_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-extensions")


class DevTools:
    """A minimal DevTools-protocol client over a stdlib WebSocket (text frames only)."""

    def __init__(self, ws_url: str, timeout: float = 60.0):
        u = urlparse(ws_url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        assert head.startswith(b"HTTP/1.1 101"), head
        self.next_id, self.events = 0, []

    def _recv_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("DevTools socket closed")
            buf += chunk
        return buf

    def _send_frame(self, payload: bytes, opcode: int = 1) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        head += bytes([0x80 | n]) if n < 126 else (bytes([0x80 | 126]) + struct.pack(">H", n) if n < 65536
                                                    else bytes([0x80 | 127]) + struct.pack(">Q", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _recv_message(self) -> dict:
        data = b""
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._recv_exact(8))[0]
            payload = self._recv_exact(n)
            opcode = b0 & 0x0F
            if opcode == 9:                       # ping
                self._send_frame(payload, 10)
                continue
            if opcode == 8:
                raise ConnectionError("DevTools closed the connection")
            data += payload
            if b0 & 0x80:
                return json.loads(data)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self._send_frame(json.dumps(msg).encode())
        while True:
            m = self._recv_message()
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_event(self, method: str, timeout: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout
        for e in self.events:
            if e.get("method") == method:
                return e
        while time.monotonic() < deadline:
            m = self._recv_message()
            self.events.append(m)
            if m.get("method") == method:
                return m
        raise TimeoutError(method)


class Page:
    """One tab of a :func:`headless_chromium` browser: navigate, evaluate, wait, screenshot."""

    def __init__(self, cdp: DevTools, width: int = 1400, height: int = 1000):
        self.cdp = cdp
        self.width, self.height = width, height
        target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime.enable", "Log.enable", "Page.enable"):
            cdp.call(domain, session=self.session)
        cdp.call("Emulation.setDeviceMetricsOverride",
                 {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session=self.session)

    def navigate(self, url: str) -> None:
        """Load ``url`` as a new document (through about:blank, so that a URL differing only in
        its ``#fragment`` -- a single-page app's route -- loads afresh and fires its load event)."""
        for target in ("about:blank", url):
            self.cdp.events = [e for e in self.cdp.events if e.get("method") != "Page.loadEventFired"]
            self.cdp.call("Page.navigate", {"url": target}, session=self.session)
            self.cdp.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str, await_promise: bool = False):
        result = self.cdp.call("Runtime.evaluate", {"expression": expression, "awaitPromise": await_promise,
                                                    "returnByValue": True}, session=self.session)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression[:80]}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60.0, poll: float = 0.25):
        """The value of ``expression`` once it is truthy (evaluated every ``poll`` s); TimeoutError after ``timeout``."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() >= deadline:
                raise TimeoutError(f"not true after {timeout:.0f} s: {expression}")
            time.sleep(poll)

    def text(self) -> str:
        """The rendered page's visible text (``document.body.innerText``)."""
        return self.evaluate("document.body ? document.body.innerText : ''") or ""

    def url(self) -> str:
        return self.evaluate("location.href")

    def screenshot(self, path: Path, full_page: bool = False, max_height: int = 16000) -> Path:
        height = self.height
        if full_page:
            height = min(self.cdp.call("Page.getLayoutMetrics", session=self.session)["cssContentSize"]["height"],
                         max_height)
        shot = self.cdp.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": full_page, "clip": {
            "x": 0, "y": 0, "width": self.width, "height": height, "scale": 1}}, session=self.session)
        path.write_bytes(base64.b64decode(shot["data"]))
        return path

    def errors(self) -> list[dict]:
        """Uncaught exceptions, console errors and log errors of this tab so far."""
        return [e for e in self.cdp.events if e.get("sessionId") == self.session and (
            e.get("method") == "Runtime.exceptionThrown"
            or (e.get("method") == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert"))
            or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error"))]


@contextmanager
def headless_chromium(profile: Path, log: Path, timeout: float = 60.0):
    """A headless Chromium with the empty profile folder ``profile``; yields its :class:`DevTools`.

    Its stderr goes to the file ``log`` (a file, not a pipe: a chatty browser can never block on
    it); the browser is terminated (then killed) on exit.
    """
    if CHROMIUM is None:
        raise RuntimeError("chromium is not installed (.ci/setup.d/20-chromium.sh installs it)")
    with open(log, "w") as err:
        proc = subprocess.Popen([CHROMIUM, *HEADLESS_FLAGS, f"--user-data-dir={profile}",
                                 "--remote-debugging-port=0", "about:blank"],
                                stdout=subprocess.DEVNULL, stderr=err)
    try:
        ws_url, deadline = None, time.monotonic() + timeout
        while ws_url is None and time.monotonic() < deadline and proc.poll() is None:
            m = re.search(r"DevTools listening on (ws://\S+)", log.read_text(errors="replace"))
            ws_url = m.group(1) if m else time.sleep(0.1)
        assert ws_url, "chromium did not start its DevTools endpoint: " + log.read_text(errors="replace")[-2000:]
        yield DevTools(ws_url)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
