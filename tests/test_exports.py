"""Issue 20: the exact trajectory, the controller formats (CLI, REST, Python), the reader-only install.

On the small real library of conftest (two solved flat gaits, one failed stairs gait).
"""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
from gaitlib.library import Library
from gaitlib.library import export as X
from gaitlib.library.piecewise import PiecewiseTrajectory

FLAT_A, FLAT_B, STAIRS = "flat-speed0.500", "flat-speed0.550", "stairs-rise+0.030-speed0.500"
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lib(real_library):
    with Library(real_library) as L:
        yield L


@pytest.fixture(scope="module")
def traj_meta(lib):
    return X.select(lib, gait=FLAT_A, rate_hz=1000.0)


# ------------------------------------------------------------------ the exact trajectory
def test_the_exact_trajectory_reproduces_the_stored_samples(lib):
    """Re-sampled at the stored rate, the exact trajectory is the stored samples (restore builds
    them with the same module), mode by mode."""
    for gid in (FLAT_A, FLAT_B):
        g = lib.get(gid)
        again = g.trajectory().at(g.samples.rate_hz)
        np.testing.assert_array_equal(again.t, g.samples.t)
        assert again.mode.tolist() == g.samples.mode.tolist() and again.stance == g.samples.stance
        np.testing.assert_array_equal(again.touchdowns, g.samples.touchdowns)
        for k in ("q", "v", "vdot", "u", "forces"):
            np.testing.assert_allclose(getattr(again, k), getattr(g.samples, k), rtol=0, atol=1e-9, err_msg=k)


def test_the_exact_trajectory_hits_the_knots_and_collocation_forces(lib):
    g = lib.get(FLAT_A)
    pw = g.trajectory()
    assert isinstance(pw, PiecewiseTrajectory) and len(pw.modes) == len(g.stance)
    last = np.r_[np.diff(g.t) > 0, True]  # a pre-impact knot shares its time with the virtual knot after it
    at = pw.sample(g.t[last])
    for k in ("q", "u"):
        np.testing.assert_allclose(getattr(at, k), getattr(g, k)[last], rtol=0, atol=1e-12)
    post = pw.sample(g.t[g.virtual])  # a touchdown instant is post-impact: the virtual knot's velocity
    np.testing.assert_allclose(post.v, g.v[g.virtual], rtol=0, atol=1e-12)
    mid = 0.5 * (g.t[g.interval_knot] + g.t[g.interval_knot + 1])
    np.testing.assert_allclose(pw.sample(mid).forces, g.forces_c, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="no knot arrays"):
        lib.get(FLAT_A, arrays=False).trajectory()
    with pytest.raises(ValueError, match="rate_hz"):
        pw.at(0.0)


