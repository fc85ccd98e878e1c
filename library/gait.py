"""A stored gait as the reader returns it: its index entry (``GaitInfo``) and the gait in full
(``Gait``), and what makes a gait usable (its check passed and it walked).

Imports only numpy and the standard library (and the library's own trajectory types).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.library.piecewise import PiecewiseTrajectory
from gaitlib.library.trajectory import Trajectory

__all__ = ["Gait", "GaitInfo", "TransitionInfo", "freeze", "unusable_reason", "walk_of"]


def walk_of(simulation: Any) -> tuple[bool | None, str]:
    """(walked, why it fell) from a gait's ``simulation`` figures: True when the closed-loop run
    succeeded, False when it fell (with its ``failure_reason``), None when never simulated."""
    if not isinstance(simulation, Mapping) or "success" not in simulation:
        return None, ""
    if simulation["success"] is True:
        return True, ""
    return False, str(simulation.get("failure_reason") or "no reason given")


def unusable_reason(status: str, reason: str, walked: bool | None, sim_reason: str) -> str:
    """Why a gait is not usable ("" when it is): usable = its check passed (status ``solved``)
    and it walked in the closed-loop simulation; a gait never simulated is not usable."""
    if status != "solved":
        return f"{status}: {reason or 'no reason given'}"
    if walked is None:
        return "not simulated"
    return "" if walked else f"fell: {sim_reason}"


@dataclass(frozen=True)
class GaitInfo:
    """The index entry of one gait (cheap: attributes only); ``walked`` as :func:`walk_of`."""

    gait_id: str
    family: str
    grid: dict[str, float]
    status: str
    reason: str
    walked: bool | None = None
    sim_reason: str = ""  # why it fell ("" unless walked is False)

    @property
    def usable(self) -> bool:
        """Its check passed and it walked (see :func:`unusable_reason`)."""
        return not self.why_unusable

    @property
    def why_unusable(self) -> str:
        return unusable_reason(self.status, self.reason, self.walked, self.sim_reason)

    def to_dict(self) -> dict[str, Any]:
        return {"gait_id": self.gait_id, "family": self.family, "grid": dict(self.grid),
                "status": self.status, "reason": self.reason, "walked": self.walked, "usable": self.usable}


@dataclass(frozen=True)
class TransitionInfo:
    """A stored transition (schema v2, ``schema.TRANSITION_FAMILY``): its index entry and the gait
    ids of its two ends (``from``, ``to``)."""

    info: GaitInfo
    source: str
    target: str

    def to_dict(self) -> dict[str, Any]:
        return {**self.info.to_dict(), "from": self.source, "to": self.target}


@dataclass
class Gait:
    """One stored gait: metadata, names and (when it has them) its arrays.

    Field names match ``generator.result.GaitResult`` so a ``Gait`` can be written back
    with ``write_gait``.  For a gait stored without arrays (typically a failed one) the
    array fields are None.
    """

    gait_id: str
    family: str
    grid: dict[str, float]
    status: str
    reason: str
    spec: dict[str, Any]
    warm_start: str
    solver: dict[str, Any]
    check: dict[str, Any]
    simulation: dict[str, Any] | None
    slacks: dict[str, Any] = field(default_factory=dict)
    q_names: list[str] = field(default_factory=list)
    u_names: list[str] = field(default_factory=list)
    contact_names: list[str] = field(default_factory=list)
    force_components: list[str] = field(default_factory=list)
    stance: list[str] = field(default_factory=list)
    t: np.ndarray | None = None  # (K,) s
    mode: np.ndarray | None = None  # (K,) int
    virtual: np.ndarray | None = None  # (K,) bool
    q: np.ndarray | None = None  # (K, nq)
    v: np.ndarray | None = None  # (K, nq)
    vdot: np.ndarray | None = None  # (K, nq)
    u: np.ndarray | None = None  # (K, nu)
    forces: np.ndarray | None = None  # (K, 4, 2)
    interval_knot: np.ndarray | None = None  # (C,)
    forces_c: np.ndarray | None = None  # (C, 4, 2)
    gamma_c: np.ndarray | None = None  # (C, 3)
    impact_knot: np.ndarray | None = None  # (I,)
    impulses: np.ndarray | None = None  # (I, 4, 2)
    footholds: np.ndarray | None = None  # (M, 2)
    stride: np.ndarray | None = None  # (2,)
    samples: Trajectory | None = None  # uniform samples, with the hybrid structure from the knots
    # IPOPT's multipliers {"key", "lam_x", "lam_g"} when stored (schema "duals"): a warm start of a
    # solve of the same program structure (generator.polish) starts from them too
    duals: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    @property
    def has_arrays(self) -> bool:
        return self.q is not None

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    @property
    def duration(self) -> float | None:
        return float(self.t[-1] - self.t[0]) if self.t is not None and len(self.t) else None

    @property
    def speed(self) -> float | None:
        d = self.duration
        return float(self.stride[0] / d) if d else None

    @property
    def walked(self) -> bool | None:
        """True when it walked in the closed-loop simulation, False when it fell, None when never simulated."""
        return walk_of(self.simulation)[0]

    @property
    def usable(self) -> bool:
        """Its check passed and it walked."""
        return self.info().usable

    def trajectory(self) -> PiecewiseTrajectory:
        """The exact trajectory from the knots (``library.piecewise``): ``.sample(t)``, ``.at(rate_hz)``
        (Drake splines: ``generator.restore.to_drake``); ValueError for a gait stored without arrays
        (or read with ``arrays=False``)."""
        if self.forces is None:
            raise ValueError(f"gait {self.gait_id!r} ({self.status}) has no knot arrays: it has no trajectory")
        return PiecewiseTrajectory.from_record(self)

    def info(self) -> GaitInfo:
        walked, why = walk_of(self.simulation)
        return GaitInfo(self.gait_id, self.family, dict(self.grid), self.status, self.reason, walked, why)


def array_bytes(gait: Gait) -> int:
    """The bytes of a gait's arrays (knots, samples, multipliers): what ``Library.get_shared``'s
    cache charges it (the exact trajectory a blend builds from it is not counted)."""
    holders = [gait] + ([gait.samples] if gait.samples is not None else [])
    total = sum(v.nbytes for h in holders for v in vars(h).values() if isinstance(v, np.ndarray))
    return total + sum(v.nbytes for v in (gait.duals or {}).values() if isinstance(v, np.ndarray))


def freeze(gait: Gait) -> None:
    """Make every array of a gait read-only (it is shared through the cache)."""
    holders = [gait] + ([gait.samples] if gait.samples is not None else [])
    for h in holders:
        for v in vars(h).values():
            if isinstance(v, np.ndarray):
                v.flags.writeable = False
