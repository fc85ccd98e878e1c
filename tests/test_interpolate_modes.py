"""Mode-aligned blends with projection (issue 16), the planar kinematics and the dense judge.

The corners are the session's real flat solve (``small_flat``) and a copy of it re-timed mode
by mode (mode 0 1.4x longer, the others shorter: its touchdowns sit at phases about 0.14
apart from the original's, as the quick library's stairs corners do) -- a real stairs solve
costs about a minute.  The library carries the real robot URDF, so the blend is projected.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from gaitlib.generator.blend_check import THRESHOLDS, judge
from gaitlib.generator.pipeline import gait_provenance
from gaitlib.generator.restore import sample
from gaitlib.generator.robot import default_robot
from gaitlib.generator.terrain import Flat
from gaitlib.library import Library, LibraryWriter, Trajectory
from gaitlib.library.interpolate import ModeMismatch, _robot, query
from gaitlib.library.kinematics import PlanarChain
from gaitlib.library.trajectory import SIDES, modes_at

FACTORS = (1.4, 0.85)  # modes 0 and 1 of the re-timed copy; mode 2 makes up its 0.55 m/s duration


def _retimed(result, speed: float):
    """``result`` with each mode's time stretched (v / a, vdot / a^2), to the duration of ``speed``."""
    r = copy.copy(result)
    starts = np.array([result.t[result.mode == m][0] for m in range(3)])
    ends = np.array([result.t[result.mode == m][-1] for m in range(3)])
    lengths = ends - starts
    total = float(result.stride[0]) / speed
    a = np.array([FACTORS[0], FACTORS[1], (total - FACTORS[0] * lengths[0] - FACTORS[1] * lengths[1]) / lengths[2]])
    assert a[2] > 0.2
    new_starts = result.t[0] + np.r_[0.0, np.cumsum(a * lengths)[:-1]]
    am = a[result.mode][:, None]
    r.t = new_starts[result.mode] + a[result.mode] * (result.t - starts[result.mode])
    r.v, r.vdot = result.v / am, result.vdot / am**2
    r.spec = result.spec.with_(speed=speed)
    return r


def recut(result, knot: int):
    """``result`` cut at another point of its split stance: the stride starts at knot ``knot`` of its
    last mode (the knots after it, one stride back, open the first mode).  The same periodic gait."""
    r = copy.copy(result)
    mode = np.asarray(result.mode)
    m0, m1, m2 = (np.flatnonzero(mode == m) for m in range(3))
    assert 0 < knot < len(m2) - 1
    A, B, C, D = m2[knot:], m0[1:], m1, m2[:knot + 1]
    order = np.concatenate([A, B, C, D])
    new_of = {int(k): i for i, k in enumerate(np.concatenate([A, B, C]))}  # left knots keep their place
    new_of.update({int(k): len(A) + len(B) + len(C) + i for i, k in enumerate(D[:-1])})
    new_of[int(m0[0])] = len(A) - 1  # the old first knot is the cut's last knot moved one stride back
    dx, dz = result.stride
    T = float(result.t[-1] - result.t[0])
    tj = float(result.t[m2[knot]])
    t = np.asarray(result.t, float)[order] + (T - tj)
    t[:len(A)] -= T
    q = np.asarray(result.q, float)[order].copy()
    q[:len(A), 0] -= dx
    q[:len(A), 1] -= dz
    r.t, r.q = t, q
    for name in ("v", "vdot", "u", "forces", "virtual"):
        setattr(r, name, np.asarray(getattr(result, name))[order].copy())
    r.mode = np.repeat([0, 1, 2], [len(A) + len(B), len(C), len(D)])
    ik = np.asarray(result.interval_knot)
    keep = [i for i, k in enumerate(ik) if int(k) in new_of]
    r.interval_knot = np.array([new_of[int(ik[i])] for i in keep])
    srt = np.argsort(r.interval_knot, kind="stable")
    r.interval_knot = r.interval_knot[srt]
    r.forces_c = np.asarray(result.forces_c)[keep][srt]
    r.gamma_c = np.asarray(result.gamma_c)[keep][srt]
    r.impact_knot = np.array([len(A) + len(B) - 1, len(A) + len(B) + len(C) - 1])
    return r