def test_to_drake_hits_the_knots_and_has_the_impacts_as_breaks(lib):
    pytest.importorskip("pydrake")
    from gaitlib.generator.restore import to_drake

    g = lib.get(FLAT_A)
    pw = g.trajectory()
    d = to_drake(pw)
    breaks = np.array(d["q"].get_segment_times())
    np.testing.assert_array_equal(breaks, pw.breaks)
    assert set(pw.touchdowns.tolist()) <= set(breaks.tolist()) and len(pw.touchdowns) == 2
    for k, t in enumerate(g.t):
        if k + 1 < len(g.t) and g.t[k + 1] == t:
            continue  # the pre-impact knot: at its time Drake, like the library, is post-impact
        np.testing.assert_allclose(d["q"].value(t).ravel(), g.q[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(d["v"].value(t).ravel(), g.v[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(d["u"].value(t).ravel(), g.u[k], rtol=0, atol=1e-12)
    ts = np.sort(np.random.default_rng(0).uniform(pw.start, pw.end, 50))
    ours = pw.sample(ts)
    for key in ("q", "v", "vdot", "u"):
        theirs = np.array([d[key].value(t).ravel() for t in ts])
        np.testing.assert_allclose(theirs, getattr(ours, key), rtol=0, atol=1e-9, err_msg=key)
    theirs = np.array([d["forces"].value(t).ravel() for t in ts])
    np.testing.assert_allclose(theirs, ours.forces.reshape(len(ts), -1), rtol=0, atol=1e-9)


def test_the_exact_trajectory_has_the_solvers_dense_residual_at_any_rate(lib):
    """The dense dynamics residual of the exact trajectory is the check's (the solver's own
    interpolation), at 1 kHz and at other rates, below a linear resample of the 100 Hz samples."""
    pytest.importorskip("pydrake")
    from gaitlib.generator.check import TOLERANCES, trajectory_residual

    g = lib.get(FLAT_A)
    res = lambda tr: trajectory_residual(tr.q_names, tr.u_names, tr.q, tr.v, tr.vdot, tr.u,
                                         tr.forces)["max_dynamics_residual"]
    solver = g.check["max_dense_dynamics_residual"]
    figures = {rate: res(g.trajectory().at(rate)) for rate in (1000.0, 400.0)}
    for rate, r in figures.items():
        assert r <= 1.05 * solver and r <= TOLERANCES["dense_dynamics_residual"], (rate, r, solver)
    assert figures[1000.0] >= 0.9 * solver  # the same figure, not a smaller one by luck


# ------------------------------------------------------------------ the formats round-trip
def _joints(traj):
    return [traj.q_names.index(n) for n in traj.u_names]


def test_joint_trajectory_round_trips_with_the_message_fields_and_types(traj_meta):
    traj, meta = traj_meta
    doc = json.loads(X.export(traj, "joint_trajectory", meta))
    msg, side = doc["joint_trajectory"], doc["sidecar"]
    # trajectory_msgs/msg/JointTrajectory: std_msgs/Header header, string[] joint_names, points[]
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert msg["joint_names"] == traj.u_names and len(msg["points"]) == traj.n
    for p in msg["points"]:  # JointTrajectoryPoint: float64[] x 4, builtin_interfaces/Duration
        assert set(p) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        assert all(isinstance(x, float) for k in ("positions", "velocities", "accelerations", "effort")
                   for x in p[k])
        d = p["time_from_start"]
        assert set(d) == {"sec", "nanosec"} and all(isinstance(x, int) for x in d.values())
        assert 0 <= d["nanosec"] < 10**9 and 0 <= d["sec"] < 2**31
    j = _joints(traj)
    got = lambda k: np.array([p[k] for p in msg["points"]])
    for key, want in (("positions", traj.q[:, j]), ("velocities", traj.v[:, j]),
                      ("accelerations", traj.vdot[:, j]), ("effort", traj.u)):
        np.testing.assert_allclose(got(key), want, rtol=1e-8, atol=1e-8, err_msg=key)
    tfs = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in msg["points"]])
    np.testing.assert_allclose(tfs, traj.t - traj.t[0], rtol=0, atol=1e-9)
    base = [i for i in range(len(traj.q_names)) if i not in j]
    assert side["base"]["names"] == ["base_x", "base_z", "base_pitch"] and side["base"]["units"] == ["m", "m", "rad"]
    np.testing.assert_allclose(side["base"]["positions"], traj.q[:, base], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(side["forces"]["values"], traj.forces, rtol=1e-8, atol=1e-6)
    assert side["mode"] == traj.mode.tolist() and side["stance"] == traj.stance_of_sample.tolist()
    sched = side["contact_schedule"]
    assert [m["stance"] for m in sched["modes"]] == traj.stance
    np.testing.assert_allclose(sched["touchdowns_s"], traj.touchdowns - traj.t[0], atol=1e-12)
    assert side["meta"]["sources"] == [{"gait_id": FLAT_A, "weight": 1.0}]
    # the Python form carries the same document at full precision
    full = X.to_joint_trajectory(traj, meta)
    np.testing.assert_array_equal(np.array([p["positions"] for p in full["joint_trajectory"]["points"]]), traj.q[:, j])


def test_csv_round_trips_with_units_mode_stance_and_metadata(traj_meta, lib):
    traj, meta = traj_meta
    text = X.export(traj, "csv", meta).decode()
    lines = text.splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    got = {k: json.loads(v) for k, v in (ln[2:].split(": ", 1) for ln in comments)}
    assert got["sources"] == [{"gait_id": FLAT_A, "weight": 1.0}] and got["rate_hz"] == 1000.0
    assert got["library_commit"] == lib.provenance["git_commit"]
    rows = list(csv.reader(io.StringIO("\n".join(lines[len(comments):]))))
    head, body = rows[0], rows[1:]
    assert head[:4] == ["t[s]", "mode", "stance", "q_base_x[m]"] and "q_left_knee[rad]" in head
    assert "v_left_knee[rad/s]" in head and "u_left_knee[N m]" in head and head[-1] == "f_right_heel_z[N]"
    assert len(body) == traj.n
    assert [int(r[1]) for r in body] == traj.mode.tolist() and [r[2] for r in body] == traj.stance_of_sample.tolist()
    data = np.array([[r[0], *r[3:]] for r in body], float)
    nq, nu = len(traj.q_names), len(traj.u_names)
    want = np.column_stack([traj.t, traj.q, traj.v, traj.vdot, traj.u, traj.forces.reshape(traj.n, -1)])
    assert data.shape == want.shape == (traj.n, 1 + 3 * nq + nu + 8)
    np.testing.assert_allclose(data, want, rtol=1e-8, atol=1e-6)


def test_npz_round_trips(traj_meta, tmp_path):
    traj, meta = traj_meta
    p = X.write(tmp_path / "g.npz", traj, "npz", meta)
    with np.load(p, allow_pickle=False) as z:
        for k in ("t", "q", "v", "vdot", "u", "forces", "mode", "touchdowns"):
            np.testing.assert_array_equal(z[k], getattr(traj, k), err_msg=k)
        assert z["q_names"].tolist() == traj.q_names and z["stance"].tolist() == traj.stance
        assert z["contact_names"].tolist() == traj.contact_names and float(z["rate_hz"]) == 1000.0
        assert json.loads(str(z["meta"]))["sources"][0]["gait_id"] == FLAT_A


def test_mat_is_matlab_v73_and_round_trips_in_column_major_order(traj_meta, tmp_path):
    traj, meta = traj_meta
    p = X.write(tmp_path / "g.mat", traj, "mat", meta)
    head = p.read_bytes()[:128]
    assert head.startswith(b"MATLAB 7.3 MAT-file") and head[124:128] == b"\x00\x02IM"
    with h5py.File(p, "r") as f:
        assert f.userblock_size == 512
        assert f["q"].shape == (len(traj.q_names), traj.n)  # MATLAB (and h5read) see N x nq
        for k in ("t", "q", "v", "vdot", "u", "forces", "mode", "touchdowns"):
            a = f[k][()].T
            want = np.asarray(getattr(traj, k), float)
            np.testing.assert_array_equal(a.reshape(want.shape) if want.ndim == 1 else a, want, err_msg=k)
            assert f[k].attrs["MATLAB_class"] == b"double"
        chars = lambda k: "".join(map(chr, f[k][()].ravel()))
        assert chars("q_names").split(",") == traj.q_names and chars("stance").split(",") == traj.stance
        assert f["q_names"].attrs["MATLAB_class"] == b"char" and json.loads(chars("meta"))["rate_hz"] == 1000.0


def test_bezier_per_mode_round_trips_within_its_reported_fit_error(traj_meta, lib):
    from gaitlib.library import bezier

    traj, meta = traj_meta
    doc = json.loads(X.export(traj, "bezier", meta))
    assert doc["degree"] == 5 and doc["joint_names"] == traj.u_names and len(doc["modes"]) == traj.n_modes
    j = _joints(traj)
    g = lib.get(FLAT_A)
    for m, mode in enumerate(doc["modes"]):
        assert mode["stance"] == traj.stance[m] and mode["variable"] == "hip"
        assert np.array(mode["coefficients"]).shape == (len(j), 6)
        idx = np.flatnonzero(traj.mode == m)  # the phase: hip over the stance foot's centre, normalized
        theta = np.maximum.accumulate(traj.q[idx, 0] - g.footholds[m, 0])
        assert theta[0] == pytest.approx(mode["theta_start"]) and theta[-1] == pytest.approx(mode["theta_end"])
        s = (theta - theta[0]) / (theta[-1] - theta[0])
        err = np.abs(bezier.evaluate(mode["coefficients"], s) - traj.q[idx][:, j])
        np.testing.assert_allclose(err.max(axis=0), mode["max_error_rad"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(np.sqrt((err**2).mean(axis=0)), mode["rms_error_rad"], rtol=1e-9, atol=1e-12)
    assert 0 < doc["max_error_rad"] < 0.05 and doc["meta"]["footholds"] == g.footholds.tolist()
    finer = X.to_bezier(traj, meta, degree=9)
    assert finer["max_error_rad"] < doc["max_error_rad"]
    blend, bmeta = X.select(lib, family="flat", speed=0.525, rate_hz=500.0, allow_uncertified=True)
    both = 0.5 * (lib.get(FLAT_A).footholds + lib.get(FLAT_B).footholds)
    np.testing.assert_allclose(bmeta["footholds"], both)
    assert X.to_bezier(blend, bmeta)["max_error_rad"] < 0.05
    for kwargs, field in (({"degree": 0}, "degree"), ({"degree": 2.5}, "degree")):
        with pytest.raises(X.ExportError) as e:
            X.export(traj, "bezier", meta, **kwargs)
        assert e.value.field == field
    with pytest.raises(X.ExportError) as e:
        X.export(traj, "bezier", {})
    assert e.value.field == "format" and "footholds" in str(e.value)
    with pytest.raises(X.ExportError) as e:
        X.export(lib.get(FLAT_A).trajectory().at(5.0), "bezier", meta)
    assert e.value.field == "rate_hz"


def test_an_exported_grid_point_is_the_gaits_exact_trajectory(lib):
    traj, meta = X.select(lib, family="flat", speed=0.5, rate_hz=250.0)
    exact = lib.get(FLAT_A).trajectory().at(250.0)
    np.testing.assert_array_equal(traj.q, exact.q)
    assert meta["sources"] == [{"gait_id": FLAT_A, "weight": 1.0}] and meta["family"] == "flat"
    blend, meta = X.select(lib, family="flat", speed=0.525, rate_hz=250.0, allow_uncertified=True)
    assert [s["weight"] for s in meta["sources"]] == pytest.approx([0.5, 0.5]) and not meta["exact"]
    assert X.export(blend, "csv", meta).decode().count("\n") > blend.n


def test_bad_formats_ids_and_rates_are_named(lib, traj_meta):
    traj, meta = traj_meta
    for kwargs, field in (({"gait": "nope"}, "gait"), ({"gait": STAIRS}, "gait"),
                          ({"gait": FLAT_A, "rate_hz": 0.0}, "rate_hz"), ({"gait": FLAT_A, "rate_hz": float("nan")},
                                                                          "rate_hz")):
        with pytest.raises(X.ExportError) as e:
            X.select(lib, **kwargs)
        assert e.value.field == field
    with pytest.raises(X.ExportError, match="xml") as e:
        X.export(traj, "xml", meta)
    assert e.value.field == "format"


# ------------------------------------------------------------------ CLI and REST
def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gaitlib", *args], capture_output=True, text=True, timeout=300,
                          env=env, cwd=ROOT)


def test_cli_export_writes_each_format_and_names_bad_input(real_library, lib, tmp_path):
    n = len(lib.get(FLAT_A).trajectory().at(500.0).t)
    for fmt in X.FORMATS:
        out = tmp_path / f"g.{fmt}"
        r = _cli("export", str(real_library), "--gait", FLAT_A, "--format", fmt, "--rate", "500", "--out", str(out),
                 "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["samples"] == n and json.loads(r.stdout)["out"] == str(out)
        assert out.stat().st_size > 1000
    with np.load(tmp_path / "g.npz") as z:
        assert z["rate_hz"] == 500.0
    r = _cli("export", str(real_library), "--family", "flat", "--speed", "0.525", "--format", "csv", "--out",
             str(tmp_path / "b.csv"))
    assert r.returncode == 1 and "not certified" in r.stderr, r.stderr  # the real library holds no certificates
    r = _cli("export", str(real_library), "--family", "flat", "--speed", "0.525", "--format", "csv", "--out",
             str(tmp_path / "b.csv"), "--allow-uncertified")
    assert r.returncode == 0, r.stderr
    assert "flat-speed0.550" in (tmp_path / "b.csv").read_text()
    for args, words in ((["--gait", "nope", "--format", "csv"], ["--gait", "nope"]),
                        (["--gait", FLAT_A, "--format", "xml"], ["--format", "xml"]),
                        (["--gait", FLAT_A, "--format", "csv", "--rate", "0"], ["--rate", "[1, 10000]"]),
                        (["--gait", FLAT_A, "--format", "bezier", "--degree", "40"], ["--degree", "[1, 12]"]),
                        (["--family", "flat", "--speed", "0.9", "--format", "csv"], ["speed", "[0.5, 0.55]"]),
                        (["--format", "csv"], ["--gait", "--family"])):
        r = _cli("export", str(real_library), *args, "--out", str(tmp_path / "x"))
        assert r.returncode == 2 and all(w in r.stderr for w in words), (args, r.stderr)
        assert "Traceback" not in r.stderr and not (tmp_path / "x").exists()


def test_rest_format_on_the_gait_and_query_routes(real_library):
    from fastapi.testclient import TestClient
    from gaitlib.server.app import create_app

    with TestClient(create_app(real_library, viewer_port=None), base_url="http://127.0.0.1") as c:
        r = c.get(f"/api/gaits/{FLAT_A}", params={"format": "joint_trajectory", "rate_hz": 200})
        assert r.status_code == 200 and f'filename="{FLAT_A}-200hz.json"' in r.headers["content-disposition"]
        doc = r.json()
        assert len(doc["joint_trajectory"]["points"]) == len(Library(real_library).get(FLAT_A).trajectory().at(200).t)
        r = c.get(f"/api/gaits/{FLAT_A}", params={"format": "mat"})
        assert r.status_code == 200 and r.content.startswith(b"MATLAB 7.3")
        r = c.get("/api/query", params={"family": "flat", "speed": 0.525, "format": "csv", "allow_uncertified": "true"})
        assert r.status_code == 200 and r.text.startswith("# library") and "stance" in r.text
        r = c.get("/api/query", params={"family": "flat", "speed": 0.5, "format": "npz", "rate_hz": 300})
        with np.load(io.BytesIO(r.content)) as z:
            np.testing.assert_array_equal(z["q"], Library(real_library).get(FLAT_A).trajectory().at(300).q)
        for path, params, status, field in (
                (f"/api/gaits/{FLAT_A}", {"format": "xml"}, 422, "format"),
                (f"/api/gaits/{FLAT_A}", {"format": "csv", "rate_hz": 0}, 422, "rate_hz"),
                (f"/api/gaits/{FLAT_A}", {"rate_hz": 50}, 422, "rate_hz"),
                ("/api/gaits/nope", {"format": "csv"}, 404, "gait_id"),
                (f"/api/gaits/{STAIRS}", {"format": "csv"}, 409, "gait_id"),
                ("/api/query", {"family": "flat", "speed": 0.5, "format": "xml"}, 422, "format"),
                ("/api/query", {"family": "flat", "speed": 0.5, "format": "csv", "rate_hz": 1e5}, 422, "rate_hz")):
            r = c.get(path, params=params)
            assert r.status_code == status and r.json()["field"] == field, (path, params, r.text)
        assert c.get(f"/api/gaits/{FLAT_A}").json()["gait_id"] == FLAT_A  # without format: as before


# ------------------------------------------------------------------ the reader-only install
BLOCKER = textwrap.dedent('''
    """Make the optional dependencies (the solve and server extras) unimportable."""
    import sys

    BLOCKED = {"pydrake", "casadi", "tqdm", "matplotlib", "fastapi", "uvicorn", "viser", "starlette", "orjson",
               "dask", "distributed", "yourdfpy", "scipy"}


    class Blocker:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None


    sys.meta_path.insert(0, Blocker())
''')


def test_the_reader_commands_work_without_the_solver_and_the_web_stack(real_library, tmp_path):
    """With Drake, CasADi, matplotlib, tqdm and the web stack unimportable, info, verify, query and
    export work; build, solve and serve name the extra to install (exit 2, no traceback)."""
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    probe = subprocess.run([sys.executable, "-c", "import pydrake"], env=env, capture_output=True, text=True)
    assert probe.returncode == 1 and "ModuleNotFoundError" in probe.stderr  # the blocker is in force
    lib = str(real_library)
    for args in (["info", lib], ["verify", lib], ["query", lib, "--family", "flat", "--speed", "0.525", "--json", "--allow-uncertified"],
                 ["export", lib, "--gait", FLAT_A, "--format", "mat", "--rate", "1000", "--out", str(tmp_path / "a")],
                 ["export", lib, "--family", "flat", "--speed", "0.52", "--format", "joint_trajectory",
                  "--out", str(tmp_path / "b"), "--allow-uncertified"]):
        r = _cli(*args, env=env)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (args, r.stderr)
    assert "needs the solve extra" in json.loads(_cli("query", lib, "--family", "flat", "--speed", "0.525", "--json",
                                                      "--allow-uncertified", "--check", env=env).stdout)["check"]
    for args, extra in ((["build", "--preset", "quick", "--out", str(tmp_path / "q.h5")], "solve"),
                        (["solve", "--experiment", "flat"], "solve"),
                        (["simulate", lib, "--gait", FLAT_A], "solve")):
        r = _cli(*args, env=env)
        assert r.returncode == 2 and "Traceback" not in r.stderr, (args, r.stderr)
        assert f"gaitlib {args[0]} needs the {extra} extra: pip install 'gaitlib[{extra}]'" in r.stderr, r.stderr
    r = _cli("serve", lib, env=env)
    assert r.returncode == 2 and "pip install 'gaitlib[server]'" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------ self-describing HDF5
def test_every_dataset_carries_units_and_its_axis_names_and_the_file_verifies(real_library, lib):
    seen = []
    with h5py.File(real_library, "r") as f:
        for gid, g in f["gaits"].items():
            def look(name, obj, gid=gid):
                if isinstance(obj, h5py.Dataset):
                    assert {"units", "dims"} <= set(obj.attrs), (gid, name, dict(obj.attrs))
                    assert len(obj.attrs["dims"].split(",")) == obj.ndim, (gid, name)
                    seen.append(name)
            g.visititems(look)
        a = f["gaits"][FLAT_A]
        names = list(a["names/q"].asstr()[()])
        assert a["knots/q"].attrs["columns"].split(",") == names == a["samples/v"].attrs["columns"].split(",")
        assert a["knots/q"].attrs["units"].split(",")[:4] == ["m", "m", "rad", "rad"]
        assert a["samples/vdot"].attrs["units"].split(",")[0] == "m/s^2" and a["knots/u"].attrs["units"] == "N m"
        assert a["knots/forces"].attrs["columns"] == "left_toe,left_heel,right_toe,right_heel"
        assert a["knots/forces"].attrs["components"] == "x,z" and a["impacts/impulses"].attrs["units"] == "N s"
        assert a["samples/t"].attrs["units"] == "s" and a["stride"].attrs["columns"] == "dx,dz"
    assert {"knots/q", "collocation/gamma", "names/q", "stance", "samples/forces"} <= set(seen)
    assert lib.verify()["intact"]
