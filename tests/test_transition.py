"""Transitions between library gaits (issue 18, item 2): the grid points and their errors, the
joined terrain, the boundary rows of a transition's program, and (slow) a solved transition that
passes the check, is written to T.h5 and walks A -> T -> B in the simulation."""

import json

import numpy as np
import pytest
from gaitlib.generator.modes import FixedStates, Mode, ModeSequence
from gaitlib.generator.solve import robot
from gaitlib.generator.spec import EXPERIMENTS
from gaitlib.generator.terrain import Flat, Joined, Piles, Stairs, terrain_from_dict
from gaitlib.generator.transcription import Dircon
from gaitlib.generator.transition import TransitionError, end_foothold, join_terrain, parse_point

from gaitlib.cli import main


def test_points_are_parsed_in_the_familys_axis_order():
    p = parse_point("stairs:speed=0.4,rise=-0.04", "--from")
    assert p.family == "stairs" and list(p.grid) == ["rise", "speed"]
    assert p.gait_id() == "stairs-rise-0.040-speed0.400"


@pytest.mark.parametrize("text, words", [
    ("flit:speed=0.3", ["--from", "unknown family 'flit'", "flat"]),
    ("flat:sped=0.3", ["no axis 'sped'", "speed"]),
    ("flat:speed=3", ["speed = 3", "valid range"]),
    ("flat:speed=fast", ["speed must be a number"]),
    ("stairs:speed=0.4", ["missing axis", "rise"]),
    ("flat", ["flat:speed=V"]),
])
def test_bad_points_are_named(text, words):
    with pytest.raises(TransitionError) as e:
        parse_point(text, "--from")
    assert all(w in str(e.value) for w in words), str(e.value)


def test_flat_then_stairs_join_at_the_first_stair():
    s = Stairs(rise=0.04, run=0.22)
    t = join_terrain(Flat(), s, 2, 0.2)
    assert isinstance(t, Joined) and terrain_from_dict(t.to_dict()) == t
    assert t.tread(0).z == 0.0 and t.tread(1).z == pytest.approx(0.04) and t.tread(2).z == pytest.approx(0.08)
    assert t.x_join == pytest.approx(0.1) and t.tread(1).x0 == pytest.approx(0.1)
    (r,) = t.risers_around(0)
    assert r.up and r.x == pytest.approx(0.1) and r.width_low == pytest.approx(0.22)  # not all of the flat ground
    assert [z for _, z in t.edges(-1.0, 0.6)] == pytest.approx([0.04, 0.08, 0.12])
    assert t.height_at(0.05) == 0.0 and t.height_at(0.2) == pytest.approx(0.04)
    down = join_terrain(s, Flat(), 3, 0.2)  # off the last stair onto flat ground one rise up
    assert down.tread(2).z == pytest.approx(0.08) and down.tread(3).z == pytest.approx(0.12)
    assert down.tread(3).x0 == pytest.approx(s.tread(2).x1) and down.tread(3).x1 > 100
    piles = join_terrain(Flat(), Piles(length=0.25, gap=0.1), 2, 0.2)
    assert piles.risers_around(1) == [] and piles.height_at(piles.x_join + 0.3) == -0.3  # the first gap
    assert join_terrain(s, s, 2, 0.2) is s  # a speed change walks its own terrain


def test_a_joined_terrain_finds_the_treads_behind_the_transition():
    """A walk starts A's strides before the transition (4 treads back on stairs): the simulation
    judges a touchdown there against the tread under it (it once found none below tread -2)."""
    down = join_terrain(Stairs(rise=0.02, run=0.22), Flat(), 2, 0.2)
    assert [down.tread_index(x) for x in (-0.9, -0.6, -0.3, 0.0, 5.0)] == [-4, -3, -1, 0, 2]
    off = join_terrain(Piles(length=0.25, gap=0.1), Flat(), 2, 0.2)
    assert [off.tread_index(x) for x in (-1.05, -0.7, 0.0)] == [-3, -2, 0]


def test_pairs_that_cannot_join_are_named():
    with pytest.raises(TransitionError, match="piles gait and a stairs gait cannot be joined"):
        join_terrain(Piles(length=0.25, gap=0.1), Stairs(rise=0.04, run=0.22), 2, 0.2)
    with pytest.raises(TransitionError, match="cannot be joined"):
        join_terrain(Stairs(rise=0.04, run=0.22), Stairs(rise=-0.04, run=0.22), 2, 0.2)


