"""The page and its embedded viser player as one tool, in a real headless Chromium (issue 21).

Against ``live_server`` (the real test library: two flat gaits that walked, a stairs gait that
failed; not certified).  Two tabs each drive their own player (the token their iframe carries),
the selection lives in the URL and a deep link opens it in a fresh tab, a query result plays,
Space and the arrow keys pause and step (on the page and, as viser hotkeys, in the player), the
timeline carries touchdown marks, and the page says what it is, in plain words at the field.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import httpx
import numpy as np
import pytest

from tests.test_browser import TIMEOUT_MS, VIEWER_TIMEOUT_MS, _open, api, browser  # noqa: F401 - fixtures

FLAT = ("flat-speed0.500", "flat-speed0.550")


def _tab(page) -> str:
    return page.locator("body").get_attribute("data-tab")


def _describe(live_server, token: str) -> dict:
    return httpx.get(f"{live_server.url}/api/viewer/tabs/{token}", timeout=10).json()


def _wait_label(live_server, token: str, want, timeout: float = 60.0) -> dict:
    """Poll what the tab's player shows until ``want(doc)``; the doc."""
    end = time.monotonic() + timeout
    doc = {}
    while time.monotonic() < end:
        doc = _describe(live_server, token)
        if doc.get("connected") and want(doc):
            return doc
        time.sleep(0.1)
    raise AssertionError(f"the player of tab {token} never showed it: {doc}")


def _player_shows(page, text: str) -> None:
    """The viser panel inside this page's iframe shows ``text`` (in its status line)."""
    page.frame_locator("iframe#viser").get_by_text(text).first.wait_for(timeout=VIEWER_TIMEOUT_MS)


def _open_playing(browser, live_server, gait_id: str, viewport=(1280, 900)):  # noqa: F811 - a parameter
    """A page opened on ``gait_id`` whose player shows it: ``(context, session, tab token, player frame)``."""
    ctx, s = _open(browser, live_server, path=f"/?gait={gait_id}", viewer=True, viewport=viewport)
    token = _tab(s.page)
    _wait_label(live_server, token, lambda d: d["label"] == gait_id)
    _player_shows(s.page, gait_id)
    return ctx, s, token, s.page.frame_locator("iframe#viser")


def _row(page, gait_id: str):
    return page.locator(f"#gaits-table tbody tr[data-gait-id='{gait_id}']")


def test_two_tabs_each_drive_their_own_player_and_links_reopen_it(browser, live_server, api):  # noqa: F811 - the fixtures
    if api["viewer"]["url"] is None:
        pytest.fail("the live server runs without the viewer")
    opened = [_open(browser, live_server, viewer=True, viewport=(900, 700)) for _ in range(2)]
    try:
        (ctx_a, a), (ctx_b, b) = opened
        ta, tb = _tab(a.page), _tab(b.page)
        assert ta and tb and ta != tb
        for s in (a, b):
            s.page.locator("iframe#viser").scroll_into_view_if_needed()  # viser connects a client it can draw
            s.page.frame_locator("iframe#viser").get_by_text("Playing:").first.wait_for(timeout=VIEWER_TIMEOUT_MS)
            assert f"/tab/{_tab(s.page)}" in s.page.locator("iframe#viser").get_attribute("src")

        # a table row in tab A, another in tab B: each player plays its own tab's choice
        _row(a.page, FLAT[1]).click()
        _wait_label(live_server, ta, lambda d: d["label"] == FLAT[1])
        _player_shows(a.page, FLAT[1])
        _row(b.page, FLAT[0]).click()
        _wait_label(live_server, tb, lambda d: d["label"] == FLAT[0])
        _player_shows(b.page, FLAT[0])
        assert _describe(live_server, ta)["label"] == FLAT[1]  # B's click left A's player alone
        assert parse_qs(urlparse(a.page.url).query)["gait"] == [FLAT[1]]
        assert _row(a.page, FLAT[1]).get_attribute("class").count("selected") == 1
        assert "usable" in a.page.locator("#viewer-status").inner_text() or FLAT[1] in a.page.locator(
            "#viewer-status").inner_text()

        # a query result plays in the player, flagged (this library is not certified), and names the URL
        b.page.select_option("#q-family", "flat")
        b.page.fill("#q-axis-speed", "0.525")
        b.page.click("#q-submit")
        doc = _wait_label(live_server, tb, lambda d: (d["label"] or "").startswith("flat ["))
        assert "speed=0.525" in doc["label"] and "uncertified" in doc["warning"]
        b.page.locator("iframe#viser").scroll_into_view_if_needed()  # viser draws (and updates) only in view
        _player_shows(b.page, "flat [speed=0.525]")
        b.page.frame_locator("iframe#viser").get_by_text("uncertified blend").first.wait_for(timeout=TIMEOUT_MS)
        q = parse_qs(urlparse(b.page.url).query)
        assert q["family"] == ["flat"] and float(q["speed"][0]) == pytest.approx(0.525)
        assert "uncertified" in b.page.locator("#viewer-status").inner_text()
        ctx_b.close()

        # A's link opened in a fresh tab: the same selection, in that tab's own player
        link = a.page.url
        ctx_a.close()
        ctx_c, c = _open(browser, live_server, path="/" + link.split("/", 3)[3], viewer=True, viewport=(900, 700))
        opened.append((ctx_c, c))
        tc = _tab(c.page)
        assert tc not in (ta, tb)
        _wait_label(live_server, tc, lambda d: d["label"] == FLAT[1])
        _player_shows(c.page, FLAT[1])
        assert _row(c.page, FLAT[1]).get_attribute("class").count("selected") == 1
        c.page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
        assert FLAT[1] in c.page.locator("#query-summary").inner_text()
        for _, s in (opened[0], opened[2]):
            assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        for ctx, _ in opened:
            ctx.close()


