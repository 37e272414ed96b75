#!/usr/bin/env python3
"""Screenshots of a recording in Rerun's web viewer, in a real headless browser.

A developer tool (not a test): it serves ``.rrd`` files with the real Rerun
binary (``--serve-web`` bound to 127.0.0.1), opens the web viewer in the
system's headless Chromium with software WebGL (SwiftShader, ``renderer=webgl``:
the WebGPU renderer crashes on SwiftShader), moves the time cursor with the
viewer's ``#when=`` URL fragment and writes one PNG per (recording, theme,
time, layout), plus ``load.json`` with the time the viewer needed to load
each recording (``decoded_s``: until the viewer logged that it finished
decoding the file; ``drawn_s``: until the page also stopped changing).

The time cursor is moved by pausing the viewer (space) and clicking the
collapsed time panel's scrub bar (``#when=`` is not applied to files fetched
over HTTP); the time field at the bottom right of each PNG shows the time
actually reached.

Needs ``apt-get install chromium`` and the ``screenshots`` extra
(``.venv/bin/pip install -e '.[screenshots]'``: Playwright's Python package
drives the system browser; no browser is downloaded).

Usage::

    .venv/bin/python scripts/viewer_screenshots.py runs/paper/recording.rrd \\
        --out runs/shots --times 0,7,20 --themes dark,light --map

``--map`` adds screenshots with the map maximised: on the same page, after the
full layout's, by the map view's maximise button (a map-only blueprint served
next to the recording lost to the recording's own blueprint). ``--load-only``
measures the load time only.
Allow 1-2 minutes per page on a 2-core machine: software WebGL renders a frame in seconds.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote

from usvfleet.viz._env import LOOPBACK, free_loopback_port, rerun_binary, rerun_env, wait_for_port

CHROMIUM_ARGS = [
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--no-sandbox",
]
VIEWPORT = {"width": 1600, "height": 1000}


class _CorsFiles(http.server.SimpleHTTPRequestHandler):
    """Static files for the web viewer's fetch (another port, hence the CORS header)."""

    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, *args: object) -> None:
        pass


