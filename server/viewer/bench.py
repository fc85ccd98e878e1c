"""The browser benchmark of the page's embedded player (issue 21; not a timed test).

``python -m gaitlib.server.viewer.bench LIB.h5 [--runs 5]`` serves ``LIB.h5`` (uvicorn + viser,
in this process) and, in headless Chromium (``/usr/bin/chromium`` through Playwright), opens
the page ``--runs`` times in a fresh browser context each and measures, from the navigation's
start:

* connected: the player's viser client is connected and its session built (``GET
  /api/viewer/tabs/{token}`` says so; polled every 10 ms);
* first frame: the player's panel shows "Playing:" (its first frame is drawn in that update);
* click to playing: a click on another table row until the player's panel names that gait;
* longest frame: the longest gap between two animation frames of the player from its first frame until
  ``WATCH_S`` after the navigation's start (a frozen player: e.g. an environment map prefiltered in
  software WebGL held one frame 4-5 s);

and counts console errors.  Prints one JSON line per run and the medians, with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

WATCH_S = 10.0  # s after the navigation's start over which the player's longest frame is taken
# in every frame of the page: the animation frames' times (the player's iframe is one of them)
RAF_JS = """(() => { const t = []; window.__gaitlibFrames = t; const R = window.requestAnimationFrame.bind(window);
  const tick = () => { t.push(performance.timeOrigin + performance.now()); if (t.length > 20000) t.shift(); R(tick); }; R(tick); })();"""
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def _run_once(browser: Any, url: str, gaits: list[str]) -> dict[str, Any]:
    import httpx

    ctx = browser.new_context(viewport={"width": 1440, "height": 900})
    ctx.add_init_script(RAF_JS)
    errors: list[str] = []
    try:
        page = ctx.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        t0 = time.perf_counter()
        wall0 = time.time() * 1000.0  # the frames' clock (ms since the epoch)
        page.goto(url + "/")
        page.wait_for_selector("body[data-loaded=true]", timeout=60_000)
        loaded = time.perf_counter() - t0
        token = page.locator("body").get_attribute("data-tab")
        with httpx.Client(base_url=url, timeout=10) as c:
            while not c.get(f"/api/viewer/tabs/{token}").json()["connected"]:
                if time.perf_counter() - t0 > 120:
                    raise RuntimeError("the player never connected")
                time.sleep(0.01)
        connected = time.perf_counter() - t0
        frame = page.frame_locator("iframe#viser")
        frame.get_by_text("Playing:").first.wait_for(timeout=120_000)
        first = time.perf_counter() - t0
        target = gaits[-1]
        t1 = time.perf_counter()
        page.locator(f"#gaits-table tbody tr[data-gait-id='{target}']").click()
        frame.get_by_text(target).first.wait_for(timeout=60_000)
        click = time.perf_counter() - t1
        time.sleep(max(0.0, WATCH_S - (time.perf_counter() - t0)))
        player = next(f for f in page.frames if "websocket=" in f.url)
        frames = [t for t in player.evaluate("window.__gaitlibFrames") if t <= wall0 + 1000.0 * WATCH_S]
        start = next((i for i, t in enumerate(frames) if t >= wall0 + 1000.0 * first), len(frames))
        gaps = [b - a for a, b in zip(frames[max(0, start - 1):], frames[start:])]
        return {"page_loaded_s": round(loaded, 3), "connected_s": round(connected, 3),
                "first_frame_s": round(first, 3), "click_to_playing_s": round(click, 3),
                "longest_frame_s": round(max(gaps, default=float("nan")) / 1000.0, 3),
                "console_errors": len(errors)}
    finally:
        ctx.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("library", type=Path)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    a = ap.parse_args(argv)

    from gaitlib.library.reader import Library
    from gaitlib.server.run import BackgroundServer
    from playwright.sync_api import sync_playwright

    with Library(a.library) as lib:
        gaits = [i.gait_id for i in lib.list(status="solved")]
    if len(gaits) < 2:
        raise SystemExit("the benchmark needs a library with two solved gaits")
    runs = []
    with BackgroundServer(a.library, viewer=True) as srv, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=a.chromium, args=ARGS)
        time.sleep(3)  # the viewer warms up (imports) as a server does before its first visitor
        for _ in range(a.runs):
            runs.append(_run_once(browser, srv.url, gaits))
            print(json.dumps(runs[-1]), flush=True)
        browser.close()
    keys = [k for k in runs[0] if k != "console_errors"]
    summary = {f"median_{k}": statistics.median(r[k] for r in runs) for k in keys}
    summary["console_errors"] = sum(r["console_errors"] for r in runs)
    summary["runs"] = len(runs)
    summary["load_average"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
