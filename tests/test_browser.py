"""The browser page in a real headless Chromium (Debian's /usr/bin/chromium) driven by Playwright.

Against ``live_server`` (tests/conftest.py: uvicorn + viser in a background thread
serving ``real_library``).  Checks that the page loads with no console errors and no
request leaving 127.0.0.1, that coverage, the gait table (sorting, filters) and the
query form (plots, CSV link, the server's error messages) show what the API says, that
a hot reload (a new ``generation`` in /api/health) reloads the data, and that the viser
viewer inside the page's iframe connects and plays.  Never downloads a browser.
"""

from __future__ import annotations

import io
import math
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import httpx
import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists() and shutil.which("chromium") is None:
    pytest.skip("no Chromium at /usr/bin/chromium (apt-get install chromium); browser tests skipped",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (pip install playwright)")

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
LOCAL_HOSTS = {"127.0.0.1", "localhost"}  # the page puts its player under the other loopback name (web/viewer.js)
TIMEOUT_MS = 20_000
VIEWER_TIMEOUT_MS = 60_000  # a viser client in software WebGL on a shared, loaded machine


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM if CHROMIUM.exists() else shutil.which("chromium")),
                              args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def api(live_server):
    """What the server says, read directly over HTTP (the page must show the same)."""
    with httpx.Client(base_url=live_server.url, timeout=30) as c:
        lib = c.get("/api/library").json()
        gaits = c.get("/api/gaits", params={"limit": 10000}).json()
        viewer = c.get("/api/viewer").json()
    return {"library": lib, "gaits": gaits, "viewer": viewer}


@dataclass
class Session:
    page: object
    requests: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)


def _open(browser, live_server, path: str = "/", viewer: bool = False,
          viewport: tuple[int, int] = (1280, 900)) -> tuple[object, Session]:
    ctx = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]})
    page = ctx.new_page()
    s = Session(page)
    ctx.on("request", lambda r: s.requests.append(r.url))
    page.on("websocket", lambda ws: s.requests.append(ws.url))
    page.on("requestfailed", lambda r: s.failed.append(f"{r.url}: {r.failure}"))
    page.on("console", lambda m: s.console_errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: s.page_errors.append(str(e)))
    if not viewer:  # keep the WebGL viewer out of the tests that do not look at it (CPU)
        vurl = live_server.viewer_url
        if vurl:
            host = urlparse(vurl)
            ctx.route(f"{host.scheme}://*:{host.port}/**",  # under either loopback name
                      lambda route: route.fulfill(status=200, content_type="text/html", body="<p>viewer</p>"))
    page.goto(live_server.url + path)
    page.wait_for_selector("body[data-loaded=true]", timeout=TIMEOUT_MS)
    return ctx, s


@pytest.fixture
def session(browser, live_server):
    ctx, s = _open(browser, live_server)
    yield s
    ctx.close()


def _fmt_axis(name: str, v: float) -> str:
    s = f"{v:.3f}"
    return "+" + s if name != "speed" and v > 0 else s


def _non_solved_cells(lib: dict) -> list[tuple[str, dict]]:
    return [(name, c) for name, fam in lib["families"].items() for c in fam["cells"]
            if c["status"] not in ("solved", "missing")]


# ---------------------------------------------------------------------- tests
def test_page_loads_locally_without_errors(browser, live_server, api):
    ctx, s = _open(browser, live_server, viewer=True)
    try:
        page = s.page
        page.wait_for_selector("#gaits-table tbody tr", timeout=TIMEOUT_MS)
        # the viewer's own page and its websocket are part of the load
        if api["viewer"]["url"]:
            page.locator("iframe#viser").scroll_into_view_if_needed()  # viser's client connects once it draws
            page.frame_locator("iframe#viser").get_by_text("Playing:").first.wait_for(timeout=VIEWER_TIMEOUT_MS)
        page.wait_for_timeout(500)
        assert s.requests, "no request recorded"
        outside = [u for u in s.requests if urlparse(u).scheme not in ("data", "blob", "about")
                   and urlparse(u).hostname not in LOCAL_HOSTS]
        assert not outside, f"requests left 127.0.0.1: {outside}"
        for needed in ("/static/app.js", "/static/style.css", "/static/vendor/uPlot.iife.min.js", "/api/library",
                       "/api/gaits", "/api/health", "/api/viewer"):
            assert any(urlparse(u).path == needed for u in s.requests), f"{needed} was not requested"
        assert not s.failed, f"failed requests: {s.failed}"
        assert not s.page_errors, f"uncaught errors: {s.page_errors}"
        assert not s.console_errors, f"console errors: {s.console_errors}"
        assert page.locator("#load-error").is_hidden()

        lib = api["library"]
        assert page.locator("#lib-name").text_content() == lib["library"]
        header = page.locator("header").inner_text()
        assert lib["generator_version"] in header and lib["git_commit"][:10] in header
        for status, n in lib["counts"].items():
            assert page.locator(f"#counts .count[data-status={status}]").text_content() == f"{n} {status}"
        assert page.locator("#health").get_attribute("data-state") == "ok"
        assert "generation" in page.locator("#health-text").text_content()
    finally:
        ctx.close()


