"""The build run: a sweep solved on a pool or Dask into one library file, resumably.

``build(sweep, out, workers=N | scheduler=ADDR)`` solves the grid on a local process pool
or on Dask distributed (the same ``Executor`` protocol); workers return results, only the
driver writes.  Each finished gait is checkpointed at once (``generator.build.checkpoints``),
so a build killed at any moment resumes without re-solving; at the end the library is
assembled beside ``out`` and replaced atomically (``library.writer.LibraryWriter``).
Ctrl-C or SIGTERM stops dispatching and writes the finished gaits to ``LIB.partial.h5``.

A sweep's transitions (``[[transitions]]``) are tasks of the same executor: each is dispatched
once both its ends are finished and no grid point is ready to start (grid gaits come first), warm
from the ends' records (``generator.build.task.transition_task``); one whose end did not solve
is stored as failed, naming that end, without a solve.  They are checkpointed like gaits (their
own files beside the gaits'), so ``--resume`` skips the finished ones, and go into the library
after the gaits (``LibraryWriter.add_transition``: family ``transition``, ``from`` / ``to``).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import statistics
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gaitlib.generator.build.checkpoints import (
    load_parts,
    load_transition_parts,
    move_into_place,
    open_parts,
    partial_path,
    parts_dir,
    remove_stale_temporaries,
    worker_pid,
    write_checkpoint,
    write_transition_checkpoint,
)
from gaitlib.generator.build.definition import GridPoint, Sweep, SweepError, TransitionPair
from gaitlib.generator.build.executors import Executor, SchedulerUnreachable, make_executor
from gaitlib.generator.build.outliers import ROUNDS as ROUNDS_OF_OUTLIERS
from gaitlib.generator.build.outliers import FixedPlanner, Outlier, OutlierState, better, cost_of, find
from gaitlib.generator.build.planner import WARM_STARTS, Planner
from gaitlib.generator.build.records import Record, failure_record, is_cold, is_solved, solve_time
from gaitlib.generator.build.refine import RefineState, budget_gaits, choose, library_attr, propose
from gaitlib.generator.build.task import Solver, solve_task, transition_task
from gaitlib.library.certificates import cell_key
from gaitlib.library.gait import walk_of


# Per attempt, on top of time_limit_s: the check and the simulation after a solve, one late
# QP, worker start-up.  The environment variable lets a test exercise the kill path.
def _wall_margin() -> float:
    text = os.environ.get("GAITLIB_WALL_MARGIN_S", "60")
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise SweepError(f"GAITLIB_WALL_MARGIN_S = {text!r}: expected seconds >= 0")
    return value


def _wall_limit(p: GridPoint, neighbours: list[str], margin: float) -> float:
    """The driver's safety net for one task: ``time_limit_s`` per attempt (each warm start,
    then cold) is enforced inside the worker; a task still running past this (``margin``
    more per attempt, and one attempt more for the walk retry) is killed."""
    return (len(neighbours) + 2) * (p.time_limit_s + margin)


def _sigterm_interrupts():
    """During a build, SIGTERM (a stopped job, a scheduler's time limit) is a Ctrl-C: the build
    stops dispatching and writes what it has.  Returns the handler to restore (None: none set)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    return signal.signal(signal.SIGTERM, handler)


def _restore_sigterm(old) -> None:
    if old is not None:
        signal.signal(signal.SIGTERM, old)


# ------------------------------------------------------------------ the report
@dataclass
class BuildReport:
    out: Path
    total: int
    solved: int
    failed: int
    resumed: int
    solved_now: int
    wall_s: float
    families: dict[str, dict[str, Any]]
    interrupted: bool = False  # stopped by Ctrl-C / SIGTERM: ``out`` is the partial library
    certified: dict | None = None  # generator.certify's report (None: not certified)
    refined: dict | None = None  # the refinement: values added, rounds, budget, used, why it stopped
    transitions: dict | None = None  # the sweep's transitions (``_transition_summary``; None: it has none)
    outliers: dict | None = None  # the cost outliers re-solved (``OutlierState.summary``; None: none looked for)

    @property
    def unfinished(self) -> int:
        return self.total - self.solved - self.failed

    @property
    def walked(self) -> int:
        return sum(r["walked"] for r in self.families.values())

    @property
    def fell(self) -> int:
        return sum(r["fell"] for r in self.families.values())

    def table(self) -> str:
        head = f"{'family':<8} {'gaits':>5} {'solved':>6} {'failed':>6} {'walked':>6} {'fell':>5} {'median s':>8} " \
               f"{'warm':>5} {'cold':>5} {'warm med s':>10} {'cold med s':>10}"
        rows = [head, "-" * len(head)]
        f = lambda x: "-" if x is None else f"{x:.2f}"
        for fam, r in self.families.items():
            rows.append(f"{fam:<8} {r['total']:>5} {r['solved']:>6} {r['failed']:>6} {r['walked']:>6} {r['fell']:>5} "
                        f"{f(r['median_solve_s']):>8} {r['warm']:>5} {r['cold']:>5} {f(r['median_warm_s']):>10} "
                        f"{f(r['median_cold_s']):>10}")
        rows.append(f"{self.solved}/{self.total} solved, {self.failed} not solved; of the solved {self.walked} walked, "
                    f"{self.fell} fell; {self.resumed} from checkpoints; {self.wall_s:.1f} s wall")
        retried = sum(r["retried"] for r in self.families.values())
        if retried:
            rescued = sum(r["rescued"] for r in self.families.values())
            rows.append(f"walk retry: {retried} fell at first and were re-solved with wider margins; "
                        f"{rescued} of them walked then")
        falls = [g for r in self.families.values() for g in r["falls"]]
        if falls:
            rows.append(f"fell in simulation ({len(falls)}): " + ", ".join(falls))
        if self.transitions is not None:
            t = self.transitions
            rows.append(f"transitions: {t['solved']}/{t['total']} solved, {t['failed']} not solved; of the solved "
                        f"{t['walked']} walked, {t['fell']} fell; {t['resumed']} from checkpoints")
            rows += [f"  {f['status']}: {f['gait_id']} ({f['reason'][:160]})" for f in t["failures"]]
        if self.interrupted:
            rows.append(f"interrupted: {self.unfinished} gaits not finished; the same command resumes the build")
        if self.certified is not None:
            c = self.certified
            rows.append(f"certified: {c['passed']}/{c['cells']} cells passed ({c['wall_s']:.1f} s)")
        if self.refined is not None:
            r = self.refined
            vals = "; ".join(f"{f} {a} " + ", ".join(f"{v:g}" for v in vs) for f, axes in r["added"].items()
                             for a, vs in axes.items())
            rows.append(f"refined: {vals or 'nothing added'}; {r['used']}/{r['budget']} gaits of the budget, "
                        f"{r['rounds']} rounds; stopped: {r['stopped']}")
        if self.outliers is not None and self.outliers["tried"]:
            o = self.outliers
            rows.append(f"cost outliers: {o['tried']} re-solved from their neighbours, {o['replaced']} replaced "
                        "(cheaper, and walked)")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        return {"out": str(self.out), "total": self.total, "solved": self.solved, "failed": self.failed,
                "walked": self.walked, "fell": self.fell, "resumed": self.resumed, "solved_now": self.solved_now, "wall_s": self.wall_s,
                "families": self.families, "interrupted": self.interrupted, "unfinished": self.unfinished,
                "certified": self.certified, "refined": self.refined, "transitions": self.transitions,
                "outliers": self.outliers}


def _retry(r: Record) -> dict | None:
    """The walk retry's story of a record (``generator.build.task``), None if it had none."""
    story = r.solver.get("walk_retry") if isinstance(r.solver, Mapping) else None
    return story if isinstance(story, Mapping) else None


def _summarize(points: list[GridPoint], recs: dict[str, Record]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    med = lambda xs: statistics.median(xs) if xs else None
    times = lambda rs: [solve_time(r) for r in rs if solve_time(r) is not None]
    for fam in dict.fromkeys(p.family for p in points):
        ids = [p.gait_id for p in points if p.family == fam]
        recs_f = [recs[i] for i in ids if i in recs]
        st = [r.status for r in recs_f]
        solved = [r for r in recs_f if is_solved(r)]
        walks = [walk_of(r.simulation)[0] for r in solved]
        warm = [r for r in solved if not is_cold(r)]
        cold = [r for r in solved if is_cold(r)]
        out[fam] = {
            "total": len(ids), "solved": len(solved), "failed": len(recs_f) - len(solved),
            "missing": len(ids) - len(recs_f),
            # of the solved: walked in the closed-loop simulation, fell (ids listed), never simulated
            "walked": walks.count(True), "fell": walks.count(False), "not_simulated": walks.count(None),
            "falls": [i for i in ids if i in recs and is_solved(recs[i]) and walk_of(recs[i].simulation)[0] is False],
            # fell at first, re-solved with wider margins (the walk retry): walked then / fell again
            "retried": sum(1 for r in solved if _retry(r) is not None),
            "rescued": sum(1 for r in solved if (_retry(r) or {}).get("kept") == "robust"),
            "by_status": {s: st.count(s) for s in ("solved", "failed", "infeasible", "timeout")},
            "median_solve_s": med(times(solved)),
            "warm": len(warm), "cold": len(cold),
            "median_warm_s": med(times(warm)), "median_cold_s": med(times(cold)),
        }
    return out


def _transition_summary(pairs: tuple[TransitionPair, ...], recs: dict[str, Record], resumed: int) -> dict:
    """The transitions' counts (total, solved, failed = finished but not solved, missing; of the
    solved: walked, fell, not simulated), the median solve time, and each one not solved or fallen."""
    done = [(t, recs[t.gait_id]) for t in pairs if t.gait_id in recs]
    solved = [(t, r) for t, r in done if is_solved(r)]
    walks = [walk_of(r.simulation)[0] for _, r in solved]
    times = [solve_time(r) for _, r in solved if solve_time(r) is not None]
    bad = [{"gait_id": t.gait_id, "from": t.source.gait_id, "to": t.target.gait_id, "status": r.status,
            "reason": r.reason if not is_solved(r) else f"fell: {walk_of(r.simulation)[1]}"}
           for t, r in done if not is_solved(r) or walk_of(r.simulation)[0] is False]
    return {"total": len(pairs), "solved": len(solved), "failed": len(done) - len(solved),
            "missing": len(pairs) - len(done), "walked": walks.count(True), "fell": walks.count(False),
            "not_simulated": walks.count(None), "resumed": resumed,
            "median_solve_s": statistics.median(times) if times else None, "failures": bad}


def _checkpoint(write: Any, spec: Any, record: Record, samples: Any) -> Record:
    """``write(record, samples)`` a finished gait's or transition's checkpoint; a record the writer
    refuses (ValueError) is written as failed, saying why, and that record is returned (a disk that
    refuses it: CheckpointError, named, and the build stops)."""
    try:
        write(record, samples)
    except ValueError as e:
        record = failure_record(spec, "failed", f"could not store the result: {e}",
                                record.warm_start or "default", solve_time(record) or 0.0)
        write(record, None)
    return record


# ------------------------------------------------------------------ the run
@dataclass
class _Flight:
    """A task in flight: its gait (or transition), the warm starts it was given (nearest first),
    when it started, the wall-clock limit after which it is killed."""

    gid: str
    neighbours: list[str]
    start: float
    limit: float
    transition: bool = False


class _Run:
    """One build: the checkpoints, the planner, the executor, the gaits in flight, the progress bar."""

    def __init__(self, sweep: Sweep, out: Path, *, resume: bool, progress: bool, rate_hz: float, log,
                 solver: Solver | None):
        from gaitlib.generator.pipeline import gait_provenance

        self.base, self.out, self.rate_hz, self.log, self.solver = sweep, out, rate_hz, log, solver
        self.margin = _wall_margin()  # a bad GAITLIB_WALL_MARGIN_S fails here, before any work
        self.pdir = open_parts(sweep, len(sweep.points()), out, resume, log)
        self.piddir = self.pdir / ".running"
        self.prov = gait_provenance(sweep.text)
        self.state = RefineState.load(self.pdir)  # what a refinement killed before had added
        self.outliers = OutlierState.load(self.pdir)  # the cost outliers re-solved before a kill
        self.resolving: dict[str, Outlier] | None = None  # while re-solving outliers: them, by gait id
        self.refining = False  # set by build(): write the families' ``refined`` attribute
        self.records: dict[str, Record] = {}
        self.extend(self.state.added)  # the points, refined ones included
        self.records = load_parts(self.pdir, self.by_id)  # they need the points' ids
        self._replay()
        self.resumed = len(self.records)
        self.pairs = {t.gait_id: t for t in sweep.transitions}
        self.t_records: dict[str, Record] = load_transition_parts(self.pdir, self.pairs)
        self.t_pending = [tid for tid in self.pairs if tid not in self.t_records]  # in the sweep's order
        self.t_resumed = len(self.t_records)
        self.solved_now = 0
        self.inflight: dict[Any, _Flight] = {}  # future -> its task
        self.ex: Executor | None = None
        self.progress = progress
        self.bar = None

    def extend(self, added: dict[str, dict[str, list[float]]]) -> None:
        """The grid with the values refinement ``added``: its points, and a planner that knows
        every finished gait (the new points are pending, warm from their solved neighbours)."""
        self.sweep = self.base.with_refined(added)
        self.points = self.sweep.points()
        self.by_id = {p.gait_id: p for p in self.points}
        self.planner = Planner(self.points)
        self._replay()

    def _replay(self) -> None:
        """Tell the planner every finished gait (solved ones warm their neighbours)."""
        for gid, r in self.records.items():
            self.planner.finish(gid, is_solved(r))

    # -------------------------------------------------------------- bookkeeping
    def persist(self, p: GridPoint, record: Record, samples: Any) -> None:
        """Checkpoint one finished gait (``_checkpoint``)."""
        self.records[p.gait_id] = _checkpoint(
            lambda r, s: write_checkpoint(self.pdir / f"{p.gait_id}.h5", r, s, self.prov, gait_id=p.gait_id,
                                          family=p.family, grid=p.grid_dict()), p.spec, record, samples)

    def finished(self, gid: str, solved: bool) -> None:
        self.planner.finish(gid, solved)
        if self.bar is not None:
            self.bar.update(1)
        self.counts()

    def counts(self) -> None:
        if self.bar is not None:
            s = sum(1 for r in self.records.values() if is_solved(r))
            self.bar.set_postfix(solved=s, failed=len(self.records) - s, running=len(self.planner.running))

    def persist_transition(self, t: TransitionPair, record: Record, samples: Any) -> None:
        """Checkpoint one finished transition, with copies of its ends (``_checkpoint``)."""
        self.t_records[t.gait_id] = _checkpoint(
            lambda r, s: write_transition_checkpoint(self.pdir / f"{t.gait_id}.h5", r, s, self.prov, t),
            t.spec_dict(), record, samples)
        if self.bar is not None:
            self.bar.update(1)

    def _failed(self, fl: _Flight, status: str, reason: str, wall: float) -> None:
        if self.resolving is not None and not fl.transition:  # the stored gait stays
            self._tried(fl.gid, None, False, f"{status}: {reason}")
            self.finished(fl.gid, False)
            return
        if fl.transition:
            t = self.pairs[fl.gid]
            self.persist_transition(t, failure_record(t.spec_dict(), status, reason, "default", wall), None)
            return
        p = self.by_id[fl.gid]
        self.persist(p, failure_record(p.spec, status, reason, fl.neighbours[0] if fl.neighbours else "default", wall), None)
        self.finished(fl.gid, False)

    # -------------------------------------------------------------- one round
    def dispatch(self) -> None:
        """Submit the next points while a worker is free; then transitions whose ends are finished."""
        while len(self.inflight) < self.ex.workers:
            nxt = self.planner.next()
            if nxt is None:
                if self.dispatch_transition():
                    continue
                break
            gid, nb = nxt
            p = self.by_id[gid]
            (self.piddir / f"{gid}.pid").unlink(missing_ok=True)
            nbs = self.planner.neighbours(gid, WARM_STARTS) if nb else []  # nearest first: nbs[0] == nb
            fut = self.ex.submit(solve_task, p.spec.to_dict(), gid, [(g, self.records[g]) for g in nbs],
                                 self.rate_hz, str(self.piddir), p.time_limit_s, p.warm_guess == "predict",
                                 self.solver, self.sweep.walk_strides, self.sweep.retry_margins())
            self.planner.start(gid)
            self.inflight[fut] = _Flight(gid, nbs, time.monotonic(), _wall_limit(p, nbs, self.margin))

    def dispatch_transition(self) -> bool:
        """Start the first pending transition whose ends are both finished (True), storing as failed,
        without a solve, each one met before it whose end did not solve; False if none can start."""
        for tid in list(self.t_pending):
            t = self.pairs[tid]
            ends = [self.records.get(p.gait_id) for p in (t.source, t.target)]
            if any(r is None for r in ends):
                continue  # an end is not finished yet
            self.t_pending.remove(tid)
            unsolved = [(p.gait_id, r) for p, r in zip((t.source, t.target), ends) if not is_solved(r)]
            if unsolved:
                why = "; ".join(f"{g} is {r.status} ({r.reason})" for g, r in unsolved)
                self.persist_transition(t, failure_record(t.spec_dict(), "failed", f"an end did not solve: {why}",
                                                          "default", 0.0), None)
                continue
            (self.piddir / f"{tid}.pid").unlink(missing_ok=True)
            fut = self.ex.submit(transition_task, t, *ends, self.rate_hz, str(self.piddir), self.solver,
                                 self.sweep.walk_strides)
            # one attempt, then the walk: as a grid point's safety net with no warm start
            self.inflight[fut] = _Flight(tid, [], time.monotonic(), 2 * (t.time_limit_s + self.margin), True)
            return True
        return False

    def wait(self) -> set:
        """The futures finished within 5 s, or by the nearest wall-clock deadline."""
        now = time.monotonic()
        # each attempt (warm starts, then cold) gets the limit in the worker; this is the safety net
        deadline = min(fl.start + fl.limit for fl in self.inflight.values())
        return self.ex.wait_any(self.inflight, timeout=max(0.1, min(deadline - now, 5.0)))

    def collect(self, done) -> bool:
        """Store the finished tasks' results; True if a worker was lost (its gait requeued)."""
        lost = False
        for fut in done:
            fl = self.inflight.pop(fut)
            (self.piddir / f"{fl.gid}.pid").unlink(missing_ok=True)  # only a running gait's pid is needed
            kind, val = self.ex.outcome(fut)
            if kind == "lost":
                self.requeue(fl)
                lost = True
            elif kind == "ok" and fl.transition:
                self.persist_transition(self.pairs[fl.gid], val["result"], val["samples"])
            elif kind == "ok" and self.resolving is not None:
                self.keep_if_better(fl.gid, val["result"], val["samples"])
            elif kind == "ok":
                self.persist(self.by_id[fl.gid], val["result"], val["samples"])
                solved = is_solved(self.records[fl.gid])  # as stored (the writer may refuse it)
                self.solved_now += solved
                self.finished(fl.gid, solved)
            else:
                self._failed(fl, "failed", f"worker error: {val}", time.monotonic() - fl.start)
        return lost

    def kill_overdue(self) -> bool:
        """Kill the tasks past their wall-clock limit (stored as timeouts); True if one was killed
        where that breaks the others."""
        lost = False
        now = time.monotonic()
        for fut, fl in list(self.inflight.items()):
            if now - fl.start <= fl.limit or fut.done():
                continue
            self.ex.kill(fut, worker_pid(self.piddir, fl.gid))
            self.inflight.pop(fut)
            per = (self.pairs[fl.gid] if fl.transition else self.by_id[fl.gid]).time_limit_s
            self._failed(fl, "timeout", f"no result within the wall-clock limit of {fl.limit:.0f} s "
                                        f"(time_limit_s = {per:g} per attempt)", now - fl.start)
            lost = lost or self.ex.kill_breaks_others
        return lost

    def requeue_all(self) -> None:
        """A killed worker broke the pool: every other running gait is requeued on a fresh one."""
        for fut, fl in list(self.inflight.items()):
            self.requeue(fl)
            self.inflight.pop(fut)
        self.ex.recover()

    def requeue(self, fl: _Flight) -> None:
        if fl.transition:
            self.t_pending.insert(0, fl.gid)
        else:
            self.planner.requeue(fl.gid)

    # -------------------------------------------------------------- the whole run
    def solve_all(self, workers: int, scheduler: str | None) -> bool:
        """Solve every pending point; True if interrupted (Ctrl-C or SIGTERM)."""
        if self.progress:
            from tqdm import tqdm

            total, done = ((len(self.planner.pending), 0) if self.resolving is not None else
                           (len(self.points) + len(self.pairs), len(self.records) + len(self.t_records)))
            self.bar = tqdm(total=total, initial=done, unit="gait", dynamic_ncols=True, file=sys.stderr,
                            desc="cost outliers" if self.resolving is not None else None)
        self.counts()
        self.ex = make_executor(workers, scheduler) if self.planner.pending or self.t_pending else None
        interrupted = False
        old_term = _sigterm_interrupts()
        try:
            while self.ex is not None and (self.planner.pending or self.inflight or self.t_pending):
                self.dispatch()
                if not self.inflight:
                    break
                lost = self.collect(self.wait())
                lost = self.kill_overdue() or lost
                if lost and self.ex.kill_breaks_others:
                    self.requeue_all()
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (_sigterm_interrupts): keep what is finished
            interrupted = True
            for fut, fl in list(self.inflight.items()):  # the gaits in flight are dropped, not waited for
                self.ex.kill(fut, worker_pid(self.piddir, fl.gid))
            self.log(f"interrupted: {len(self.records)} of {len(self.points)} gaits finished"
                     + (f" and {len(self.t_records)} of {len(self.pairs)} transitions" if self.pairs else "") + ", "
                     f"{len(self.inflight)} in flight dropped; the same command resumes from {self.pdir}")
        finally:
            _restore_sigterm(old_term)
            if self.bar is not None:
                self.bar.close()
            if self.ex is not None:
                self.ex.close(wait=not interrupted)
        return interrupted

    def assemble(self, interrupted: bool) -> Path:
        """The whole library beside ``out``, then replaced atomically; an interrupted build writes
        what it has to ``partial_path(out)`` and leaves ``out`` as it was.  Returns the path written."""
        out = partial_path(self.out) if interrupted else self.out
        self.write_library(out)
        if not interrupted and all(p.gait_id in self.records for p in self.points) and not self.t_pending:
            self.clear_parts()
        return out

    def write_library(self, path: Path) -> Path:
        """Every finished gait, into the library at ``path`` (atomically replaced)."""
        from gaitlib.library.schema import TRANSITION_FAMILY
        from gaitlib.library.writer import LibraryWriter

        with LibraryWriter(path, self.prov) as w:
            for fam in self.sweep.families:
                w.add_family(fam.family, self.sweep.axes_of(fam))
                if self.refining:
                    w.set_refinement(fam.family, library_attr(self.base, self.state, fam.family))
            for p in self.points:
                f = self.pdir / f"{p.gait_id}.h5"
                if f.exists():
                    w.add_from_file(f, [p.gait_id])
            finished = [t for t in self.pairs.values() if (self.pdir / f"{t.gait_id}.h5").exists()]
            if finished:  # after the gaits: each names two of them (``from``, ``to``)
                w.add_family(TRANSITION_FAMILY, {})
            for t in finished:
                w.add_from_file(self.pdir / f"{t.gait_id}.h5", [t.gait_id])
        return path

    def clear_parts(self) -> None:
        shutil.rmtree(self.pdir, ignore_errors=True)  # the library holds every gait now
        partial_path(self.out).unlink(missing_ok=True)  # and every gait an interrupted run left there

    # -------------------------------------------------------------- cost outliers
    def resolve_outliers(self, workers: int, scheduler: str | None) -> bool:
        """Re-solve the cost outliers of the solved grid from their neighbours, keeping the cheaper
        gaits that walk (``generator.build.outliers``); True if interrupted.  The ends of the sweep's
        transitions are left as they are (a transition starts from its end's stored state)."""
        tol = self.base.outlier_tolerance
        ends = {p.gait_id for t in self.pairs.values() for p in (t.source, t.target)}
        interrupted = False
        while tol > 0 and self.outliers.rounds < ROUNDS_OF_OUTLIERS:
            todo = [o for o in find(self.sweep, self.points, self.records, tol, self.outliers.tried,
                                    self.outliers.last_replaced()) if o.gait_id not in ends]
            if not todo:
                break
            self.outliers.rounds += 1
            self.outliers.save(self.pdir)
            self.log(f"cost outliers, round {self.outliers.rounds}: {len(todo)} re-solved from their neighbours")
            self.resolving = {o.gait_id: o for o in todo}
            self.planner = FixedPlanner(todo)
            try:
                interrupted = self.solve_all(workers, scheduler)
            finally:
                self.resolving = None
                self.extend(self.state.added)  # the grid's planner again
            if interrupted:
                break
        return interrupted

    def keep_if_better(self, gid: str, result: Any, samples: Any) -> None:
        """A re-solve of outlier ``gid``: its checkpoint replaces the stored gait if ``better`` (the
        certificates of the cells it is a corner of are forgotten: they are judged again)."""
        old, o, p = self.records[gid], self.resolving[gid], self.by_id[gid]
        keep, why = better(old, result)
        if keep:
            result.solver["replaced"] = {"cost": cost_of(old), "warm_start": old.warm_start, "why": o.why()}
            try:  # atomic: a result the writer refuses leaves the stored gait as it was
                write_checkpoint(self.pdir / f"{gid}.h5", result, samples, self.prov, gait_id=gid,
                                 family=p.family, grid=p.grid_dict())
            except ValueError as e:
                keep, why = False, f"the re-solve could not be stored: {e}"
            else:
                self.records[gid] = result
                self._forget_cells(p)
        self._tried(gid, cost_of(result), keep, why or o.why())
        self.finished(gid, keep)

    def _forget_cells(self, p: GridPoint) -> None:
        """Drop the known certificates of every cell with ``p`` at a corner."""
        known = self.state.certs.get(p.family, {})
        at = [v for _, v in p.grid]
        stale = [k for k in known if all(any(abs(v - e) <= 1e-9 * max(1.0, abs(v)) for e in lh) for v, lh in zip(at, k))]
        for k in stale:
            del known[k]
        if stale:
            self.state.save_certs(self.pdir)

    def _tried(self, gid: str, new_cost: float | None, kept: bool, why: str) -> None:
        self.outliers.record(gid, self.resolving[gid], new_cost, kept, why)
        self.outliers.save(self.pdir)

    # -------------------------------------------------------------- certification and refinement
    def certify_and_refine(self, workers: int, scheduler: str | None, job) -> tuple[Path, dict, dict | None, bool]:
        """Certify the library, then refine (``generator.build.refine``) while cells fail and the
        budget lasts; each round's library is assembled in the checkpoint folder, the last one
        replaces ``out`` atomically.  Returns (the path written, the certification, the refinement
        (None: not refining), interrupted)."""
        from gaitlib.generator.certify import cell_job, certify_library

        work = self.pdir / "library.h5"
        budget = budget_gaits(self.base) if self.refining else 0
        wall = 0.0
        while True:
            self.write_library(work)
            rep = certify_library(str(work), strides=self.base.walk_strides, workers=workers,
                                  progress=self.progress, known=self.state.certs, job=job or cell_job)
            wall += rep.wall_s
            self.keep_certificates(rep.certs)
            if not self.refining:
                stopped = None
                break
            proposed = propose(self.sweep, rep.certs, self.state.certs)
            left = budget - self.state.gaits_added(self.base)
            added, taken = choose(self.base, self.state.added, proposed, left)
            if not taken:
                stopped = ("every cell passed" if rep.passed == rep.cells else "no failed cell can be split"
                           if not proposed else f"the budget: {left} gaits left, too few for the next split")
                break
            self.state.added, self.state.rounds = added, self.state.rounds + 1
            self.state.save_added(self.pdir)
            self.log(f"refinement round {self.state.rounds}: " + ", ".join(
                f"{t.family} {t.axis} {t.value:g}" for t in taken) + f" ({self.state.gaits_added(self.base)}/"
                f"{budget} gaits of the budget)")
            self.extend(added)
            if self.solve_all(workers, scheduler) or self.resolve_outliers(workers, scheduler):
                return self.assemble(True), rep.to_dict(), None, True
        move_into_place(work, self.out)
        self.clear_parts()
        certified = {**rep.to_dict(), "path": str(self.out), "wall_s": wall}
        refined = None if stopped is None else {
            "added": self.state.added, "rounds": self.state.rounds, "budget": budget,
            "used": self.state.gaits_added(self.base), "stopped": stopped}
        return self.out, certified, refined, False

    def keep_certificates(self, certs: dict) -> None:
        """Every cell's certificate by its corner values, checkpointed (a resumed refinement reuses them)."""
        for fam in self.sweep.families:
            values = list(self.sweep.axes_of(fam).values())
            known = self.state.certs.setdefault(fam.family, {})
            for cell, cert in certs.get(fam.family, {}).items():
                known[cell_key(cell, values)] = cert
        self.state.save_certs(self.pdir)


# A sweep this large asks for ``gaitlib build --yes`` first (and says how long it would take).
CONFIRM_GAITS = 2000
CONFIRM_HOURS = 12.0
# Worker-seconds per gait, for the estimate: the nightly preset, 308 gaits in 78.2 min on 2
# workers (BENCHMARKS.md), so about 30 s of one worker per gait.
WORKER_S_PER_GAIT = 30.0
# Worker-seconds per transition (its solve and check, then A, T and B walked: 2 + walk_strides
# strides).  Measured on a sample of the transitions preset at the default knots (README,
# "Transitions in a build": flat 0.40 <-> 0.45 m/s, flat <-> stairs +2 cm at 0.4 m/s), one worker
# under nice 19 beside the nightly: 10-34 s each in the worker, median 25 s, about 14 s of it
# building the solver for each new program structure.  The preset itself has not been built.
WORKER_S_PER_TRANSITION = 30.0


def estimate(sweep: Sweep, out: str | os.PathLike, workers: int) -> dict[str, Any]:
    """The gaits and transitions left to solve (the sweep's, less the checkpoints in ``out``'s parts
    folder), the estimated wall time on ``workers`` workers, and whether that is large enough to
    ask first (more than ``CONFIRM_GAITS`` programs, gaits and transitions, or ``CONFIRM_HOURS``)."""
    pdir = parts_dir(Path(out))
    ids = {p.gait_id for p in sweep.points()}
    tids = {t.gait_id for t in sweep.transitions}
    stems = {f.stem for f in pdir.glob("*.h5")} if pdir.is_dir() else set()
    left, left_t = len(ids - stems), len(tids - stems)
    hours = (left * WORKER_S_PER_GAIT + left_t * WORKER_S_PER_TRANSITION) / max(1, workers) / 3600.0
    return {"gaits": len(ids), "left": left, "transitions": len(tids), "transitions_left": left_t,
            "workers": max(1, workers), "hours": hours, "ask": left + left_t > CONFIRM_GAITS or hours > CONFIRM_HOURS}


def build(
    sweep: Sweep, out: str | os.PathLike, *, workers: int = 1, scheduler: str | None = None,
    resume: bool = False, progress: bool = True, rate_hz: float = 100.0, log=None, solver: Solver | None = None,
    certify: bool | None = None, cell_job=None,
) -> BuildReport:
    """Solve ``sweep`` into the library ``out`` (see the module docstring); ``solver``: what the
    workers solve with (``generator.build.task.DirconSolver`` by default; picklable).  A finished
    build then certifies every cell (``generator.certify``; ``cell_job``: what judges a cell,
    ``generator.certify.cell_job`` by default) unless ``certify`` (default: the sweep's
    ``certify``) is false, and refines the failed cells within the sweep's ``refine_budget``
    (``generator.build.refine``)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    t_start = time.perf_counter()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for f in remove_stale_temporaries(out):  # a killed assembly of this output left it
        log(f"removed {f.name}, left by a build that was killed while writing {out.name}")
    fresh = not parts_dir(out).exists()
    run = _Run(sweep, out, resume=resume, progress=progress, rate_hz=rate_hz, log=log, solver=solver)
    try:
        interrupted = run.solve_all(workers, scheduler) or run.resolve_outliers(workers, scheduler)
    except SchedulerUnreachable:  # failed before any work: leave nothing behind
        if fresh:
            shutil.rmtree(run.pdir, ignore_errors=True)
        raise
    certified = refined = None
    if interrupted or not (sweep.certify if certify is None else certify):
        written = run.assemble(interrupted)
    else:
        run.refining = sweep.refine_budget > 0
        written, certified, refined, interrupted = run.certify_and_refine(workers, scheduler, cell_job)
    fams = _summarize(run.points, run.records)
    solved = sum(f["solved"] for f in fams.values())
    trans = _transition_summary(sweep.transitions, run.t_records, run.t_resumed) if sweep.transitions else None
    return BuildReport(out=written, total=len(run.points), solved=solved, failed=len(run.records) - solved,
                       resumed=run.resumed, solved_now=run.solved_now, wall_s=time.perf_counter() - t_start,
                       families=fams, interrupted=interrupted, certified=certified, refined=refined,
                       transitions=trans, outliers=run.outliers.summary() if sweep.outlier_tolerance > 0 else None)
