"""Shared fixtures: one small real solve reused by the check and impact tests."""

import pytest
from gaitlib.generator.pipeline import solve_gait
from gaitlib.generator.spec import EXPERIMENTS


@pytest.fixture(scope="session")
def plant():
    """Drake's MultibodyPlant of the robot URDF (continuous time, finalized)."""
    from gaitlib.models import robot_config
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    p = MultibodyPlant(0.0)
    Parser(p).AddModels(robot_config()["urdf_path"])
    p.Finalize()
    return p


@pytest.fixture(scope="session")
def small_flat():
    """The flat experiment with coarse knots (5+9+5): a real solve of ~10 s."""
    result, samples = solve_gait(EXPERIMENTS["flat"].with_(knots=(5, 9, 5)))
    assert result.status == "solved", result.reason
    return result, samples



@pytest.fixture(scope="session")
def real_library(small_flat, tmp_path_factory):
    """A small real library: flat at 0.50 m/s (``small_flat``, walked in simulation here) and 0.55 m/s
    (warm-started from it and walked in simulation), and a stairs gait that failed (IPOPT stopped after 3 iterations),
    written by the library writer with the generator's provenance (about 10 s on top of ``small_flat``)."""
    import copy

    from gaitlib.generator.build import solve_task
    from gaitlib.generator.pipeline import gait_provenance, solve_gait
    from gaitlib.generator.simulate import simulate_result
    from gaitlib.library.writer import LibraryWriter

    result, samples = small_flat
    result = copy.copy(result)  # small_flat is shared: its simulation figures go on a copy
    assert simulate_result(result, samples).success, result.simulation["failure_reason"]
    spec = result.spec
    fast = solve_task(spec.with_(speed=0.55).to_dict(), "flat-speed0.550", [("flat-speed0.500", result)])
    assert fast["result"].status == "solved", fast["result"].reason
    bad, bad_samples = solve_gait(EXPERIMENTS["stairs"].with_(knots=(5, 9, 5), max_iterations=3))
    assert bad.status != "solved"
    out = tmp_path_factory.mktemp("real") / "test.h5"
    sweep = ("knots = [5, 9, 5]\n[families.flat]\nspeed = [0.5, 0.55]\n"
             "[families.stairs]\nrise = [0.03]\nrun = 0.22\nspeed = [0.5]\n")  # what the file holds
    with LibraryWriter(out, gait_provenance(sweep)) as w:
        w.add_family("flat", {"speed": [0.5, 0.55]})
        w.add_family("stairs", {"rise": [0.03], "speed": [0.5]})
        w.add_gait("flat-speed0.500", result, samples, "flat", {"speed": 0.5})
        w.add_gait("flat-speed0.550", fast["result"], fast["samples"], "flat", {"speed": 0.55})
        w.add_gait("stairs-rise+0.030-speed0.500", bad, bad_samples, "stairs", {"rise": 0.03, "speed": 0.5})
    return out


@pytest.fixture(scope="session")
def live_server(real_library):
    """uvicorn + the viser viewer on free ports in a background thread, serving ``real_library``."""
    from gaitlib.server.run import BackgroundServer

    with BackgroundServer(real_library, viewer=True) as s:
        yield s