def test_coverage_shows_every_grid_point(session, api):
    page = session.page
    lib = api["library"]
    assert lib["families"], "the library has no families"
    for name, fam in lib["families"].items():
        cells = page.locator(f"#coverage-{name} td.cell")
        assert cells.count() == len(fam["cells"]), name
        shown = {}
        for i in range(cells.count()):
            c = cells.nth(i)
            shown[c.get_attribute("data-index")] = (c.get_attribute("data-status"), c.get_attribute("data-gait-id"),
                                                    c.get_attribute("title"))
        for cell in fam["cells"]:
            status, gait_id, title = shown[",".join(str(i) for i in cell["index"])]
            assert status == cell["status"]
            assert gait_id == (cell["gait_id"] or "")
            assert f"status: {cell['status']}" in title
            for axis, v in cell["grid"].items():
                assert f"{axis}={_fmt_axis(axis, v)}" in title
            if cell["gait_id"]:
                assert cell["gait_id"] in title
        # one row per combination of the terrain axes; columns = speed values
        n_rows = math.prod(len(a["values"]) for a in fam["axes"] if a["name"] != "speed")
        assert page.locator(f"#coverage-{name} tbody tr").count() == n_rows
        speed = next(a for a in fam["axes"] if a["name"] == "speed")
        assert page.locator(f"#coverage-{name} caption").text_content() == f"speed ({speed['unit']})"  # the API's unit
    legend = page.locator("#legend").inner_text()
    for s in ("solved", "failed", "infeasible", "timeout", "missing"):
        assert s in legend

    bad = _non_solved_cells(lib)
    assert bad, "the test library should hold a gait that failed (with a reason)"
    with_reason = [(n, c) for n, c in bad if c["reason"]]
    assert with_reason, f"no failed cell has a reason: {bad}"
    for name, cell in with_reason:
        td = page.locator(f"#coverage-{name} td.cell[data-index='{','.join(map(str, cell['index']))}']")
        assert f"reason: {cell['reason']}" in td.get_attribute("title")
        assert "clickable" not in td.get_attribute("class")


def test_clicking_a_solved_cell_queries_it(session, api):
    page = session.page
    name, cell = next((n, c) for n, f in api["library"]["families"].items() for c in f["cells"]
                      if c["status"] == "solved")
    page.locator(f"#coverage-{name} td.cell[data-gait-id='{cell['gait_id']}']").click()
    page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
    assert page.locator("#q-family").input_value() == name
    for axis, v in cell["grid"].items():
        assert float(page.locator(f"#q-axis-{axis}").input_value()) == pytest.approx(v)
    summary = page.locator("#query-summary").inner_text()
    assert "exact" in summary and cell["gait_id"] in summary
    assert page.locator(f"#gaits-table tbody tr.selected[data-gait-id='{cell['gait_id']}']").count() == 1