def test_keys_step_frames_and_the_timeline_marks_touchdowns(browser, live_server, api):  # noqa: F811 - the fixtures
    ctx, s = _open(browser, live_server, path=f"/?gait={FLAT[0]}", viewer=True, viewport=(900, 700))
    try:
        page = s.page
        token = _tab(page)
        frame = page.frame_locator("iframe#viser")
        _wait_label(live_server, token, lambda d: d["label"] == FLAT[0] and d["playing"])
        _player_shows(page, FLAT[0])
        # the page's keys (focus on the page, not in a field)
        page.locator("h1").click()
        page.keyboard.press("Space")
        paused = _wait_label(live_server, token, lambda d: not d["playing"])
        page.keyboard.press("ArrowRight")
        page.keyboard.press("ArrowRight")
        stepped = _wait_label(live_server, token, lambda d: d["t_play"] > paused["t_play"] + 1e-6)
        gait = httpx.get(f"{live_server.url}/api/gaits/{FLAT[0]}", timeout=30).json()
        dt = gait["samples"]["t"][1] - gait["samples"]["t"][0]
        time.sleep(0.3)
        stepped = _describe(live_server, token)
        assert not stepped["playing"]
        assert stepped["t_play"] == pytest.approx((round(paused["t_play"] / dt) + 2) * dt, abs=1e-6)
        page.keyboard.press("ArrowLeft")
        _wait_label(live_server, token, lambda d: d["t_play"] == pytest.approx(stepped["t_play"] - dt, abs=1e-6))
        # the timeline: a touchdown and a lift-off mark of each foot in the first stride
        for mark in ("L\u2193", "L\u2191", "R\u2193", "R\u2191"):
            assert frame.get_by_text(mark, exact=True).count() >= 1, mark
        # viser's own hotkeys, with the focus inside the player
        box = page.locator("iframe#viser").bounding_box()
        page.mouse.click(box["x"] + 80, box["y"] + box["height"] - 60)
        page.keyboard.press("Space")
        _wait_label(live_server, token, lambda d: d["playing"])
        # camera presets and the legend
        r = httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"camera": "side"}, timeout=10)
        assert r.status_code == 200 and r.json()["camera"] == "side"
        bad = httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"camera": "top"}, timeout=10)
        assert bad.status_code == 422 and bad.json()["field"] == "camera"
        frame.get_by_text("Left foot").first.wait_for(timeout=TIMEOUT_MS)
        assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        ctx.close()


