"""Transitions in the library build (issue 18, item 3): a sweep's ``[[transitions]]`` parsed with
named errors, the ``transitions`` preset, and builds that make them after the gaits, store them
with their ends, count them in ``gaitlib info`` and skip the finished ones on ``--resume``.

The builds here run a scripted solver (no solve: records made at once, ``tests.test_library.make``),
so the build's bookkeeping is tested on its own; ``test_a_tiny_real_build_makes_its_transition``
(about 30 s) solves, checks and walks a real one."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from gaitlib.generator.build import SweepError, load_preset, parse_sweep, parts_dir

from gaitlib.cli import main
from tests.conftest import build_until_marked

GRID = "knots = [5, 9, 5]\ntime_limit_s = 60\ncertify = false\nwalk_strides = 2\n" \
       "[families.flat]\nspeed = [0.5, 0.55, 0.6]\n[families.stairs]\nrise = [-0.02, 0.02]\nspeed = [0.5]\n"
PAIR = '[[transitions]]\nfrom = "flat:speed=0.5"\nto = "flat:speed=0.55"\n'


def _pairs(sw):
    return [(t.source.gait_id, t.target.gait_id, t.steps) for t in sw.transitions]


# ------------------------------------------------------------------ the sweep's table
def test_transitions_are_parsed_as_tables_or_one_inline_array():
    sw = parse_sweep(GRID + PAIR + '[[transitions]]\nfrom = "flat:speed=0.5"\nto = "stairs:speed=0.5,rise=0.02"\n'
                     "steps = 3\n")
    assert _pairs(sw) == [("flat-speed0.500", "flat-speed0.550", 2),
                          ("flat-speed0.500", "stairs-rise+0.020-speed0.500", 3)]
    t = sw.transitions[0]
    assert t.gait_id == "transition-flat-speed0.500-to-flat-speed0.550-steps2" and t.time_limit_s == 60
    assert t.spec_dict()["from"] == {"family": "flat", "grid": {"speed": 0.5}, "gait_id": "flat-speed0.500"}
    inline = parse_sweep('transitions = [{from = "flat:speed=0.5", to = "flat:speed=0.55"}]\n' + GRID)
    assert _pairs(inline) == _pairs(sw)[:1]
    assert inline.hash == sw.hash == parse_sweep(GRID).hash  # the gaits' checkpoints stay valid
    assert parse_sweep(GRID).transitions == ()


@pytest.mark.parametrize("entry, words", [
    ('from = "hill:speed=0.5"\nto = "flat:speed=0.55"', ["transitions[0].from 'hill:speed=0.5'",
                                                          "unknown family 'hill'", "flat"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.65"', ["transitions[0].to", "speed = 0.65 is not on this sweep's "
                                                          "grid; valid: [0.5, 0.55, 0.6]"]),
    ('from = "stairs:rise=0.04,speed=0.5"\nto = "flat:speed=0.5"', ["rise = 0.04 is not on this sweep's grid; "
                                                                     "valid: [-0.02, 0.02]"]),
    ('from = "piles:gap=0.1,speed=0.5"\nto = "flat:speed=0.5"', ["family 'piles' is not in this sweep; valid: "
                                                                  "['flat', 'stairs']"]),
    ('from = "flat:speed=0.5"\nto = "flat:sped=0.55"', ["transitions[0].to", "no axis 'sped'"]),
    ('from = "stairs:speed=0.5"\nto = "flat:speed=0.55"', ["missing axis", "rise"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.55"\nsteps = 5', ["transitions[0].steps: 5 must be an integer "
                                                                     "in [2, 4]"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.55"\nsteps = 1', ["transitions[0].steps: 1"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.55"\nsteps = 2.5', ["transitions[0].steps: 2.5"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.55"\nstep = 2', ["unknown field(s) ['step']; valid: "
                                                                    "['from', 'to', 'steps']"]),
    ('from = "flat:speed=0.5"', ["transitions[0].to: missing"]),
    ('from = 0.5\nto = "flat:speed=0.55"', ["transitions[0].from: must be a grid point such as"]),
    ('from = "flat:speed=0.5"\nto = "flat:speed=0.5"', ["same gait 'flat-speed0.500'"]),
    ('from = "stairs:rise=0.02,speed=0.5"\nto = "stairs:rise=-0.02,speed=0.5"', ["transitions[0]: a stairs gait and "
                                                                                  "a stairs gait cannot be joined"]),
])
def test_bad_transitions_are_named(entry, words):
    with pytest.raises(SweepError) as e:
        parse_sweep(GRID + "[[transitions]]\n" + entry + "\n")
    assert all(w in str(e.value) for w in words), str(e.value)


def test_a_pair_listed_twice_and_a_bad_table_are_named():
    with pytest.raises(SweepError, match=r"transitions\[1\]: the pair flat-speed0.500 -> flat-speed0.550 is listed "
                                         r"twice \(also transitions\[0\]\)"):
        parse_sweep(GRID + PAIR + PAIR.replace("\n", "\nsteps = 3\n", 1).replace("steps = 3\nfrom", "from"))
    with pytest.raises(SweepError, match=r"its own \[\[transitions\]\] table"):
        parse_sweep(GRID + PAIR.replace("[[transitions]]", "[transitions]"))
    with pytest.raises(SweepError, match="transitions: must be an array of tables"):
        parse_sweep("transitions = 3\n" + GRID)


# ------------------------------------------------------------------ the preset
def test_the_transitions_preset_holds_the_reference_set():
    """Flat: every neighbouring speed both ways and 0.3 <-> 0.8; flat <-> stairs for every rise of the
    nightly at 0.4 m/s; flat <-> piles for every gap of the nightly at 0.5 m/s."""
    sw, nightly = load_preset("transitions"), load_preset("nightly")
    axes = {f.family: f.axes_dict() for f in sw.families}
    night = {f.family: f.axes_dict() for f in nightly.families}
    assert axes["flat"]["speed"] == night["flat"]["speed"]
    assert axes["stairs"] == {"rise": night["stairs"]["rise"], "speed": [0.4]}
    assert axes["piles"] == {"gap": night["piles"]["gap"], "speed": [0.5]}
    flat = [f"flat:speed={v:g}" for v in axes["flat"]["speed"]]
    want = {(a, b) for a, b in zip(flat, flat[1:])} | {(b, a) for a, b in zip(flat, flat[1:])}
    want |= {("flat:speed=0.3", "flat:speed=0.8"), ("flat:speed=0.8", "flat:speed=0.3")}
    for r in axes["stairs"]["rise"]:
        want |= {("flat:speed=0.4", f"stairs:rise={r:g},speed=0.4"), (f"stairs:rise={r:g},speed=0.4", "flat:speed=0.4")}
    for g in axes["piles"]["gap"]:
        want |= {("flat:speed=0.5", f"piles:gap={g:g},speed=0.5"), (f"piles:gap={g:g},speed=0.5", "flat:speed=0.5")}
    from gaitlib.generator.transition import parse_point

    ids = {(parse_point(a, "").gait_id(), parse_point(b, "").gait_id()) for a, b in want}
    got = {(s, t) for s, t, _ in _pairs(sw)}
    assert got == ids and len(got) == len(sw.transitions) == 76
    assert {t.steps for t in sw.transitions} == {2}
    assert len(sw.points()) == 11 + 11 + 16


def test_the_transitions_preset_prints_its_estimate_and_asks_above_the_limits(tmp_path, capsys, monkeypatch):
    from gaitlib.generator.build import run

    e = run.estimate(load_preset("transitions"), tmp_path / "t.h5", 1)
    assert (e["gaits"], e["left"], e["transitions"], e["transitions_left"]) == (38, 38, 76, 76)
    assert e["hours"] == pytest.approx((38 * run.WORKER_S_PER_GAIT + 76 * run.WORKER_S_PER_TRANSITION) / 3600)
    monkeypatch.setattr(run, "CONFIRM_HOURS", 0.5 * e["hours"])  # over the limit: it asks
    assert main(["build", "--preset", "transitions", "--out", str(tmp_path / "t.h5")]) == 2
    err = capsys.readouterr().err
    assert "has 38 gaits (38 to solve) and 76 transitions (76 to solve): about" in err and "--yes" in err, err
    assert not (tmp_path / "t.h5").exists() and not parts_dir(tmp_path / "t.h5").exists()


# ------------------------------------------------------------------ builds with a scripted solver
class ScriptedSolver:
    """No solve: a gait at a speed in ``fail`` is stored failed, others solved and walked; a transition
    is solved and walked, with ``reason`` in its solver figures (which run made it)."""

    def __init__(self, fail: tuple[float, ...] = (), mark: str = "first", error: str | None = None,
                 sleep_to: str | None = None) -> None:
        self.fail, self.mark, self.error, self.sleep_to = fail, mark, error, sleep_to

    def _gait(self, spec, warm_start):
        from tests.test_library import make

        failed = any(math.isclose(spec.speed, v) for v in self.fail)
        rec, samples = make(0.0, spec.speed, status="failed" if failed else "solved",
                            reason="scripted" if failed else "", arrays=not failed)
        rec.spec, rec.warm_start = spec, warm_start
        return rec, samples

    def cold(self, spec, *, rate_hz, time_limit_s):
        return self._gait(spec, "default")

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        return self._gait(spec, neighbour_id)

    def simulate(self, result, samples, *, strides):
        result.simulation = {"success": True, "failure_reason": ""}

    def transition(self, pair, a, b, *, rate_hz, time_limit_s):
        from tests.test_library import make

        assert a.status == b.status == "solved"  # only solved ends reach a worker
        if self.sleep_to is not None and pair.target.family == "stairs":  # marks its start, then sleeps
            import os
            import time

            Path(self.sleep_to, str(os.getpid())).touch()
            time.sleep(600)
        if self.error == "timeout":
            from gaitlib.generator.transcription import SolveTimeLimit

            raise SolveTimeLimit("no solution within the time limit of 60 s")
        if self.error is not None:
            raise RuntimeError(self.error)
        rec, samples = make(0.0, 0.52)
        rec.spec, rec.warm_start = pair.spec_dict(), f"transition: {pair.source.gait_id}, {pair.target.gait_id}"
        rec.solver = {**rec.solver, "run": self.mark}
        return rec, samples

    def walk_transition(self, a, t, b, *, strides):
        t.simulation = {"success": True, "failure_reason": "", "strides": strides}


TWO = GRID.replace("[0.5, 0.55, 0.6]", "[0.5, 0.55]") + PAIR + \
      '[[transitions]]\nfrom = "flat:speed=0.55"\nto = "stairs:rise=0.02,speed=0.5"\n'


def _build(tmp_path: Path, text: str = TWO, **kw):
    from gaitlib.generator.build import build

    return build(parse_sweep(text), tmp_path / "lib.h5", workers=1, progress=False, log=lambda m: None, **kw)


def test_a_build_makes_its_transitions_after_the_gaits_and_info_counts_them(tmp_path, capsys):
    from gaitlib.library.reader import Library

    rep = _build(tmp_path, solver=ScriptedSolver(fail=(0.55,)))
    t = rep.transitions
    assert (rep.total, t["total"], t["solved"], t["failed"], t["resumed"]) == (4, 2, 0, 2, 0)
    assert all("an end did not solve: flat-speed0.550 is failed (scripted)" in f["reason"] for f in t["failures"])
    assert "transitions: 0/2 solved, 2 not solved" in rep.table()
    rep = _build(tmp_path / "b", solver=ScriptedSolver())
    assert (rep.transitions["solved"], rep.transitions["walked"], rep.solved) == (2, 2, 4)
    out = tmp_path / "b" / "lib.h5"
    assert not parts_dir(out).exists()
    from gaitlib.generator.build import reusable

    assert reusable(parse_sweep(TWO), out) is None  # every gait and transition of the sweep is there
    with Library(out) as lib:
        ts = {x.info.gait_id: (x.source, x.target, x.info.status) for x in lib.transitions()}
        g = lib.get("transition-flat-speed0.500-to-flat-speed0.550-steps2")
        assert g.simulation["strides"] == 2 and g.spec["kind"] == "transition"  # walked the sweep's strides
        assert g.warm_start == "transition: flat-speed0.500, flat-speed0.550"
    assert ts == {"transition-flat-speed0.500-to-flat-speed0.550-steps2": ("flat-speed0.500", "flat-speed0.550", "solved"),
                  "transition-flat-speed0.550-to-stairs-rise+0.020-speed0.500-steps2":
                      ("flat-speed0.550", "stairs-rise+0.020-speed0.500", "solved")}
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["total"] == 4 and "transition" not in info["families"]
    assert (info["transitions"]["total"], info["transitions"]["solved"], info["transitions"]["walked"]) == (2, 2, 2)
    assert {(x["from"], x["to"]) for x in info["transitions"]["list"]} == {v[:2] for v in ts.values()}


@pytest.mark.parametrize("error, status, words", [
    ("timeout", "timeout", "no solution within the time limit of 60 s"),
    ("the guess has no stance", "failed", "RuntimeError: the guess has no stance"),
])
def test_a_transition_whose_solve_raises_is_stored_with_why(tmp_path, error, status, words):
    from gaitlib.library.reader import Library

    rep = _build(tmp_path, solver=ScriptedSolver(error=error))
    assert (rep.solved, rep.transitions["failed"]) == (4, 2)
    with Library(tmp_path / "lib.h5") as lib:
        for t in lib.transitions():
            g = lib.get(t.info.gait_id)
            assert g.status == status and words in g.reason and g.solver["attempts"][0]["status"] == status
            assert g.spec["from"]["gait_id"] == t.source  # what was known before the solve


def test_resume_skips_the_finished_transitions(tmp_path):
    """A build killed after its transitions were checkpointed (before assembly) resumes without
    solving them again: the library holds the first run's."""
    from gaitlib.generator.build.run import _Run
    from gaitlib.library.reader import Library

    sw = parse_sweep(TWO)
    out = tmp_path / "lib.h5"
    run = _Run(sw, out, resume=False, progress=False, rate_hz=100.0, log=lambda m: None, solver=ScriptedSolver())
    assert run.solve_all(1, None) is False  # every gait and transition checkpointed, no library yet
    assert not out.exists() and len(list(parts_dir(out).glob("transition-*.h5"))) == 2
    (parts_dir(out) / f"{sw.transitions[1].gait_id}.h5").unlink()  # killed before the second was stored
    rep = _build(tmp_path, resume=True, solver=ScriptedSolver(mark="second"))
    assert (rep.resumed, rep.solved_now, rep.transitions["resumed"], rep.transitions["solved"]) == (4, 0, 1, 2)
    with Library(out) as lib:
        runs = [lib.get(t.gait_id).solver["run"] for t in sw.transitions]
    assert runs == ["first", "second"]


