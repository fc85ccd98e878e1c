"""What a solve produces: the knots, forces, impulses and figures of one gait.

Arrays are addressed by the names stored beside them (``q_names``, ``u_names``,
``contact_names``).  Knot ``k`` belongs to mode ``mode[k]``; the first knot of every mode
after the first is the virtual knot of METHOD.md (``virtual[k]``): it shares its time
and q with the knot before it and carries the post-impact velocity.  Contact forces
are per point (toe, heel of each foot) as (tangential x, normal z) in newtons, zero on
a foot that is not in stance.  Collocation data is per interval (between knots k and
k+1 of one mode): ``interval_knot[c] = k``.  A ``GaitResult`` is a
``library.record.GaitRecord``: the library writer stores it as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.generator.spec import GaitSpec

STATUSES = ("solved", "failed", "infeasible", "timeout")
CONTACT_NAMES = ("left_toe", "left_heel", "right_toe", "right_heel")


@dataclass
class GaitResult:
    spec: GaitSpec
    status: str  # one of STATUSES; "solved" only when the independent check passed
    reason: str  # why (solver exit, or the first failed check), "" when solved
    q_names: list[str]
    u_names: list[str]
    stance: list[str]  # stance side per mode ("left" / "right")
    t: np.ndarray  # (K,) knot times, s
    mode: np.ndarray  # (K,) mode index of each knot
    virtual: np.ndarray  # (K,) bool: virtual (post-impact) knot
    q: np.ndarray  # (K, nq)
    v: np.ndarray  # (K, nq)
    vdot: np.ndarray  # (K, nq)
    u: np.ndarray  # (K, nu) N m
    forces: np.ndarray  # (K, 4, 2) N, per contact point (tangential, normal)
    interval_knot: np.ndarray  # (C,) left knot of each collocation interval
    forces_c: np.ndarray  # (C, 4, 2) N at the collocation points
    gamma_c: np.ndarray  # (C, 3) velocity slack of DIRCON (stance rows)
    impact_knot: np.ndarray  # (I,) index of the pre-impact knot of each touchdown
    impulses: np.ndarray  # (I, 4, 2) N s, per contact point of the new stance foot
    footholds: np.ndarray  # (modes, 2) stance foot centre (x, z) per mode
    stride: tuple[float, float]  # (dx, dz) the gait's periodic shift
    solver: dict[str, Any] = field(default_factory=dict)  # time_s, iterations, cost, exit
    check: dict[str, Any] = field(default_factory=dict)  # independent check figures
    simulation: dict[str, Any] | None = None  # closed-loop figures, when run
    slacks: dict[str, float] = field(default_factory=dict)  # swing-constraint slacks by name
    warm_start: str = "default"  # where the initial guess came from
    # IPOPT's multipliers at the solution (generator.nlp.Outcome.duals), for warm starts of
    # neighbours in the same process or build; not stored in a library file
    duals: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    contact_names: tuple[str, ...] = CONTACT_NAMES

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def speed(self) -> float:
        return float(self.stride[0] / self.duration)

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    def summary(self) -> dict[str, Any]:
        """The flat figures of the CLI's --json output."""
        return {
            "status": self.status,
            "reason": self.reason,
            "solve_time_s": self.solver.get("time_s"),
            "iterations": self.solver.get("iterations"),
            "cost": self.solver.get("cost"),
            "peak_torque_nm": float(np.max(np.abs(self.u))) if self.u.size else None,
            "max_dynamics_residual": self.check.get("max_dynamics_residual"),
            "max_dense_dynamics_residual": self.check.get("max_dense_dynamics_residual"),
            "min_swing_clearance_m": self.check.get("min_swing_clearance_m"),
            "speed_mps": self.speed,
            "duration_s": self.duration,
            "check_passed": bool(self.check.get("passed", False)),
            "warm_start": self.warm_start,
        }