def test_the_page_says_what_it_is_in_plain_words_and_keeps_the_last_plots(browser, live_server, api):  # noqa: F811 - the fixtures
    ctx, s = _open(browser, live_server)
    try:
        page = s.page
        about = page.locator("#about").inner_text()
        assert "planar biped" in about and "stairs" in about
        fam = api["library"]["families"]["stairs"]
        rise = next(a for a in fam["axes"] if a["name"] == "rise")
        assert page.locator("#coverage-stairs .corner").inner_text() == f"rise ({rise['unit']})"
        assert "Rate (Hz)" in page.locator("#query-form").inner_text()
        # a good answer, then an empty field: the message sits at the field, the plots stay
        page.select_option("#q-family", "flat")
        page.fill("#q-axis-speed", "0.5")
        page.click("#q-submit")
        page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
        page.fill("#q-axis-speed", "")
        page.click("#q-submit")
        err = page.locator("#q-axis-speed").locator("xpath=..").locator(".field-error")
        err.wait_for(timeout=TIMEOUT_MS)
        assert err.inner_text().startswith("Enter a speed") and "m/s" in err.inner_text()
        assert "parse" not in err.inner_text() and "422" not in page.locator("#query-error").inner_text()
        assert page.locator("#q-axis-speed").get_attribute("aria-invalid") == "true"
        assert page.locator("#query-plot .uplot").count() == 2 and page.locator("#query-stale").is_visible()
        # the server's message, in the form's words (Rate, not rate_hz)
        page.fill("#q-axis-speed", "0.5")
        page.fill("#q-rate", "5000")
        page.click("#q-submit")
        page.wait_for_function("document.querySelector('#query-error').dataset.field === 'rate_hz'", timeout=TIMEOUT_MS)
        text = page.locator("#query-error").inner_text()
        assert "rate_hz" not in text and "Rate" in text
        assert page.locator("#query-plot .uplot").count() == 2
        expected = "the server responded with a status of 422"  # the refused query, as Chromium logs it
        assert not s.page_errors and not [e for e in s.console_errors if expected not in e], s.console_errors
    finally:
        ctx.close()


def test_the_player_has_a_legend_and_a_frame_that_resizes(browser, live_server):  # noqa: F811
    """The left/right legend in the player; its frame is taller than the old 560 px and the user can drag it
    taller (the iframe follows).  (The grid's metre labels are drawn into the canvas: test_viewer checks
    them in the scene.)"""
    ctx, s, token, frame = _open_playing(browser, live_server, FLAT[0], viewport=(1440, 900))
    try:
        page = s.page
        assert "Left" in frame.get_by_text("foot: blue line").first.inner_text()
        wrap = page.locator(".viewer-wrap")
        wrap.scroll_into_view_if_needed()
        before = page.locator("iframe#viser").bounding_box()
        assert before["height"] > 560, before
        assert page.evaluate("getComputedStyle(document.querySelector('.viewer-wrap')).resize") == "vertical"
        box = wrap.bounding_box()  # drag its resize handle (the bottom-right corner) 150 px down
        page.mouse.move(box["x"] + box["width"] - 3, box["y"] + box["height"] - 3)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] - 3, box["y"] + box["height"] + 147, steps=5)
        page.mouse.up()
        after = page.locator("iframe#viser").bounding_box()
        assert after["height"] >= before["height"] + 100, (before, after)
        assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        ctx.close()


def test_phone_layout_keeps_the_player_in_view(browser, live_server):  # noqa: F811
    ctx, s = _open(browser, live_server, viewport=(390, 844))
    try:
        page = s.page
        frame = page.locator("iframe#viser").bounding_box()
        assert frame and frame["width"] <= 390 and frame["height"] >= 0.6 * 844 * 0.9
        cov = page.locator("#coverage-section").bounding_box()
        assert frame["y"] < cov["y"]  # the player comes first on a phone
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 392, f"the page scrolls sideways on a phone ({width} px)"
    finally:
        ctx.close()


