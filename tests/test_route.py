"""Routes (issue 18, item 4): a route string parsed against a library with named errors per leg, its
legs and stored transitions assembled into one continuous trajectory (``library.route``, stitched by
``library.stitch``), ``gaitlib plan`` writing PLAN.h5 (``library.plan_file``).

Two libraries: a synthetic one (``tests.test_library.make`` gaits and transitions, no solve) for the
errors and the bookkeeping, and ``route_library`` (conftest: the real flat gaits of ``real_library`` and
stand-in transitions whose ends are exactly their gaits' states) for continuity.  The slow test solves
real transitions and checks the junctions are continuous within the transitions' boundary tolerance."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from gaitlib.library.reader import IntegrityError, Library
from gaitlib.library.route import RouteError, RouteNotCertified, RouteNotServed, parse_route, plan_route

from gaitlib.cli import main
from tests.test_library import PROV, certify_all, make

SPEEDS = [0.3, 0.5, 0.7]


def _tid(a: float, b: float) -> str:
    return f"transition-flat-v{a:.2f}-to-flat-v{b:.2f}-steps2"


def _transition(a: float, b: float, walked: bool | None = True, status: str = "solved"):
    rec, samples = make(0.0, 0.4, status=status, reason="" if status == "solved" else "IPOPT: restoration failed",
                        arrays=status == "solved")
    rec.spec = {"kind": "transition", "steps": 2, "terrain": {"kind": "stairs", "rise": 0.0, "run": 0.22},
                "to": {"time_s": 0.0}}
    rec.simulation = None if walked is None else {"success": walked, "failure_reason": "" if walked else "fell"}
    return rec, samples


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> Path:
    """Flat at 0.3, 0.5, 0.7 m/s and stairs (rise 0, 0.03 at 0.5 m/s), synthetic; transitions 0.3 -> 0.5
    and 0.5 -> 0.3 (walked), 0.5 -> 0.7 (not simulated), 0.7 -> 0.5 (failed)."""
    path = tmp_path_factory.mktemp("route") / "synthetic.h5"
    from gaitlib.library.writer import LibraryWriter

    with LibraryWriter(path, PROV) as w:
        w.add_family("flat", {"speed": SPEEDS})
        w.add_family("stairs", {"rise": [0.0, 0.03], "speed": [0.5]})
        certify_all(w, "flat", [3])
        for s in SPEEDS:
            w.add_gait(f"flat-v{s:.2f}", *make(0.0, s), "flat", {"speed": s})
        for r in (0.0, 0.03):
            w.add_gait(f"stairs-r{r:.3f}", *make(r, 0.5), "stairs", {"rise": r, "speed": 0.5})
        for a, b, kw in ((0.3, 0.5, {}), (0.5, 0.3, {}), (0.5, 0.7, {"walked": None}), (0.7, 0.5, {"status": "failed"})):
            w.add_transition(_tid(a, b), *_transition(a, b, **kw), f"flat-v{a:.2f}", f"flat-v{b:.2f}")
    return path


@pytest.fixture(scope="module")
def lib(synthetic):
    with Library(synthetic) as lib:
        yield lib


# ------------------------------------------------------------------ parsing
@pytest.mark.parametrize("route, words", [
    ("", ["the route is empty", "strides=N"]),
    ("  ", ["the route is empty"]),
    ("hill:speed=0.5:strides=2", ["leg 0 'hill:speed=0.5:strides=2'", "unknown family 'hill'", "['flat', 'stairs']"]),
    ("flat:sped=0.5:strides=2", ["leg 0", "no axis 'sped'", "['speed']"]),
    ("stairs:speed=0.5:strides=2", ["leg 0", "missing axis ['rise']"]),
    ("flat:speed=0.9:strides=2", ["speed = 0.9 is outside the valid range [0.3, 0.7]"]),
    ("flat:speed=fast:strides=2", ["speed must be a number"]),
    ("flat:speed=0.5", ["leg 0 'flat:speed=0.5'", "end the leg with :strides=N or :steps=N"]),
    ("flat:speed=0.5:strides=0", ["strides must be a positive integer of at most 50, got '0'"]),
    ("flat:speed=0.5:steps=2.5", ["steps must be a positive integer", "'2.5'"]),
    ("flat:speed=0.5:strides=-1", ["strides must be a positive integer"]),
    ("flat:speed=0.5:strides=\u00b2", ["strides must be a positive integer"]),
    ("flat:speed=0.5:strides=51", ["at most 50"]),
    ("flat:speed=0.5:paces=2", ["end the leg with :strides=N or :steps=N"]),
    ("flat:speed=0.5:strides=2;", ["leg 1 '' is empty"]),
    ("flat:speed=0.5:strides=1;stairs:rise=0.03,speed=0.5,speed=0.5:strides=1", ["leg 1", "speed is given twice"]),
    (";".join(["flat:speed=0.5:strides=1"] * 51), ["51 legs, more than 50"]),
])
def test_bad_routes_are_named(lib, route, words):
    with pytest.raises(RouteError) as e:
        plan_route(lib, route)
    assert all(w in str(e.value) for w in words), str(e.value)
    assert e.value.field == "route"


def test_a_route_parses_into_legs_in_axis_order(lib):
    legs = parse_route(" flat:speed=0.3:strides=2 ; stairs:speed=0.5,rise=0.03:steps=4", lib)
    assert [(x.index, x.family, x.point, x.unit, x.count, x.steps) for x in legs] == [
        (0, "flat", {"speed": 0.3}, "strides", 2, 4), (1, "stairs", {"rise": 0.03, "speed": 0.5}, "steps", 4, 4)]
    assert legs[1].text == "stairs:speed=0.5,rise=0.03:steps=4"


# ------------------------------------------------------------------ what the library cannot serve
@pytest.mark.parametrize("route, error, words", [
    ("flat:speed=0.3:strides=1;flat:speed=0.7:strides=1", RouteNotServed,
     ["between leg 0 'flat:speed=0.3:strides=1' and leg 1 'flat:speed=0.7:strides=1'", "no solved transition from "
      "flat-v0.30 to flat-v0.70", "it has: ['flat-v0.50']", "[[transitions]] from = \"flat:speed=0.3\", to = "
      "\"flat:speed=0.7\"", "gaitlib transition"]),
    ("flat:speed=0.7:strides=1;flat:speed=0.5:strides=1", RouteNotServed,
     ["between leg 0", "and leg 1", "no stored transition solved", _tid(0.7, 0.5), "failed (IPOPT: restoration failed)"]),
    ("flat:speed=0.4:strides=1;flat:speed=0.5:strides=1", RouteNotServed,
     ["leg 0 'flat:speed=0.4:strides=1' lies between grid points", "transitions between grid gaits only"]),
    ("flat:speed=0.5:strides=1;flat:speed=0.7:strides=1", RouteNotCertified,
     [f"transition {_tid(0.5, 0.7)!r} not simulated", "allow_uncertified=true"]),
    ("flat:speed=0.3:steps=3;flat:speed=0.5:strides=1", RouteError,
     ["leg 0 'flat:speed=0.3:steps=3': 3 steps from where it starts end mid-stride", "valid steps here are 2, 4, 6"]),
])
def test_a_route_the_library_cannot_serve_is_named(lib, route, error, words):
    with pytest.raises(error) as e:
        plan_route(lib, route)
    assert type(e.value) is error and all(w in str(e.value) for w in words), str(e.value)


def test_an_uncertified_transition_is_used_when_allowed_and_listed(lib):
    r = plan_route(lib, "flat:speed=0.5:strides=1;flat:speed=0.7:strides=1", allow_uncertified=True)
    assert r.uncertified == [(_tid(0.5, 0.7), "not simulated")] and not r.certified
    assert [x["kind"] for x in r.legs] == ["leg", "transition", "leg"] and r.legs[1]["usable"] is False


# ------------------------------------------------------------------ the answer's structure
def test_legs_and_transitions_follow_one_another_with_every_touchdown(lib):
    r = plan_route(lib, "flat:speed=0.3:strides=2;flat:speed=0.5:steps=2;flat:speed=0.5:strides=1;"
                        "flat:speed=0.3:steps=3", rate_hz=200)
    kinds = [(x["kind"], x["gait_id"]) for x in r.legs]
    assert kinds == [("leg", "flat-v0.30"), ("transition", _tid(0.3, 0.5)), ("leg", "flat-v0.50"),
                     ("leg", "flat-v0.50"), ("transition", _tid(0.5, 0.3)), ("leg", "flat-v0.30")]
    assert [x["t1"] for x in r.legs[:-1]] == [x["t0"] for x in r.legs[1:]] and r.legs[0]["t0"] == 0.0
    assert r.t[-1] == pytest.approx(r.legs[-1]["t1"]) and r.rate_hz == 200 and np.all(np.diff(r.t) > 0)
    # steps: 4 + transition 2 + 2 + 2 + transition 2 + 3
    assert len(r.touchdowns) == len(r.events()) == 15 and len(r.stance) == 16
    assert all(a != b for a, b in zip(r.stance, r.stance[1:]))  # every touchdown changes the stance foot
    assert r.mode[0] == 0 and r.mode[-1] == 15 and np.all(np.diff(r.mode) >= 0)
    assert [e["stance"] for e in r.events()] == r.stance[1:]
    assert [j.kind for j in r.junctions].count("piece") == 5
    assert [s["piece"] for s in r.terrain] == list(range(6)) and r.terrain[0]["x0"] is None
    assert r.terrain[-1]["x1"] is None and r.terrain[1]["terrain"]["kind"] == "stairs"


# ------------------------------------------------------------------ the answers themselves
GOLDEN_ROUTE = "flat:speed=0.3:strides=2;flat:speed=0.5:steps=2;flat:speed=0.5:strides=1;flat:speed=0.3:steps=3"
GOLDEN = [(GOLDEN_ROUTE, 10.0), ("stairs:rise=0.03,speed=0.5:strides=2", 10.0)]  # each a sample on a touchdown
GOLDEN_FILE = Path(__file__).parent / "data" / "route_golden.json.gz"  # their answers, made at f921f35


def _same(got, want, where: str = "") -> None:
    """``got`` is ``want`` (decoded JSON): the same keys in order, lengths and values, floats to 1e-12."""
    assert type(got) is type(want), (where, got, want)
    if isinstance(want, dict):
        assert list(got) == list(want), where
        for k in want:
            _same(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _same(g, w, f"{where}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-12, abs=1e-300), where
    else:
        assert got == want, where


def test_route_answers_are_unchanged(lib):
    """The JSON of /api/plan (``documents.route_doc``, encoded) of routes with legs, transitions, a leg
    after a leg at its point, stairs and samples on touchdowns: as before the route was made faster."""
    import gzip

    from gaitlib.server.documents import encode, route_doc

    golden = json.loads(gzip.decompress(GOLDEN_FILE.read_bytes()))
    assert list(golden) == [f"{route}@{rate!r}" for route, rate in GOLDEN]
    for route, rate in GOLDEN:
        _same(json.loads(encode(route_doc(plan_route(lib, route, rate)))), golden[f"{route}@{rate!r}"], route)


def test_each_sample_is_its_piece_at_that_time(lib):
    """Every sample of a route is its piece's own trajectory at the piece's time (a leg's strides
    counted, the base moved by them and by the piece's shift), a sample on a touchdown post-impact."""
    from gaitlib.library.piecewise import shared_trajectory

    r = plan_route(lib, GOLDEN_ROUTE, 10.0)
    on = np.isin(r.t, r.touchdowns)
    assert on.sum() == 1 and np.all(r.mode[on] == np.searchsorted(r.touchdowns, r.t[on], side="right"))
    checked = 0
    for row in r.legs:
        g = lib.get_shared(row["gait_id"])
        traj, (u0, _) = shared_trajectory(g), row["span"]
        stride = np.asarray(g.stride, float) if row["kind"] == "leg" else np.zeros(2)
        period = traj.end - traj.start
        last = row is r.legs[-1]
        for i in np.flatnonzero((r.t >= row["t0"]) & ((r.t <= row["t1"]) if last else (r.t < row["t1"]))):
            u = u0 + (r.t[i] - row["t0"])
            j = np.floor(u / period + 1e-12) if row["kind"] == "leg" else 0.0
            tau = traj.start + u - j * period
            if on[i]:  # on a touchdown: exactly the trajectory's (its own time may round to either side)
                tau = traj.touchdowns[np.argmin(np.abs(traj.touchdowns - tau))]
            x = traj.sample([tau])  # post-impact on a touchdown
            q = x.q[0].copy()
            q[[0, 1]] += j * stride + np.asarray(row["shift"])
            assert np.allclose(r.q[i], q, rtol=0, atol=1e-12), (i, row["piece"])
            for k in ("v", "vdot", "u", "forces"):
                assert np.allclose(getattr(r, k)[i], getattr(x, k)[0], rtol=0, atol=1e-12), (i, k)
            checked += 1
    assert checked == r.n




def test_a_legs_gait_is_kept_per_library_and_not_changed_by_a_route(lib, synthetic):
    """``route._leg_source`` keeps each leg's gait per library: a second route walking the same leg
    uses it again; what a route's caller changes in its answer does not reach the next route."""
    import gc
    import weakref

    from gaitlib.library import route as R

    a = plan_route(lib, "flat:speed=0.3:strides=1")
    kept = R._SOURCES[lib]
    before = len(kept)
    a.terrain[0]["terrain"]["rise"] = 99.0
    b = plan_route(lib, "flat:speed=0.3:strides=2")
    assert len(kept) == before and b.terrain[0]["terrain"]["rise"] == 0.0
    with Library(synthetic) as other:  # another open file: its own, dropped with it
        plan_route(other, "flat:speed=0.3:strides=1")
        assert R._SOURCES[other] is not kept
    gone = weakref.ref(other)
    del other
    gc.collect()
    assert gone() is None and len(R._SOURCES) >= 1


# ------------------------------------------------------------------ continuity (real gaits)
ROUTE3 = "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2;flat:speed=0.5:steps=3"


def test_a_three_leg_route_is_continuous_at_every_junction(route_library):
    with Library(route_library) as lib:
        with pytest.raises(RouteNotCertified, match="not simulated"):  # the stand-ins never walked
            plan_route(lib, ROUTE3)
        r = plan_route(lib, ROUTE3, allow_uncertified=True)
    assert [x["kind"] for x in r.legs] == ["leg", "transition", "leg", "transition", "leg"]
    seams = [j for j in r.junctions if j.kind == "piece"]
    assert len(seams) == 4 and len([j for j in r.junctions if j.kind == "stride"]) == 3  # 2 + 2 strides, 3 steps
    for j in r.junctions:  # the stand-ins meet their gaits exactly; stored strides are periodic
        assert j.dq < 1e-9 and j.dv < 1e-9 and j.dfoothold < 1e-9, j
    dt = np.diff(r.t)
    for j in seams:  # the samples around a seam move as the velocity says (no jump in the samples)
        i = int(np.searchsorted(r.t, j.t))
        step = np.abs(r.q[i] - r.q[i - 1])
        assert np.all(step <= 1.5 * np.abs(r.v[i - 1 : i + 1]).max(axis=0) * dt[i - 1] + 1e-9), (j, step)
    assert r.q[-1, 0] - r.q[0, 0] > 3.0


def test_a_transitions_changed_ends_are_refused_where_the_route_uses_them(route_library, tmp_path):
    """``Library.transitions()`` lists the ends without checking each transition's digest (the cost of
    a first route request); the digest covers them, so a route that would use a transition whose
    ends were changed on disk is refused, not served."""
    import shutil

    damaged = tmp_path / "damaged.h5"
    shutil.copy(route_library, damaged)
    with Library(damaged) as lib:
        (back,) = [x for x in lib.transitions() if x.source == "flat-speed0.550"]
    with h5py.File(damaged, "r+") as f:  # the 0.55 -> 0.5 transition now claims to go 0.5 -> 0.55
        f["gaits"][back.info.gait_id].attrs["from"] = back.target
        f["gaits"][back.info.gait_id].attrs["to"] = back.source
    with Library(damaged) as lib:
        claims = [x.info.gait_id for x in lib.transitions() if (x.source, x.target) == (back.target, back.source)]
        assert len(claims) == 2 and back.info.gait_id in claims  # listed as it reads
        with pytest.raises(IntegrityError, match=back.info.gait_id):
            plan_route(lib, "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2", allow_uncertified=True)


def test_a_blend_leg_walks_its_strides_continuously(route_library):
    with Library(route_library) as lib:
        r = plan_route(lib, "flat:speed=0.52:strides=3", allow_uncertified=True)  # real_library has no certificates
        with pytest.raises(RouteNotServed, match="lies between grid points"):
            plan_route(lib, "flat:speed=0.52:strides=1;flat:speed=0.55:strides=1", allow_uncertified=True)
    (row,) = r.legs
    assert row["method"] == "mode-aligned" and row["gait_id"] is None and len(row["sources"]) == 2
    assert len(r.junctions) == 2 and r.max_jump[0] < 1e-6 and r.max_jump[1] < 1e-4, r.junctions
    assert len(r.touchdowns) == 6


def test_a_routes_terrain_chains_its_pieces_terrains(route_library):
    """``transition_sim.route_terrain``: the pieces' terrains as one ``terrain.Chain`` for the simulation;
    the tread a seam's foot stands on (described by both pieces) is one tread, every foothold on one."""
    from gaitlib.generator.simulate import terrain_boxes
    from gaitlib.generator.terrain import Chain, Flat, Stairs, terrain_from_dict
    from gaitlib.generator.transition_sim import route_terrain

    with Library(route_library) as lib:
        r = plan_route(lib, ROUTE3, allow_uncertified=True)
    chain = route_terrain(r)
    assert len(chain.parts) == 5 and len(chain.treads) == 1 and chain.height_at(1.0) == 0.0  # flat all along
    assert terrain_from_dict(chain.to_dict()) == chain and len(terrain_boxes(chain, -1, 5)) == 1
    stairs = Chain((Flat(), Stairs(0.04, 0.22)), ((0.0, 0.0), (0.61, 0.0)), (-1.0, 0.5, 2.0))  # flat, stairs up
    assert [t.z for t in stairs.treads[:3]] == pytest.approx([0.0, 0.04, 0.08])
    assert stairs.treads[0].x1 == pytest.approx(0.72)  # stair 0, level with the flat, joins it
    assert stairs.edges(0, 1) == [(pytest.approx(0.72), pytest.approx(0.04)), (pytest.approx(0.94), pytest.approx(0.08))]
    assert stairs.tread_index(0.8) == 1 and stairs.support(1) == pytest.approx((0.72, 0.94))


# ------------------------------------------------------------------ gaitlib plan
def test_plan_writes_a_plan_file_that_reads_back(route_library, tmp_path, capsys):
    from gaitlib.library.plan_file import read_plan

    out = tmp_path / "plan.h5"
    argv = ["plan", str(route_library), "--route", ROUTE3, "--out", str(out), "--json", "--allow-uncertified"]
    assert main(argv) == 0, capsys.readouterr().err
    s = json.loads(capsys.readouterr().out)
    assert s["route"] == ROUTE3 and len(s["legs"]) == 5 and s["max_dq"] < 1e-9 and s["out"] == str(out)
    with Library(route_library) as lib:
        direct = plan_route(lib, ROUTE3, allow_uncertified=True)
    back = read_plan(out)
    assert np.array_equal(back.q, direct.q) and back.stance == direct.stance and back.legs == json.loads(
        json.dumps(direct.legs)) and back.junctions == direct.junctions
    with Library(out) as plan:  # a library file: its gaits and transitions, readable as any
        assert plan.verify()["intact"] and len(plan.transitions()) == 2
    assert main(["info", str(out)]) == 0 and "transitions: 2/2 solved" in capsys.readouterr().out
    with h5py.File(out, "r+") as f:  # a changed sample is caught by the route's digest
        f["route/q"][3, 0] += 1e-6
    with pytest.raises(IntegrityError, match="/route does not match its digest"):
        read_plan(out)


def test_simulate_knows_a_plan_file_and_refuses_a_damaged_one(route_library, tmp_path, capsys):
    from gaitlib.cli_plan import plan_to_walk

    out = tmp_path / "plan.h5"
    assert main(["plan", str(route_library), "--route", ROUTE3, "--out", str(out), "--allow-uncertified"]) == 0
    assert plan_to_walk(str(out)) and not plan_to_walk(str(route_library)) and not plan_to_walk(str(tmp_path / "no"))
    with h5py.File(out, "r+") as f:
        f["route/v"][0, 0] += 1.0
    capsys.readouterr()
    assert main(["simulate", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "/route does not match its digest" in err, err


@pytest.mark.parametrize("route, code, words", [
    ("flat:speed=0.5", 2, ["gaitlib plan: error: --route: leg 0 'flat:speed=0.5'", "strides=N"]),
    ("flat:speed=0.3:strides=1;flat:speed=0.7:strides=1", 1, ["no solved transition from flat-v0.30 to flat-v0.70"]),
    ("flat:speed=0.5:strides=1;flat:speed=0.7:strides=1", 1, ["not simulated", "--allow-uncertified"]),
])
def test_plan_errors_are_one_line_and_leave_no_file(synthetic, tmp_path, capsys, route, code, words):
    out = tmp_path / "plan.h5"
    assert main(["plan", str(synthetic), "--route", route, "--out", str(out)]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and all(w in err for w in words), err
    assert not list(tmp_path.iterdir())


def test_plan_of_a_missing_library_and_a_bad_rate_exit_2(synthetic, tmp_path, capsys):
    assert main(["plan", str(tmp_path / "no.h5"), "--route", "flat:speed=0.5:strides=1", "--out",
                 str(tmp_path / "p.h5")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["plan", str(synthetic), "--route", "flat:speed=0.5:strides=1", "--rate", "0", "--out",
                 str(tmp_path / "p.h5")]) == 2
    assert "--rate: rate_hz = 0.0 is outside the valid range [1, 2000] Hz" in capsys.readouterr().err


# ------------------------------------------------------------------ real transitions
@pytest.mark.slow
def test_a_route_through_solved_transitions_is_continuous(real_library, tmp_path, capsys):
    """Flat 0.50 -> 0.55 in 2 steps and 0.55 -> 0.50 in 3 (handing over at B's mid-stride), solved and
    checked (``gaitlib transition``), stored beside the gaits: the route's junctions meet within the
    transitions' boundary tolerance (generator.transition.BOUNDARY_TOL)."""
    from gaitlib.generator.transition import BOUNDARY_TOL
    from gaitlib.library.writer import LibraryWriter

    files = []
    for steps, (a, b) in ((2, ("0.5", "0.55")), (3, ("0.55", "0.5"))):
        files.append(tmp_path / f"t{steps}.h5")
        assert main(["transition", "--from", f"flat:speed={a}", "--to", f"flat:speed={b}", "--steps", str(steps),
                     "--library", str(real_library), "--out", str(files[-1])]) == 0, capsys.readouterr().err
    out = tmp_path / "lib.h5"
    with Library(real_library) as lib:
        prov = {k: v for k, v in lib.provenance.items() if k not in ("schema_version", "created")}
        fams = {f: {x.name: list(x.values) for x in lib.axes(f)} for f in lib.families()}
    with LibraryWriter(out, prov) as w:
        for f, axes in fams.items():
            w.add_family(f, axes)
        w.add_family("transition", {})
        w.add_from_file(real_library)
        for f in files:
            with Library(f) as t:
                ids = [x.info.gait_id for x in t.transitions()]
            w.add_from_file(f, ids)  # with its from and to attributes: the gaits of real_library
    route = "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2;flat:speed=0.5:steps=3"
    with Library(out) as lib:
        r = plan_route(lib, route, allow_uncertified=True)
    assert [x["kind"] for x in r.legs] == ["leg", "transition", "leg", "transition", "leg"]
    assert r.legs[3]["steps"] == 3 and r.legs[4]["span"][0] > 0  # B starts at its mid-stride
    for j in r.junctions:
        assert j.dq <= 2 * BOUNDARY_TOL["q"] and j.dv <= 2 * BOUNDARY_TOL["v"], j
    seams = [(f"{j.dq:.2e} {j.dq_name}", f"{j.dv:.2e} {j.dv_name}") for j in r.junctions if j.kind == "piece"]
    plan = tmp_path / "plan.h5"
    capsys.readouterr()
    assert main(["plan", str(out), "--route", route, "--out", str(plan), "--allow-uncertified"]) == 0
    code = main(["simulate", str(plan), "--json"])  # the route end to end in the Drake simulation
    walk = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    print("\nsolved transitions, junctions (dq, dv):", seams, "\nroute walked:", walk)
    assert code == 0 and walk["success"] and walk["transitions"] == 2, walk


@pytest.mark.slow
def test_plan_solve_makes_the_missing_transition(real_library, tmp_path, capsys):
    """``real_library`` stores no transition: ``plan`` names the missing one (exit 1); ``--solve`` solves
    it (2 steps), checks and walks it, and PLAN.h5 holds it; LIB is not changed."""
    route = "flat:speed=0.5:strides=1;flat:speed=0.55:strides=2"
    out = tmp_path / "plan.h5"
    assert main(["plan", str(real_library), "--route", route, "--out", str(out)]) == 1
    assert "no solved transition from flat-speed0.500 to flat-speed0.550" in capsys.readouterr().err
    assert main(["plan", str(real_library), "--route", route, "--out", str(out), "--solve", "--json"]) == 0, \
        capsys.readouterr().err
    s = json.loads(capsys.readouterr().out)
    tid = "transition-flat-speed0.500-to-flat-speed0.550-steps2"
    assert s["solved_transitions"] == [tid] and [x["kind"] for x in s["legs"]] == ["leg", "transition", "leg"]
    with Library(out) as plan:
        (t,) = plan.transitions()
        assert t.info.gait_id == tid and t.info.status == "solved"
    with Library(real_library) as lib:
        assert lib.transitions() == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # the solve's copy is gone
    print(f"\n--solve: {tid} walked {t.info.walked}; junctions max dq {s['max_dq']:.2e}, dv {s['max_dv']:.2e}")


def test_a_route_is_walked_once_to_its_end_not_repeated_because_its_ends_look_alike(route_library):
    """A route whose first and last states match up to its displacement looked periodic to the simulation,
    which then walked it again for half its length (a 9.3 m route "fell" 3.9 s after its end; a
    transition's A, T, B walk showed 39 touchdowns for 26 planned).  A walk is walked once, to its end."""
    from gaitlib.generator.transition_sim import simulate_route
    from gaitlib.library import Library
    from gaitlib.library.route import plan_route

    with Library(route_library) as lib:
        route = plan_route(lib, "flat:speed=0.5:strides=2;flat:speed=0.55:strides=2", allow_uncertified=True)
    rep = simulate_route(route).to_dict()
    assert rep["planned_time_s"] == pytest.approx(route.duration, abs=0.02)  # not the route twice over
    assert rep["touchdowns_planned"] == len(route.touchdowns)
    assert rep["reference_time_s"] <= rep["planned_time_s"] + 1e-6