def test_table_lists_every_gait_and_sorts(session, api):
    page = session.page
    rows = api["gaits"]["gaits"]
    assert api["gaits"]["total"] == len(rows) == api["library"]["n_gaits"]
    body = page.locator("#gaits-table tbody tr")
    assert body.count() == len(rows)
    ids = [body.nth(i).get_attribute("data-gait-id") for i in range(body.count())]
    assert ids == sorted(r["gait_id"] for r in rows)  # default: by gait id
    assert "(" + str(len(rows)) + ")" in page.locator("#gaits-count").text_content()

    by_id = {r["gait_id"]: r for r in rows}
    for gid in ids:
        r = by_id[gid]
        tr = page.locator(f"#gaits-table tbody tr[data-gait-id='{gid}']")
        assert tr.locator("td.col-status").inner_text() == r["status"]
        assert tr.locator("td.col-family").inner_text() == r["family"]
        res = tr.locator("td.col-max_dynamics_residual").inner_text()
        if r["max_dynamics_residual"] is None:
            assert res == "\u2013"
        else:
            assert re.fullmatch(r"\d\.\d\de[-+]\d+", res), res
            assert float(res) == pytest.approx(r["max_dynamics_residual"], rel=1e-2)
        if r["reason"]:
            assert tr.locator("td.col-reason").inner_text() == r["reason"]  # as text, escaped
        sim = tr.locator("td.col-sim_success span")
        if r["sim_success"] is True:
            assert sim.inner_text() == "walked"
        elif r["sim_success"] is False:
            assert sim.inner_text() == f"fell ({r['sim_reason'] or 'no reason given'})"
            assert (r["sim_reason"] or "") in sim.get_attribute("title")

    def column(key: str) -> list[float | None]:
        cells = page.locator(f"#gaits-table tbody td.col-{key}")
        return [None if (v := cells.nth(i).get_attribute("data-value")) is None else float(v)
                for i in range(cells.count())]

    for key in ("iterations", "solve_time_s"):
        head = page.locator(f"#gaits-table thead th[data-key={key}]")
        head.click()
        assert page.locator(f"#gaits-table thead th[data-key={key}]").get_attribute("aria-sort") == "ascending"
        values = column(key)
        present = [v for v in values if v is not None]
        assert len(present) >= 2, f"too few values of {key} to check sorting"
        assert present == sorted(present), f"{key} ascending: {values}"  # numeric, not lexical
        assert values[:len(present)] == present  # missing values last
        page.locator(f"#gaits-table thead th[data-key={key}]").click()
        assert page.locator(f"#gaits-table thead th[data-key={key}]").get_attribute("aria-sort") == "descending"
        values = column(key)
        present = [v for v in values if v is not None]
        assert present == sorted(present, reverse=True), f"{key} descending: {values}"
        assert values[:len(present)] == present

    # filters
    statuses = sorted({r["status"] for r in rows})
    for st in statuses:
        page.select_option("#filter-status", st)
        shown = page.locator("#gaits-table tbody tr")
        assert shown.count() == sum(r["status"] == st for r in rows)
        assert all(shown.nth(i).get_attribute("data-status") == st for i in range(shown.count()))
    page.select_option("#filter-status", "")
    fam = rows[0]["family"]
    page.select_option("#filter-family", fam)
    assert page.locator("#gaits-table tbody tr").count() == sum(r["family"] == fam for r in rows)


def _blend_point(lib: dict) -> tuple[str, dict, list[str]]:
    """A point halfway between two solved neighbours on the speed axis (the others on a grid value)."""
    for name, fam in sorted(lib["families"].items()):
        axes = [a["name"] for a in fam["axes"]]
        k = axes.index("speed")
        by_index = {tuple(c["index"]): c for c in fam["cells"]}
        for idx, c in sorted(by_index.items()):
            nxt = by_index.get(idx[:k] + (idx[k] + 1,) + idx[k + 1:])
            if c["status"] == "solved" and nxt is not None and nxt["status"] == "solved":
                point = dict(c["grid"])
                point["speed"] = round((c["grid"]["speed"] + nxt["grid"]["speed"]) / 2, 6)
                return name, point, [c["gait_id"], nxt["gait_id"]]
    pytest.skip("no two solved neighbours on a speed axis to blend")


def _fill_query(page, family: str, point: dict, rate: str = "100", allow_uncertified: bool = True) -> None:
    """Ask the page's query form; the test library is not certified, so blends between its grid
    points need the "allow uncertified" box (ticked unless told otherwise)."""
    page.select_option("#q-family", family)
    for axis, v in point.items():
        page.fill(f"#q-axis-{axis}", str(v))
    page.fill("#q-rate", rate)
    page.set_checked("#q-allow-uncertified", allow_uncertified)
    page.click("#q-submit")