def _box(d, var):
    """The bounds of ``var`` in effect: every bounding box of the program on it, intersected."""
    lo, hi, found = -np.inf, np.inf, False
    for b in d.prog.bounding_box_constraints():
        for i, v in enumerate(b.variables()):
            if v.EqualTo(var):
                lo, hi, found = max(lo, b.evaluator().lower_bound()[i]), min(hi, b.evaluator().upper_bound()[i]), True
    if not found:
        raise KeyError(var)
    return lo, hi


def test_the_boundary_rows_of_a_five_mode_transition():
    """Start in boxes around A's state; the end's base x relative to the last foothold, its z
    relative to the last tread; the mean speed between A's and B's."""
    r = robot()
    rng = np.random.default_rng(0)
    # states inside the joint limits and the base's height bounds (those rows hold as well)
    joint = np.isfinite(r.q_lower) & np.isfinite(r.q_upper)
    mid = np.where(joint, 0.5 * (np.where(joint, r.q_lower, 0.0) + np.where(joint, r.q_upper, 0.0)), 0.0)
    qa, qb = (mid + rng.uniform(-0.1, 0.1, r.nq) for _ in range(2))
    va, vb = (rng.uniform(-0.1, 0.1, r.nq) for _ in range(2))
    qa[1], qb[0], qb[1] = 0.7, 0.05, 0.7
    terrain = join_terrain(Flat(), Stairs(rise=0.04, run=0.22), 4, 0.2)
    modes = tuple(Mode("left" if i % 2 == 0 else "right", i, 4, (0.1, 0.6)) for i in range(5))
    seq = ModeSequence(modes, terrain, FixedStates(qa, va, qb, vb, tol_q=1e-3, tol_v=1e-2, speed=(0.3, 0.8)))
    d = Dircon(EXPERIMENTS["flat"], r, seq)
    assert len(d.impacts) == 4 and [p.tread_z for p in d.plans] == pytest.approx([0.0, 0.04, 0.08, 0.12, 0.16])
    for j in range(r.nq):
        assert _box(d, d.q[0, j]) == pytest.approx((qa[j] - 1e-3, qa[j] + 1e-3))
        assert _box(d, d.v[0, j]) == pytest.approx((va[j] - 1e-2, va[j] + 1e-2))
        assert _box(d, d.v[-1, j]) == pytest.approx((vb[j] - 1e-2, vb[j] + 1e-2))
    for j in range(2, r.nq):
        assert _box(d, d.q[-1, j]) == pytest.approx((qb[j] - 1e-3, qb[j] + 1e-3))
    assert _box(d, d.q[-1, 1]) == pytest.approx((0.7 + 0.16 - 1e-3, 0.7 + 0.16 + 1e-3))
    rel = [b for b in d.prog.linear_constraints() if b.variables()[0].EqualTo(d.q[-1, 0])]
    (b,) = rel
    assert b.variables()[1].EqualTo(d.xf[4]) and list(b.evaluator().GetDenseA()[0]) == [1.0, -1.0]
    assert b.evaluator().lower_bound()[0] == pytest.approx(0.05 - 1e-3)
    # the stride is the base's advance; the mean speed rows bound it by the duration
    x = np.zeros(d.prog.num_vars())
    idx = d.prog.FindDecisionVariableIndices
    x[idx(d.h)] = 0.02
    T = 0.02 * sum(p.knots - 1 for p in d.plans)
    x[idx([d.q[-1, 0]])] = 0.5 * T
    x[idx([d.stride])] = 0.5 * T
    for b in d.prog.GetAllConstraints():
        vs = list(b.variables())
        if vs and vs[0].EqualTo(d.stride):
            val = d.prog.EvalBinding(b, x)
            assert np.all(val >= b.evaluator().lower_bound() - 1e-12) and np.all(val <= b.evaluator().upper_bound() + 1e-12)