class WebViewer:
    """Rerun's web viewer (the real binary, own process group) and a file server, both on loopback.

    The files are fetched over plain HTTP (``?url=http://.../recording.rrd``):
    on this machine the gRPC proxy of ``--serve-web FILE`` had delivered no
    row to the browser after 4 minutes, while the HTTP fetch streams at once.
    """

    def __init__(self, files: list[Path], log_path: Path, urls: list[str] | None = None) -> None:
        self.files = [Path(f).resolve() for f in files]
        self.urls = list(urls or [])  # opened as they are (e.g. a live run's rerun+http://.../proxy)
        root = self.files[0].parent if self.files else log_path.parent
        for f in self.files[1:]:
            if f.parent != root:
                shutil.copy(f, root / f.name)
        self.http = http.server.ThreadingHTTPServer((LOOPBACK, 0), functools.partial(_CorsFiles, directory=str(root)))
        threading.Thread(target=self.http.serve_forever, daemon=True).start()
        self.http_port = self.http.server_address[1]
        self.grpc_port = free_loopback_port()
        self.web_port = free_loopback_port()
        cmd = [
            str(rerun_binary()), "--serve-web", "--bind", LOOPBACK, "--port", str(self.grpc_port),
            "--web-viewer-port", str(self.web_port),
        ]
        self.log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(  # noqa: S603 - fixed argv
            cmd, env=rerun_env(), stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        alive = lambda: self.proc.poll() is None  # noqa: E731
        if not wait_for_port(LOOPBACK, self.web_port, 60, alive):
            self.stop()
            raise RuntimeError(f"rerun --serve-web did not start (see {log_path})")

    def page_url(self) -> str:
        query = []
        for f in self.files:
            data = f"http://{LOOPBACK}:{self.http_port}/{f.name}"
            query.append("url=" + quote(data, safe=""))
        query += ["url=" + quote(u, safe="") for u in self.urls]
        return f"http://{LOOPBACK}:{self.web_port}/?{'&'.join(query)}&renderer=webgl"

    def stop(self) -> None:
        # the rerun server first: it runs in its own session, so nothing else ends it if this process
        # is interrupted further down (a stop by `timeout` once left it running)
        try:
            if self.proc.poll() is None:
                for sig in (signal.SIGINT, signal.SIGKILL):
                    try:
                        os.killpg(self.proc.pid, sig)
                        self.proc.wait(timeout=5)
                        break
                    except (ProcessLookupError, subprocess.TimeoutExpired):
                        continue
        finally:
            self.http.shutdown()
            self.log.close()


def _settled(page, region: dict, *, interval_s: float, stable: int, timeout_s: float) -> float | None:
    """Seconds until the screenshot of ``region`` stopped changing ``stable`` times in a row."""
    t0 = time.monotonic()
    last = None
    same = 0
    while time.monotonic() - t0 < timeout_s:
        shot = page.screenshot(clip=region)
        if shot == last:
            same += 1
            if same >= stable:
                return time.monotonic() - t0 - stable * interval_s
        else:
            same = 0
        last = shot
        page.wait_for_timeout(1000 * interval_s)
    return None


def _open(page, url: str, timeout_s: float) -> dict[str, float | None]:
    """Open the viewer page; wait until the recording is decoded, pause it, wait until the page stops changing.

    Returns
    -------
    dict
        ``decoded_s``: from the navigation to the viewer's "Finished decoding"
        log line for the last file (the data is in the viewer's store);
        ``drawn_s``: until the paused page also stopped changing (None if it
        kept changing for ``timeout_s``).
    """
    t0 = time.monotonic()
    decoded: list[float] = []
    page.on("console", lambda m: decoded.append(time.monotonic() - t0) if "Finished decoding" in m.text else None)
    page.goto(url)
    n_files = url.count("url=")
    while len(decoded) < n_files and time.monotonic() - t0 < timeout_s:
        page.wait_for_timeout(200)
    # a file opens playing from its start: pause it (space) so that the page can settle
    page.wait_for_timeout(2000)
    page.keyboard.press("Space")
    rest = _settled(page, {"x": 0, "y": 0, **VIEWPORT}, interval_s=2.0, stable=2,
                    timeout_s=max(1.0, timeout_s - (time.monotonic() - t0)))
    return {"decoded_s": decoded[-1] if len(decoded) >= n_files else None,
            "drawn_s": None if rest is None else time.monotonic() - t0 - 4.0}


# The collapsed time panel's scrub bar for VIEWPORT (1600 px wide): x of the first and the last
# time of the recording (measured by clicking it and reading the viewer's time field)
TIME_BAR_X = (296.0, 1392.0)
TIME_BAR_Y = 987.0
# The map view's maximise button (top right of its title bar) in the default layout, for VIEWPORT
MAP_MAXIMISE_XY = (940.0, 50.0)


def _seek(page, t_s: float, t_range: tuple[float, float]) -> None:
    """Move the (paused) time cursor to ``t_s`` by clicking the time panel's scrub bar."""
    t_min, t_max = t_range
    frac = 0.0 if t_max <= t_min else min(max((t_s - t_min) / (t_max - t_min), 0.0), 1.0)
    page.mouse.click(TIME_BAR_X[0] + frac * (TIME_BAR_X[1] - TIME_BAR_X[0]), TIME_BAR_Y)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", nargs="*", type=Path, help="recordings to look at")
    ap.add_argument("--live", metavar="URL", help="instead: join a served run (rerun+http://127.0.0.1:PORT/proxy) "
                    "and screenshot it every --every seconds for --live-for seconds")
    ap.add_argument("--every", type=float, default=20.0)
    ap.add_argument("--live-for", type=float, default=120.0)
    ap.add_argument("--out", type=Path, default=Path("runs/shots"))
    ap.add_argument("--times", default="0,7,20", help="simulation times (s) of the time cursor, comma-separated")
    ap.add_argument("--themes", default="dark,light")
    ap.add_argument("--map", action="store_true", help="also screenshot the map maximised")
    ap.add_argument("--load-only", action="store_true", help="only measure the load time")
    ap.add_argument("--load-timeout", type=float, default=600.0, help="give up waiting for a load after this (s)")
    ap.add_argument("--settle", type=float, default=3.0, help="wait at least this long after moving the time (s)")
    ap.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    args = ap.parse_args(argv)
    # a TERM ends the run through the finally blocks below: the browser and the rerun server go too
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    from playwright.sync_api import sync_playwright

    from usvfleet.viz.reader import read_recording

    args.out.mkdir(parents=True, exist_ok=True)
    times = [float(x) for x in args.times.split(",") if x.strip()]
    themes = [x.strip() for x in args.themes.split(",") if x.strip()]
    loads: dict[str, dict[str, float | None]] = {}
    if args.live:
        return _watch_live(args, sync_playwright)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=args.chromium, headless=True, args=CHROMIUM_ARGS)
        try:
            for rrd in args.rrd:
                name = rrd.parent.name if rrd.name == "recording.rrd" else rrd.stem
                summary = read_recording(rrd)
                t_range = (summary.sim_time_min_s or 0.0, summary.sim_time_max_s or 0.0)
                layouts = ["full"] + (["map"] if args.map and not args.load_only else [])
                server = WebViewer([rrd], args.out / f"{name}-rerun.log")
                try:
                    for theme in themes if not args.load_only else themes[:1]:
                        ctx = browser.new_context(viewport=VIEWPORT, color_scheme=theme)
                        page = ctx.new_page()
                        # a software-rendered frame of the wasm viewer can take long on a loaded machine
                        page.set_default_timeout(180_000)
                        load = _open(page, server.page_url(), args.load_timeout)
                        print(f"{name} {theme}: {load}", flush=True)
                        if theme == themes[0]:
                            loads[name] = {**load, "bytes": rrd.stat().st_size}
                            page.screenshot(path=str(args.out / f"{name}-loaded.png"))  # what "drawn" shows
                        if args.load_only:
                            ctx.close()
                            continue
                        for layout in layouts:
                            if layout == "map":
                                page.mouse.click(*MAP_MAXIMISE_XY)
                            for t in times:
                                _seek(page, t, t_range)
                                page.wait_for_timeout(1000 * args.settle)
                                _settled(page, {"x": 0, "y": 0, **VIEWPORT}, interval_s=1.5, stable=2,
                                         timeout_s=args.load_timeout)
                                path = args.out / f"{name}-{layout}-{theme}-t{t:g}.png"
                                page.screenshot(path=str(path))
                                print(f"wrote {path}", flush=True)
                        ctx.close()
                finally:
                    server.stop()
        finally:
            browser.close()
    (args.out / "load.json").write_text(json.dumps(loads, indent=2))
    return 0


