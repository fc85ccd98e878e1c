"""Adaptive refinement (issue 16 item 4): a failed cell's midpoint becomes a grid value, solved and
certified, within the sweep's budget; a killed refinement resumes.

The builds here run a scripted solver (no solve: every gait is stored as failed, at once) and a
scripted cell judge (a cell fails while it is wider than ``WIDE`` at the low speeds), so the
refinement's bookkeeping is tested on its own; the real judge is ``generator.certify``'s."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from gaitlib.generator.build import SweepError, parse_sweep, parts_dir
from gaitlib.generator.build.refine import REFINE_FILE, RefineState, choose, propose, split_axis
from gaitlib.library.certificates import Certificate

from tests.conftest import build_until_marked

ROOT = Path(__file__).resolve().parents[1]
# 3 gaits; the budget 2/3 of them: 2 more gaits
SWEEP = "knots = [5, 9, 5]\ntime_limit_s = 60\nrefine_budget = 0.67\n[families.flat]\nspeed = [0.3, 0.35, 0.4]\n"
WIDE = 0.02  # m/s: a cell below 0.33 m/s wider than this fails
JUDGED = "GAITLIB_TEST_JUDGED"  # a folder: the judge marks each cell it judges there


def _scripted(lo: float, hi: float) -> tuple[bool, float]:
    """The scripted judge of the cell [lo, hi] m/s: whether it fails (below 0.33 m/s and wider than
    ``WIDE``) and its residual, the worse the lower the cell, and second order in its width as a
    blend's residual is (so a split pays: ``refine.stalled``)."""
    fails = lo < 0.33 and hi - lo > WIDE + 1e-9
    return fails, (5e-3 * (1.0 + (0.4 - lo)) * ((hi - lo) / 0.025) ** 1.5 if fails else 1e-3)


class ScriptedSolver:
    """Every solve returns at once a failed record; a solve at ``sleep_at`` m/s marks ``marks``
    and sleeps (the build's driver is killed meanwhile)."""

    def __init__(self, marks: str | None = None, sleep_at: float | None = None) -> None:
        self.marks, self.sleep_at = marks, sleep_at

    def _solve(self, spec, warm_start: str):
        from gaitlib.library.record import PlainRecord

        if self.sleep_at is not None and abs(spec.speed - self.sleep_at) < 1e-9:
            Path(self.marks, str(os.getpid())).touch()
            time.sleep(600)
        return PlainRecord(spec=spec, status="failed", reason="scripted", warm_start=warm_start,
                           solver={"time_s": 0.01}), None

    def cold(self, spec, *, rate_hz, time_limit_s):
        return self._solve(spec, "default")

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        return self._solve(spec, neighbour_id)

    def simulate(self, result, samples, *, strides):
        pass


def judge_cell(path: str, family: str, cell: tuple[int, ...], strides: int) -> dict:
    """A scripted ``generator.certify.cell_job``: fails a cell below 0.33 m/s wider than ``WIDE``,
    its residual the worse the lower the cell."""
    from gaitlib.library.reader import Library

    with Library(path) as lib:
        v = lib.axes(family)[0].values
    lo, hi = v[cell[0]], v[cell[0] + 1]
    if os.environ.get(JUDGED):
        Path(os.environ[JUDGED], f"{lo:.6f}-{hi:.6f}").touch()
    fails, residual = _scripted(lo, hi)
    check = {"label": "centre", "point": {"speed": (lo + hi) / 2}, "passed": not fails,
             "worst": {"residual": {"value": residual, "t": 0.1, "which": "base_z"}}}
    return Certificate(kind="cell", passed=not fails, cell=tuple(cell), checks=(check,), walked=True,
                       failures=(f"centre: residual {residual:.3g} beyond 0.005",) if fails else ()).to_dict()


# ------------------------------------------------------------------ the sweep and the choice
def test_refine_budget_is_validated_and_refined_ids_carry_the_precision():
    for bad in ("-0.1", "11", "true", "'lots'"):
        with pytest.raises(SweepError, match="refine_budget: .* must be a number in \\[0, 10\\]"):
            parse_sweep(f"refine_budget = {bad}\n[families.flat]\nspeed = [0.5]\n")
    sw = parse_sweep(SWEEP)
    assert sw.refine_budget == 0.67 and parse_sweep("[families.flat]\nspeed = [0.5]\n").refine_budget == 0.3
    refined = sw.with_refined({"flat": {"speed": [0.325, 0.3125, 0.30625]}})
    ids = [p.gait_id for p in refined.points()]
    assert ids == ["flat-speed0.300", "flat-speed0.30625", "flat-speed0.3125", "flat-speed0.325",
                   "flat-speed0.350", "flat-speed0.400"]
    assert refined.hash == sw.hash  # the checkpoints of the grid stay valid
    deep = sw.with_refined({"flat": {"speed": [0.3 + 0.05 / 2 ** k for k in range(1, 15)]}})
    assert len({p.gait_id for p in deep.points()}) == 17  # 9 decimals: no two refined values collide
    stairs = parse_sweep("[families.stairs]\nrise = [0.0, 0.02]\nspeed = [0.3, 0.35]\n")
    ids = [p.gait_id for p in stairs.with_refined({"stairs": {"rise": [0.01], "speed": [0.325]}}).points()]
    assert "stairs-rise+0.010-speed0.325" in ids and len(ids) == 9  # a full row along each axis