@pytest.mark.parametrize("argv, words", [
    (["--from", "flit:speed=0.3", "--to", "flat:speed=0.5"], ["unknown family 'flit'"]),
    (["--from", "flat:sped=0.3", "--to", "flat:speed=0.5"], ["no axis 'sped'"]),
    (["--from", "flat:speed=0.3", "--to", "flat:speed=0.5", "--steps", "5"], ["--steps 5", "[2, 4]"]),
    (["--from", "flat:speed=0.3", "--to", "flat:speed=0.5", "--steps", "1"], ["--steps 1", "[2, 4]"]),
    (["--from", "piles:gap=0.1,speed=0.5", "--to", "stairs:rise=0.04,speed=0.4"], ["cannot be joined"]),
])
def test_bad_transitions_exit_2_naming_the_option(argv, words, tmp_path, capsys):
    assert main(["transition", *argv, "--out", str(tmp_path / "t.h5")]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    assert not (tmp_path / "t.h5").exists()


def test_the_last_foothold_stands_on_its_tread_where_b_stands_on_its_own():
    """B walks on from the transition's last foothold over treads laid out as its own: that foothold
    stands as far from its tread's centre as B's does from its own (a stairs-up transition that
    ended 1 cm further forward made every later toe of B strike the next riser at lift-off)."""
    stairs = Stairs(rise=0.04, run=0.22)
    t = join_terrain(Flat(), stairs, 2, 0.2)
    last = t.tread(2)
    for x_b in (0.02, 0.44 - 0.015, -0.22 + 0.03):  # B's foothold on tread 0, 2 and -1
        own = stairs.tread(round(x_b / 0.22))
        assert end_foothold(stairs, x_b, t, 2) - 0.5 * (last.x0 + last.x1) == pytest.approx(x_b - 0.5 * (own.x0 + own.x1))
    piles = Piles(length=0.25, gap=0.1)
    tp = join_terrain(Flat(), piles, 3, 0.2)
    assert end_foothold(piles, 0.35 + 0.01, tp, 3) == pytest.approx(0.5 * (tp.tread(3).x0 + tp.tread(3).x1) + 0.01)
    assert end_foothold(Flat(), 0.3, join_terrain(stairs, Flat(), 2, 0.2), 2) is None  # B may start anywhere


def test_a_pinned_last_foothold_and_a_pinned_first_knot():
    """``FixedStates.foothold_end`` boxes the last foothold; the first knot of a sequence pinned to
    A's state carries no apex or riser rows (A's swing foot cleared A's terrain, not the stair ahead:
    every flat -> stairs-up transition was infeasible on that row), while a periodic gait's does."""
    r = robot()
    q0 = np.zeros(r.nq)
    terrain = join_terrain(Flat(), Stairs(rise=0.04, run=0.22), 2, 0.2)
    modes = tuple(Mode("left" if i % 2 == 0 else "right", i, 4, (0.1, 0.6)) for i in range(3))
    seq = ModeSequence(modes, terrain, FixedStates(q0, q0, q0, q0, foothold_end=0.45))
    d = Dircon(EXPERIMENTS["flat"], r, seq)
    assert _box(d, d.xf[2]) == pytest.approx((0.45 - 1e-3, 0.45 + 1e-3))
    interior, apex = d._swing_interior()[0][:2]
    assert not interior and not apex
    assert d._swing_interior()[1][0]  # the next knot's riser rows stay
    periodic = Dircon(EXPERIMENTS["stairs"], r)
    assert periodic._swing_interior()[0][:2] == (True, True)
    no_pin = Dircon(EXPERIMENTS["flat"], r, ModeSequence(modes, terrain, FixedStates(q0, q0, q0, q0)))
    assert _box(no_pin, no_pin.xf[2])[1] - _box(no_pin, no_pin.xf[2])[0] > 0.05  # the tread's safe interval


@pytest.mark.slow
def test_a_value_off_the_librarys_grid_is_named(real_library, tmp_path, capsys):
    argv = ["transition", "--from", "flat:speed=0.5", "--to", "flat:speed=0.6", "--library", str(real_library),
            "--out", str(tmp_path / "t.h5")]
    assert main(argv) == 2
    assert "speed = 0.6 is not on the library's grid; valid: [0.5, 0.55]" in capsys.readouterr().err


@pytest.mark.slow
def test_a_transition_solves_checks_and_walks_a_t_b(real_library, tmp_path, capsys):
    """flat 0.50 -> 0.55 m/s in 2 steps (then 0.55 -> 0.50 in 3, ending at B's mid-stride): solved,
    the independent check passed, T.h5 holds A, T and B, and ``simulate T.h5`` walks them."""
    for steps, (a, b) in ((2, ("0.5", "0.55")), (3, ("0.55", "0.5"))):
        out = tmp_path / f"t{steps}.h5"
        argv = ["transition", "--from", f"flat:speed={a}", "--to", f"flat:speed={b}", "--steps", str(steps),
                "--library", str(real_library), "--out", str(out), "--json"]
        assert main(argv) == 0, capsys.readouterr().err
        s = json.loads(capsys.readouterr().out)
        assert s["status"] == "solved" and s["check_passed"] and s["peak_torque_nm"] <= 50.0
        from gaitlib.library.reader import Library

        with Library(out) as lib:
            assert sorted(lib.families()) == ["flat", "transition"]
            (t,) = lib.list("transition")
            g = lib.get(t.gait_id)
            assert g.spec["kind"] == "transition" and g.spec["steps"] == steps
            assert len(g.stance) == steps + 1 and len(g.impact_knot) == steps
        assert main(["simulate", str(out), "--strides", "2", "--json"]) == 0, capsys.readouterr().err
        assert json.loads(capsys.readouterr().out)["success"]


@pytest.mark.slow
@pytest.mark.parametrize("rise", ["0.04", "-0.08"])
def test_flat_onto_stairs_up_and_down_solves_checks_and_walks_on(rise, tmp_path, capsys):
    """flat 0.4 m/s -> stairs 0.4 m/s in 2 steps, A and B solved first: the transition stands
    its last foot on its tread where B stands (else B's toe struck the next riser at lift-off,
    +4 cm), keeps its heel off the corner stepped down (-8 cm: it struck it), passes the check
    and walks A -> T -> B for 4 strides of B."""
    out = tmp_path / "t.h5"
    argv = ["transition", "--from", "flat:speed=0.4", "--to", f"stairs:rise={rise},speed=0.4",
            "--out", str(out), "--json"]
    assert main(argv) == 0, capsys.readouterr().err
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "solved" and s["check_passed"], s
    assert main(["simulate", str(out), "--strides", "4", "--json"]) == 0, capsys.readouterr().err
    walk = json.loads(capsys.readouterr().out)
    assert walk["success"] and walk["touchdowns_ok"] == walk["touchdowns_planned"], walk["failure_reason"]


def test_transitions_are_stored_with_their_ends_and_counted(tmp_path, capsys):
    """Schema v2's added fields: several transitions in one file (family ``transition``, no grid),
    each with ``from`` and ``to`` gait ids; ``gaitlib info`` counts them apart from the gaits."""
    from gaitlib.library.reader import Library
    from gaitlib.library.writer import LibraryWriter

    from gaitlib.cli_library import library_info
    from tests.test_library import PROV, make

    path = tmp_path / "t.h5"
    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": [0.3, 0.5]})
        for s in (0.3, 0.5):
            w.add_gait(f"flat-v{s:.2f}", *make(0.0, s), "flat", {"speed": s})
        with pytest.raises(ValueError, match=r"end gait\(s\) \['flat-v0.80'\] are not written yet"):
            w.add_transition("t-bad", *make(0.0, 0.4), "flat-v0.30", "flat-v0.80")
        w.add_transition("t-up", *make(0.0, 0.4), "flat-v0.30", "flat-v0.50")
        w.add_transition("t-down", *make(0.0, 0.4, status="failed", reason="IPOPT: restoration failed",
                                          arrays=False), "flat-v0.50", "flat-v0.30")
    with Library(path) as lib:
        ts = {t.info.gait_id: (t.source, t.target, t.info.status) for t in lib.transitions()}
        assert ts == {"t-up": ("flat-v0.30", "flat-v0.50", "solved"),
                      "t-down": ("flat-v0.50", "flat-v0.30", "failed")}
        info = library_info(lib)
    assert info["total"] == 2 and info["solved"] == 2 and "transition" not in info["families"]
    tr = info["transitions"]
    assert (tr["total"], tr["solved"], tr["walked"]) == (2, 1, 1)
    assert [(t["gait_id"], t["from"], t["to"]) for t in tr["list"]] == [
        ("t-down", "flat-v0.50", "flat-v0.30"), ("t-up", "flat-v0.30", "flat-v0.50")]
    capsys.readouterr()
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "transitions: 1/2 solved, 1 walked" in out and "t-up: flat-v0.30 -> flat-v0.50" in out, out
