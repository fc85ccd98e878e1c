"""The smaller items of issue 22 (item 6): no file-system paths in answers, Allow on 405 and HEAD
on GET routes, repeated parameters refused, OpenAPI as strict as the server, the Host allow-list,
``serve`` host errors, range messages that do not round, and a large sweep that asks for --yes."""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest
from gaitlib.server.guards import allowed_hosts, host_name
from gaitlib.server.ports import bind_error, free_port
from gaitlib.server.run import BackgroundServer

from gaitlib.cli import main
from tests.test_integrity import build, copy, fid, flip_dataset


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build(tmp_path_factory.mktemp("strict") / "lib.h5")


@pytest.fixture(scope="module")
def http(lib):
    with BackgroundServer(lib, allowed_host=["gaits.lab.example"]) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        yield c


def test_a_damaged_gait_is_a_503_that_names_no_path(lib, tmp_path):
    bad = copy(lib, tmp_path / "bad.h5")
    flip_dataset(bad, fid(0.5), "samples/q")
    with BackgroundServer(bad) as s, httpx.Client(base_url=s.url, timeout=30) as c:
        r = c.get(f"/api/gaits/{fid(0.5)}")
        assert r.status_code == 503 and fid(0.5) in r.json()["detail"] and "bad.h5" in r.json()["detail"]
        row = next(g for g in c.get("/api/gaits").json()["gaits"] if g["gait_id"] == fid(0.5))
        q = c.get("/api/query", params={"family": "flat", "speed": 0.5})
        assert q.status_code == 503
        for text in (r.text, row["reason"], q.text):
            assert str(tmp_path) not in text, text


def test_405_says_allow_and_head_is_answered_like_get(http):
    r = http.post("/api/health")
    assert r.status_code == 405 and r.headers["allow"] == "GET, HEAD", r.headers
    assert set(r.json()) == {"detail", "field"} and "POST is not allowed" in r.json()["detail"]
    for path in ("/api/health", f"/api/gaits/{fid(0.5)}", "/api/query?family=flat&speed=0.5", "/"):
        get, head = http.get(path), http.head(path)
        assert head.status_code == get.status_code == 200 and head.content == b"", path
        assert head.headers["content-type"] == get.headers["content-type"]
    assert http.head("/api/gaits/nope").status_code == 404


@pytest.mark.parametrize("query, field", [
    ("family=flat&family=stairs&speed=0.5", "family"),
    ("family=flat&speed=0.5&speed=0.55", "speed"),
])
def test_a_repeated_parameter_is_refused(http, query, field):
    r = http.get(f"/api/query?{query}")
    assert r.status_code == 422 and r.json()["field"] == field and "2 times" in r.json()["detail"], r.text
    r = http.get("/api/gaits?limit=1&limit=2")
    assert r.status_code == 422 and r.json()["field"] == "limit"


def test_openapi_is_as_strict_as_the_server(http):
    from gaitlib.generator.families import FAMILIES

    spec = http.get("/openapi.json").json()
    for path in ("/api/query", "/api/query.csv"):
        params = {p["name"]: p for p in spec["paths"][path]["get"]["parameters"]}
        assert params["family"]["required"] and params["speed"]["required"]
        assert params["family"]["schema"]["enum"] == list(FAMILIES)
        assert (params["rate_hz"]["schema"]["minimum"], params["rate_hz"]["schema"]["maximum"]) == (1, 2000)
    lst = {p["name"]: p["schema"] for p in spec["paths"]["/api/gaits"]["get"]["parameters"]}
    assert "grid" not in lst["sort"]["enum"] and "solve_time_s" in lst["sort"]["enum"]
    assert lst["order"]["enum"] == ["asc", "desc"] and lst["status"]["enum"][0] == "solved"
    for s in lst["sort"]["enum"]:  # every documented value is accepted
        assert http.get("/api/gaits", params={"sort": s}).status_code == 200, s
    assert http.get("/api/gaits", params={"sort": "grid"}).status_code == 422


def test_host_allow_list(http):
    port = http.base_url.port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}", "gaits.lab.example", "LOCALHOST."):
        assert http.get("/api/health", headers={"Host": host}).status_code == 200, host
    r = http.get("/api/health", headers={"Host": f"rebound.attacker.example:{port}"})
    assert r.status_code == 400 and r.json()["field"] == "Host" and "--allowed-host" in r.json()["detail"]
    assert host_name("[::1]:8000") == "::1" and host_name("Example.COM.:80") == "example.com"
    assert allowed_hosts("0.0.0.0", ["a.example"]) == ["localhost", "127.0.0.1", "::1", "a.example"]
    assert allowed_hosts("10.1.2.3") == ["localhost", "127.0.0.1", "::1", "10.1.2.3"]


def test_range_messages_show_the_value_given(http):
    r = http.get("/api/query", params={"family": "flat", "speed": 0.5, "rate_hz": 2000.5})
    assert r.status_code == 422 and "rate_hz = 2000.5 is outside the valid range [1, 2000]" in r.json()["detail"]
    r = http.get("/api/query", params={"family": "flat", "speed": 0.5500001})
    assert "speed = 0.5500001 is outside" in r.json()["detail"], r.text


def test_serve_names_a_bad_host(lib, capsys):
    assert main(["serve", str(lib), "--host", "not_a_host", "--no-viewer"]) == 2
    err = capsys.readouterr().err
    assert "--host 'not_a_host' is not a valid host name" in err and "in use" not in err, err
    assert "not an address of this machine" in bind_error("192.0.2.1", free_port())
    with BackgroundServer(lib) as s:
        assert "is in use" in bind_error("127.0.0.1", s.port)


def test_a_large_sweep_asks_for_yes_and_prints_its_estimate(tmp_path, capsys):
    rises = ", ".join(f"{x:.3f}" for x in np.linspace(-0.05, 0.05, 41))
    speeds = ", ".join(f"{x:.3f}" for x in np.linspace(0.3, 0.8, 51))
    sweep = tmp_path / "big.toml"
    sweep.write_text(f"[families.stairs]\nrise = [{rises}]\nspeed = [{speeds}]\n")
    out = tmp_path / "big.h5"
    t0 = time.monotonic()
    assert main(["build", str(sweep), "--out", str(out), "--workers", "4"]) == 2
    err = capsys.readouterr().err
    assert "2091 gaits (2091 to solve)" in err and "about 4.4 h with 4 worker(s)" in err and "--yes" in err, err
    assert not out.exists() and not (tmp_path / "big.h5.parts").exists() and time.monotonic() - t0 < 60  # no solve started
