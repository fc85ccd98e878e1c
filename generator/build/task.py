"""The worker task: one grid point solved warm from its neighbours, then cold, then walked.

``solve_task`` runs in a worker process (pool or Dask) and returns a picklable dict; the
solver is passed in (``Solver``: a cold solve, a warm solve from a neighbour's record, the
closed-loop simulation), ``DirconSolver`` by default, so a test can script the solves
without patching modules.

A solved gait is walked ``walk_strides`` strides in the closed-loop simulation.  One that
falls is solved again, warm from itself, with wider margins (``generator.spec.robust``:
the walk retry, issue 17) and walked again under the same controller and conditions; the
re-solve is kept when it solved and walked, else the first solve is stored as "solved,
fell".  Either way ``result.solver["walk_retry"]`` tells the story.

``transition_task`` solves one of a sweep's transitions (``[[transitions]]``) from the solved
records of its two ends (``generator.transition.solve_transition``: the guess is made of A's and
B's steps) and walks it A -> T -> B (``generator.transition_sim``), as ``Solver.transition`` and
``Solver.walk_transition`` do it.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from gaitlib.generator.build.definition import TransitionPair
from gaitlib.generator.build.records import Record, failure_record, is_cold, is_solved
from gaitlib.generator.spec import GaitSpec, robust, stepping_stone
from gaitlib.library.gait import walk_of
from gaitlib.library.record import PlainRecord


class Solver(Protocol):
    """What a worker solves with; each solve returns (result, samples) or raises
    (``generator.transcription.SolveTimeLimit`` when out of time)."""

    def cold(self, spec: GaitSpec, *, rate_hz: float, time_limit_s: float | None) -> tuple[Any, Any]:
        """Solve ``spec`` from its default guess."""

    def warm(self, spec: GaitSpec, neighbour_id: str, neighbour: Record, *, predict: bool, rate_hz: float,
             time_limit_s: float | None) -> tuple[Any, Any]:
        """Solve ``spec`` from the solved ``neighbour`` (moved by the kinematic guess if ``predict``)."""

    def simulate(self, result: Any, samples: Any, *, strides: int) -> None:
        """Walk a solved gait ``strides`` strides in closed loop; the figures go into ``result.simulation``."""

    def transition(self, pair: TransitionPair, a: Record, b: Record, *, rate_hz: float,
                   time_limit_s: float | None) -> tuple[Any, Any]:
        """Solve ``pair`` from its solved ends ``a`` and ``b`` (and check it): (result, samples or None)."""

    def walk_transition(self, a: Record, t: Any, b: Record, *, strides: int) -> None:
        """Walk A (2 strides), the solved transition ``t``, then B (``strides``); figures into ``t.simulation``."""


class DirconSolver:
    """The real solver: ``generator.pipeline.solve_gait`` on the hybrid DIRCON program.
    Stateless and picklable; it imports Drake and CasADi on first use, in the worker."""

    def cold(self, spec: GaitSpec, *, rate_hz: float, time_limit_s: float | None) -> tuple[Any, Any]:
        from gaitlib.generator.pipeline import solve_gait

        return solve_gait(spec, rate_hz=rate_hz, time_limit_s=time_limit_s)

    def warm(self, spec: GaitSpec, neighbour_id: str, neighbour: Record, *, predict: bool, rate_hz: float,
             time_limit_s: float | None) -> tuple[Any, Any]:
        from gaitlib.generator.guess import guess_from_result
        from gaitlib.generator.pipeline import solve_gait
        from gaitlib.generator.robot import default_robot
        from gaitlib.generator.transcription import Dircon

        program = Dircon(spec, default_robot())
        guess = guess_from_result(program, neighbour, predict=predict)
        return solve_gait(spec, guess=guess, warm_start=neighbour_id, rate_hz=rate_hz, program=program,
                          time_limit_s=time_limit_s)

    def simulate(self, result: Any, samples: Any, *, strides: int) -> None:
        from gaitlib.generator.simulate import simulate_result

        simulate_result(result, samples, strides=strides)

    def transition(self, pair: TransitionPair, a: Record, b: Record, *, rate_hz: float,
                   time_limit_s: float | None) -> tuple[Any, Any]:
        from gaitlib.generator.restore import sample
        from gaitlib.generator.transition import Point, solve_transition

        ends = [Point(p.family, p.grid_dict()) for p in (pair.source, pair.target)]
        result, _ = solve_transition(a, b, *ends, pair.steps, time_limit_s=time_limit_s)
        return result, sample(result, rate_hz) if result.status == "solved" else None

    def walk_transition(self, a: Record, t: Any, b: Record, *, strides: int) -> None:
        from gaitlib.generator.transition_sim import walk_solved_transition

        walk_solved_transition(a, t, b, strides)


def _cold_repeats_a_warm_start(spec: GaitSpec, neighbours: list[tuple[str, Record]]) -> bool:
    """Whether the cold solve of ``spec`` would repeat a warm start already tried: its
    stepping stone is one of ``neighbours``, solved from its own default guess, so the cold
    solve would solve that gait again, identically, and warm-start from it as the attempt
    did, with less time (a stairs-up seed from the level gait at its speed)."""
    stone = stepping_stone(spec)
    if stone is None:
        return False
    want = json.loads(stone.to_json())
    for _, nb in neighbours:
        s = nb.spec
        s = json.loads(s.to_json()) if isinstance(s, GaitSpec) else s
        if s == want and is_cold(nb):
            return True
    return False


class _Attempts:
    """The solves of one task in order, each with its label (neighbour id or "default"),
    status, time and reason; an attempt that raises leaves no result, not a lost point."""

    def __init__(self, timeout_error: type[BaseException]):
        self.log: list[dict] = []
        self._timeout_error = timeout_error

    def run(self, label: str, solve: Callable[[], tuple[Any, Any]]) -> tuple[Any, Any]:
        ta = time.perf_counter()
        try:
            res, smp = solve()
        except Exception as e:  # a bad warm start or a time-out must not lose the point
            timeout = isinstance(e, self._timeout_error)
            self.log.append({"warm_start": label, "status": "timeout" if timeout else "failed",
                             "time_s": time.perf_counter() - ta,
                             "reason": str(e) if timeout else f"{type(e).__name__}: {e}"})
            return None, None
        self.log.append({"warm_start": label, "status": res.status, "time_s": res.solver.get("time_s"),
                         "reason": res.reason})
        return res, smp

    def failure(self, spec: GaitSpec, wall: float) -> PlainRecord:
        """The record when no attempt left a result: each attempt's story; a timeout only if all timed out."""
        status = "timeout" if all(a["status"] == "timeout" for a in self.log) else "failed"
        reason = "; ".join(f"{a['warm_start']}: {a['status']} ({a['reason']})" for a in self.log)
        return failure_record(spec, status, reason, self.log[0]["warm_start"], wall, attempts=self.log)


