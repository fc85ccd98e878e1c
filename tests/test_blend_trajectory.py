"""Issue 20: a blend is a callable trajectory with the interface of a gait's, and the exports
sample it at any rate (``Blend.trajectory()``, ``interpolate.BlendTrajectory``).

On the small real library of conftest (two solved flat gaits 0.50 and 0.55 m/s, one failed
stairs gait; not certified, so every lookup passes ``allow_uncertified``).
"""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from gaitlib.library import Library
from gaitlib.library import export as X
from gaitlib.library.interpolate import (
    Blend,
    BlendTrajectory,
    _exact,
    _land,
    _landing_changes,
    _robot,
    blend_trajectory,
    query,
)
from gaitlib.library.piecewise import CallableTrajectory, PiecewiseTrajectory, uniform_times
from gaitlib.library.trajectory import SIDES, modes_at

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("q", "v", "vdot", "u", "forces")
SPEED = 0.5237  # off the grid: a real blend of both flat gaits


@pytest.fixture(scope="module")
def opened(real_library):
    """The library, open, and the blend at ``SPEED`` sampled at the stored 100 Hz."""
    with Library(real_library) as lib:
        yield lib, query(lib, "flat", {}, SPEED, 100.0, allow_uncertified=True)


def _definition(lib: Library, b: Blend, t: np.ndarray) -> dict[str, np.ndarray]:
    """The mode-aligned blend at ``t`` from its definition, one corner and one mode at a time
    through the corners' public ``PiecewiseTrajectory.sample`` (not the batched evaluator):
    positions by w, velocities by w r, accelerations by w r^2, torques and forces by w r^2 / S,
    the first and last modes (one stance of these periodic gaits) at the same fraction of that
    stance, landed, and projected onto the stance foot, whose acceleration is left at the corners'
    own (weighed by w r^2)."""
    gaits = [(lib.get_shared(g), w) for g, w in b.sources]
    corners = [g.trajectory() for g, _ in gaits]
    w = np.array([wc for _, wc in gaits])
    starts = np.array([[p.start for p in c.modes] for c in corners])
    lengths = np.array([[p.end for p in c.modes] for c in corners]) - starts
    T = w @ lengths
    mode_start = float(w @ starts[:, 0]) + np.r_[0.0, np.cumsum(T)[:-1]]
    mode = modes_at(mode_start[1:], t)
    model = _robot(lib, gaits[0][0])
    side = np.array([SIDES.index(sd) for sd in b.stance])
    out = {k: np.zeros((len(t),) + getattr(b, k).shape[1:]) for k in KEYS}
    accel = np.zeros((len(t), 3))  # the corners' own stance-foot accelerations, weighed like accelerations
    last = len(T) - 1
    L_st, T_st = lengths[:, 0] + lengths[:, last], T[0] + T[last]  # periodic: modes 0 and M-1 are one stance
    for i, ti in enumerate(t):
        m = mode[i]
        p = min(max((ti - mode_start[m]) / T[m], 0.0), 1.0)
        rates = lengths[:, m] / T[m] if 0 < m < last else L_st / T_st
        S = float(w @ rates**2)
        for c, (corner, wc) in enumerate(zip(corners, w)):
            r, cm, shift = rates[c], m, 0.0
            tau = starts[c, m] + p * lengths[c, m]
            if m in (0, last):  # the same fraction of the whole stance, in whichever part of it the corner is
                frac = T[last] / T_st + p * T[0] / T_st if m == 0 else p * T[last] / T_st
                cut = lengths[c, last] / L_st[c]
                cm = 0 if frac >= cut else last
                tau = starts[c, cm] + (frac - (cut if cm == 0 else 0.0)) * L_st[c]
                shift = {(0, last): -1.0, (last, 0): 1.0}.get((m, cm), 0.0)
            s = corner.sample([min(tau, corner.modes[cm].end - 1e-15)])
            q = s.q[0].copy()
            q[model.ix] += shift * gaits[c][0].stride[0]
            q[model.iz] += shift * gaits[c][0].stride[1]
            for k, f, val in (("q", wc, q), ("v", wc * r, s.v[0]), ("vdot", wc * r * r, s.vdot[0]),
                              ("u", wc * r * r / S, s.u[0]), ("forces", wc * r * r / S, s.forces[0])):
                out[k][i] += f * val
            accel[i] += wc * r * r * model.stance_accel(q[None], s.v, s.vdot, np.array([side[m]]))[0]
    for i, m in enumerate(mode):
        for k, name in enumerate(b.contact_names):
            if not name.startswith(b.stance[m] + "_"):
                out["forces"][i, k] = 0.0
    d = _landing_changes(model, corners, w, side, b.footholds)
    _land(out, d, mode, np.clip((t - mode_start[mode]) / T[mode], 0.0, 1.0), T)
    model.project(out["q"], out["v"], out["vdot"], side[mode], b.footholds[mode], accel=accel)
    return out


