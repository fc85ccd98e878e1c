"""What a build holds per gait: a typed ``library.record.GaitRecord``.

A record is a ``generator.result.GaitResult`` (a worker's fresh solve), a
``library.reader.Gait`` (read back from a checkpoint) or a ``library.record.PlainRecord``
(``failure_record``: a point with no solve result).  All three have the same attributes,
so the build reads them directly; these helpers name the few questions it asks.
"""

from __future__ import annotations

from gaitlib.generator.spec import GaitSpec
from gaitlib.library.record import GaitRecord, PlainRecord

Record = GaitRecord


def is_solved(r: Record) -> bool:
    return r.status == "solved"


def is_cold(r: Record) -> bool:
    """The record's gait started from the default guess (no neighbour)."""
    return r.warm_start in ("default", "", None)


def solve_time(r: Record) -> float | None:
    """The solver time (s) the record states, if any."""
    return (r.solver or {}).get("time_s")


def failure_record(spec: GaitSpec | dict, status: str, reason: str, warm: str, wall: float,
                   attempts: list | None = None) -> PlainRecord:
    """The record of a gait with no solve result (a worker error, a time-out, a refused write;
    ``attempts``: each warm start's story, when there were any; a transition's ``spec`` is the dict
    ``TransitionPair.spec_dict``)."""
    solver = {"time_s": wall, "wall_s": wall} | ({"attempts": attempts} if attempts is not None else {})
    return PlainRecord(spec=spec, status=status, reason=reason, warm_start=warm, solver=solver)
