"""A headless Chromium driven over the DevTools protocol: open a page, run JavaScript in it, take screenshots.

Used by the live-view test and to take the live view's screenshot (`python tests/headless_chromium.py`
is not a script: see tests/test_live.py). Only localhost pages are opened.
"""
from __future__ import annotations

import asyncio
import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
                None)


class HeadlessChromium:
    """One headless Chromium process with one page; `close()` ends it (also on `with`)."""

    def __init__(self, size=(1200, 700), timeout: float = 30.0):
        if CHROMIUM is None:
            raise RuntimeError("no Chromium on this machine")
        self._profile = tempfile.mkdtemp(prefix="drakevs-chromium-")
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={self._profile}",
             "--remote-debugging-port=0", "--remote-allow-origins=*", f"--window-size={size[0]},{size[1]}",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("headless Chromium did not start its DevTools server")
            time.sleep(0.05)
        self.port = int(port_file.read_text().split()[0])
        self._ids = itertools.count(1)

    def _page_socket(self) -> str:
        with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list", timeout=10) as f:
            targets = json.load(f)
        return next(t["webSocketDebuggerUrl"] for t in targets if t.get("type") == "page")

    def call(self, method: str, **params):
        """One DevTools command on the page; its result."""
        return asyncio.run(self._call(method, params))

    async def _call(self, method, params):
        from tornado.websocket import websocket_connect
        ws = await websocket_connect(self._page_socket(), max_message_size=256 * 1024 * 1024)
        try:
            ident = next(self._ids)
            ws.write_message(json.dumps({"id": ident, "method": method, "params": params}))
            while True:
                message = await ws.read_message()
                if message is None:
                    raise RuntimeError(f"DevTools closed the connection during {method}")
                reply = json.loads(message)
                if reply.get("id") == ident:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return reply.get("result", {})
        finally:
            ws.close()

    def open(self, url: str, settle: float = 0.0) -> None:
        self.call("Page.navigate", url=url)
        deadline = time.monotonic() + 30.0
        while self.evaluate("document.readyState") != "complete":
            if time.monotonic() > deadline:
                raise RuntimeError(f"{url} did not load")
            time.sleep(0.05)
        time.sleep(settle)

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not self.evaluate(expression):
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out waiting for {expression}")
            time.sleep(0.05)

    def screenshot(self, path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