# ------------------------------------------------------------------ the interface
def test_a_blend_trajectory_has_the_interface_of_a_gaits(opened):
    lib, blend = opened
    tr = blend.trajectory()
    assert isinstance(tr, BlendTrajectory) and isinstance(tr, CallableTrajectory)
    assert isinstance(lib.get("flat-speed0.500").trajectory(), CallableTrajectory)
    public = {n for n in dir(PiecewiseTrajectory) if not n.startswith("_")} - {"from_record", "modes", "layout",
                                                                               "mode_starts", "mode_ends"}
    assert public <= {n for n in dir(tr) if not n.startswith("_")}, public - set(dir(tr))
    assert tr.stance == blend.stance and tr.q_names == blend.q_names and tr.contact_names == blend.contact_names
    np.testing.assert_array_equal(tr.touchdowns, blend.touchdowns)
    assert tr.start == blend.t[0] and tr.end == blend.t[-1] and tr.duration == pytest.approx(blend.duration)
    assert set(tr.touchdowns.tolist()) | {tr.start, tr.end} <= set(tr.breaks.tolist())
    assert np.all(np.diff(tr.breaks) > 0) and len(tr.breaks) > 3 * len(lib.get("flat-speed0.500").stance)
    one = tr(float(blend.t[37]))  # callable, at one time
    assert isinstance(one, Blend) and one.n == 1 and one.rate_hz is None and one.sources == blend.sources
    np.testing.assert_allclose(one.q[0], blend.q[37], rtol=0, atol=1e-12)
    ts = np.r_[tr.touchdowns, tr.touchdowns - 1e-6]  # mode and stance per time, post-impact at a touchdown
    assert tr.mode_of(ts).tolist() == [1, 2, 0, 1]
    assert tr.stance_of(ts).tolist() == [blend.stance[m] for m in (1, 2, 0, 1)]
    late = tr.sample([tr.start - 1.0, tr.end + 1.0])  # clamped to the ends
    np.testing.assert_allclose(late.q, blend.q[[0, -1]], rtol=0, atol=1e-12)
    assert tr.at(250.0).trajectory() is tr
    with pytest.raises(ValueError, match="rate_hz"):
        tr.at(0.0)
    with pytest.raises(ValueError, match="no trajectory"):
        Blend(**{k: getattr(blend, k) for k in ("t", "q", "v", "vdot", "u", "forces", "q_names", "u_names",
                                                 "contact_names", "stance", "touchdowns", "family", "point", "stride",
                                                 "sources", "exact")}).trajectory()


def test_the_trajectory_at_the_sample_times_is_the_blend_and_its_definition(opened):
    """Behaviour preserved: at the blend's own times the trajectory gives its arrays, and both are
    the blend as defined (each corner in its own per-mode time, blended, zeroed, landed, projected)."""
    lib, blend = opened
    tr = blend.trajectory()
    again = tr.sample(blend.t, rate_hz=blend.rate_hz)
    assert again.mode.tolist() == blend.mode.tolist() and again.method == blend.method == "mode-aligned"
    want = _definition(lib, blend, blend.t)
    for k in KEYS:
        np.testing.assert_allclose(getattr(again, k), getattr(blend, k), rtol=0, atol=1e-12, err_msg=k)
        np.testing.assert_allclose(getattr(blend, k), want[k], rtol=1e-12, atol=1e-10, err_msg=k)
    # a grid point: the gait itself (its stored samples at the stored rate; its exact trajectory anywhere)
    g = lib.get("flat-speed0.500")
    at_grid = query(lib, "flat", {}, 0.5, 100.0)
    assert at_grid.method == "samples" and at_grid.trajectory().method == "restored"
    exact = g.trajectory().at(333.0)
    for k in KEYS:
        np.testing.assert_array_equal(getattr(at_grid, k), getattr(g.samples, k))
        np.testing.assert_array_equal(getattr(at_grid.trajectory().at(333.0), k), getattr(exact, k))
        np.testing.assert_allclose(getattr(at_grid.trajectory().sample(g.samples.t), k), getattr(g.samples, k),
                                   rtol=0, atol=1e-9, err_msg=k)
    assert _exact(lib.get_shared("flat-speed0.500")) is _exact(lib.get_shared("flat-speed0.500"))  # cached