def test_the_players_picker_refuses_a_point_outside_the_grid(browser, live_server, api):  # noqa: F811 - the fixtures
    """Typed into the player's own picker: a speed outside the grid is refused with its valid range and
    nothing else plays (a clamping slider played 0.55 for a typed 0.7); a speed inside plays as typed."""
    ctx, s, token, frame = _open_playing(browser, live_server, FLAT[0])
    try:
        page = s.page
        frame.get_by_text("Interpolated gait", exact=True).first.click()
        box = frame.get_by_label("speed (m/s)")
        box.wait_for(timeout=TIMEOUT_MS)
        box.fill("0.7")
        frame.get_by_role("button", name="Play interpolated").click()
        frame.get_by_text("Not played").first.wait_for(timeout=VIEWER_TIMEOUT_MS)
        msg = frame.locator("p", has_text="Not played").first.inner_text()
        assert "speed = 0.7" in msg and "valid range [0.5, 0.55]" in msg and "m/s" in msg, msg
        assert box.input_value() == "0.7"  # the box still says what was asked ...
        time.sleep(0.5)
        assert _describe(live_server, token)["label"] == FLAT[0]  # ... and nothing else was played
        box.fill("0.525")
        frame.get_by_role("button", name="Play interpolated").click()
        _wait_label(live_server, token, lambda d: d["label"] == "flat [speed=0.525]")
        _player_shows(page, "flat [speed=0.525]")
        assert box.input_value() == "0.525"
        assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        ctx.close()


_STANCE_PIXELS = """() => [...document.querySelectorAll('#query-plot .plot')].map((w) => {
  const u = w.uplot, out = [];
  for (const part of w.dataset.stance.split(' ')) {
    const [side, span] = part.split(':');
    const [t0, t1] = span.split('-').map(Number);
    if (t1 - t0 < 0.05) continue;
    const x = Math.round(u.valToPos((t0 + t1) / 2, 'x', true));
    let n = 0, tinted = 0;
    for (let f = 0.03; f < 1; f += 0.06) {
      const [r, g, b] = u.ctx.getImageData(x, Math.round(u.bbox.top + f * u.bbox.height), 1, 1).data;
      n += 1;
      if (side === 'L' ? b - r > 15 : r - b > 30) tinted += 1;
    }
    out.push([side, tinted / n]);
  }
  return out;
})"""


def test_the_page_plots_shade_stance_and_carry_the_players_playhead(browser, live_server, api):  # noqa: F811 - the fixtures
    """The page's plots of the selected gait: each foot's stance shaded in its colour (from the answer's
    modes), and a playhead that moves with the player and sits on its time when paused and stepped."""
    ctx, s = _open(browser, live_server, path=f"/?gait={FLAT[0]}", viewer=True, viewport=(1280, 900))
    try:
        page = s.page
        token = _tab(page)
        _wait_label(live_server, token, lambda d: d["label"] == FLAT[0] and d["playing"])
        page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
        grid = next(r for r in api["gaits"]["gaits"] if r["gait_id"] == FLAT[0])["grid"]
        res = httpx.get(f"{live_server.url}/api/query", params={"family": "flat", **grid}, timeout=30).json()
        sides = [res["stance"][m] for m in res["mode"]]
        assert {"left", "right"} <= set(sides)
        plots = page.locator("#query-plot .plot")
        assert plots.count() == 2
        for i in range(2):
            stance = plots.nth(i).get_attribute("data-stance").split()
            assert [p[0] for p in stance] == [k[0].upper() for j, k in enumerate(sides) if j == 0 or k != sides[j - 1]]
        for plot in page.evaluate(_STANCE_PIXELS):
            assert plot and all(share >= 0.6 for _, share in plot), plot  # the shading shows through the lines
        assert "left foot in stance" in page.locator(".stance-legend").inner_text()

        # playing: the playhead moves in both plots
        heads = page.locator("#query-plot .playhead")
        page.wait_for_function("[...document.querySelectorAll('#query-plot .playhead')].every((h) => !h.hidden)",
                               timeout=VIEWER_TIMEOUT_MS)
        t1 = float(heads.first.get_attribute("data-t"))
        time.sleep(0.4)
        t2 = float(heads.first.get_attribute("data-t"))
        assert t1 != t2
        # paused with Space and stepped with the arrow key: on the player's time
        page.locator("h1").click()
        page.keyboard.press("Space")
        _wait_label(live_server, token, lambda d: not d["playing"])
        page.keyboard.press("ArrowRight")
        time.sleep(1.5)  # one sync of the page with the player
        doc = _describe(live_server, token)
        want = res["t"][0] + doc["t_play"] % doc["duration"]
        for i in range(2):
            assert float(heads.nth(i).get_attribute("data-t")) == pytest.approx(want, abs=2e-3)
        left = page.evaluate(f"document.querySelector('#query-plot .plot').uplot.valToPos({want}, 'x')")
        assert float(heads.first.evaluate("h => parseFloat(h.style.left)")) == pytest.approx(left, abs=1.0)
        assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        ctx.close()


