"""The REST server over real HTTP (uvicorn on a free port) against a real small library.

``live_server`` (tests/conftest.py) serves ``real_library``: flat gaits solved at 0.50 and
0.55 m/s and a failed stairs gait.  Every endpoint, its error paths (4xx naming the field
and the valid range, never a 5xx), schemathesis against the OpenAPI schema, and hot
reload of a replaced file under concurrent requests.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import threading
import time

import h5py
import httpx
import numpy as np
import pytest
from gaitlib.library import Library
from gaitlib.server import models as M
from gaitlib.server.run import BackgroundServer

FLAT_A, FLAT_B, STAIRS = "flat-speed0.500", "flat-speed0.550", "stairs-rise+0.030-speed0.500"


@pytest.fixture(scope="module")
def http(live_server):
    with httpx.Client(base_url=live_server.url, timeout=30) as c:
        yield c


def error_of(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, (r.status_code, r.text)
    body = r.json()
    assert set(body) == {"detail", "field"} and body["detail"], body
    return body


# ------------------------------------------------------------------ library, health
def test_health_and_library_coverage(http):
    h = M.HealthOut.model_validate(http.get("/api/health").json())
    assert h.n_gaits == 3 and h.generation == 1 and h.reload_error is None and h.library == "test.h5"
    lib = M.LibraryOut.model_validate(http.get("/api/library").json())
    assert lib.counts == {"solved": 2, "failed": 1, "infeasible": 0, "timeout": 0}
    flat = lib.families["flat"]
    assert [c.status for c in flat.cells] == ["solved", "solved"]
    assert [c.grid for c in flat.cells] == [{"speed": 0.5}, {"speed": 0.55}]
    (cell,) = lib.families["stairs"].cells
    assert cell.status == "failed" and cell.gait_id == STAIRS and "Maximum_Iterations_Exceeded" in cell.reason
    assert len(lib.git_commit) in (7, 40) or lib.git_commit == "unknown"


def test_library_axes_and_query_parameters_come_from_the_family_registry(http):
    from gaitlib.generator import families

    lib = http.get("/api/library").json()
    for name, fam in lib["families"].items():
        for a in fam["axes"]:
            assert a["unit"] == families.family(name).axis_named(a["name"]).unit
    assert lib["families"]["stairs"]["axes"][0] == {"name": "rise", "values": [0.03], "unit": "m"}
    params = {p["name"]: p for p in http.get("/openapi.json").json()["paths"]["/api/query"]["get"]["parameters"]}
    terrain = families.terrain_axes()
    assert [p for p in params if p not in ("check", "polish", "format")] == ["family", "speed", *terrain, "rate_hz", "allow_uncertified"]
    for name, axis in terrain.items():
        assert axis.label() in params[name]["description"]


def test_list_filter_sort_page(http):
    rows = M.GaitListOut.model_validate(http.get("/api/gaits").json())
    assert rows.total == 3 and [g.gait_id for g in rows.gaits] == sorted([FLAT_A, FLAT_B, STAIRS])
    solved = http.get("/api/gaits", params={"status": "solved"}).json()
    assert {g["gait_id"] for g in solved["gaits"]} == {FLAT_A, FLAT_B}
    by_speed = http.get("/api/gaits", params={"family": "flat", "sort": "speed_mps", "order": "desc"}).json()
    assert [g["gait_id"] for g in by_speed["gaits"]] == [FLAT_B, FLAT_A]
    page = http.get("/api/gaits", params={"limit": 1, "offset": 1}).json()
    assert page["total"] == 3 and len(page["gaits"]) == 1
    row = next(g for g in rows.gaits if g.gait_id == FLAT_B)
    assert row.solve_time_s > 0 and row.peak_torque_nm > 0 and row.max_dynamics_residual < 1e-4
    assert row.sim_success is True and abs(row.speed_mps - 0.55) < 1e-6
    assert row.walked is True and row.usable is True
    failed = next(g for g in rows.gaits if g.gait_id == STAIRS)
    assert failed.status == "failed" and failed.sim_success is None and failed.reason
    assert failed.walked is None and failed.usable is False


@pytest.mark.parametrize("params, field, words", [
    ({"family": "hills"}, "family", ["hills", "flat", "stairs"]),
    ({"status": "great"}, "status", ["great", "solved", "timeout"]),
    ({"sort": "colour"}, "sort", ["colour", "solve_time_s"]),
    ({"order": "up"}, "order", ["asc", "desc"]),
    ({"limit": 0}, "limit", ["greater than or equal to 1"]),
    ({"limit": 10**6}, "limit", ["less than or equal to 10000"]),
    ({"offset": -1}, "offset", ["greater than or equal to 0"]),
    ({"limit": "many"}, "limit", ["integer"]),
    ({"famliy": "flat"}, "famliy", ["unknown parameter", "family"]),
])
def test_list_errors(http, params, field, words):
    body = error_of(http.get("/api/gaits", params=params), 422)
    assert body["field"] == field
    for w in words:
        assert w in body["detail"], body


# ------------------------------------------------------------------ one gait
def test_gait_in_full_matches_the_file(http, real_library):
    g = M.GaitOut.model_validate(http.get(f"/api/gaits/{FLAT_B}").json())
    with h5py.File(real_library, "r") as f:
        grp = f[f"gaits/{FLAT_B}"]
        np.testing.assert_array_equal(np.array(g.samples.q), grp["samples/q"][()])
        np.testing.assert_array_equal(np.array(g.knots.forces), grp["knots/forces"][()])
        np.testing.assert_array_equal(np.array(g.knots.virtual), grp["knots/virtual"][()].astype(bool))
    assert len(g.samples.q[0]) == len(g.q_names) == 9 and len(g.samples.u[0]) == len(g.u_names) == 6
    assert np.array(g.samples.forces).shape[1:] == (4, 2) and len(g.force_components) == 2
    assert g.spec["speed"] == 0.55 and g.simulation["success"] is True
    failed = M.GaitOut.model_validate(http.get(f"/api/gaits/{STAIRS}").json())
    with h5py.File(real_library, "r") as f:
        has_samples = "samples" in f[f"gaits/{STAIRS}"]
    assert failed.status == "failed" and "Maximum_Iterations_Exceeded" in failed.reason
    assert (failed.samples is not None) == has_samples


def test_gait_errors(http):
    body = error_of(http.get("/api/gaits/flat-speed9.000"), 404)
    assert "flat-speed9.000" in body["detail"] and "/api/gaits" in body["detail"]
    error_of(http.get(f"/api/gaits/{FLAT_A}/knots"), 404)  # no HDF5 path traversal through the id
    error_of(http.get("/api/gaits/..%2F..%2Fetc%2Fpasswd"), 404)
    error_of(http.get("/api/nowhere"), 404)


def test_gait_csv(http, real_library):
    r = http.get(f"/api/gaits/{FLAT_A}/csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="{FLAT_A}.csv"' in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    with Library(real_library) as lib:
        g = lib.get(FLAT_A)
    assert rows[0][:2] == ["t", "q_base_x"] and "u_left_knee" in rows[0] and rows[0][-1] == "f_right_heel_z"
    assert len(rows) - 1 == len(g.samples.t) and len(rows[0]) == 1 + 9 + 9 + 6 + 8
    np.testing.assert_allclose(np.array(rows[1:], float)[:, 1:10], g.samples.q, rtol=1e-8, atol=1e-9)


# ------------------------------------------------------------------ interpolated queries
def test_query_exact_and_blend(http, real_library):
    with Library(real_library) as lib:
        a, b = lib.get(FLAT_A), lib.get(FLAT_B)
    exact = M.QueryOut.model_validate(http.get("/api/query", params={"family": "flat", "speed": 0.5}).json())
    assert exact.exact and exact.sources[0].gait_id == FLAT_A
    np.testing.assert_array_equal(np.array(exact.q), a.samples.q)
    refused = http.get("/api/query", params={"family": "flat", "speed": 0.525})  # the library is not certified
    body = error_of(refused, 409)
    assert body["field"] == "allow_uncertified" and "not certified" in body["detail"]
    mid = http.get("/api/query", params={"family": "flat", "speed": 0.525, "rate_hz": 50,
                                         "allow_uncertified": "true"}).json()
    assert not mid["certificate"]["passed"] and mid["certificate"]["cells"] == [[0]]
    assert exact.certificate["kind"] == "gait" and exact.certificate["passed"]
    assert not mid["exact"] and [s["weight"] for s in mid["sources"]] == pytest.approx([0.5, 0.5])
    T = 0.5 * (a.duration + b.duration)
    assert mid["duration_s"] == pytest.approx(T) and len(mid["t"]) == int(np.floor(T * 50 + 1e-9)) + 1 + (
        0 if abs(T * 50 - round(T * 50)) < 1e-9 else 1)
    assert np.array(mid["forces"]).shape == (len(mid["t"]), 4, 2)
    assert 0.5 < mid["speed_mps"] < 0.55


def test_query_check_and_csv(http):
    r = http.get("/api/query", params={"family": "flat", "speed": 0.52, "check": "true",
                                       "allow_uncertified": "true"}).json()
    f = r["check"]
    assert f["samples"] == len(r["t"]) and 0 < f["figures"]["residual"]["value"] < 0.5
    assert f["figures"]["swing_force"]["value"] == 0.0  # the blend's swinging foot carries no force
    c = http.get("/api/query.csv", params={"family": "flat", "speed": 0.52, "rate_hz": 200, "allow_uncertified": "true"})
    assert c.status_code == 200 and "attachment" in c.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(c.text)))
    t = np.array([float(x[0]) for x in rows[1:]])
    assert np.allclose(np.diff(t)[:-1], 1 / 200)


@pytest.mark.parametrize("params, status, field, words", [
    ({"speed": 0.5}, 422, "family", ["family is required", "flat"]),
    ({"family": "hills", "speed": 0.5}, 422, "family", ["hills", "valid"]),
    ({"family": "flat"}, 422, "speed", ["required", "[0.5, 0.55]"]),
    ({"family": "flat", "speed": 0.9}, 422, "speed", ["outside", "[0.5, 0.55]"]),
    ({"family": "flat", "speed": "nan"}, 422, "speed", ["finite", "[0.5, 0.55]"]),
    ({"family": "flat", "speed": "inf"}, 422, "speed", ["finite"]),
    ({"family": "flat", "speed": "fast"}, 422, "speed", ["number", "fast"]),
    ({"family": "flat", "speed": 0.5, "rise": 0.03}, 422, "rise", ["unknown parameter", "speed"]),
    ({"family": "flat", "speed": 0.5, "rize": 0.03}, 422, "rize", ["unknown parameter"]),
    ({"family": "flat", "speed": 0.5, "rate_hz": 0}, 422, "rate_hz", ["[1, 2000]"]),
    ({"family": "flat", "speed": 0.5, "rate_hz": 1e9}, 422, "rate_hz", ["[1, 2000]"]),
    ({"family": "flat", "speed": 0.5, "rate_hz": "-inf"}, 422, "rate_hz", ["finite"]),
    ({"family": "stairs", "speed": 0.5}, 422, "rise", ["rise is required", "[0.03, 0.03]"]),
    ({"family": "stairs", "speed": 0.5, "rise": 0.03}, 409, None, [STAIRS, "failed", "Maximum_Iterations_Exceeded"]),
])
def test_query_errors(http, params, status, field, words):
    for path in ("/api/query", "/api/query.csv"):
        body = error_of(http.get(path, params=params), status)
        assert body["field"] == field, body
        for w in words:
            assert w in body["detail"], body


# ------------------------------------------------------------------ a corner that fell
@pytest.fixture(scope="module")
def fallen(real_library, tmp_path_factory):
    """``real_library`` with FLAT_B's simulation figures rewritten as a fall (through the writer),
    served on its own server."""
    import dataclasses

    from gaitlib.library.writer import LibraryWriter

    path = tmp_path_factory.mktemp("fallen") / "fallen.h5"
    with Library(real_library) as lib:
        prov = {k: v for k, v in lib.provenance.items() if k != "schema_version"}
        b = lib.get(FLAT_B)
        with LibraryWriter(path, prov) as w:
            for fam in lib.families():
                w.add_family(fam, [a.to_dict() for a in lib.axes(fam)])
            w.add_from_file(real_library, [FLAT_A, STAIRS])
            fell = dataclasses.replace(b, simulation={**b.simulation, "success": False,
                                                      "failure_reason": "base fell below 0.3 m at t=1.2 s"})
            w.add_gait(FLAT_B, fell, b.samples, "flat", b.grid)
    with BackgroundServer(path) as srv, httpx.Client(base_url=srv.url, timeout=30) as c:
        yield c


def test_a_fallen_corner_is_a_409_unless_allow_uncertified(fallen):
    for path in ("/api/query", "/api/query.csv"):
        for params in ({"family": "flat", "speed": 0.52}, {"family": "flat", "speed": 0.55}):
            body = error_of(fallen.get(path, params=params), 409)
            assert body["field"] == "allow_uncertified", body
            for w in (FLAT_B, "fell", "base fell below 0.3 m"):
                assert w in body["detail"], body
        ok = fallen.get(path, params={"family": "flat", "speed": 0.52, "allow_uncertified": "true"})
        assert ok.status_code == 200, ok.text
    doc = M.QueryOut.model_validate(fallen.get("/api/query", params={"family": "flat", "speed": 0.52,
                                                                      "allow_uncertified": True}).json())
    assert [u.gait_id for u in doc.uncertified] == [FLAT_B] and "base fell" in doc.uncertified[0].reason
    exact = fallen.get("/api/query", params={"family": "flat", "speed": 0.5}).json()  # the walking corner alone
    assert exact["exact"] and exact["uncertified"] == []
    body = error_of(fallen.get("/api/query", params={"family": "flat", "speed": 0.52, "allow_uncertified": "maybe"}),
                    422)
    assert body["field"] == "allow_uncertified" and "maybe" in body["detail"], body


def test_walks_filter_rows_and_coverage_say_what_fell(fallen):
    walks = fallen.get("/api/gaits", params={"walks": "true"}).json()
    assert [g["gait_id"] for g in walks["gaits"]] == [FLAT_A]
    others = fallen.get("/api/gaits", params={"walks": "false"}).json()
    assert sorted(g["gait_id"] for g in others["gaits"]) == sorted([FLAT_B, STAIRS])
    b = next(M.GaitRow.model_validate(g) for g in others["gaits"] if g["gait_id"] == FLAT_B)
    assert b.status == "solved" and b.walked is False and b.usable is False and b.sim_success is False
    body = error_of(fallen.get("/api/gaits", params={"walks": "often"}), 422)
    assert body["field"] == "walks"
    lib = M.LibraryOut.model_validate(fallen.get("/api/library").json())
    flat = lib.families["flat"]
    assert flat.walks.model_dump() == {"walked": 1, "fell": 1, "not_simulated": 0, "usable": 1}
    assert lib.walks.fell == 1 and lib.walks.walked == 1
    cell_a, cell_b = flat.cells
    assert cell_a.walked is True and cell_a.usable and cell_a.sim_reason == ""
    assert cell_b.status == "solved" and cell_b.walked is False and not cell_b.usable
    assert "base fell" in cell_b.sim_reason
    (stairs,) = lib.families["stairs"].cells
    assert stairs.walked is None and not stairs.usable


# ------------------------------------------------------------------ page, viewer, schema
def test_viewer_url_and_docs(http, live_server):
    url = http.get("/api/viewer").json()["url"]
    assert url and url.rstrip("/").endswith(str(live_server.app.state.gaitlib.viewer.port))
    assert httpx.get(url, timeout=10).status_code == 200
    assert http.get("/docs").status_code == 200
    spec = http.get("/openapi.json").json()
    assert {"/api/health", "/api/library", "/api/gaits", "/api/gaits/{gait_id}", "/api/gaits/{gait_id}/csv",
            "/api/query", "/api/query.csv", "/api/viewer"} <= set(spec["paths"])


def test_page_served(http):
    r = http.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]


def test_schemathesis_finds_no_server_error(live_server):
    schemathesis = pytest.importorskip("schemathesis")
    from hypothesis import HealthCheck, given, settings
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        response_schema_conformance,
        status_code_conformance,
    )

    schema = schemathesis.openapi.from_url(f"{live_server.url}/openapi.json")
    failures = []

    def fuzz(op):
        @given(case=op.as_strategy())
        @settings(max_examples=40, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        def run(case):
            r = case.call(base_url=live_server.url)
            if r.status_code >= 500:
                failures.append((op.label, r.status_code, case.as_curl_command()))
            case.validate_response(r, checks=[content_type_conformance, response_schema_conformance,
                                                status_code_conformance])

        run()

    ops = [result.ok() for result in schema.get_all_operations()]
    assert len(ops) >= 8
    for op in ops:
        fuzz(op)
    assert not failures, failures


# ------------------------------------------------------------------ hot reload
def _variant(src, dst, drop: str) -> None:
    """A copy of ``src`` without gait ``drop`` (written beside ``dst`` and renamed over it; its digests
    re-sealed, as the writer would)."""
    from gaitlib.library.integrity import seal

    tmp = dst.with_suffix(".tmp.h5")
    shutil.copy(src, tmp)
    with h5py.File(tmp, "a") as f:
        del f[f"gaits/{drop}"]
        seal(f)
    os.replace(tmp, dst)


def _health_once(url: str, done, timeout: float = 15.0) -> dict:
    """/api/health, polled until ``done(health)`` (a replacement is validated in a worker thread)."""
    deadline = time.monotonic() + timeout
    while True:
        time.sleep(0.1)
        h = httpx.get(f"{url}/api/health").json()
        if done(h) or time.monotonic() > deadline:
            return h


def test_hot_reload_under_concurrent_requests(real_library, tmp_path):
    path = tmp_path / "served.h5"
    shutil.copy(real_library, path)
    full, small = tmp_path / "full.h5", tmp_path / "small.h5"
    shutil.copy(real_library, full)
    _variant(real_library, small, STAIRS)
    errors, counts, stop = [], {"ok": 0}, threading.Event()
    with BackgroundServer(path) as s:
        def client():
            with httpx.Client(base_url=s.url, timeout=30) as c:
                i = 0
                while not stop.is_set():
                    i += 1
                    r = c.get("/api/query", params={"family": "flat", "speed": 0.5 + 0.0001 * (i % 50),
                                                    "allow_uncertified": "true"}) \
                        if i % 2 else c.get("/api/gaits")
                    if r.status_code != 200:
                        errors.append((r.status_code, r.text[:200]))
                    else:
                        counts["ok"] += 1

        threads = [threading.Thread(target=client) for _ in range(8)]
        for t in threads:
            t.start()
        gens = []
        for k in range(6):
            time.sleep(0.3)
            src = small if k % 2 == 0 else full
            tmp = tmp_path / f".swap{k}.h5"
            shutil.copy(src, tmp)
            os.utime(tmp, ns=(time.time_ns(), time.time_ns() + k))  # a distinct mtime even if sizes match
            os.replace(tmp, path)
            h = _health_once(s.url, lambda h, k=k: h["generation"] >= k + 2)  # validated in a worker thread
            gens.append((h["generation"], h["n_gaits"]))
        # a bad file replaces the library: the old one keeps serving and health says why
        (tmp_path / ".bad").write_bytes(b"not a library")
        os.replace(tmp_path / ".bad", path)
        # (while it settles, reload_error says it waits; then why it was refused)
        h = _health_once(s.url, lambda h: "not an HDF5" in (h["reload_error"] or ""))
        stop.set()
        for t in threads:
            t.join()
    assert not errors, errors[:5]
    assert counts["ok"] > 100
    assert [n for _, n in gens] == [2, 3, 2, 3, 2, 3] and [g for g, _ in gens] == list(range(2, 8))
    assert h["generation"] == 7 and h["n_gaits"] == 3 and "not an HDF5 file" in h["reload_error"]


@pytest.fixture
def holder(real_library, tmp_path):
    """A LibraryHolder over a copy of ``real_library`` at ``tmp_path / "lib.h5"``."""
    from gaitlib.server.holder import LibraryHolder

    path = tmp_path / "lib.h5"
    shutil.copy(real_library, path)
    h = LibraryHolder(path)
    yield h
    h.close()


def test_holder_missing_then_restored_file(holder, tmp_path):
    aside = tmp_path / "aside.h5"
    os.replace(holder.path, aside)
    with holder.lease() as v:
        assert v.generation == 1 and len(v.library) == 3  # still serving the open file
    assert "missing" in holder.reload_error
    os.replace(aside, holder.path)  # the same file back: nothing to reload, and no error left
    with holder.lease() as v:
        assert v.generation == 1
    assert holder.reload_error is None


def test_holder_refuses_a_library_with_a_damaged_index(holder, real_library, tmp_path):
    bad = tmp_path / ".bad.h5"
    shutil.copy(real_library, bad)
    with h5py.File(bad, "a") as f:
        del f[f"gaits/{FLAT_A}"].attrs["grid"]  # opens fine; its gait index does not read
    os.replace(bad, holder.path)
    with holder.lease() as v:
        assert v.generation == 1 and v.library.get(FLAT_A).grid == {"speed": 0.5}
    holder.wait_reload()  # the replacement is validated in a worker thread
    assert "gait index" in holder.reload_error


def test_response_cache_is_bounded_in_bytes_and_entries():
    from gaitlib.server.holder import ANSWERS_KEPT, answer_cache

    c = answer_cache()
    c.limit = 1000  # bytes, for the test
    for i in range(10):
        c.put(i, b"x" * 300)
    assert c.usage() == (3, 900) and [k for k, _ in c.items()] == [9, 8, 7]  # most recent first
    assert c.put("big", b"y" * 5000) == b"y" * 5000 and "big" not in c
    c.limit = 10**9
    for i in range(ANSWERS_KEPT + 5):
        c.put(("n", i), b"z")
    assert len(c) == ANSWERS_KEPT and ("n", 0) not in c and ("n", ANSWERS_KEPT + 4) in c


def test_shutdown_waits_for_the_solver_warm_up(real_library):
    """The app's exit stops the polish solvers' warm-up and waits for the build under way: a daemon
    thread still inside CasADi when the interpreter finalizes aborts the process ("pure virtual
    method called"), which a server stopped during its warm-up did."""
    from fastapi.testclient import TestClient
    from gaitlib.server.app import create_app

    with TestClient(create_app(real_library, viewer_port=None), base_url="http://127.0.0.1") as c:
        assert c.get("/api/health").status_code == 200
        warm = [t for t in threading.enumerate() if t.name == "solvers-warm-up"]
        assert len(warm) == 1 and warm[0].is_alive()  # a family's solver takes seconds to build
    assert not warm[0].is_alive()