def test_a_blend_at_1khz_and_at_the_stored_rate_agree_at_the_shared_times(opened):
    lib, blend = opened
    fine = blend.trajectory().at(1000.0)
    assert fine.rate_hz == 1000.0 and fine.t[0] == blend.t[0] and fine.t[-1] == blend.t[-1]
    idx = np.flatnonzero(np.isin(np.round(fine.t * 1e9), np.round(blend.t * 1e9)))
    assert len(idx) == blend.n
    np.testing.assert_allclose(fine.t[idx], blend.t, rtol=0, atol=1e-12)
    assert fine.mode[idx].tolist() == blend.mode.tolist()
    for k in KEYS:
        np.testing.assert_allclose(getattr(fine, k)[idx], getattr(blend, k), rtol=1e-12, atol=1e-10, err_msg=k)
    # the same through the export path, and the blend's guarantees hold between the stored samples
    traj, meta = X.select(lib, family="flat", speed=SPEED, rate_hz=1000.0, allow_uncertified=True)
    np.testing.assert_array_equal(traj.q, fine.q)
    assert meta["rate_hz"] == 1000.0 and not meta["exact"] and len(meta["sources"]) == 2
    for i, m in enumerate(fine.mode):
        off = [k for k, n in enumerate(fine.contact_names) if not n.startswith(fine.stance[m] + "_")]
        assert np.all(fine.forces[i, off] == 0.0)