def test_query_draws_plots_and_links_the_csv(session, api, live_server):
    page = session.page
    family, point, sources = _blend_point(api["library"])
    _fill_query(page, family, point, rate="50")
    page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
    assert page.locator("#query-plot .uplot").count() == 2  # angles and torques
    assert page.locator("#query-error").is_hidden()
    summary = page.locator("#query-summary").inner_text()
    assert "blend" in summary
    for gid in sources:
        assert gid in summary
    assert page.locator("#query-summary .sources li").count() == 2
    # the valid ranges are shown next to the inputs
    axes = {a["name"]: a["values"] for a in api["library"]["families"][family]["axes"]}
    lo, hi = min(axes["speed"]), max(axes["speed"])
    assert f"m/s [{lo:.3f}, {hi:.3f}]" in page.locator("#q-axes").inner_text()  # the unit from /api/library
    assert float(page.locator("#q-axis-speed").get_attribute("max")) == pytest.approx(hi)

    href = page.locator("#csv-link").get_attribute("href")
    u = urlparse(href)
    assert u.path == "/api/query.csv"
    q = {k: v[0] for k, v in parse_qs(u.query).items()}
    assert q["family"] == family and float(q["rate_hz"]) == 50
    for axis, v in point.items():
        assert float(q[axis]) == pytest.approx(v)
    r = page.request.get(live_server.url + href)
    assert r.status == 200 and r.headers["content-type"].startswith("text/csv")
    lines = r.text().splitlines()
    assert lines[0].startswith("t,")
    with httpx.Client(base_url=live_server.url, timeout=30) as c:
        n = len(c.get("/api/query", params=q).json()["t"])
    assert len(lines) == n + 1


def test_bad_query_shows_the_server_message(session, api, live_server):
    page = session.page
    family, fam = next(iter(sorted(api["library"]["families"].items())))
    point = {a["name"]: a["values"][0] for a in fam["axes"]}
    point["speed"] = max(next(a["values"] for a in fam["axes"] if a["name"] == "speed")) + 1.0
    with httpx.Client(base_url=live_server.url, timeout=30) as c:
        r = c.get("/api/query", params={"family": family, **point, "rate_hz": 100})
    assert r.status_code == 422
    detail = r.json()["detail"]
    _fill_query(page, family, point)
    box = page.locator("#query-error")
    box.wait_for(state="visible", timeout=TIMEOUT_MS)
    assert detail[0].upper() + detail[1:] in box.inner_text() and box.get_attribute("data-status") == "422"
    assert "422" not in box.inner_text() and box.get_attribute("data-field") == "speed"  # plain words, at the field
    assert detail[0].upper() + detail[1:] in page.locator("#q-axis-speed").locator("xpath=..").locator(".field-error").inner_text()
    assert page.locator("#query-plot canvas").count() == 0

    # a query at a grid point that did not solve: 409 naming the gait
    bad = _non_solved_cells(api["library"])
    if bad:
        name, cell = bad[0]
        _fill_query(page, name, cell["grid"])
        page.wait_for_function("document.querySelector('#query-error').dataset.status === '409'", timeout=TIMEOUT_MS)
        assert cell["gait_id"] in box.inner_text()


