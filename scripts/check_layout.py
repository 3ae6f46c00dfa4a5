"""Check that a recording opens in Rerun's web viewer with the twin's layout, as a person sees it.

    python scripts/check_layout.py FILE.rrd [--screenshot OUT.png] [--timeout 180]

1. The views of the blueprint stored in FILE (names, kinds, origins, read back from the file)
   must be those :func:`upes_twin.viewer.blueprint` lays out for the recording's driven joints.
2. FILE is served with ``upes-twin replay FILE --web``; the address it prints is opened in
   headless Chromium (software rendering, a new profile), and once the viewer has drawn the data
   (its canvas shown and two screenshots in a row the same) the page is saved as a PNG.
3. The screenshot must not be blank: the standard deviation of its grey levels at least
   ``MIN_STD``.

Step 2 is for a person to look at (the viewer draws on a canvas; which layout it shows cannot
be read back); steps 1 and 3 are checked. Exit code 0: all checks pass; 1: a check failed (one
line each); 2: bad input; 3: nothing to check with (no ``chromium`` on PATH, the viewer's ports
taken, or the viewer did not come up).
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

#: Browser window [px] (the screenshot's size).
WINDOW_PX = (1600, 1000)
#: Least standard deviation of the screenshot's grey levels [0-255] that counts as not blank: an
#: empty page is 0; measured at 1600 x 1000 px, the viewer's welcome page 22, the twin's layout 39.
MIN_STD = 10.0
#: Seconds between screenshots while waiting for the viewer to settle.
POLL_S = 2.0
#: Chromium's flags: headless, software WebGL, no network beyond localhost, a throw-away profile.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
    "--use-gl=swiftshader",
)


class Unavailable(Exception):
    """Nothing to check with (exit code 3)."""


def driven_joints(path: Path) -> list[str]:
    """The recording's driven joints, in the run's order: the series of ``/plots/angle``."""
    import rerun as rr

    from upes_twin.errors import ConfigError

    try:
        chunks = (
            rr.chunk.RrdReader(path)
            .stream()
            .filter(content="/plots/angle", is_static=True, components="SeriesLines:names")
        )
        names = [c.to_record_batch().column("SeriesLines:names")[0].as_py() for c in chunks]
    except (RuntimeError, OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    labels = names[-1] if names and names[-1] else []
    return [label.rsplit(" [", 1)[0] for label in labels if " encoder " not in label]


def check_views(path: Path) -> list[str]:
    """Step 1: the failures (none if the stored views are the intended ones)."""
    from upes_twin.viewer import blueprint, blueprint_views
    from upes_twin.viewer.layout import views

    driven = driven_joints(path)
    intended = [
        (v.name, v.class_identifier, v.origin) for v in views(blueprint(driven).root_container)
    ]
    stored = blueprint_views(path)
    print(f"views ({', '.join(driven) or 'no driven joint'}):")
    for view in stored:
        print(f"  {view[0]!r} ({view[1]} of {view[2]})")
    if stored == intended:
        return []
    missing = [v[0] for v in intended if v not in stored]
    extra = [v[0] for v in stored if v not in intended]
    return [f"stored views differ from the layout's: missing {missing}, unexpected {extra}"]


def _port_taken(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


class _Cdp:
    """Chrome's DevTools protocol over ``--remote-debugging-pipe`` (fds 3 and 4, messages ended by
    NUL): no websocket client needed."""

    def __init__(self, chromium: str, profile: str) -> None:
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()

        def fds() -> None:
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        w, h = WINDOW_PX
        self.proc = subprocess.Popen(
            [
                chromium,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={w},{h}",
                "--remote-debugging-pipe",
                "about:blank",
            ],
            pass_fds=(3, 4),
            preexec_fn=fds,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._id = 0
        self._session: str | None = None

    def call(self, method: str, **params: object) -> dict:
        self._id += 1
        msg: dict = {"id": self._id, "method": method, "params": params}
        if self._session and not method.startswith("Target."):
            msg["sessionId"] = self._session
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                data = os.read(self._from_chrome, 1 << 20)
                if not data:
                    raise Unavailable("chromium closed its debugging pipe")
                self._buffer += data
            line, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(line)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise Unavailable(f"chromium: {method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def open(self, url: str) -> None:
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t["targetId"] for t in targets if t["type"] == "page")
        self._session = self.call("Target.attachToTarget", targetId=page, flatten=True)["sessionId"]
        w, h = WINDOW_PX
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=w,
            height=h,
            deviceScaleFactor=1,
            mobile=False,
        )
        self.call("Page.navigate", url=url)

    def canvas_shown(self) -> bool:
        canvas = "document.getElementById('the_canvas_id')"
        js = f"(c => !!c && !c.classList.contains('hidden'))({canvas})"
        return bool(self.call("Runtime.evaluate", expression=js)["result"].get("value"))

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        os.close(self._to_chrome)
        os.close(self._from_chrome)


def screenshot(path: Path, out: Path, timeout_s: float) -> bytes:
    """Step 2: serve ``path`` with ``upes-twin replay --web`` and screenshot it in Chromium."""
    from upes_twin.viewer import GRPC_PORT, WEB_VIEWER_PORT

    chromium = shutil.which("chromium")
    if chromium is None:
        raise Unavailable("no chromium on PATH")
    for port in (WEB_VIEWER_PORT, GRPC_PORT):
        if _port_taken(port):
            raise Unavailable(f"port {port} is taken (another viewer is serving)")
    # BROWSER: rerun opens the viewer in the desktop's browser too; not here.
    env = {**os.environ, "BROWSER": "true"}
    server = subprocess.Popen(
        [sys.executable, "-m", "upes_twin.cli.main", "replay", str(path), "--web"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        start_new_session=True,
    )
    profile = tempfile.mkdtemp(prefix="check_layout-")
    cdp = None
    try:
        first = server.stdout.readline() if server.stdout else ""
        found = re.search(r"https?://\S+", first)
        if not found:
            raise Unavailable(f"upes-twin replay --web printed no address: {first.strip()!r}")
        url = found.group(0)
        # rerun logs to the same pipe: keep it drained so the server never blocks on it.
        threading.Thread(target=server.stdout.read, daemon=True).start()
        deadline = time.monotonic() + timeout_s
        while not _port_taken(WEB_VIEWER_PORT):
            if server.poll() is not None or time.monotonic() > deadline:
                raise Unavailable("the web viewer did not start")
            time.sleep(0.2)
        print(f"opening {url}")
        cdp = _Cdp(chromium, profile)
        cdp.open(url)
        last = b""
        while time.monotonic() < deadline:
            time.sleep(POLL_S)
            if not cdp.canvas_shown():
                continue
            png = cdp.screenshot()
            if png == last:
                out.write_bytes(png)
                return png
            last = png
        raise Unavailable(f"the viewer did not settle within {timeout_s:.0f} s")
    finally:
        if cdp is not None:
            cdp.close()
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(10)
        shutil.rmtree(profile, ignore_errors=True)


def grey_std(png: bytes) -> float:
    """Standard deviation of the grey levels [0-255] of a PNG."""
    import io

    import numpy as np
    from PIL import Image  # a dependency of rerun-sdk

    grey = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    return float(grey.std())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", type=Path, help="an .rrd file written by upes-twin")
    parser.add_argument("--screenshot", type=Path, help="where to save the screenshot (PNG)")
    parser.add_argument("--timeout", type=float, default=180.0, help="seconds to wait [s]")
    args = parser.parse_args(argv)
    from upes_twin.errors import ConfigError

    if not args.recording.is_file():
        print(f"recording: {args.recording}: file not found", file=sys.stderr)
        return 2
    if not args.timeout > 0:
        print(f"--timeout: must be > 0 s (got {args.timeout})", file=sys.stderr)
        return 2
    try:
        failures = check_views(args.recording)
    except ConfigError as err:
        print(err, file=sys.stderr)
        return 2
    out = args.screenshot or Path(tempfile.mkdtemp(prefix="check_layout-")) / "layout.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        png = screenshot(args.recording, out, args.timeout)
    except Unavailable as err:
        print(f"not checked in a browser: {err}", file=sys.stderr)
        for failure in failures:
            print(f"FAIL {failure}")
        return 1 if failures else 3
    std = grey_std(png)
    print(f"screenshot {out} ({len(png) // 1024} KiB), grey level std {std:.1f}")
    if std < MIN_STD:
        failures.append(f"screenshot blank: grey level std {std:.1f} < {MIN_STD}")
    for failure in failures:
        print(f"FAIL {failure}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