def build_until_marked(sweep: str, out, marks, solver: str, extra: str = "", session: bool = False,
                       waiting_for: str = "no mark"):
    """Start ``build(parse_sweep(<sweep>), out, workers=1, solver=<solver><extra>)`` in a child
    Python (``sweep`` is ``module:NAME``, e.g. ``tests.test_refine:SWEEP``; the module's names
    are imported, so ``solver`` and ``extra`` may use them) and return it once a file appears in ``marks`` (a scripted
    solver's sign that it reached the point to interrupt); the child's stderr when it ends first."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    module, name = sweep.split(":")
    code = ("from pathlib import Path; from gaitlib.generator.build import build, parse_sweep; "
            f"from {module} import *; "
            f"build(parse_sweep({name}), Path({str(out)!r}), workers=1, progress=False, solver={solver}{extra})")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=session)
    t0 = time.time()
    while not list(Path(marks).iterdir()) and time.time() - t0 < 240 and proc.poll() is None:
        time.sleep(0.2)
    assert list(Path(marks).iterdir()), proc.stderr.read().decode() if proc.poll() is not None else waiting_for
    return proc


def stand_in_transition(a, b):
    """A two-step "transition" from gait ``a`` to gait ``b`` for tests of the stitching, not of the solver:
    ``a``'s modes 0 and 1, then ``b``'s mode 2 moved to stand where ``a``'s would (time and place).  It
    starts exactly in ``a``'s state at its stride boundary and ends exactly in ``b``'s (its stride's end,
    relative to its foothold), as a solved transition does within its tolerance; inside, its second
    touchdown joins ``a``'s pose to ``b``'s.  Stored as not simulated (it never walked): a (record, samples)."""
    import numpy as np
    from gaitlib.library.piecewise import PiecewiseTrajectory
    from gaitlib.library.record import PlainRecord

    ka, kb = np.flatnonzero(np.asarray(a.mode) <= 1), np.flatnonzero(np.asarray(b.mode) == 2)
    move = np.asarray(a.footholds[2]) - np.asarray(b.footholds[2])
    qb = np.array(b.q[kb])
    qb[:, :2] += move

    def cat(name):
        return np.concatenate([np.asarray(getattr(a, name))[ka], np.asarray(getattr(b, name))[kb]])

    ia = np.flatnonzero(np.asarray(a.mode)[a.interval_knot] <= 1)
    ib = np.flatnonzero(np.asarray(b.mode)[b.interval_knot] == 2)
    spec = {"kind": "transition", "steps": 2, "terrain": a.spec["terrain"],
            "from": {"family": a.family, "grid": a.grid, "spec": a.spec},
            "to": {"family": b.family, "grid": b.grid, "spec": b.spec, "time_s": 0.0},
            "stand_in": "tests.conftest.stand_in_transition: a's modes 0-1, b's mode 2"}
    q = np.concatenate([np.asarray(a.q)[ka], qb])
    rec = PlainRecord(
        spec=spec, status="solved", warm_start="stand-in", q_names=list(a.q_names), u_names=list(a.u_names),
        contact_names=list(a.contact_names), stance=["left", "right", "left"],
        t=np.concatenate([np.asarray(a.t)[ka], np.asarray(b.t)[kb] - b.t[kb[0]] + a.t[ka[-1]]]),
        mode=cat("mode"), virtual=cat("virtual"), q=q, v=cat("v"), vdot=cat("vdot"), u=cat("u"), forces=cat("forces"),
        interval_knot=np.concatenate([np.asarray(a.interval_knot)[ia], np.asarray(b.interval_knot)[ib] - kb[0] + len(ka)]),
        forces_c=np.concatenate([np.asarray(a.forces_c)[ia], np.asarray(b.forces_c)[ib]]),
        gamma_c=np.concatenate([np.asarray(a.gamma_c)[ia], np.asarray(b.gamma_c)[ib]]),
        impact_knot=np.array([a.impact_knot[0], len(ka) - 1]), impulses=np.stack([a.impulses[0], b.impulses[1]]),
        footholds=np.asarray(a.footholds, dtype=float), stride=q[-1, :2] - q[0, :2], check={"passed": True})
    return rec, PiecewiseTrajectory.from_record(rec).at(100.0)


@pytest.fixture(scope="session")
def route_library(real_library, tmp_path_factory):
    """``real_library`` (flat 0.50 and 0.55 m/s, walked; a failed stairs gait) plus the stand-in
    transitions 0.50 -> 0.55 and 0.55 -> 0.50 (``stand_in_transition``, not simulated)."""
    from gaitlib.library.reader import Library
    from gaitlib.library.writer import LibraryWriter

    out = tmp_path_factory.mktemp("route") / "route.h5"
    with Library(real_library) as lib:
        prov = {k: v for k, v in lib.provenance.items() if k not in ("schema_version", "created")}
        fams = {f: {a.name: list(a.values) for a in lib.axes(f)} for f in lib.families()}
        a, b = lib.get("flat-speed0.500"), lib.get("flat-speed0.550")
    with LibraryWriter(out, prov) as w:
        for f, axes in fams.items():
            w.add_family(f, axes)
        w.add_from_file(real_library)
        for x, y in ((a, b), (b, a)):
            w.add_transition(f"transition-{x.gait_id}-to-{y.gait_id}-steps2", *stand_in_transition(x, y),
                             x.gait_id, y.gait_id)
    return out