@pytest.fixture(scope="module")
def mode_library(small_flat, tmp_path_factory):
    result, samples = small_flat
    slow = _retimed(result, 0.55)
    path = tmp_path_factory.mktemp("modes") / "modes.h5"
    with LibraryWriter(path, gait_provenance()) as w:
        w.add_family("flat", {"speed": [0.5, 0.55]})
        w.add_gait("flat-speed0.500", result, samples, "flat", {"speed": 0.5})
        w.add_gait("flat-speed0.550", slow, sample(slow), "flat", {"speed": 0.55})
    with Library(path) as lib:
        yield lib


def _stance_points(b: Trajectory) -> np.ndarray:
    """(N, 2, 2) world (x, z) of the stance foot's two contact points of every sample."""
    chain = PlanarChain(default_robot().cfg["urdf_text"], b.q_names)
    out = np.zeros((b.n, 2, 2))
    for i, side in enumerate(b.stance_of_sample):
        for k, name in enumerate(n for n in b.contact_names if n.startswith(side + "_")):
            out[i, k] = chain.point(b.q[i], name)[0]
    return out


def test_touchdowns_far_apart_blend_at_the_blended_instant_with_the_stance_foot_fixed(mode_library):
    lib = mode_library
    a, c = (lib.get(g) for g in ("flat-speed0.500", "flat-speed0.550"))
    phase = [g.samples.touchdowns / g.duration for g in (a, c)]
    assert abs(phase[0][0] - phase[1][0]) > 0.1  # the corners touch down far apart in phase
    b = query(lib, "flat", {}, 0.53, allow_uncertified=True)
    w = dict(b.sources)
    assert b.method == "mode-aligned" and not b.exact and w["flat-speed0.550"] == pytest.approx(0.6)
    # each mode lasts the blended duration, so the touchdowns are the blended instants
    def lengths(g):
        starts = [g.t[g.mode == m][0] for m in range(3)]
        return np.diff(np.r_[starts, g.t[-1]])
    T = w["flat-speed0.500"] * lengths(a) + w["flat-speed0.550"] * lengths(c)
    np.testing.assert_allclose(b.touchdowns, np.cumsum(T)[:2], rtol=0, atol=1e-12)
    assert b.duration == pytest.approx(T.sum(), abs=1e-12)
    np.testing.assert_array_equal(b.mode, modes_at(b.touchdowns, b.t))
    # the stance foot stays exactly where it touched down, flat on the ground, on the blended foothold
    pts = _stance_points(b)
    for m in range(3):
        sel = b.mode == m
        assert np.max(np.abs(pts[sel] - pts[sel][0])) < 1e-9
        assert np.max(np.abs(pts[sel][:, :, 1])) < 1e-9  # flat, on the tread (height 0)
        np.testing.assert_allclose(pts[sel][0].mean(axis=0), b.footholds[m], atol=1e-9)
    # the foot that swings carries exactly no force
    for i, side in enumerate(b.stance_of_sample):
        for k, name in enumerate(b.contact_names):
            if not name.startswith(side + "_"):
                assert np.all(b.forces[i, k] == 0.0)
    # and the projected base velocity keeps the stance foot at rest; the swing foot lands exactly
    v = judge(b, Flat())
    assert v["stance_drift"].value < 1e-9 and v["stance_speed"].value < 1e-9 and v["swing_force"].value == 0.0
    assert v["penetration"].value > -1e-9
    # q is continuous across the touchdowns (no jump of the base when the stance foot changes)
    steps = np.max(np.abs(np.diff(b.q, axis=0)), axis=1)
    for td in b.touchdowns:
        i = int(np.searchsorted(b.t, td))
        assert steps[i - 1] < 2.0 * max(steps[i - 2], steps[i]), (td, steps[i - 2:i + 1])


def test_the_old_global_phase_blend_smears_the_touchdown(mode_library):
    old = query(mode_library, "flat", {}, 0.53, allow_uncertified=True, _method="global-phase")
    v = judge(old, Flat())
    assert old.method == "global-phase"
    assert {"stance_drift", "swing_force"} <= set(v.failures), v.summary()