def _ghost_pixels(page) -> int:
    """Light-blue pixels of the see-through ghost robot in the player (server/viewer/ghost.py GHOST_COLOR)."""
    from tests.test_browser import _png_array

    box = page.locator("iframe#viser").bounding_box()
    img = _png_array(page.screenshot(clip={"x": box["x"] + 2, "y": box["y"] + 2, "width": box["width"] - 320,
                                           "height": box["height"] - 4}, timeout=TIMEOUT_MS))
    R, G, B = img[..., 0], img[..., 1], img[..., 2]
    return int(((B > 150) & (B > R + 50) & (B > G + 15)).sum())


def test_a_ghost_downloads_and_a_recording_that_plays_without_a_server(browser, live_server, api, tmp_path):  # noqa: F811
    """Item 5 and 6 of issue 21: a second gait as a see-through ghost, chosen in the page and in the player;
    the shown gait downloaded from the player (the REST export's bytes); the playback saved from the
    player as one HTML file that plays from disk with every network request refused."""
    ctx, s, token, frame = _open_playing(browser, live_server, FLAT[0])
    try:
        page = s.page
        httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"camera": "side", "action": "pause"}, timeout=10)
        time.sleep(2)
        without = _ghost_pixels(page)
        # the page's ghost picker
        page.select_option("#ghost-select", FLAT[1])
        _wait_label(live_server, token, lambda d: d["ghost"] == FLAT[1])
        page.wait_for_function(f"document.querySelector('#ghost-status').dataset.ghost === '{FLAT[1]}'",
                               timeout=TIMEOUT_MS)
        frame.get_by_text("Compare (ghost)", exact=True).first.click()
        frame.get_by_text("Ghost (light blue)").first.wait_for(timeout=VIEWER_TIMEOUT_MS)
        httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"action": "step", "frames": 30}, timeout=10)
        time.sleep(2)
        with_ghost = _ghost_pixels(page)
        print(f"ghost pixels: {without} without, {with_ghost} with")
        assert with_ghost > without + 300, (without, with_ghost)
        bad = httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"ghost": {"gait_id": 3}}, timeout=10)
        assert bad.status_code == 422 and bad.json()["field"] == "ghost"
        # the player's own ghost picker: none
        frame.get_by_label("Ghost", exact=True).click()
        frame.get_by_role("option", name="(none)").click()
        _wait_label(live_server, token, lambda d: d["ghost"] is None)

        # downloads from the player: the REST exports' bytes
        frame.get_by_text("Download", exact=True).first.click()
        rest = httpx.get(f"{live_server.url}/api/gaits/{FLAT[0]}", params={"format": "csv", "rate_hz": 100},
                         timeout=30).content
        with page.expect_download(timeout=VIEWER_TIMEOUT_MS) as d:
            frame.get_by_role("button", name="Download CSV (units, stance)").click()
        assert d.value.suggested_filename == f"{FLAT[0]}-100hz.csv"
        got = Path(d.value.path()).read_bytes()
        assert got.splitlines()[-5:] == rest.splitlines()[-5:] and got.count(b"\n") == rest.count(b"\n")
        with page.expect_download(timeout=VIEWER_TIMEOUT_MS) as d:
            frame.get_by_role("button", name="Download JointTrajectory JSON (ROS 2)").click()
        doc = json.loads(Path(d.value.path()).read_text())
        assert doc["joint_trajectory"]["joint_names"] and d.value.suggested_filename.endswith(".json")

        # the recording: saved from the player, opened from disk with no server
        httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"ghost": {"gait_id": FLAT[1]}}, timeout=10)
        with page.expect_download(timeout=300_000) as d:
            frame.get_by_role("button", name="Save recording (HTML, opens without a server)").click()
        saved = tmp_path / d.value.suggested_filename
        d.value.save_as(saved)
        assert saved.name == f"{FLAT[0]}-recording.html" and saved.stat().st_size > 100_000
        assert not s.page_errors and not s.console_errors, (s.page_errors, s.console_errors)
    finally:
        ctx.close()
    _plays_from_disk(browser, saved)