def _write_pid(pid_dir: str | None, gait_id: str) -> None:
    """Tell the driver which process solves ``gait_id`` (it kills it past the wall limit)."""
    if pid_dir:
        try:
            Path(pid_dir, f"{gait_id}.pid").write_text(str(os.getpid()))
        except OSError:
            pass


def solve_task(spec_dict: dict, gait_id: str, neighbours: list[tuple[str, Record]],
               rate_hz: float = 100.0, pid_dir: str | None = None, time_limit_s: float | None = None,
               predict: bool = True, solver: Solver | None = None, walk_strides: int = 10,
               retry: dict[str, float] | None = None) -> dict:
    """Solve one grid point (runs in a worker): warm from each of ``neighbours`` ((gait id,
    solved record), nearest first) until one solves, then cold if none did.  Each attempt
    gets ``time_limit_s`` of solver time (stopped inside the worker); a point whose every
    attempt ran out is returned as a ``timeout`` record.  A solved gait is walked
    ``walk_strides`` strides; one that falls is re-solved with the margins ``retry``
    (None: no retry; see the module docstring).  Returns a picklable dict (result, samples,
    figures)."""
    _write_pid(pid_dir, gait_id)
    from gaitlib.generator.transcription import SolveTimeLimit

    solver = solver if solver is not None else DirconSolver()
    spec = GaitSpec.from_dict(spec_dict)
    t0 = time.perf_counter()
    tries = _Attempts(SolveTimeLimit)
    result = samples = None
    for nb_id, nb in neighbours:
        res, smp = tries.run(nb_id, lambda i=nb_id, r=nb: solver.warm(
            spec, i, r, predict=predict, rate_hz=rate_hz, time_limit_s=time_limit_s))
        if res is not None and (result is None or res.status == "solved"):
            result, samples = res, smp  # the first warm result, unless a later one solves
        if result is not None and result.status == "solved":
            break
    if (result is None or result.status != "solved") and not _cold_repeats_a_warm_start(spec, neighbours):
        cold, cold_samples = tries.run("default", lambda: solver.cold(spec, rate_hz=rate_hz,
                                                                      time_limit_s=time_limit_s))
        if cold is not None:
            result, samples = cold, cold_samples
        elif result is None:  # no attempt left a result: a record of each attempt's story
            return {"gait_id": gait_id, "samples": None, "result": tries.failure(spec, time.perf_counter() - t0)}
        # else: keep the first warm attempt's unsolved result (its reason says why), with every attempt
    result.solver["attempts"] = tries.log
    if result.status == "solved" and samples is not None:
        _walk(solver, result, samples, walk_strides)
        if retry is not None and walk_of(result.simulation)[0] is False:
            result, samples = _walk_retry(solver, tries, spec, gait_id, result, samples, retry, walk_strides,
                                          rate_hz=rate_hz, time_limit_s=time_limit_s)
    result.solver["wall_s"] = time.perf_counter() - t0
    return {"gait_id": gait_id, "result": result, "samples": samples}


