"""Polish on demand (issue 16 item 5): a gait solved at the exact query point.

A blend is a convex combination of solved gaits, not itself a solution of the dynamics
(``generator.blend_check`` measures how far it is).  ``polish(library, family, params,
speed)`` solves hybrid DIRCON at the query point itself, with the spec the library's own
sweep gives that point (``Sweep.spec_at``), and answers with that gait only when the
independent check (``generator.check``) passed it, as a build would.

Warm starts, tried in order until one solves within the time limit:

1. ``blend``: the cell's corners blended **at their knots**, mode by mode in the mode's own
   normalized time (every corner of a sweep has the same knots per mode): blended mode
   durations and footholds (the blend's mode split), knot values blended with the same
   weights as the lookup, velocities and accelerations scaled by ``r = T_m^i / T_m`` and
   ``r^2`` by the lookup's own rule (``library.timewarp.ModeWarp``), impulses, slacks and
   the stored IPOPT multipliers blended too;
2. ``<gait id>``: the corner nearest the point (its largest weight), with the build's
   first-order prediction of how the solution moves (``guess_from_result(predict=True)``).

The starts share one DIRCON program: a start whose solve failed leaves it to the next
(``generator.solve.solve`` re-solves a program whose solve failed), so the program is built
once per polish.  Both starts carry the corners' IPOPT multipliers when the library stores
them (schema ``duals``, written by builds from session 12: with them a stairs polish took 15
IPOPT iterations instead of 144, BENCHMARKS.md); without them the start is primal only.  A
point on a grid value of every axis whose gait is usable (check passed, walked) is answered
by that gait itself (polish is the identity on a solved gait).

The answer is a ``library.interpolate.Blend`` with ``method`` "polished", ``exact`` False,
the corners it was warm-started from as ``sources``, and the certificate kind "polished"
(its own check passed; it was not simulated); ``Polished.report`` says which start
solved, how long it took and the check's figures.  A polish that finds no checked
solution raises ``PolishError`` naming every attempt and why it failed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from gaitlib.library.certificates import Certificate
from gaitlib.library.gait import Gait
from gaitlib.library.interpolate import Blend, query
from gaitlib.library.reader import Library
from gaitlib.library.timewarp import ModeWarp

__all__ = ["DEFAULT_TIME_LIMIT_S", "Job", "PolishError", "Polished", "knot_blend", "polish", "polish_spec", "prebuild",
           "prepare", "run"]

DEFAULT_TIME_LIMIT_S = 60.0  # s, for all attempts together


class PolishError(ValueError):
    """No checked solution at the point: ``attempts`` holds each warm start and why it failed."""

    def __init__(self, message: str, attempts: list[dict[str, Any]] | None = None):
        super().__init__(message)
        self.attempts = attempts or []


@dataclass
class Polished:
    """The polished answer and how it was made (``report``: JSON-ready)."""

    answer: Blend
    report: dict[str, Any] = field(default_factory=dict)


def polish_spec(library: Library, family: str, point: dict[str, float]):
    """The spec the library's sweep gives ``family`` at ``point`` (PolishError without a sweep)."""
    from gaitlib.generator.build.definition import SweepError, parse_sweep

    text = library.provenance.get("sweep")
    if not text:
        raise PolishError("the library holds no sweep definition (it was not written by gaitlib build): "
                          "polish needs the sweep's spec at the point")
    try:
        return parse_sweep(text).spec_at(family, point)
    except SweepError as e:
        raise PolishError(f"the library's sweep cannot state the point: {e}") from None


def prebuild(library: Library, family: str) -> float:
    """Build the IPOPT solver of ``family``'s program structure at its grid's centre (the cost a
    first polish would otherwise pay: CasADi differentiates the Lagrangian twice), cached in the
    process (``generator.nlp``): the warm-start variant when the family's gaits store their
    multipliers (a polish then starts from them), else the plain one; the seconds it took.  Points whose program has another
    structure (another count of swing-clearance rows) build theirs on first use."""
    from gaitlib.generator.nlp import prebuild as build
    from gaitlib.generator.robot import default_robot
    from gaitlib.generator.transcription import Dircon

    centre = {a.name: 0.5 * (a.values[0] + a.values[-1]) for a in library.axes(family)}
    spec = polish_spec(library, family, centre)
    program = Dircon(spec, default_robot())
    solved = library.list(family, status="solved")
    key = library.duals_key(solved[0].gait_id) if solved else None  # a polish starts from stored ones
    return build(program.prog, program.casadi_rows, spec.tolerance, spec.max_iterations, duals_key=key)


