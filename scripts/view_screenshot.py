"""The screenshot of docs/view.md: a World 1 run in the Rerun web viewer, taken by headless Chromium.

    python scripts/view_screenshot.py [--seed 9100] [--out docs/view-world1.png]

Runs `seedtool run --robot sim:world1 --seed SEED --rerun serve` (the shipped seeds, the web viewer on
127.0.0.1), waits for the run to end, opens the viewer's URL in Debian's headless Chromium (a fresh
profile, no GPU, no background networking) and saves what it shows once the picture has settled, then
ends the run's viewer. Chromium is driven over its DevTools pipe (--remote-debugging-pipe: JSON messages
on file descriptors 3 and 4), so nothing but the standard library is needed. Not run by the tests or CI:
it needs `apt-get install chromium` and takes about a minute.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEEDTOOL = Path(sys.executable).with_name("seedtool")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader"]  # WebGL on the CPU, for the viewer's canvas
SIZE = (1600, 1000)
SETTLE_S, LIMIT_S = 8.0, 150.0  # the picture unchanged this long counts as settled; give up after LIMIT_S


class DevTools:
    """Chromium's DevTools protocol over --remote-debugging-pipe."""

    def __init__(self, chromium: str, profile: str) -> None:
        to_child, self._send = os.pipe()
        self._receive, from_child = os.pipe()

        def fds() -> None:  # in the child: the pipe ends as fds 3 (commands in) and 4 (replies out)
            high = os.dup(to_child), os.dup(from_child)  # out of the way of 3 and 4 first
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self.process = subprocess.Popen([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                         f"--window-size={SIZE[0]},{SIZE[1]}", "--remote-debugging-pipe",
                                         "about:blank"], pass_fds=(3, 4), preexec_fn=fds,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_child)
        os.close(from_child)
        self._buffer, self._id = b"", 0

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params} | ({"sessionId": session} if session else {})
        os.write(self._send, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._receive, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed its DevTools pipe")
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()


def screenshot(url: str, out: Path) -> None:
    chromium = shutil.which("chromium") or sys.exit("no chromium: apt-get install chromium")
    with tempfile.TemporaryDirectory() as profile:
        tools = DevTools(chromium, profile)
        try:
            page = next(t for t in tools.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
            session = tools.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
            tools.call("Emulation.setDeviceMetricsOverride", session, width=SIZE[0], height=SIZE[1],
                       deviceScaleFactor=1, mobile=False)
            tools.call("Page.navigate", session, url=url)
            began, last, since = time.monotonic(), None, time.monotonic()
            while time.monotonic() - began < LIMIT_S:
                time.sleep(2)
                png = base64.b64decode(tools.call("Page.captureScreenshot", session, format="png")["data"])
                if png != last:
                    last, since = png, time.monotonic()
                elif time.monotonic() - since >= SETTLE_S and len(png) > 100_000:  # past the loading screen
                    break
            out.write_bytes(last)
        finally:
            tools.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=9100)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "view-world1.png")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = subprocess.Popen([str(SEEDTOOL), "run", "--robot", "sim:world1", "--seed", str(args.seed),
                                "--out", f"{tmp}/run", "--rerun", "serve"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        try:
            url = None
            for line in run.stderr:  # the viewer's URL, then the run's end
                print(line, end="", file=sys.stderr)
                if found := re.search(r"web viewer at (\S+)", line):
                    url = found.group(1)
                if "the recording stays at" in line:
                    break
            if url is None:
                sys.exit("seedtool run printed no viewer URL")
            screenshot(url, args.out)
        finally:
            run.send_signal(signal.SIGTERM)  # seedtool stops the viewer it started
            run.wait(timeout=30)
    print(json.dumps({"png": str(args.out), "bytes": args.out.stat().st_size, "url": url, "seed": args.seed}))


if __name__ == "__main__":
    main()
