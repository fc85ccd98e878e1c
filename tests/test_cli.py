"""The gaitlib command end to end: solve, simulate, and named errors for bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

REPO = Path(__file__).resolve().parent.parent


def run(*args, timeout=300):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "gaitlib", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.parametrize(
    "args, words",
    [
        (["solve", "--experiment", "nope"], ["--experiment", "flat", "piles"]),
        (["solve", "--speed", "5"], ["speed", "[0.05, 2]"]),
        (["solve", "--speed", "nan"], ["speed", "finite"]),
        (["solve", "--terrain", "piles", "--pile-length", "0.1"], ["piles.length", "foot"]),
        (["solve", "--terrain", "piles", "--gap", "-0.1"], ["piles.gap", "[0, 0.5]"]),
        (["solve", "--terrain", "stairs", "--rise", "0.5"], ["stairs.rise", "[-0.15, 0.15]"]),
        (["solve", "--knots", "10,20"], ["--knots", "3"]),
        (["solve", "--knots", "2,20,10"], ["knots[0]", "[3, 100]"]),
        (["solve", "--duration", "1.0,0.5"], ["duration", "min"]),
        (["solve", "--rate", "0"], ["--rate", "[1, 10000]"]),
        (["simulate", "/nonexistent.h5"], ["GAIT_FILE", "does not exist"]),
        (["simulate", str(REPO / "README.md")], ["GAIT_FILE"]),
        (["serve", "/nonexistent.h5"], ["LIB", "does not exist"]),
        (["serve", str(REPO / "README.md")], ["LIB", "not an HDF5 file"]),
        (["serve", str(REPO / "README.md"), "--port", "70000"], ["--port", "[1, 65535]"]),
        (["serve", str(REPO / "README.md"), "--port", "9000", "--viser-port", "9000"], ["--viser-port", "different"]),
    ],
)
def test_bad_input_is_named(args, words):
    p = run(*args)
    assert p.returncode == 2, p.stderr
    for w in words:
        assert w in p.stderr, (w, p.stderr)
    assert "Traceback" not in p.stderr


def test_failed_solve_leaves_no_file(tmp_path):
    out = tmp_path / "g.h5"
    p = run("solve", "--experiment", "flat", "--knots", "4,6,4", "--max-iterations", "1", "--out", str(out), "--json")
    assert p.returncode == 1, p.stdout + p.stderr
    summary = json.loads(p.stdout)
    assert summary["status"] != "solved" and summary["reason"]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def small_gait(tmp_path_factory):
    out = tmp_path_factory.mktemp("gait") / "flat_small.h5"
    p = run("solve", "--experiment", "flat", "--knots", "5,9,5", "--out", str(out), "--json", timeout=600)
    return p, out


def test_solve_small_gait_end_to_end(small_gait):
    p, out = small_gait
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads(p.stdout)
    for key in ("status", "solve_time_s", "iterations", "cost", "peak_torque_nm", "max_dynamics_residual",
                "min_swing_clearance_m", "speed_mps", "check_passed"):
        assert key in s
    assert s["status"] == "solved" and s["check_passed"]
    assert s["peak_torque_nm"] <= 50.0
    assert abs(s["speed_mps"] - 0.5) < 1e-6
    with h5py.File(out, "r") as f:
        assert f.attrs["schema_version"] == 2 and f.attrs["index_digest"].startswith("sha256:")
        (gid,) = list(f["gaits"])
        g = f["gaits"][gid]
        assert g.attrs["status"] == "solved"
        assert g["samples/q"].shape[1] == 9


def test_simulate_cli(small_gait, tmp_path):
    _, out = small_gait
    p = run("simulate", str(out), "--strides", "2", "--json", "--plot", str(tmp_path))
    s = json.loads(p.stdout)
    for key in ("success", "strides", "distance_m", "planned_distance_m", "tracking_rms_rad",
                "max_tracking_error_rad", "peak_torque_nm", "failure_reason"):
        assert key in s
    assert p.returncode == 0 and s["success"] is True, s["failure_reason"]  # the coarse flat gait walks
    assert s["controller"] == "phase" and s["strides_completed"] == 2
    assert any(f.endswith(".png") for f in s["plots"]) and any(f.endswith(".svg") for f in s["plots"])
    bad = run("simulate", str(out), "--controller", "lqr")
    assert bad.returncode == 2 and "pd+ff" in bad.stderr
    pushed = run("simulate", str(out), "--strides", "2", "--push", "400", "--json")
    assert pushed.returncode == 1 and json.loads(pushed.stdout)["success"] is False  # a large push: it falls
    for opt, val, words in (("--push", "900", "[-500, 500]"), ("--mass-error", "0.7", "[0, 0.5]"),
                            ("--terrain-error", "-0.01", "[0, 0.05]"), ("--seed", "-2", "--seed")):
        bad = run("simulate", str(out), opt, val)
        assert bad.returncode == 2 and opt in bad.stderr and words in bad.stderr, bad.stderr


def test_serve_end_to_end(real_library):
    """`gaitlib serve` as a user runs it: prints its URLs, answers over HTTP, stops on Ctrl-C."""
    import signal
    import time
    import urllib.request

    from gaitlib.server.run import free_port

    port, vport = free_port(), free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "gaitlib", "serve", str(real_library), "--port", str(port),
                             "--viser-port", str(vport)], stderr=subprocess.PIPE, text=True, env=env)
    try:
        lines = []
        t0 = time.time()
        while not any("3D viewer" in x for x in lines) and time.time() - t0 < 60:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
        text = "".join(lines)
        assert f"http://127.0.0.1:{port}/" in text and "/docs" in text and "3D viewer: http://127.0.0.1:" in text, text
        body = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=10).read())
        assert body["status"] == "ok" and body["n_gaits"] == 3 and body["viewer_url"]
        assert urllib.request.urlopen(body["viewer_url"], timeout=10).status == 200
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
    assert rc == 0


def test_info_counts_walks_and_query_refuses_a_fallen_corner(tmp_path):
    from tests.test_library import SPEEDS, _walk_library

    lib = str(_walk_library(tmp_path / "w.h5"))  # flat 0.3 walked, 0.5 fell, 0.7 not simulated
    r = run("info", lib, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    flat = info["families"]["flat"]
    assert (flat["walked"], flat["fell"], flat["not_simulated"], flat["usable"]) == (1, 1, 1, 1)
    assert info["walked"] == 1 and info["fell"] == 1 and info["solved"] == len(SPEEDS)
    assert [x["gait_id"] for x in flat["falls"]] == ["flat-v0.50"] and "riser" in flat["falls"][0]["sim_reason"]
    r = run("info", lib)
    assert r.returncode == 0 and "1 walked, 1 fell, 1 not simulated" in r.stdout
    assert "fell" in r.stdout and "flat-v0.50: left toe struck a riser" in r.stdout

    r = run("query", lib, "--family", "flat", "--speed", "0.4", "--json")
    assert r.returncode == 1 and r.stdout == ""
    assert "flat-v0.50" in r.stderr and "fell: left toe struck a riser" in r.stderr and "--allow-uncertified" in r.stderr
    r = run("query", lib, "--family", "flat", "--speed", "0.4", "--json", "--allow-uncertified")
    assert r.returncode == 0, r.stderr
    q = json.loads(r.stdout)
    assert [u["gait_id"] for u in q["uncertified"]] == ["flat-v0.50"] and len(q["sources"]) == 2
    r = run("query", lib, "--family", "flat", "--speed", "0.3", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["uncertified"] == [], r.stderr