def test_sigterm_keeps_the_finished_transitions_in_the_partial_library_then_resume(tmp_path):
    """SIGTERM while the second transition is solved: LIB.partial.h5 holds the gaits and the first
    transition (with its ends), LIB.h5 is not written, and the same build resumes the second only."""
    import signal

    from gaitlib.generator.build import partial_path
    from gaitlib.library.reader import Library

    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "lib.h5"
    proc = build_until_marked("tests.test_transition_build:TWO", out, marks,
                              f"ScriptedSolver(sleep_to={str(marks)!r})", waiting_for="no transition started")
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=120)[1].decode()
    assert "4 of 4 gaits finished and 1 of 2 transitions" in err, err
    assert not out.exists()
    with Library(partial_path(out)) as lib:
        assert [t.info.gait_id for t in lib.transitions()] == [TWO_IDS[0]] and len(lib.list()) == 4 + 1
    rep = _build(tmp_path, resume=True, solver=ScriptedSolver(mark="second"))
    assert (rep.resumed, rep.transitions["resumed"], rep.transitions["solved"]) == (4, 1, 2)
    assert not partial_path(out).exists() and not parts_dir(out).exists()
    with Library(out) as lib:
        assert [lib.get(t).solver["run"] for t in TWO_IDS] == ["first", "second"]