def _mode_knots(g: Gait, n_modes: int) -> list[np.ndarray]:
    return [np.flatnonzero(np.asarray(g.mode) == m) for m in range(n_modes)]


def knot_blend(gaits: list[tuple[Gait, float]], spec) -> SimpleNamespace | None:
    """The corners blended at their knots (module docstring, start 1): an object with the
    fields ``guess_from_result`` reads from a neighbour, or None when the corners' knots per
    mode or stance sequences differ (then they cannot be blended knot by knot)."""
    ref = gaits[0][0]
    n_modes = len(ref.stance)
    if any(list(g.stance) != list(ref.stance) for g, _ in gaits):
        return None
    idx = [_mode_knots(g, n_modes) for g, _ in gaits]
    if any(len(ix[m]) != len(idx[0][m]) or len(ix[m]) < 2 for ix in idx for m in range(n_modes)):
        return None
    w = np.array([x for _, x in gaits], float)
    starts = np.array([[g.t[ix[0]] for ix in gi] for (g, _), gi in zip(gaits, idx)])
    lengths = np.array([[g.t[ix[-1]] for ix in gi] for (g, _), gi in zip(gaits, idx)]) - starts
    warp = ModeWarp(w, starts, lengths, t0=0.0)  # the lookup's rule (library.timewarp), at the knots
    if np.any(warp.T <= 0.0):
        return None
    keys = ("q", "v", "vdot", "u", "forces")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in (*keys, "t", "mode")}
    for m in range(n_modes):
        s = np.array([(g.t[gi[m]] - g.t[gi[m][0]]) / lengths[c, m] for c, ((g, _), gi) in enumerate(zip(gaits, idx))])
        parts["t"].append(warp.time(m, w @ s))
        mode = np.full(len(idx[0][m]), m)
        parts["mode"].append(mode)
        x = {k: np.stack([np.asarray(getattr(g, k), float)[gi[m]] for (g, _), gi in zip(gaits, idx)]) for k in keys}
        for k, a in warp.blend(x, mode).items():
            parts[k].append(a)
    slacks: dict[str, float] = {}
    for g, x in gaits:
        for name, val in (g.slacks or {}).items():
            slacks[name] = slacks.get(name, 0.0) + x * float(val)
    return SimpleNamespace(
        spec=spec, **{k: np.concatenate(v) for k, v in parts.items()}, slacks=slacks, duals=_blended_duals(gaits, w),
        impulses=sum(x * np.asarray(g.impulses, float) for g, x in gaits),
        footholds=sum(x * np.asarray(g.footholds, float) for g, x in gaits),
        stride=tuple(sum(x * np.asarray(g.stride, float) for g, x in gaits)))


def _blended_duals(gaits: list[tuple[Gait, float]], w: np.ndarray) -> dict[str, Any] | None:
    """The corners' stored multipliers blended with the lookup's weights, when every corner has
    them for one program structure (else None: the start is then primal only)."""
    duals = [g.duals for g, _ in gaits]
    if any(d is None for d in duals) or len({d["key"] for d in duals}) != 1:
        return None
    if len({(d["lam_x"].shape, d["lam_g"].shape) for d in duals}) != 1:
        return None
    return {"key": duals[0]["key"], **{k: sum(x * np.asarray(d[k], float) for d, x in zip(duals, w))
                                        for k in ("lam_x", "lam_g")}}


def _attempt(spec, name: str, make_guess, rate_hz: float, time_limit_s: float,
             program: Any = None) -> tuple[Any, Any, dict, Any]:
    """One warm start: (result, samples, its report row, the program).  ``program``: the previous
    attempt's, solved again from this start when its solve failed (``generator.solve.solve``);
    a new one when there is none or it solved (its check failed)."""
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.robot import default_robot
    from gaitlib.generator.transcription import Dircon, SolveTimeLimit

    t0 = time.perf_counter()
    if program is None or program.solved:
        program = Dircon(spec, default_robot())
    row: dict[str, Any] = {"warm_start": name}
    try:
        result, samples = solve_gait(spec, guess=make_guess(program), warm_start=name, rate_hz=rate_hz,
                                     program=program, time_limit_s=time_limit_s)
    except SolveTimeLimit as e:
        row.update(status="time limit", reason=str(e), wall_s=time.perf_counter() - t0)
        return None, None, row, program
    row.update(status=result.status, reason=result.reason, wall_s=time.perf_counter() - t0,
               iterations=result.solver.get("iterations"), solve_s=result.solver.get("time_s"),
               warm_duals=bool(result.solver.get("warm_duals")))
    return result, samples, row, program