def test_projection_is_the_identity_on_a_solved_gait(mode_library):
    g = mode_library.get("flat-speed0.500")
    model = _robot(mode_library, g)
    q, v, vd = g.q.copy(), g.v.copy(), g.vdot.copy()  # the knots: the solver's constraints hold there
    model.project(q, v, vd, np.array([SIDES.index(s) for s in g.stance])[g.mode], g.footholds[g.mode])
    assert np.max(np.abs(q - g.q)) < 1e-8
    assert np.max(np.abs(v - g.v)) < 1e-6
    assert np.max(np.abs(vd - g.vdot)) < 1e-4
    # a grid point at its stored rate is the gait's own samples; at another rate, restored exactly
    b = query(mode_library, "flat", {}, 0.5, 250.0, allow_uncertified=True)
    assert b.exact and b.method == "restored"
    on = np.isin(np.round(b.t * 1e6), np.round(g.samples.t * 1e6))
    idx = np.searchsorted(g.samples.t, b.t[on] - 1e-9)
    np.testing.assert_allclose(b.q[on], g.samples.q[idx], atol=1e-12)
    np.testing.assert_allclose(b.forces[on], g.samples.forces[idx], atol=1e-9)


def test_a_stance_split_at_another_point_blends_at_the_same_fraction_of_the_stance(small_flat, tmp_path, monkeypatch):
    """A periodic stride starts inside a stance, where the solver cut it; neighbouring stairs gaits cut
    it anywhere from 24 % to 78 % into the stance.  Here the corners are one real solve and the same
    gait cut later (its first mode 0.29 -> 0.40 s of the 0.50 s stance): every blend of the two is that
    gait, so its dense residual is the gait's own (7.1e-3 against 6.7e-3: the projection of the gait
    between its coarse knots).  Blended mode by mode (first with first) it mixed poses from different
    parts of the stance: 2.6e-2."""
    from gaitlib.library import interpolate
    result, samples = small_flat
    late = recut(result, 2)
    late.spec = result.spec.with_(speed=0.55)  # the same gait, filed at the next grid value
    path = tmp_path / "recut.h5"
    with LibraryWriter(path, gait_provenance()) as w:
        w.add_family("flat", {"speed": [0.5, 0.55]})
        w.add_gait("flat-speed0.500", result, samples, "flat", {"speed": 0.5})
        w.add_gait("flat-speed0.550", late, sample(late), "flat", {"speed": 0.55})
    with Library(path) as lib:
        own = judge(lib.get("flat-speed0.500").trajectory().at(1000.0), Flat())["residual"].value
        blend = query(lib, "flat", {}, 0.525, allow_uncertified=True).trajectory()
        assert blend._periodic
        cuts = blend._warp.cut
        assert abs(cuts[0] - cuts[1]) > 0.2  # the corners cut their stance far apart
        assert judge(blend.at(1000.0), Flat())["residual"].value <= 1.1 * own  # (the projection: the gait between its knots)
        monkeypatch.setattr(interpolate, "_periodic", lambda *a: False)  # first mode with first mode
        split = query(lib, "flat", {}, 0.525, allow_uncertified=True).trajectory()
        assert not split._periodic
        assert judge(split.at(1000.0), Flat())["residual"].value > 2.0 * own


def test_corners_with_other_stance_sequences_are_refused_by_name(small_flat, tmp_path):
    result, samples = small_flat
    other = copy.copy(result)
    other.stance = ["right", "left", "right"]
    other.spec = result.spec.with_(speed=0.55)
    path = tmp_path / "mixed.h5"
    with LibraryWriter(path, gait_provenance()) as w:
        w.add_family("flat", {"speed": [0.5, 0.55]})
        w.add_gait("flat-speed0.500", result, samples, "flat", {"speed": 0.5})
        w.add_gait("flat-speed0.550", other, samples, "flat", {"speed": 0.55})
    with Library(path) as lib, pytest.raises(ModeMismatch, match="different stance sequences"):
        query(lib, "flat", {}, 0.52, allow_uncertified=True)


