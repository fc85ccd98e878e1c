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