def test_a_gait_that_solved_but_fell_is_not_green(browser, live_server, api):
    """The API answers (routed in the browser) with one solved gait that fell: its cell, badge and
    sim column say so, never in the solved green; a blend that used it is flagged."""
    name, cell = next((n, c) for n, f in api["library"]["families"].items() for c in f["cells"]
                      if c["status"] == "solved")
    why = "left toe struck a riser at t=0.31 s"
    fell = {"walked": False, "usable": False}
    slide = "centre: stance foot slides 3.1 cm (limit 1 mm)"
    asked = []

    def library(route):
        doc = route.fetch().json()
        for c in doc["families"][name]["cells"]:
            if c["gait_id"] == cell["gait_id"]:
                c.update(fell, sim_reason=why)
        fam = doc["families"][name]
        n_cells = max(len(next(a for a in fam["axes"] if a["name"] == "speed")["values"]) - 1, 1)
        fam["certificates"] = [{"kind": "cell", "cell": [i], "passed": i > 0, "failures": [] if i else [slide],
                                "checks": [], "walked": True, "walk_reason": ""} for i in range(n_cells)]
        route.fulfill(json=doc)

    def gaits(route):
        doc = route.fetch().json()
        for r in doc["gaits"]:
            if r["gait_id"] == cell["gait_id"]:
                r.update(fell, sim_success=False, sim_reason=why)
        route.fulfill(json=doc)

    def query(route):
        asked.append(route.request.url)
        doc = route.fetch().json()
        doc["uncertified"] = [{"gait_id": cell["gait_id"], "reason": f"fell: {why}"}]
        doc["certificate"] = {"kind": "answer", "passed": False, "failures": [f"cell [0]: {slide}"], "cells": [[0]]}
        route.fulfill(json=doc)

    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    try:
        ctx.route("**/api/library", library)
        ctx.route("**/api/gaits?*", gaits)
        ctx.route("**/api/query?*", query)
        port = urlparse(live_server.viewer_url).port
        ctx.route(f"http://*:{port}/**", lambda r: r.fulfill(status=200, content_type="text/html", body=""))
        page = ctx.new_page()
        page.goto(live_server.url + "/")
        page.wait_for_selector("body[data-loaded=true]", timeout=TIMEOUT_MS)
        green = page.evaluate("getComputedStyle(document.documentElement).getPropertyValue('--solved').trim()")
        td = page.locator(f"#coverage-{name} td.cell[data-gait-id='{cell['gait_id']}']")
        badge = page.locator(f"#gaits-table tbody tr[data-gait-id='{cell['gait_id']}'] td.col-status .badge")
        colour = "e => getComputedStyle(e).getPropertyValue('--c').trim()"
        assert td.get_attribute("data-walk") == "fell" and f"simulation: fell ({why})" in td.get_attribute("title")
        assert td.evaluate(colour) != green and badge.evaluate(colour) != green and badge.inner_text() == "solved"
        sim = page.locator(f"#gaits-table tbody tr[data-gait-id='{cell['gait_id']}'] td.col-sim_success")
        assert sim.inner_text() == f"fell ({why})"
        walked = page.locator("#coverage td.cell[data-walk='walked']")
        assert walked.count() and walked.first.evaluate(colour) == green  # the others stay green
        row = page.locator(f"#gaits-table tbody tr[data-gait-id='{cell['gait_id']}']")
        assert row.get_attribute("data-usable") == "false" and row.locator("td.col-usable").inner_text() == "no"
        assert row.locator("td.col-reason").inner_text() == f"fell in simulation: {why}"
        assert td.get_attribute("data-usable") == "false" and f"not usable: fell in simulation: {why}" in td.get_attribute(
            "title")
        # the cell certificates under the grid: one failed (what, where), the others passed
        failed = page.locator(f"#coverage-{name} .cert[data-cert='failed']")
        assert failed.count() == 1 and slide in failed.get_attribute("title") and failed.inner_text().startswith("\u2717")
        assert page.locator(f"#coverage-{name} .cert").count() == page.locator(
            f"#coverage-{name} .cert[data-cert='passed']").count() + 1
        td.click()
        page.wait_for_selector("#query-warning:not([hidden])", timeout=TIMEOUT_MS)
        warning = page.locator("#query-warning").inner_text()
        assert cell["gait_id"] in warning and slide in warning and "Uncertified" in warning
        assert page.locator(f"#query-summary li.uncertified[data-gait-id='{cell['gait_id']}']").count() == 1
        assert page.locator("#query-summary .badge[data-passed='false']").inner_text().startswith("not certified")
        assert asked and all(parse_qs(urlparse(u).query)["allow_uncertified"] == ["true"] for u in asked)
        page.wait_for_selector("#query-plot canvas", timeout=TIMEOUT_MS)
        assert "\u26a0 uncertified" in page.locator("#query-plot").inner_text()
    finally:
        ctx.close()


