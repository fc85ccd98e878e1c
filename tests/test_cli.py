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
        [sys.executable, "-m", "generator.cli", *args], capture_output=True, text=True, timeout=timeout, env=env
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
        assert f.attrs["schema_version"] == 1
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
    assert p.returncode == (0 if s["success"] else 1)
    assert any(f.endswith(".png") for f in s["plots"]) and any(f.endswith(".svg") for f in s["plots"])
    bad = run("simulate", str(out), "--controller", "lqr")
    assert bad.returncode == 2 and "pd+ff" in bad.stderr