def _watch_live(args: argparse.Namespace, sync_playwright) -> int:
    """Join a served run in the web viewer; a PNG every ``args.every`` s (the time field shows how far it got)."""
    server = WebViewer([], args.out / "live-rerun.log", urls=[args.live])
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=args.chromium, headless=True, args=CHROMIUM_ARGS)
            try:
                ctx = browser.new_context(viewport=VIEWPORT, color_scheme=args.themes.split(",")[0].strip())
                page = ctx.new_page()
                page.set_default_timeout(180_000)
                t0 = time.monotonic()
                page.on("console", lambda m: print(f"{time.monotonic() - t0:7.1f} s viewer: {m.text[:200]}",
                                                   flush=True) if m.type in ("error", "warning") else None)
                page.on("requestfailed", lambda r: print(f"{time.monotonic() - t0:7.1f} s request failed: {r.url[:120]} "
                                                          f"({r.failure})", flush=True))
                page.goto(server.page_url())
                k = 0
                while time.monotonic() - t0 < args.live_for:
                    page.wait_for_timeout(1000 * max(0.0, t0 + (k + 1) * args.every - time.monotonic()))
                    path = args.out / f"live-{k:02d}.png"
                    page.screenshot(path=str(path))
                    print(f"{time.monotonic() - t0:7.1f} s wrote {path}", flush=True)
                    k += 1
            finally:
                browser.close()
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