def _plays_from_disk(browser, saved: Path) -> None:  # noqa: F811 - a parameter
    """Open a saved recording from disk with every network request refused: it draws and animates."""
    from tests.test_browser import _png_array

    ctx = browser.new_context(viewport={"width": 900, "height": 700})
    asked: list[str] = []

    def refuse(route) -> None:
        url = route.request.url
        if url.startswith(("http:", "https:", "ws:", "wss:")):
            asked.append(url)
            route.abort()
        else:
            route.continue_()

    try:
        ctx.route("**/*", refuse)
        page = ctx.new_page()
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(saved.as_uri())
        page.wait_for_selector("canvas", timeout=VIEWER_TIMEOUT_MS)
        time.sleep(6)  # the client decodes the recording and fades in
        a = _png_array(page.screenshot(timeout=TIMEOUT_MS))
        time.sleep(1.0)
        b = _png_array(page.screenshot(timeout=TIMEOUT_MS))
        assert np.abs(a - b).max() > 50, "the recording does not move"  # it plays: the robot walks
        assert a.std() > 10  # not a blank page
        assert not asked, f"the recording asked the network: {asked}"
        assert not errors, errors
    finally:
        ctx.close()


# ---------------------------------------------------------------------- arrows on their contact points
MARKER_RADIUS_MM = 14.0  # server/viewer/scene.py MARKER_RADIUS


def _arrow_offsets(img) -> list[tuple[str, float]]:
    """In one screenshot: for every contact marker seen whole (magenta left, cyan right, attached to the
    robot's toe and heel links) that has a force arrow of its side (red left, violet right) within 4 cm,
    (side, how far (mm) the arrow's nearest pixel lies outside the marker, the size of one pixel in mm);
    the scale from the marker's size."""
    from scipy import ndimage

    img = img.copy()
    img[-110:, :110] = 255  # viser's axes gizmo (red, green, blue)
    R, G, B = img[..., 0], img[..., 1], img[..., 2]
    sides = {"left": ((R > 110) & (B > 110) & (G < 0.5 * np.minimum(R, B)), (R > 100) & (R > 2.6 * G) & (R > 2.6 * B)),
             "right": ((G > 90) & (B > 90) & (R < 0.6 * np.minimum(G, B)) & (np.abs(G - B) < 40),
                       (B > 110) & (B > 1.25 * R) & (R > 1.3 * G) & (B > 1.8 * G))}
    out = []
    for side, (marker, arrow) in sides.items():
        labels, n = ndimage.label(marker)
        if not n:
            continue
        areas = ndimage.sum(marker, labels, range(1, n + 1))
        r_px = float(np.sqrt(areas.max() / np.pi))
        px_mm = r_px / MARKER_RADIUS_MM
        ay, ax = np.nonzero(arrow)
        for k in range(1, n + 1):
            if areas[k - 1] < 0.5 * areas.max() or not len(ax):
                continue  # partly hidden: its centre is not the ball's
            cy, cx = ndimage.center_of_mass(marker, labels, k)
            d = np.hypot(ax - cx, ay - cy)
            near = d < r_px + 40 * px_mm
            if near.any():
                out.append((side, max(float(d[near].min()) - r_px, 0.0) / px_mm, 1.0 / px_mm))
    return out