def test_the_split_axis_is_where_the_edge_blends_failed():
    values = [[0.0, 0.02], [0.3, 0.35]]
    fig = lambda r: {"residual": {"value": r, "t": 0.0, "which": ""}}
    # "edge 0=lo": rise held at 0, the blend varies along speed; it failed: split speed (axis 1)
    cert = Certificate(kind="cell", passed=False, cell=(0, 0), failures=("x",), checks=(
        {"label": "centre", "passed": False, "worst": fig(9e-3)},
        {"label": "edge 0=lo", "passed": False, "worst": fig(6e-3)},
        {"label": "edge 1=lo", "passed": True, "worst": fig(4e-3)}))
    assert split_axis(cert, values) == 1
    cert = Certificate(kind="cell", passed=False, cell=(0, 0), failures=("x",), checks=(
        {"label": "centre", "passed": False, "worst": fig(9e-3)},
        {"label": "edge 0=hi", "passed": True, "worst": fig(2e-3)},
        {"label": "edge 1=hi", "passed": True, "worst": fig(4.5e-3)}))  # nearer failing along rise
    assert split_axis(cert, values) == 0
    assert split_axis(Certificate(kind="cell", passed=False, cell=(0,)), [[0.3, 0.3000015]]) is None


def test_splits_are_taken_worst_first_within_the_budget():
    sw = parse_sweep(SWEEP)
    certs = {"flat": {(i,): Certificate.from_dict(judge_cell_values(i, sw)) for i in range(2)}}
    certs["flat"][(1,)] = Certificate(kind="cell", passed=False, cell=(1,), failures=("centre: fell",))
    corner = Certificate(kind="cell", passed=False, cell=(1,), failures=("corner flat-speed0.400 is not usable: x",))
    splits = propose(sw, certs)
    assert [(s.value, s.cells) for s in splits] == [(0.325, ((0,),)), (0.375, ((1,),))]  # worst first
    added, taken = choose(sw, {}, splits, 1)
    assert added == {"flat": {"speed": [0.325]}} and len(taken) == 1
    assert choose(sw, {}, splits, 0) == ({}, [])
    assert propose(sw, {"flat": {(1,): corner}}) == []  # refinement cannot mend a corner


def test_a_half_whose_split_did_not_pay_is_not_split_again():
    """Halving a cell should leave about a quarter of a blend's excess; a half still more than
    CONVERGE times as severe as the cell it came from is not split again, one that fell enough is."""
    from gaitlib.generator.build.refine import CONVERGE, cell_key, stalled

    sw = parse_sweep(SWEEP)  # flat speed 0.3, 0.35, 0.4
    values = [sw.families[0].axes[0][1]]
    fig = lambda r: {"residual": {"value": r, "t": 0.0, "which": ""}}
    failed = lambda cell, r: Certificate(kind="cell", passed=False, cell=cell, failures=("r",),
                                         checks=({"label": "centre", "passed": False, "worst": fig(r)},))
    parent = failed((0,), 2e-2)  # the cell 0.30-0.35, 4x its threshold
    history = {"flat": {((0.3, 0.35),): parent}}
    refined = [[0.3, 0.325, 0.35, 0.4]]
    half_bad, half_good = failed((0,), 1.5e-2), failed((0,), 0.6e-2)  # 0.30-0.325
    key = cell_key((0,), refined)
    assert stalled(half_bad, key, history["flat"]) and not stalled(half_good, key, history["flat"])
    assert 1.5e-2 / 2e-2 > CONVERGE > 0.6e-2 / 2e-2
    sw2 = sw.with_refined({"flat": {"speed": [0.325]}})
    assert propose(sw2, {"flat": {(0,): half_bad}}, history) == []
    assert [s.value for s in propose(sw2, {"flat": {(0,): half_good}}, history)] == [0.3125]
    assert [s.value for s in propose(sw2, {"flat": {(0,): half_bad}})] == [0.3125]  # no history: split
    assert not stalled(half_bad, cell_key((0,), values), history["flat"])  # the parent itself has no parent


def judge_cell_values(i: int, sw) -> dict:
    """``judge_cell``'s verdict on cell ``i`` of ``sw``'s flat grid, without a library."""
    v = sw.families[0].axes[0][1]
    lo, hi = v[i], v[i + 1]
    fails, residual = _scripted(lo, hi)
    return {"kind": "cell", "passed": not fails, "cell": [i], "failures": ["r"] if fails else [],
            "checks": [{"label": "centre", "passed": not fails, "worst": {"residual": {"value": residual}}}]}