def test_a_blend_sampled_beyond_the_lookups_rate_range(opened):
    """query answers up to 2 kHz; the trajectory (and the exports) at any rate of the gait's range."""
    lib, blend = opened
    tr = blend_trajectory(lib, "flat", {}, SPEED, allow_uncertified=True)
    dense = tr.at(5000.0)
    np.testing.assert_array_equal(dense.t, uniform_times(blend.t[0], blend.t[-1], 5000.0))
    assert dense.rate_hz == 5000.0 and np.max(np.diff(dense.t)) <= 2e-4 + 1e-12
    np.testing.assert_allclose(dense.q[0], blend.q[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(dense.q[-1], blend.q[-1], rtol=0, atol=1e-12)


# ------------------------------------------------------------------ the exports of a blend
def test_a_blend_export_round_trips_in_every_format(opened, tmp_path):
    lib, _ = opened
    traj, meta = X.select(lib, family="flat", speed=SPEED, rate_hz=1000.0, allow_uncertified=True)
    assert isinstance(traj, Blend) and traj.n > 900
    paths = {f: X.write(tmp_path / f"b{X.SUFFIXES[f]}", traj, f, meta) for f in X.FORMATS}
    j = [traj.q_names.index(n) for n in traj.u_names]
    doc = json.loads(paths["joint_trajectory"].read_text())
    pts = doc["joint_trajectory"]["points"]
    for key, want in (("positions", traj.q[:, j]), ("velocities", traj.v[:, j]), ("accelerations", traj.vdot[:, j]),
                      ("effort", traj.u)):
        np.testing.assert_allclose([p[key] for p in pts], want, rtol=1e-8, atol=1e-8, err_msg=key)
    side = doc["sidecar"]
    assert side["mode"] == traj.mode.tolist() and side["stance"] == traj.stance_of_sample.tolist()
    np.testing.assert_allclose(side["contact_schedule"]["touchdowns_s"], traj.touchdowns - traj.t[0], atol=1e-12)
    np.testing.assert_allclose(side["forces"]["values"], traj.forces, rtol=1e-8, atol=1e-6)
    assert [s["gait_id"] for s in side["meta"]["sources"]] == ["flat-speed0.500", "flat-speed0.550"]
    lines = paths["csv"].read_text().splitlines()
    body = list(csv.reader(io.StringIO("\n".join(ln for ln in lines if not ln.startswith("#")))))[1:]
    assert [int(r[1]) for r in body] == traj.mode.tolist() and [r[2] for r in body] == traj.stance_of_sample.tolist()
    want = np.column_stack([traj.t, traj.q, traj.v, traj.vdot, traj.u, traj.forces.reshape(traj.n, -1)])
    np.testing.assert_allclose(np.array([[r[0], *r[3:]] for r in body], float), want, rtol=1e-8, atol=1e-6)
    with np.load(paths["npz"], allow_pickle=False) as z:
        for k in ("t", *KEYS, "mode", "touchdowns"):
            np.testing.assert_array_equal(z[k], getattr(traj, k), err_msg=k)
        assert z["stance"].tolist() == traj.stance and float(z["rate_hz"]) == 1000.0
    with h5py.File(paths["mat"], "r") as f:
        for k in ("t", *KEYS, "mode", "touchdowns"):
            want = np.asarray(getattr(traj, k), float)
            np.testing.assert_array_equal(f[k][()].T.reshape(want.shape), want, err_msg=k)
    bez = json.loads(paths["bezier"].read_text())
    assert len(bez["modes"]) == traj.n_modes and 0 < bez["max_error_rad"] < 0.05
    np.testing.assert_allclose(bez["meta"]["footholds"], traj.footholds, atol=1e-12)


def test_bad_rates_and_formats_of_a_blend_export_are_named(opened, real_library, tmp_path):
    lib, blend = opened
    for rate in (0.0, 2e4, float("nan")):
        with pytest.raises(X.ExportError) as e:
            X.select(lib, family="flat", speed=SPEED, rate_hz=rate, allow_uncertified=True)
        assert e.value.field == "rate_hz" and "rate_hz" in str(e.value)
    with pytest.raises(X.ExportError) as e:
        X.export(blend, "yaml", X.export_meta(lib, blend))
    assert e.value.field == "format"
    base = ["export", str(real_library), "--family", "flat", "--speed", str(SPEED), "--allow-uncertified"]
    run = lambda *a: subprocess.run([sys.executable, "-m", "gaitlib", *base, *a], capture_output=True, text=True,
                                    timeout=300, cwd=ROOT)
    r = run("--format", "npz", "--rate", "4000", "--out", str(tmp_path / "b.npz"), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rate_hz"] == 4000.0
    with np.load(tmp_path / "b.npz") as z:
        np.testing.assert_array_equal(z["q"], blend.trajectory().at(4000.0).q)
    for args, words in ((["--format", "npz", "--rate", "20000"], ["--rate", "[1, 10000]"]),
                        (["--format", "xml"], ["--format", "xml"])):
        r = run(*args, "--out", str(tmp_path / "x"))
        assert r.returncode == 2 and all(w in r.stderr for w in words) and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "x").exists()


def test_rest_format_samples_a_blend_through_its_trajectory(opened, real_library):
    lib, _ = opened
    from fastapi.testclient import TestClient
    from gaitlib.server.app import create_app

    with TestClient(create_app(real_library, viewer_port=None), base_url="http://127.0.0.1") as c:
        r = c.get("/api/query", params={"family": "flat", "speed": SPEED, "format": "npz", "rate_hz": 1000,
                                        "allow_uncertified": "true"})
        assert r.status_code == 200, r.text
        with np.load(io.BytesIO(r.content)) as z:
            want = query(lib, "flat", {}, SPEED, 1000.0, allow_uncertified=True)
            np.testing.assert_array_equal(z["q"], want.q)
            np.testing.assert_array_equal(z["forces"], want.forces)
        r = c.get("/api/query", params={"family": "flat", "speed": 0.5, "format": "npz"})  # the stored rate
        with np.load(io.BytesIO(r.content)) as z:  # a grid point: the exact trajectory, as a gait export
            np.testing.assert_array_equal(z["vdot"], lib.get("flat-speed0.500").trajectory().at(100.0).vdot)
        for params, field in (({"format": "xml"}, "format"), ({"format": "csv", "rate_hz": 0}, "rate_hz")):
            r = c.get("/api/query", params={"family": "flat", "speed": SPEED, "allow_uncertified": "true", **params})
            assert r.status_code == 422 and r.json()["field"] == field, r.text


# ------------------------------------------------------------------ the physics of the blend (issue 16)
def _dense_residual(tr, rate_hz: float = 1000.0) -> float:
    """The worst dynamics residual / (m g) of ``tr`` (a gait's or a blend's trajectory) at ``rate_hz``,
    on Drake's plant (``generator.blend_check.judge``)."""
    from gaitlib.generator.blend_check import judge
    from gaitlib.generator.terrain import Flat
    return judge(tr.at(rate_hz), Flat())["residual"].value


def test_a_blend_balances_its_dynamics_as_well_as_its_corners(opened):
    """Two real solves at 0.50 and 0.55 m/s (coarse knots): the corners' own acceleration defects
    carried through the projection, and torques and forces weighed like the accelerations they
    balance (w r^2 / S), keep the blend's dense residual at its corners' level (with the
    projection's own base accelerations it was 2.5x theirs: 1.8e-2 against 7.5e-3 and 6.7e-3)."""
    lib, blend = opened
    corners = [_dense_residual(lib.get(g).trajectory()) for g, _ in blend.sources]
    assert _dense_residual(blend.trajectory()) <= 1.1 * max(corners), corners


def test_a_blend_next_to_a_grid_point_tends_to_its_gait(opened):
    """Continuity at a grid point: at weight 0.999 on one corner every column of the blend's torques
    and forces is within 0.5 % of the corners' difference in it of that gait's own, and of its
    motion of that gait's projected (``StanceModel.project``: the stance foot on its foothold and at
    rest, its acceleration the gait's own)."""
    lib, _ = opened
    near = query(lib, "flat", {}, 0.5 + 0.001 * 0.05, 100.0, allow_uncertified=True)
    assert not near.exact and dict(near.sources)["flat-speed0.500"] == pytest.approx(0.999)
    own = lib.get("flat-speed0.500").trajectory().sample(near.t)
    other = lib.get("flat-speed0.550").trajectory()
    far = other.sample(near.t * other.duration / own.duration)  # the other corner, at the same phase
    # the motion is projected: the stance foot exactly on its foothold and at rest, where the gait's own
    # drifts between its knots (~6e-5 m and ~2.5e-3 m/s on these coarse knots); its acceleration is the gait's
    model = _robot(lib, lib.get_shared("flat-speed0.500"))
    side = np.array([SIDES.index(sd) for sd in near.stance])[near.mode]
    proj = {k: getattr(own, k).copy() for k in ("q", "v", "vdot")}
    model.project(proj["q"], proj["v"], proj["vdot"], side, near.footholds[near.mode],
                  accel=model.stance_accel(own.q, own.v, own.vdot, side))
    for k in KEYS:
        a, b, c = (getattr(x, k).reshape(near.n, -1) for x in (near, own, far))
        gap = np.max(np.abs(b - c), axis=0)
        slack = np.max(np.abs(proj[k] - b), axis=0) if k in proj else 0.0
        np.testing.assert_array_less(np.max(np.abs(a - b), axis=0), 0.005 * gap + slack + 1e-9, err_msg=k)


def test_the_blend_benchmark_judges_and_walks_served_answers(real_library, tmp_path):
    """``blend_bench --walk``: the served answers are judged and the first ones walk in the
    simulation, as a cell certificate's centre does (a smoke run: 2 points, 1 walk of 2 strides)."""
    from gaitlib.generator import blend_bench

    out = tmp_path / "rows.json"
    assert blend_bench.main([str(real_library), "--points", "2", "--family", "flat", "--allow-uncertified",
                             "--walk", "1", "--strides", "2", "--seed", "5", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["points"] == 2 and row["refused"] == 0 and row["walks"] == 1
    assert row["walked"] + len(row["falls"]) == 1
    with pytest.raises(SystemExit):
        blend_bench.main([str(real_library), "--walk", "-1"])


def test_the_blend_benchmark_times_cold_lookups(real_library, tmp_path, capsys):
    """``blend_bench --lookup-only --cold``: each point's one lookup on a fresh Library, timed."""
    from gaitlib.generator import blend_bench

    out = tmp_path / "cold.json"
    assert blend_bench.main([str(real_library), "--points", "3", "--family", "flat", "--allow-uncertified",
                             "--lookup-only", "--cold", "--json", str(out)]) == 0
    times = json.loads(out.read_text())["lookup_s"]
    assert len(times["mode-aligned, cold"]) == 3 and times["global-phase"] == []
    assert "lookup (mode-aligned, cold, 100 Hz, no check)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        blend_bench.main([str(real_library), "--cold"])  # not without --lookup-only


def test_the_blend_benchmark_judges_every_cells_check_points(real_library, tmp_path):
    from gaitlib.generator import blend_bench

    out = tmp_path / "cells.json"
    assert blend_bench.main([str(real_library), "--cells", "--family", "flat", "--allow-uncertified",
                             "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["points"] == 1 and row["refused"] == 0  # flat 0.50-0.55: one cell, its centre
    assert json.loads(out.read_text())["lookup_s"] == {"mode-aligned": [], "global-phase": []}
