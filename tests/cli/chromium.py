"""Headless Chromium driven over the DevTools protocol on a pipe (standard library only).

Chromium's --remote-debugging-pipe reads protocol commands on fd 3 and writes replies and events
on fd 4, each message JSON ending in a NUL byte. This opens a page, records every request it
makes, evaluates expressions in it and takes full-page screenshots: what a user's browser does
with a report, checked by the test rather than trusted.
"""

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time


def find_chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class ProtocolError(Exception):
    pass


class Browser:
    """One headless Chromium process with one page; use as a context manager."""

    def __init__(self, executable, width=1200, height=900, timeout=60.0):
        self.timeout = timeout
        self.width, self.height = width, height
        self.profile = tempfile.mkdtemp(prefix="trackbound_chromium.")
        cmd_read, self.cmd_write = os.pipe()   # we write commands, Chromium reads them on fd 3
        self.evt_read, evt_write = os.pipe()   # Chromium writes on fd 4, we read
        args = [executable, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--hide-scrollbars", "--mute-audio",
                f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
                "--remote-debugging-pipe", "about:blank"]
        # The shell puts the two pipe ends on fds 3 and 4, then becomes Chromium.
        self.proc = subprocess.Popen(
            ["/bin/sh", "-c", f'exec "$0" "$@" 3<&{cmd_read} 4>&{evt_write}', *args],
            pass_fds=(cmd_read, evt_write), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(cmd_read)
        os.close(evt_write)
        self.buffer = b""
        self.next_id = 0
        self.events = []
        self.session = None

    def __enter__(self):
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 session=False)["sessionId"]
        for domain in ("Page", "Network", "Runtime"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False})
        return self

    def __exit__(self, *exc):
        try:
            if self.proc.poll() is None:
                self.send({"id": self.new_id(), "method": "Browser.close"})
                self.proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            pass
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for fd in (self.cmd_write, self.evt_read):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def new_id(self):
        self.next_id += 1
        return self.next_id

    def send(self, message):
        os.write(self.cmd_write, json.dumps(message).encode() + b"\0")

    def receive(self, deadline):
        """The next message, or ProtocolError when none comes before deadline."""
        while b"\0" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProtocolError("Chromium did not answer in time")
            ready, _, _ = select.select([self.evt_read], [], [], left)
            if not ready:
                continue
            chunk = os.read(self.evt_read, 1 << 20)
            if not chunk:
                raise ProtocolError(f"Chromium closed the pipe (exit {self.proc.poll()})")
            self.buffer += chunk
        raw, self.buffer = self.buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method, params=None, session=True):
        """Sends one command and returns its result; events that arrive meanwhile are kept."""
        message = {"id": self.new_id(), "method": method, "params": params or {}}
        if session and self.session:
            message["sessionId"] = self.session
        self.send(message)
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self.receive(deadline)
            if reply.get("id") == message["id"]:
                if "error" in reply:
                    raise ProtocolError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self.events.append(reply)

    def wait_for(self, event):
        deadline = time.monotonic() + self.timeout
        while True:
            for e in self.events:
                if e.get("method") == event:
                    return e
            self.events.append(self.receive(deadline))

    def open(self, url):
        """Navigates to url and returns once its load event fired."""
        self.events.clear()
        self.call("Page.navigate", {"url": url})
        self.wait_for("Page.loadEventFired")

    def requested_urls(self):
        return [e["params"]["request"]["url"] for e in self.events
                if e.get("method") == "Network.requestWillBeSent"]

    def evaluate(self, expression):
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in result:
            raise ProtocolError(f"evaluate: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path):
        """A PNG of the whole page, not only the window."""
        height = int(self.evaluate("document.documentElement.scrollHeight"))
        shot = self.call("Page.captureScreenshot",
                         {"format": "png", "captureBeyondViewport": True,
                          "clip": {"x": 0, "y": 0, "width": self.width, "height": height, "scale": 1}})
        with open(path, "wb") as f:
            f.write(base64.b64decode(shot["data"]))
        return height
