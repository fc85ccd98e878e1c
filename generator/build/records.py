"""What a build holds per gait: a record, in one of three shapes today.

A record is a ``generator.result.SolveResult`` (a worker's fresh solve), a
``library.reader.Gait`` (read back from a checkpoint) or a plain dict (``failure_record``:
a point with no solve result).  ``field`` reads one attribute of any of them.

The spot for the typed record (issue 19 item 4): when ``library`` has its ``GaitRecord``,
``field(r, name)`` becomes ``r.name`` and ``failure_record`` returns a ``GaitRecord``;
nothing else in ``generator.build`` looks inside a record.
"""

from __future__ import annotations

from typing import Any

from gaitlib.generator.build.definition import GridPoint

Record = Any  # SolveResult | library Gait | dict, until GaitRecord


def field(r: Record, name: str) -> Any:
    """Attribute ``name`` of a record of any shape (None if it has none)."""
    return r.get(name) if isinstance(r, dict) else getattr(r, name, None)


def is_solved(r: Record) -> bool:
    return field(r, "status") == "solved"


def solve_time(r: Record) -> float | None:
    """The solver time (s) the record states, if any."""
    return (field(r, "solver") or {}).get("time_s")


def failure_record(p: GridPoint, status: str, reason: str, warm: str, wall: float) -> dict:
    """The record of a point with no solve result (a worker error, a time-out, a refused write)."""
    return {"spec": p.spec, "status": status, "reason": reason, "warm_start": warm,
            "solver": {"time_s": wall, "wall_s": wall}}