def test_the_judge_passes_a_solved_gait_and_flags_a_broken_one(mode_library):
    s = mode_library.get("flat-speed0.500").samples
    ok = judge(s, Flat())
    # the coarse (5+9+5 knots) solve's own residual between knots is about 6e-3: only that may fail
    assert set(ok.failures) <= {"residual"} and ok["residual"].value < 0.01, ok.summary()
    assert set(ok.figures) == set(THRESHOLDS) and ok.to_dict()["passed"] is ok.passed
    broken = copy.deepcopy(s)
    mid = np.flatnonzero(broken.mode == 1)[len(np.flatnonzero(broken.mode == 1)) // 2]
    broken.q[mid, 0] += 0.005  # the base, so the stance foot, jumps 5 mm forward
    right_toe = broken.contact_names.index("right_toe")
    left = np.flatnonzero(broken.stance_of_sample == "left")[3]
    broken.forces[left, right_toe, 1] = 20.0  # 20 N on the swinging right foot
    bad = judge(broken, Flat())
    assert {"stance_drift", "swing_force", "residual"} <= set(bad.failures), bad.summary()
    assert bad["residual"].value > 0.1 and bad["residual"].t in (broken.t[mid], broken.t[left])
    assert bad["stance_drift"].value == pytest.approx(0.005, abs=1e-4) and bad["stance_drift"].t == broken.t[mid]
    assert bad["swing_force"].which == "right_toe" and bad["swing_force"].value == pytest.approx(20.0)


def test_planar_kinematics_matches_the_planner_model_and_finite_differences():
    robot = default_robot()
    chain = PlanarChain(robot.cfg["urdf_text"], robot.q_names)
    rng = np.random.default_rng(3)
    q, v = rng.normal(size=(4, robot.nq)) * 0.5, rng.normal(size=(4, robot.nq))
    names = list(robot.sx_points)
    pts = np.array([np.array(robot.f_points(x)).reshape(-1, 2) for x in q])
    for k, frame in enumerate(names):
        np.testing.assert_allclose(chain.point(q, frame), pts[:, k], atol=1e-12)
        link, local = chain.attached(frame)
        seg = chain.segments(link, local)
        p, J, bias = seg.evaluate(q, v)
        np.testing.assert_allclose(p, pts[:, k], atol=1e-12)
        eps = 1e-6
        Jn = np.stack([(seg.evaluate(q + eps * e, v)[0] - seg.evaluate(q - eps * e, v)[0]) / (2 * eps)
                       for e in np.eye(robot.nq)], axis=-1)
        np.testing.assert_allclose(J, Jn, atol=1e-8)
        Jdot = (seg.evaluate(q + eps * v, v)[1] - seg.evaluate(q - eps * v, v)[1]) / (2 * eps)
        np.testing.assert_allclose(bias, np.einsum("nij,nj->ni", Jdot, v), atol=1e-7)


def test_the_projections_inertia_and_constraint_match_drake():
    """The projection's mass matrix (from the URDF's inertias) is Drake's ``CalcMassMatrix``; its
    stance constraint's Jacobian and ``Jdot v`` are Drake's for the centre of the foot's points and
    the foot angle's; ``project`` leaves the foot on its foothold, at rest, at the asked acceleration,
    by the least change in the mass metric (no other change with the same constraint rows is smaller)."""
    from gaitlib.generator.check import _Eval
    from pydrake.multibody.tree import JacobianWrtVariable

    robot = default_robot()
    contacts = tuple(n for s in SIDES for n in robot.cfg["contacts"][s])
    from gaitlib.library.projection import StanceModel
    model = StanceModel(robot.cfg["urdf_text"], tuple(robot.q_names), tuple(robot.u_names), contacts)
    ev = _Eval(list(robot.q_names), list(robot.u_names))
    P = ev.plant
    rng = np.random.default_rng(11)
    q, v = rng.normal(size=(5, robot.nq)) * 0.4, rng.normal(size=(5, robot.nq))
    M = model.mass_matrix(q)
    for i in range(len(q)):
        ev.set(q[i], v[i])
        np.testing.assert_allclose(M[i], P.CalcMassMatrix(ev.ctx)[np.ix_(ev.vi, ev.vi)], rtol=1e-10, atol=1e-12)
        for side_i, side in enumerate(SIDES):
            toe, heel = (n for n in ev.names if n.startswith(side + "_"))
            _, J, bias = model.constraint(q[i:i + 1], np.array([side_i]), np.zeros((1, 2)), v[i:i + 1])
            Jd = 0.5 * (ev.jac(toe) + ev.jac(heel))
            bd = sum(P.CalcBiasTranslationalAcceleration(ev.ctx, JacobianWrtVariable.kV, ev.frames[n], np.zeros(3),
                                                         P.world_frame(), P.world_frame()).ravel()[[0, 2]]
                     for n in (toe, heel)) / 2
            np.testing.assert_allclose(J[0, :2], Jd, atol=1e-12)
            np.testing.assert_allclose(bias[0, :2], bd, atol=1e-10)
    side = np.array([0, 1, 0, 1, 0])
    hold = model.constraint(q, side, np.zeros((5, 2)))[0][:, :2] + rng.normal(size=(5, 2)) * 2e-3
    target = rng.normal(size=(5, 3)) * 0.05
    q1, v1, a1 = q.copy(), v.copy(), v[::-1].copy()
    model.project(q1, v1, a1, side, hold, accel=target)
    err, J, bias = model.constraint(q1, side, hold, v1)
    assert np.max(np.abs(err)) < 1e-12
    assert np.max(np.abs(np.einsum("nkj,nj->nk", J, v1))) < 1e-12
    np.testing.assert_allclose(np.einsum("nkj,nj->nk", J, a1) + bias, target, atol=1e-10)
    # least change: the velocity change is M-orthogonal to every direction that keeps J v
    dv = v1 - v
    for i in range(len(q)):
        null = np.linalg.svd(J[i])[2][3:].T  # (nq, nq - 3): J null = 0
        assert np.max(np.abs(null.T @ M[i] @ dv[i])) < 1e-9  # M at the configuration asked


def test_the_rest_answer_carries_the_hybrid_structure(live_server, real_library):
    import httpx

    with httpx.Client(base_url=live_server.url, timeout=30) as c:
        doc = c.get("/api/query", params={"family": "flat", "speed": 0.525, "allow_uncertified": "true"}).json()
    with Library(real_library) as lib:  # not certified: the answer says so, and is given when allowed
        b = query(lib, "flat", {}, 0.525, allow_uncertified=True)
    assert doc["certificate"] == b.certificate.to_dict() and not doc["certificate"]["passed"]
    assert "not certified" in doc["certificate"]["failures"][0]
    assert doc["method"] == "mode-aligned" and doc["stance"] == b.stance == ["left", "right", "left"]
    np.testing.assert_allclose(doc["touchdowns"], b.touchdowns, rtol=0, atol=1e-12)
    assert doc["mode"] == b.mode.tolist() and len(doc["mode"]) == len(doc["t"])
    np.testing.assert_allclose(doc["footholds"], b.footholds, atol=1e-12)


def test_the_blends_trajectory_keeps_its_guarantees_at_any_time(mode_library):
    """Between the stored samples too (issue 20): at 1 kHz and at random times the stance foot
    stays on its blended foothold, the swinging foot carries no force, the touchdowns fall at
    the blended instants."""
    b = query(mode_library, "flat", {}, 0.53, allow_uncertified=True)
    tr = b.trajectory()
    rng = np.random.default_rng(20)
    for s in (tr.at(1000.0), tr.sample(np.sort(rng.uniform(tr.start, tr.end, 300))), tr.at(2000.0)):
        np.testing.assert_array_equal(s.touchdowns, b.touchdowns)
        np.testing.assert_array_equal(s.mode, modes_at(b.touchdowns, s.t))
        pts = _stance_points(s)
        for m in range(3):
            sel = s.mode == m
            np.testing.assert_allclose(pts[sel].mean(axis=1), np.broadcast_to(b.footholds[m], (sel.sum(), 2)),
                                       rtol=0, atol=1e-9)
            assert np.max(np.abs(pts[sel][:, :, 1])) < 1e-9
        for i, side in enumerate(s.stance_of_sample):
            off = [k for k, n in enumerate(s.contact_names) if not n.startswith(side + "_")]
            assert np.all(s.forces[i, off] == 0.0)
    v = judge(tr.at(1000.0), Flat())
    assert v["stance_drift"].value < 1e-9 and v["stance_speed"].value < 1e-9 and v["swing_force"].value == 0.0


def test_the_projections_constraint_and_stance_acceleration_match_finite_differences():
    """``StanceModel.constraint``'s Jacobian is the derivative of its error, its ``Jdot v`` the time
    derivative of ``J v`` along ``v``, ``stance_accel`` (written without J) is ``J vdot + Jdot v``,
    and ``mass_matrix`` (a trigonometric sum; the test above compares it with Drake's) is symmetric
    positive definite: at random states, both feet, by central differences."""
    from gaitlib.library.projection import StanceModel

    robot = default_robot()
    contacts = tuple(n for s in SIDES for n in robot.cfg["contacts"][s])
    m = StanceModel(robot.cfg["urdf_text"], tuple(robot.q_names), tuple(robot.u_names), contacts)
    rng = np.random.default_rng(17)
    n, eps = 6, 1e-6
    q, v, a = rng.normal(size=(n, m.nq)) * 0.4, rng.normal(size=(n, m.nq)), rng.normal(size=(n, m.nq))
    side, hold = np.arange(n) % 2, rng.normal(size=(n, 2))
    err, J, bias = m.constraint(q, side, hold, v)
    Jn = np.stack([(m.constraint(q + eps * e, side, hold)[0] - m.constraint(q - eps * e, side, hold)[0]) / (2 * eps)
                   for e in np.eye(m.nq)], axis=-1)
    np.testing.assert_allclose(J, Jn, atol=1e-8)
    Jdot = (m.constraint(q + eps * v, side, hold)[1] - m.constraint(q - eps * v, side, hold)[1]) / (2 * eps)
    np.testing.assert_allclose(bias, np.einsum("nij,nj->ni", Jdot, v), atol=1e-7)
    np.testing.assert_allclose(m.stance_accel(q, v, a, side), np.einsum("nij,nj->ni", J, a) + bias, atol=1e-12)
    M = m.mass_matrix(q)
    np.testing.assert_allclose(M, M.transpose(0, 2, 1), atol=1e-14)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_the_projection_computes_what_its_first_implementation_did():
    """``StanceModel`` (mass matrix, constraint, ``Jdot v``, stance acceleration, touchdown change,
    projection with and without a target acceleration) against arrays frozen from its first numpy
    implementation (commit 6fa701a) at 12 states a few millimetres off both feet's footholds, as
    blends are: a faster rewrite must compute the same numbers (to rounding)."""
    from pathlib import Path

    from gaitlib.library.projection import StanceModel

    ref = np.load(Path(__file__).parent / "data" / "projection_reference.npz")
    robot = default_robot()
    contacts = tuple(n for s in SIDES for n in robot.cfg["contacts"][s])
    m = StanceModel(robot.cfg["urdf_text"], tuple(robot.q_names), tuple(robot.u_names), contacts)
    q, v, a, side, hold = (ref[k] for k in ("q", "v", "vdot", "side", "hold"))
    close = lambda x, key, atol=1e-11: np.testing.assert_allclose(x, ref[key], rtol=1e-10, atol=atol, err_msg=key)
    close(m.mass_matrix(q), "M")
    for x, key in zip(m.constraint(q, side, hold, v), ("c_err", "c_J", "c_bias")):
        close(x, key)
    close(m.stance_accel(q, v, a, side), "stance_accel")
    close(m.touchdown_change(q, side, hold, ref["landing"], ref["target"]), "touchdown")
    for accel, tag in ((ref["accel"], "p"), (None, "p0")):
        q1, v1, a1 = q.copy(), v.copy(), a.copy()
        m.project(q1, v1, a1, side, hold, accel=accel)
        for x, key in zip((q1, v1, a1), ("q", "v", "vdot")):
            close(x, f"{tag}_{key}", 1e-9)
