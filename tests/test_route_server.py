"""GET /api/plan over real HTTP (uvicorn on a free port) serving ``route_library`` (conftest: real flat
gaits and stand-in transitions): the answer (its shape, the same samples as ``library.route``), and its
errors: a bad route 422 naming the leg, a route the library cannot serve 409 naming what is missing."""

from __future__ import annotations

import httpx
import numpy as np
import pytest
from gaitlib.library.reader import Library
from gaitlib.library.route import plan_route
from gaitlib.server import models as M
from gaitlib.server.run import BackgroundServer

from tests.test_route import ROUTE3, synthetic  # noqa: F401 (a fixture)
from tests.test_server import error_of


@pytest.fixture(scope="module")
def http(route_library):
    with BackgroundServer(route_library) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        yield c


def test_a_plan_is_one_trajectory_with_its_legs_events_and_junctions(http, route_library):
    r = http.get("/api/plan", params={"route": ROUTE3, "allow_uncertified": "true", "rate_hz": 200})
    assert r.status_code == 200, r.text
    doc = M.PlanOut.model_validate(r.json())
    with Library(route_library) as lib:
        direct = plan_route(lib, ROUTE3, 200.0, allow_uncertified=True)
    assert np.allclose(doc.q, direct.q, rtol=0, atol=1e-12) and doc.t == pytest.approx(direct.t.tolist())
    assert [x.kind for x in doc.legs] == ["leg", "transition", "leg", "transition", "leg"]
    assert len(doc.events) == len(doc.touchdowns) == len(doc.stance) - 1 and len(doc.mode) == len(doc.t)
    assert doc.max_dq < 1e-9 and doc.max_dv < 1e-9 and not doc.certified
    assert {u.reason for u in doc.uncertified} == {"not simulated"} and doc.rate_hz == 200
    again = http.get("/api/plan", params={"route": ROUTE3, "allow_uncertified": "true", "rate_hz": 200})
    assert again.content == r.content  # cached per library version


@pytest.mark.parametrize("params, status, field, words", [
    ({}, 422, "route", ["route is required", "strides=N"]),
    ({"route": "flat:speed=0.5:strides=two"}, 422, "route",
     ["leg 0 'flat:speed=0.5:strides=two'", "strides must be a positive integer"]),
    ({"route": "flat:speed=0.5:strides=1;hill:speed=0.5:strides=1"}, 422, "route",
     ["leg 1 'hill:speed=0.5:strides=1'", "unknown family 'hill'", "valid: ['flat', 'stairs']"]),
    ({"route": "flat:speed=0.6:strides=1"}, 422, "route", ["speed = 0.6 is outside the valid range [0.5, 0.55]"]),
    ({"route": ROUTE3}, 409, "allow_uncertified", ["between leg 0", "not simulated", "allow_uncertified=true"]),
    ({"route": "flat:speed=0.52:strides=1;flat:speed=0.55:strides=1", "allow_uncertified": "true"}, 409, "route",
     ["leg 0 'flat:speed=0.52:strides=1' lies between grid points", "transitions between grid gaits only"]),
    ({"route": "flat:speed=0.5:strides=1;stairs:rise=0.03,speed=0.5:strides=1", "allow_uncertified": "true"}, 409,
     "route", ["between leg 0", "and leg 1", "no solved transition from flat-speed0.500 to stairs-rise+0.030-speed0.500",
               "[[transitions]]"]),
    ({"route": "flat:speed=0.5:strides=1", "rate_hz": 5000}, 422, "rate_hz", ["rate_hz = 5000.0 is outside"]),
    ({"route": "flat:speed=0.5:strides=1", "rate_hz": "fast"}, 422, "rate_hz", ["rate_hz"]),
    ({"route": "flat:speed=0.5:strides=1", "rout": "x"}, 422, "rout", ["unknown parameter(s) ['rout']"]),
])
def test_plan_errors_name_the_leg_and_what_is_valid_or_missing(http, params, status, field, words):
    body = error_of(http.get("/api/plan", params=params), status)
    assert body["field"] == field and all(w in body["detail"] for w in words), body


def test_the_plan_route_is_documented_strictly(http):
    op = http.get("/openapi.json").json()["paths"]["/api/plan"]["get"]
    prm = {p["name"]: p for p in op["parameters"]}
    assert prm["route"]["required"] and prm["route"]["schema"]["type"] == "string"
    assert prm["rate_hz"]["schema"]["maximum"] == 2000 and set(op["responses"]) >= {"200", "409", "422", "503"}


def test_the_benchmark_walks_through_stored_usable_transitions(synthetic):  # noqa: F811
    from gaitlib.server.plan_bench import route_through_transitions

    with Library(synthetic) as lib:
        route, usable = route_through_transitions(lib, 4, 1)
        assert usable and route == ";".join(f"flat:speed={s}:strides=1" for s in (0.3, 0.5, 0.3, 0.5))
        assert plan_route(lib, route).certified  # served as it is


@pytest.mark.parametrize("argv, words", [(["--block", "0"], "--block 0 must be an integer >= 1"),
                                         (["--requests", "-1"], "--requests -1 must be"),
                                         (["--against", "/nonexistent/python"], "not an executable file")])
def test_plan_bench_names_a_bad_option(argv, words, capsys, tmp_path):
    from gaitlib.server.plan_bench import main

    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "none.h5"), *argv])
    assert e.value.code == 2 and words in capsys.readouterr().err