def _walk(solver: Solver, result: Any, samples: Any, strides: int) -> None:
    """The closed-loop figures (issue 3) go into the library with the gait."""
    try:
        solver.simulate(result, samples, strides=strides)
    except Exception as e:  # a simulation error must not lose the solved gait
        result.simulation = {"success": False, "failure_reason": f"simulation error: {type(e).__name__}: {e}"}


def _walk_retry(solver: Solver, tries: _Attempts, spec: GaitSpec, gait_id: str, first: Any, first_samples: Any,
                margins: dict[str, float], strides: int, *, rate_hz: float,
                time_limit_s: float | None) -> tuple[Any, Any]:
    """Re-solve a gait that fell with the margins ``margins`` (``generator.spec.robust``), warm from
    itself, and walk it again; the re-solve if it solved and walked, else the first result.  The
    record kept carries every attempt and ``solver["walk_retry"]``."""
    robust_spec = robust(spec, margins)
    fell = walk_of(first.simulation)[1]
    res, smp = tries.run(f"robust:{gait_id}", lambda: solver.warm(
        robust_spec, gait_id, first, predict=False, rate_hz=rate_hz, time_limit_s=time_limit_s))
    story = {"first_fell": fell, "margins": dict(margins), "status": "failed" if res is None else res.status,
             "walked": None, "kept": "first"}
    if res is not None and res.status == "solved" and smp is not None:
        _walk(solver, res, smp, strides)
        walked, why = walk_of(res.simulation)
        story["walked"] = walked
        if not walked:
            story["fell"] = why
        if walked:
            story["kept"] = "robust"
            res.warm_start = first.warm_start  # the continuation it came from (solver["walk_retry"]: then itself)
            res.solver["attempts"] = tries.log
            res.solver["walk_retry"] = story
            return res, smp
    first.solver["attempts"] = tries.log
    first.solver["walk_retry"] = story
    return first, first_samples


# ------------------------------------------------------------------ transitions
def transition_task(pair: TransitionPair, a: Record, b: Record, rate_hz: float = 100.0, pid_dir: str | None = None,
                    solver: Solver | None = None, walk_strides: int = 10) -> dict:
    """Solve one transition (runs in a worker) from the solved records ``a`` and ``b`` of its ends,
    stopped after ``pair.time_limit_s`` of solver time (a ``timeout`` record); a solved one is
    walked A (2 strides), T, B (``walk_strides``).  Returns a picklable dict like ``solve_task``'s."""
    _write_pid(pid_dir, pair.gait_id)
    from gaitlib.generator.transcription import SolveTimeLimit

    solver = solver if solver is not None else DirconSolver()
    t0 = time.perf_counter()
    tries = _Attempts(SolveTimeLimit)
    label = f"transition: {pair.source.gait_id}, {pair.target.gait_id}"
    result, samples = tries.run(label, lambda: solver.transition(pair, a, b, rate_hz=rate_hz,
                                                                 time_limit_s=pair.time_limit_s))
    if result is None:
        (attempt,) = tries.log
        return {"gait_id": pair.gait_id, "samples": None,
                "result": failure_record(pair.spec_dict(), attempt["status"], attempt["reason"], label,
                                         time.perf_counter() - t0, attempts=tries.log)}
    result.solver["attempts"] = tries.log
    result.warm_start = label  # its guess is made of its two ends' steps
    if is_solved(result) and samples is not None:
        try:
            solver.walk_transition(a, result, b, strides=walk_strides)
        except Exception as e:  # a simulation error must not lose the solved transition
            result.simulation = {"success": False, "failure_reason": f"simulation error: {type(e).__name__}: {e}"}
    result.solver["wall_s"] = time.perf_counter() - t0
    return {"gait_id": pair.gait_id, "result": result, "samples": samples}