@dataclass
class Job:
    """What a polish needs from the library, read up front (``prepare``) so the solve
    (``run``) touches no file: the lookup's blend, the corners, the spec at the point."""

    blend: Blend
    corners: list[tuple[Gait, float]]
    spec: Any = None  # None: the point is a usable grid point, answered by its gait


def prepare(library: Library, family: str, params: dict[str, Any] | None, speed: float | None = None,
            rate_hz: float = 100.0) -> Job:
    """Read what polishing at the point needs (QueryError on a bad point, PolishError without a sweep)."""
    blend = query(library, family, params, speed, rate_hz, allow_uncertified=True)
    if blend.exact and blend.certificate is not None and blend.certificate.passed:  # kind "gait": usable
        return Job(blend, [])
    corners = [(library.get(g), w) for g, w in blend.sources]
    return Job(blend, corners, polish_spec(library, family, blend.point))


def run(job: Job, *, time_limit_s: float | None = None) -> Polished:
    """Solve the prepared point (module docstring) within ``time_limit_s`` (``DEFAULT_TIME_LIMIT_S``
    when None) for all warm starts together: PolishError when no start gives a checked solution."""
    from gaitlib.generator.guess import guess_from_result

    if time_limit_s is None:
        time_limit_s = DEFAULT_TIME_LIMIT_S
    t0 = time.perf_counter()
    blend = job.blend
    if job.spec is None:
        return Polished(blend, {"status": "solved", "warm_start": None, "attempts": [], "wall_s": 0.0,
                                "note": "a grid point: its own gait, solved, checked and walked"})
    nearest = max(job.corners, key=lambda c: c[1])[0]
    starts = []
    kb = None if blend.exact else knot_blend(job.corners, job.spec)
    if kb is not None:
        starts.append(("blend", lambda d: guess_from_result(d, kb, predict=True)))
    starts.append((nearest.gait_id, lambda d: guess_from_result(d, nearest, predict=True)))
    attempts, program = [], None
    for name, make in starts:
        left = time_limit_s - (time.perf_counter() - t0)
        if left <= 1.0:
            attempts.append({"warm_start": name, "status": "not tried", "reason": "the time limit was spent"})
            break
        result, samples, row, program = _attempt(job.spec, name, make, blend.rate_hz, left, program)
        attempts.append(row)
        if result is not None and result.status == "solved":
            return Polished(_answer(blend, result, samples), {
                "status": "solved", "warm_start": name, "attempts": attempts, "wall_s": time.perf_counter() - t0,
                "check": dict(result.check)})
    raise PolishError(f"polish found no checked solution at {blend.point} in family {blend.family!r}: "
                      + "; ".join(f"from {a['warm_start']}: {a['status']}"
                                  + (f" ({a['reason']})" if a.get("reason") else "") for a in attempts), attempts)


def polish(library: Library, family: str, params: dict[str, Any] | None, speed: float | None = None,
           rate_hz: float = 100.0, *, time_limit_s: float | None = None) -> Polished:
    """``run(prepare(...))``: QueryError (bad point), PolishError (no checked solution),
    ModuleNotFoundError (the solve extra is missing) propagate."""
    return run(prepare(library, family, params, speed, rate_hz), time_limit_s=time_limit_s)


def _answer(blend: Blend, result, samples) -> Blend:
    """The solved gait as an answer of the lookup's shape (module docstring)."""
    return Blend(t=samples.t, q=samples.q, v=samples.v, vdot=samples.vdot, u=samples.u, forces=samples.forces,
                 q_names=list(samples.q_names), u_names=list(samples.u_names),
                 contact_names=list(samples.contact_names), stance=list(samples.stance),
                 touchdowns=samples.touchdowns, mode=samples.mode, rate_hz=blend.rate_hz, family=blend.family,
                 point=dict(blend.point), stride=np.asarray(result.stride, float), sources=list(blend.sources),
                 exact=False, footholds=np.asarray(result.footholds, float), method="polished",
                 certificate=Certificate(kind="polished", passed=True))