TWO_IDS = ["transition-flat-speed0.500-to-flat-speed0.550-steps2",
           "transition-flat-speed0.550-to-stairs-rise+0.020-speed0.500-steps2"]


def test_certification_skips_the_transitions_and_keeps_them(tmp_path):
    from gaitlib.library.reader import Library

    from tests.test_refine import judge_cell

    rep = _build(tmp_path, TWO.replace("certify = false", "certify = true\nrefine_budget = 0"),
                 solver=ScriptedSolver(), cell_job=judge_cell)
    assert rep.certified["cells"] == 2 and rep.transitions["solved"] == 2  # flat's one cell, stairs' one
    with Library(tmp_path / "lib.h5") as lib:
        assert len(lib.transitions()) == 2 and sorted(lib.families()) == ["flat", "stairs", "transition"]
        assert lib.certificates("flat") is not None and lib.verifiable


# ------------------------------------------------------------------ a real one
def test_a_tiny_real_build_makes_its_transition(tmp_path, capsys):
    """The test suite's small knots: flat 0.50 and 0.55 m/s and the transition 0.50 -> 0.55 in 2
    steps, solved warm from both, checked and walked A -> T -> B; checkpointed, then a resumed build
    (as after a kill before assembly) solves nothing again and ``gaitlib info`` counts it."""
    from gaitlib.generator.build import build
    from gaitlib.generator.build.run import _Run
    from gaitlib.library.reader import Library

    sw = parse_sweep("knots = [5, 9, 5]\ntime_limit_s = 120\ncertify = false\nwalk_strides = 2\n"
                     "[families.flat]\nspeed = [0.5, 0.55]\n" + PAIR)
    out = tmp_path / "lib.h5"
    (t,) = sw.transitions
    run = _Run(sw, out, resume=False, progress=False, rate_hz=100.0, log=lambda m: None, solver=None)
    assert run.solve_all(1, None) is False
    first = run.t_records[t.gait_id]
    assert first.status == "solved", first.reason
    with Library(parts_dir(out) / f"{t.gait_id}.h5") as lib:
        stored = json.dumps(lib.get(t.gait_id).solver, sort_keys=True)
    rep = build(sw, out, workers=1, resume=True, progress=False, log=lambda m: None)
    assert (rep.resumed, rep.solved_now, rep.transitions["resumed"]) == (2, 0, 1)
    tr = rep.transitions
    assert tr["solved"] == 1 and tr["walked"] + tr["fell"] == 1, tr
    with Library(out) as lib:
        g = lib.get(t.gait_id)
        assert json.dumps(g.solver, sort_keys=True) == stored  # not solved again
        assert g.check["passed"] and g.spec["steps"] == 2 and len(g.stance) == 3
        assert g.simulation is not None and "success" in g.simulation
    capsys.readouterr()
    assert main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["transitions"]
    assert (info["total"], info["solved"]) == (1, 1)
    assert [(x["gait_id"], x["from"], x["to"]) for x in info["list"]] == [
        (t.gait_id, "flat-speed0.500", "flat-speed0.550")]
    print(f"\ntransition: solve {g.solver.get('time_s'):.1f} s, task wall {g.solver.get('wall_s'):.1f} s, "
          f"walked {g.simulation.get('success')}, peak torque {g.check.get('peak_torque_nm')}")