@pytest.mark.slow  # not reliable yet: three runs on one commit judged 2.8, 5.9 and 28.4 mm (issue 21's note)
def test_no_rendered_frame_has_an_arrow_off_its_contact_point(browser, live_server, api):  # noqa: F811 - the fixtures
    """During playback at 1x, in screenshots of what Chromium rendered: every force arrow starts on the
    contact marker that the robot's own foot link carries (within 5 mm), so pose and arrows arrived in
    one update."""
    from tests.test_browser import _png_array

    ctx, s = _open(browser, live_server, path=f"/?gait={FLAT[0]}", viewer=True, viewport=(1280, 1000))
    try:
        page = s.page
        token = _tab(page)
        _wait_label(live_server, token, lambda d: d["label"] == FLAT[0] and d["playing"])
        r = httpx.post(f"{live_server.url}/api/viewer/tabs/{token}", json={"camera": "feet"}, timeout=10)
        assert r.status_code == 200 and r.json()["playing"]
        time.sleep(3)  # the camera moves in
        box = page.locator("iframe#viser").bounding_box()
        clip = {"x": box["x"] + 2, "y": box["y"] + 2, "width": box["width"] - 320, "height": box["height"] - 4}
        judged = []
        for _ in range(8):
            judged += _arrow_offsets(_png_array(page.screenshot(clip=clip, timeout=TIMEOUT_MS)))
            assert _describe(live_server, token)["playing"]
        assert len(judged) >= 3, f"too few arrows seen on their markers to judge: {judged}"
        worst = max(d for _, d, _ in judged)
        pixel = max(p for _, _, p in judged)  # the measurement's resolution: edges are antialiased
        print(f"arrows judged: {len(judged)}, worst {worst:.1f} mm off its marker (1 px = {pixel:.1f} mm)")
        # within 5 mm, up to one pixel of what the screenshot can resolve (an arrow a frame late
        # trailed its foot by 5-10 cm, issue 21)
        assert worst <= 5.0 + pixel, f"an arrow {worst:.1f} mm off its contact point (1 px = {pixel:.1f} mm): {judged}"
    finally:
        ctx.close()


ROUTE = "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2"


def test_a_planned_route_plays_in_the_player_and_its_link_reopens_it(browser, route_library):  # noqa: F811
    """The page's route form plans a route (its pieces and junction jumps shown), the player plays it once
    over its terrain, the URL names it and opens it again in a fresh tab; a bad route is refused naming its leg."""
    from gaitlib.server.run import BackgroundServer

    with BackgroundServer(route_library, viewer=True) as srv:
        ctx, s = _open(browser, srv, viewer=True, viewport=(1280, 900))
        try:
            page = s.page
            page.wait_for_selector("body[data-loaded=true]", timeout=TIMEOUT_MS)
            page.fill("#route-text", "flat:speed=0.5:strides=2;flat:speed=7:strides=2")
            page.click("#route-submit")
            page.locator("#route-error").wait_for(timeout=TIMEOUT_MS)
            assert "leg 1" in page.locator("#route-error").inner_text()
            page.fill("#route-text", ROUTE)
            page.click("#route-submit")
            page.locator("#route-result").wait_for(timeout=TIMEOUT_MS)
            assert "2 legs, 1 transitions" in page.locator("#route-summary").inner_text()
            assert page.locator("#route-legs tbody tr").count() == 3
            assert "Uncertified" in page.locator("#route-warning").inner_text()  # the stand-in transition never walked
            token = _tab(page)
            doc = _wait_label(srv, token, lambda d: d["source"] == {"route": ROUTE})
            assert doc["strides"] == 1 and not doc["error"]
            _player_shows(page, "route of 2 legs")
            assert parse_qs(urlparse(page.url).query)["route"] == [ROUTE]
            link = page.url
        finally:
            ctx.close()
        ctx, s = _open(browser, srv, path=link[len(srv.url):], viewer=True)
        try:
            token = _tab(s.page)
            _wait_label(srv, token, lambda d: d["source"] == {"route": ROUTE})
            assert s.page.locator("#route-text").input_value() == ROUTE
            assert not s.page_errors, s.page_errors
        finally:
            ctx.close()