def test_hot_reload_refetches_the_library(browser, live_server):
    """A new generation in /api/health (the file was replaced) makes the page reload its data."""
    ctx, s = _open(browser, live_server, path="/?poll=0.3")
    try:
        page = s.page
        bump = {"on": False}

        def health(route):
            resp = route.fetch()
            body = resp.json()
            if bump["on"]:
                body["generation"] += 1
            route.fulfill(response=resp, json=body)

        page.route("**/api/health", health)
        page.wait_for_selector("body[data-generation]", timeout=TIMEOUT_MS)
        gen = int(page.locator("body").get_attribute("data-generation"))
        n_lib = sum(urlparse(u).path == "/api/library" for u in s.requests)
        bump["on"] = True
        page.wait_for_function(f"document.body.dataset.generation === '{gen + 1}'", timeout=TIMEOUT_MS)
        assert sum(urlparse(u).path == "/api/library" for u in s.requests) > n_lib
        assert page.locator("#gaits-table tbody tr").count() > 0
        assert not s.console_errors and not s.page_errors
    finally:
        ctx.close()


def _png_array(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=float)


def test_viewer_iframe_connects_and_plays(browser, live_server, api):
    url = api["viewer"]["url"]
    if url is None:
        pytest.fail("the live server runs without the viewer: /api/viewer url is null")
    # a smaller window: software WebGL shares the page's renderer thread, so fewer pixels = faster calls
    ctx, s = _open(browser, live_server, viewer=True, viewport=(900, 700))
    try:
        page = s.page
        frame_el = page.locator("iframe#viser")
        assert frame_el.is_visible()
        player = url.replace("//127.0.0.1:", "//localhost:")  # its own site, so its own renderer process
        src = frame_el.get_attribute("src")
        assert src.startswith(player + "?websocket=ws://localhost:")  # with the tab's token
        # headless Chromium without a GPU draws WebGL in software: half resolution, and no shadow maps
        assert src.endswith(f"/tab/{page.locator('body').get_attribute('data-tab')}/software&fixedDpr=0.5"), src
        assert urlparse(url).hostname in LOCAL_HOSTS
        frame = page.frame_locator("iframe#viser")
        frame_el.scroll_into_view_if_needed()
        frame.locator("canvas").first.wait_for(timeout=TIMEOUT_MS)
        frame.get_by_text("Playing:").first.wait_for(timeout=VIEWER_TIMEOUT_MS)
        # a page screenshot clipped to the iframe (the canvas fills it) is much faster than an element one
        box = frame_el.bounding_box()
        assert box and box["width"] > 200 and box["height"] > 200, box
        box = {"x": box["x"] + 2, "y": box["y"] + 2, "width": box["width"] - 4, "height": box["height"] - 4}
        time.sleep(5)  # the scene fades in

        def shot() -> np.ndarray:
            img = _png_array(page.screenshot(clip=box, timeout=TIMEOUT_MS))
            h, w = img.shape[:2]
            return img[int(0.3 * h):, :max(w // 2, w - 360)]  # the 3D scene: below viser's notice, left of its panel

        a = shot()
        time.sleep(1.0)
        b = shot()
        assert a.shape == b.shape
        assert a.std() > 5.0, f"the viewer canvas looks blank (pixel std {a.std():.2f})"
        changed = (np.abs(a - b).max(axis=2) > 20).mean()
        assert changed > 1e-3, f"the 3D scene did not change in 1 s ({changed:.1e} of pixels): is the gait playing?"
        outside = [u for u in s.requests if urlparse(u).scheme not in ("data", "blob", "about")
                   and urlparse(u).hostname not in LOCAL_HOSTS]
        assert not outside, outside
        assert not s.page_errors, s.page_errors
    finally:
        ctx.close()


def test_without_viewer_the_player_is_hidden(browser, real_library):
    """A server started without viser (--no-viewer): the iframe is hidden and a note says why."""
    from gaitlib.server.run import BackgroundServer

    with BackgroundServer(real_library, viewer=False) as srv:
        assert httpx.get(srv.url + "/api/viewer").json()["url"] is None
        ctx, s = _open(browser, srv)
        try:
            page = s.page
            assert page.locator("iframe#viser").is_hidden()
            assert page.locator("iframe#viser").get_attribute("src") is None
            note = page.locator("#viewer-note")
            assert note.is_visible() and "not running" in note.inner_text()
            assert not s.console_errors and not s.page_errors
        finally:
            ctx.close()
