"""Workers die with their driver (issue 22, item 5): kill -9 of a build's driver leaves no worker
process behind, for the process pool and a ``local`` Dask cluster; kill -9 of the server leaves
no checker process.  The build runs a scripted
solver that sleeps (no real solve), so the workers are busy when the driver is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ("knots = [5, 9, 5]\ntime_limit_s = 600\n[families.flat]\nspeed = [0.5]\n"
         "[families.stairs]\nrise = [0.03]\nspeed = [0.5]\n")  # two regimes: both start at once


class SleepySolver:
    """A ``generator.build.task.Solver`` whose every solve marks its process busy, then sleeps."""

    def __init__(self, marks: str) -> None:
        self.marks = marks

    def _sleep(self):
        Path(self.marks, str(os.getpid())).touch()
        time.sleep(600)
        raise AssertionError("the driver was to be killed long before")

    def cold(self, spec, *, rate_hz, time_limit_s):
        return self._sleep()

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        return self._sleep()

    def simulate(self, result, samples):
        pass


def _drive(tmp: Path, scheduler: str | None) -> subprocess.Popen:
    marks = tmp / "marks"
    marks.mkdir()
    (tmp / "s.toml").write_text(SWEEP)
    code = ("import sys; from pathlib import Path; from gaitlib.generator.build import build, parse_sweep; "
            "from tests.test_lifeline import SleepySolver; "
            f"build(parse_sweep(Path({str(tmp / 's.toml')!r}).read_text()), Path({str(tmp / 'lib.h5')!r}), "
            f"workers=2, scheduler={scheduler!r}, progress=False, solver=SleepySolver({str(marks)!r}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)


def _processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, state) of every process."""
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            out[int(d.name)] = (int(fields[1]), fields[0])
    return out


def _descendants(root: int) -> set[int]:
    procs = _processes()
    found, frontier = set(), {root}
    while frontier:
        frontier = {p for p, (pp, _) in procs.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    procs = _processes()
    return {p for p in pids if p in procs and procs[p][1] not in ("Z", "X")}


def _kill9_leaves_none(proc: subprocess.Popen, pids: set[int]) -> None:
    """kill -9 of ``proc``; none of ``pids`` (its children) may be alive 10 s later."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t_kill = time.monotonic()
    while _alive(pids) and time.monotonic() - t_kill < 10:
        time.sleep(0.2)
    assert not _alive(pids), f"left after 10 s: {sorted(_alive(pids))} of {sorted(pids)}"


def _clean_up(proc: subprocess.Popen, pids: set[int]) -> None:
    """A failed run must not leave sleepers behind."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    for p in _alive(pids):
        os.kill(p, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("scheduler", [None, "local"], ids=["pool", "dask-local"])
def test_kill9_of_the_driver_leaves_no_worker(tmp_path, scheduler):
    proc = _drive(tmp_path, scheduler)
    workers: set[int] = set()
    try:
        t0 = time.monotonic()
        while len(list((tmp_path / "marks").iterdir())) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() - t0 < 180, "the workers did not start their solves"
            time.sleep(0.2)
        workers = _descendants(proc.pid)
        busy = {int(p.name) for p in (tmp_path / "marks").iterdir()}
        assert busy <= workers, (busy, workers)
        _kill9_leaves_none(proc, workers)
    finally:
        _clean_up(proc, workers)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill9_of_the_server_leaves_no_checker(tmp_path):
    """The server's checker process (``server/checker.py``: it validates a replacement) dies with it."""
    import shutil
    import urllib.request

    from gaitlib.server.run import free_port

    from tests.test_integrity import build

    lib = build(tmp_path / "lib.h5")
    other = build(tmp_path / "other.h5")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "gaitlib", "serve", str(lib), "--port", str(port), "--no-viewer"],
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    children: set[int] = set()
    try:
        t0 = time.monotonic()
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=1).read()
                break
            except OSError:
                assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
                assert time.monotonic() - t0 < 180, "the server did not start"
                time.sleep(0.2)
        os.utime(lib, ns=(0, 0))  # a replacement: the checker is at work when the server is killed
        shutil.copyfile(other, lib)
        urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=10).read()
        while not children:
            assert time.monotonic() - t0 < 180, "no checker process started"
            children = _descendants(proc.pid)
            time.sleep(0.2)
        _kill9_leaves_none(proc, children)
    finally:
        _clean_up(proc, children)
