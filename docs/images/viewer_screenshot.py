"""How docs/images/viewer.png was made: a recording served by `rerun --serve-web`, opened
in headless Chromium (software WebGL), the time line clicked at a chosen time, and the
page captured through Chromium's DevTools protocol (tornado's websocket client, which
Dask brings). Chromium's own `--screenshot` fires before the viewer's WebAssembly has
loaded on a busy machine; a real wait does not.

    python docs/images/viewer_screenshot.py out/flight.rrd docs/images/viewer.png --at 0.34
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from tornado.websocket import websocket_connect

WIDTH, HEIGHT = 1600, 900
# the time line's bar in the viewer's layout at this window size [CSS px]: its ends and
# its height on the page
BAR_LEFT, BAR_RIGHT, BAR_Y = 270.0, 1393.0, 743.0
PORTS = {"web": 9190, "grpc": 9191, "devtools": 9333}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--at", type=float, default=0.34,
                        help="where to put the time cursor, as a fraction of the time line")
    parser.add_argument("--wait", type=float, default=60.0,
                        help="seconds to let the viewer load before clicking [s]")
    args = parser.parse_args()
    rerun = shutil.which("rerun")
    # its own process group: `rerun` is a Python launcher of the viewer's binary, and
    # stopping the launcher alone would leave the server running
    server = subprocess.Popen([rerun, "--serve-web", "--web-viewer-port", str(PORTS["web"]),
                               "--port", str(PORTS["grpc"]), str(args.recording)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    profile = tempfile.mkdtemp(prefix="chromium-")
    url = (f"http://127.0.0.1:{PORTS['web']}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A"
           f"{PORTS['grpc']}%2Fproxy")
    browser = subprocess.Popen(
        ["chromium", "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
         f"--window-size={WIDTH},{HEIGHT}", f"--remote-debugging-port={PORTS['devtools']}",
         f"--user-data-dir={profile}", url],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        page = _page()
        time.sleep(args.wait)
        x = BAR_LEFT + args.at * (BAR_RIGHT - BAR_LEFT)
        png = asyncio.run(_capture(page, [(27.0, BAR_Y), (x, BAR_Y)]))  # pause, then seek
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_bytes(png)
        print(f"wrote {args.out} ({len(png)} bytes)")
    finally:
        browser.terminate()
        os.killpg(server.pid, signal.SIGTERM)
        browser.wait(10)
        server.wait(10)
        shutil.rmtree(profile, ignore_errors=True)


def _page() -> str:
    """The DevTools websocket of the browser's page, once it answers."""
    for _ in range(60):
        try:
            pages = json.load(urllib.request.urlopen(
                f"http://127.0.0.1:{PORTS['devtools']}/json"))
            return next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
        except (OSError, StopIteration):
            time.sleep(1.0)
    raise SystemExit("chromium did not open its DevTools port")


async def _capture(page: str, clicks: list[tuple[float, float]]) -> bytes:
    """Click at each (x, y) [CSS px], let the viewer draw, return the page as PNG."""
    socket = await websocket_connect(page, max_message_size=1 << 28)
    message = 0
    for x, y in clicks:
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            message += 1
            await socket.write_message(json.dumps({
                "id": message, "method": "Input.dispatchMouseEvent",
                "params": {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}}))
            await asyncio.sleep(0.3)
        await asyncio.sleep(3.0)
    message += 1
    await socket.write_message(json.dumps({"id": message, "method": "Page.captureScreenshot",
                                           "params": {"format": "png"}}))
    while True:
        reply = json.loads(await socket.read_message())
        if reply.get("id") == message:
            return base64.b64decode(reply["result"]["data"])


if __name__ == "__main__":
    main()