# ------------------------------------------------------------------ builds
def _build(tmp_path: Path, **kw):
    from gaitlib.generator.build import build

    return build(parse_sweep(SWEEP), tmp_path / "lib.h5", workers=1, progress=False, log=lambda m: None,
                 solver=ScriptedSolver(), cell_job=judge_cell, **kw)


def test_a_failed_cell_gets_its_midpoint_row_until_the_budget_runs_out(tmp_path, monkeypatch):
    from gaitlib.library.reader import Library

    from gaitlib.cli_library import library_info

    judged = tmp_path / "judged"
    judged.mkdir()
    monkeypatch.setenv(JUDGED, str(judged))
    rep = _build(tmp_path)
    # round 1: [0.3, 0.35] fails -> 0.325; round 2: both halves fail, the budget (2) has room for one
    # more: the worse (lower) -> 0.3125; round 3: [0.325, 0.35] still fails, the budget is spent
    assert rep.refined["added"] == {"flat": {"speed": [0.3125, 0.325]}}
    assert rep.refined["used"] == rep.refined["budget"] == 2 and rep.refined["rounds"] == 2
    assert rep.refined["stopped"].startswith("the budget")
    assert rep.total == 5 and rep.certified["cells"] == 4 and rep.certified["passed"] == 3
    # each cell judged once: the unchanged ones keep their certificates
    assert sorted(f.name for f in judged.iterdir()) == [
        "0.300000-0.312500", "0.300000-0.325000", "0.300000-0.350000", "0.312500-0.325000",
        "0.325000-0.350000", "0.350000-0.400000"]
    with Library(tmp_path / "lib.h5") as lib:
        assert lib.axes("flat")[0].values == (0.3, 0.3125, 0.325, 0.35, 0.4)
        assert "flat-speed0.3125" in lib and "flat-speed0.325" in lib
        certs = lib.certificates("flat")
        assert [certs[(i,)].passed for i in range(4)] == [True, True, False, True]
        assert lib.refinement("flat")["values"] == {"speed": [0.3125, 0.325]}
        assert lib.refinement("flat")["budget"] == {"fraction": 0.67, "gaits": 2, "used": 2}
        assert lib.verify()["intact"]
        info = library_info(lib)
    assert info["families"]["flat"]["refined"]["gaits"] == 2
    assert info["families"]["flat"]["certified"] == {"cells": 4, "passed": 3}
    assert not parts_dir(tmp_path / "lib.h5").exists()
    r = subprocess.run([sys.executable, "-m", "gaitlib", "info", str(tmp_path / "lib.h5")], capture_output=True,
                       text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "refined: speed 0.3125, 0.325 (2 gaits, 2 rounds; the build's budget 2/2 gaits" in r.stdout
    assert "certified: 3/4 cells passed" in r.stdout


def test_no_budget_no_refinement(tmp_path):
    from gaitlib.generator.build import build
    from gaitlib.library.reader import Library

    sw = parse_sweep(SWEEP.replace("refine_budget = 0.67", "refine_budget = 0"))
    rep = build(sw, tmp_path / "lib.h5", workers=1, progress=False, log=lambda m: None, solver=ScriptedSolver(),
                cell_job=judge_cell)
    assert rep.refined is None and rep.total == 3 and rep.certified["passed"] == 1
    with Library(tmp_path / "lib.h5") as lib:
        assert lib.refinement("flat") is None and len(lib.axes("flat")[0].values) == 3


def test_a_killed_refinement_resumes(tmp_path, monkeypatch):
    """kill -9 of the driver while the first refined gait is being solved: the grid's gaits, the
    value added and the certificates are in the checkpoints; --resume solves the refined row,
    re-judges only the new cells and goes on refining."""
    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "lib.h5"
    proc = build_until_marked("tests.test_refine:SWEEP", out, marks, f"ScriptedSolver({str(marks)!r}, sleep_at=0.325)",
                              ", cell_job=judge_cell", session=True, waiting_for="no refined solve")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    pdir = parts_dir(out)
    assert not out.exists()
    assert json.loads((pdir / REFINE_FILE).read_text())["added"] == {"flat": {"speed": [0.325]}}
    assert sorted(f.stem for f in pdir.glob("*.h5") if f.stem.startswith("flat-")) == [
        "flat-speed0.300", "flat-speed0.350", "flat-speed0.400"]
    assert len(RefineState.load(pdir).certs["flat"]) == 2
    judged = tmp_path / "judged"
    judged.mkdir()
    monkeypatch.setenv(JUDGED, str(judged))
    rep = _build(tmp_path, resume=True)
    assert rep.resumed == 3 and rep.total == 5 and rep.refined["added"] == {"flat": {"speed": [0.3125, 0.325]}}
    assert rep.refined["stopped"].startswith("the budget")
    assert "0.300000-0.350000" not in {f.name for f in judged.iterdir()}  # judged before the kill
    assert "0.350000-0.400000" not in {f.name for f in judged.iterdir()}
    assert not pdir.exists()
