"""Polish and check on demand (issue 16 items 3 and 5): a gait solved at the exact query point.

``real_library`` (tests/conftest.py) holds flat gaits at 0.50 and 0.55 m/s (coarse knots,
both walked) and its sweep, so ``polish`` can state the spec of any flat speed between them.
The polished gait is judged here independently of the solver: its speed is the asked one,
its dense residual on Drake's plant is that of a solved gait, and the judge of the blends
finds its stance foot fixed and its swinging foot unloaded.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import httpx
import numpy as np
import pytest
from gaitlib.generator import polish as P
from gaitlib.generator.blend_check import check_answer, judge, terrain_of
from gaitlib.generator.check import trajectory_residual
from gaitlib.library import Library, LibraryError
from gaitlib.library.interpolate import query
from gaitlib.server.errors import ApiError
from gaitlib.server.polish import Solvers
from gaitlib.server.run import BackgroundServer

REPO = Path(__file__).resolve().parents[1]
SPEED = 0.525


def test_knot_blend_of_one_gait_is_its_knots(real_library):
    with Library(real_library) as lib:
        g = lib.get("flat-speed0.500")
        kb = P.knot_blend([(g, 1.0)], P.polish_spec(lib, "flat", {"speed": 0.5}))
    for k in ("q", "v", "vdot", "u", "forces"):
        np.testing.assert_allclose(getattr(kb, k), getattr(g, k), rtol=0, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(kb.t, g.t - g.t[0], atol=1e-12)
    np.testing.assert_array_equal(kb.mode, g.mode)


def test_duals_are_stored_read_back_and_digested(real_library, small_flat, tmp_path):
    result, _ = small_flat
    with Library(real_library) as lib:
        g = lib.get("flat-speed0.500")
        assert lib.get("stairs-rise+0.030-speed0.500").duals is None  # a failed gait stores none
        assert lib.duals_key("stairs-rise+0.030-speed0.500") is None
        assert lib.duals_key("flat-speed0.500") == g.duals["key"]  # the attribute alone (polish.prebuild)
        assert lib.verify()["intact"]
    assert g.duals["key"] == result.duals["key"]
    np.testing.assert_array_equal(g.duals["lam_x"], result.duals["lam_x"])
    np.testing.assert_array_equal(g.duals["lam_g"], result.duals["lam_g"])
    bad = tmp_path / "bad.h5"
    shutil.copy(real_library, bad)
    with h5py.File(bad, "r+") as f:
        ds = f["gaits/flat-speed0.500/duals/lam_g"]
        ds[0] = ds[0] + 1.0  # a valid HDF5 write: only the gait's digest can tell
    for read in (lambda lib: lib.get("flat-speed0.500"), lambda lib: lib.duals_key("flat-speed0.500")):
        with Library(bad) as lib, pytest.raises(LibraryError, match="flat-speed0.500"):
            read(lib)  # the gait's digest is checked before its key is believed


def test_knot_blend_halfway_blends_mode_durations_and_scales_velocities(real_library):
    with Library(real_library) as lib:
        a, b = lib.get("flat-speed0.500"), lib.get("flat-speed0.550")
        kb = P.knot_blend([(a, 0.5), (b, 0.5)], P.polish_spec(lib, "flat", {"speed": SPEED}))
    for m in range(len(a.stance)):
        la, lb, lk = (np.ptp(np.asarray(x.t)[np.asarray(x.mode) == m]) for x in (a, b, kb))
        assert lk == pytest.approx(0.5 * (la + lb), abs=1e-12)
        ia = np.flatnonzero(a.mode == m)
        # velocities: the time derivative of the blended motion, sum w r v with r = T_i / T
        want = 0.5 * (la / lk) * a.v[ia] + 0.5 * (lb / lk) * b.v[ia]
        np.testing.assert_allclose(kb.v[ia], want, atol=1e-12)
    np.testing.assert_allclose(kb.footholds, 0.5 * (a.footholds + b.footholds), atol=1e-12)


@pytest.fixture(scope="module")
def polished(real_library):
    with Library(real_library) as lib:
        out = P.polish(lib, "flat", {}, SPEED, time_limit_s=600)
        return out, terrain_of(lib, out.answer)


def test_polish_solves_at_the_exact_point(polished):
    out, terrain = polished
    a = out.answer
    assert a.method == "polished" and not a.exact and a.certificate.kind == "polished" and a.certificate.passed
    assert out.report["status"] == "solved" and out.report["warm_start"] in ("blend", "flat-speed0.500",
                                                                             "flat-speed0.550")
    assert a.speed == pytest.approx(SPEED, abs=2e-3)  # the spec at 0.525 m/s, not a blend of 0.5 and 0.55
    assert out.report["attempts"][-1]["warm_duals"]  # IPOPT started from the corners' stored multipliers
    res = trajectory_residual(a.q_names, a.u_names, a.q, a.v, a.vdot, a.u, a.forces)
    assert res["max_dynamics_residual"] < 2e-2  # a solved gait on coarse knots, judged densely on Drake's plant
    v = judge(a, terrain)
    assert v["stance_drift"].value < 1e-3 and v["swing_force"].value <= 1.0 and v["penetration"].value > -1e-3


def test_a_program_whose_solve_failed_is_solved_again_from_the_next_start(real_library, small_flat):
    """polish tries its warm starts on one program: a solve stopped by its time limit leaves the
    program to be solved from the next start, one that solved refuses a second solve."""
    from gaitlib.generator.guess import guess_from_result
    from gaitlib.generator.robot import default_robot
    from gaitlib.generator.solve import solve
    from gaitlib.generator.transcription import Dircon, SolveTimeLimit

    with Library(real_library) as lib:
        spec = P.polish_spec(lib, "flat", {"speed": SPEED})
    d = Dircon(spec, default_robot())
    guess = guess_from_result(d, small_flat[0], predict=True)
    with pytest.raises(SolveTimeLimit):
        solve(spec, guess=guess, program=d, time_limit_s=1e-6)
    assert not d.solved and d.solves == 1
    res = solve(spec, guess=guess, program=d, time_limit_s=600)
    assert res.status == "solved" and d.solved and d.solves == 2, res.reason
    assert res.solver["iterations"] > 0 and d.evaluations.expired is False
    with pytest.raises(ValueError, match="solved already"):
        solve(spec, guess=guess, program=d)


def test_polish_at_a_usable_grid_point_is_its_gait(real_library):
    with Library(real_library) as lib:
        out = P.polish(lib, "flat", {}, 0.5)
        g = lib.get("flat-speed0.500")
    assert out.answer.method == "samples" and out.answer.exact and out.report["attempts"] == []
    np.testing.assert_array_equal(out.answer.q, g.samples.q)


def test_polish_that_finds_nothing_names_every_attempt(real_library):
    with Library(real_library) as lib, pytest.raises(P.PolishError) as e:
        P.polish(lib, "flat", {}, SPEED, time_limit_s=0.5)
    assert "from blend: not tried (the time limit was spent)" in str(e.value)
    assert [a["warm_start"] for a in e.value.attempts] == ["blend"]


def test_solvers_without_the_solve_extra_answer_409():
    s = Solvers()
    s.unavailable = "this server is installed without the solve extra (pydrake is missing): pip install 'gaitlib[solve]'"
    s.ready.set()
    for what in ("polish", "check"):
        with pytest.raises(ApiError) as e:
            asyncio.run(s.ensure(what))
        assert e.value.status == 409 and e.value.field == what and "gaitlib[solve]" in e.value.detail


@pytest.fixture(scope="module")
def polish_server(real_library, polished):
    with BackgroundServer(real_library, warm_solvers=True) as srv, httpx.Client(base_url=srv.url, timeout=600) as c:
        yield srv, c


def test_rest_polish_check_and_cache(polish_server, monkeypatch):
    srv, http = polish_server
    solvers = srv.app.state.gaitlib.solvers
    assert solvers.ready.wait(120) and solvers.unavailable is None
    for _ in range(600):  # the warm-up builds each family's solver in the background
        if len(solvers.built) == 2:
            break
        time.sleep(0.5)
    assert all(isinstance(solvers.built[f], float) for f in ("flat", "stairs")), solvers.built  # built at start
    params = {"family": "flat", "speed": SPEED, "polish": "true"}
    r = http.get("/api/query", params=params)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["method"] == "polished" and doc["polish"]["status"] == "solved"
    assert doc["certificate"] == {"kind": "polished", "passed": True, "failures": []}
    assert doc["speed_mps"] == pytest.approx(SPEED, abs=2e-3)
    assert http.get("/api/query", params=params).content == r.content  # cached for this library version
    checked = http.get("/api/query", params={**params, "check": "true"}).json()
    assert checked["check"]["samples"] == len(checked["t"]) and checked["check"]["figures"]["swing_force"]["value"] <= 1
    monkeypatch.setattr(P, "DEFAULT_TIME_LIMIT_S", 0.5)
    e = http.get("/api/query", params={"family": "flat", "speed": 0.51, "polish": "true"})
    assert e.status_code == 409 and e.json()["field"] == "polish" and "not tried" in e.json()["detail"]


def test_rest_check_and_bad_values(polish_server, real_library):
    _, http = polish_server
    r = http.get("/api/query", params={"family": "flat", "speed": 0.5, "check": "true"}).json()
    assert r["exact"] and set(r["check"]) == {"passed", "failures", "samples", "figures"}
    assert r["check"]["figures"]["stance_drift"]["value"] < 1e-3
    with Library(real_library) as lib:  # the one check of an answer, which the CLI's --check reports too
        b = query(lib, "flat", {}, 0.5)
        assert r["check"] == json.loads(json.dumps(check_answer(b, terrain_of(lib, b))))
    for name in ("check", "polish"):
        b = http.get("/api/query", params={"family": "flat", "speed": 0.5, name: "maybe"})
        assert b.status_code == 422 and b.json()["field"] == name, b.text


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "gaitlib", *args], capture_output=True, text=True, env=env, timeout=600)


def test_cli_polish_errors(real_library):
    r = _cli("query", str(real_library), "--family", "flat", "--speed", str(SPEED), "--polish", "--time-limit", "0")
    assert r.returncode == 2 and "--time-limit" in r.stderr and "Traceback" not in r.stderr
    r = _cli("query", str(real_library), "--family", "flat", "--speed", str(SPEED), "--polish", "--time-limit", "0.5")
    assert r.returncode == 1 and "polish found no checked solution" in r.stderr and "Traceback" not in r.stderr
    r = _cli("query", str(real_library), "--family", "flat", "--speed", "0.5", "--polish", "--check", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["method"] == "samples" and out["polish"]["attempts"] == []
    assert out["check"]["figures"]["stance_drift"]["value"] < 1e-3 and out["check"]["samples"] == out["samples"]


def test_polish_bench_runs_and_names_bad_input(real_library, polished, capsys):
    from gaitlib.generator import polish_bench

    assert polish_bench.main([str(real_library), "--points", "2", "--family", "flat", "--seed", "3"]) == 0
    table = capsys.readouterr().out
    assert "| flat | 2 | 2 | " in table  # both points polished (the judge's count follows)
    for args, words in ((["--points", "0"], "--points = 0"), (["--family", "nope"], "'nope' is not in the library")):
        with pytest.raises(SystemExit) as e:
            polish_bench.main([str(real_library), *args])
        assert e.value.code == 2 and words in capsys.readouterr().err
