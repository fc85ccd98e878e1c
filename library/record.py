"""What the writer stores of one gait: the ``GaitRecord`` protocol, and JSON-safe values.

A gait record is the solver's ``generator.result.GaitResult``, a library ``Gait`` read
back (to copy or re-store it), or a ``PlainRecord`` (a gait known only by plain values:
a failure that never reached the solver, or a dict).  The writer reads the same
attributes of each (``GaitRecord``); which gait id, family and grid point a record is
stored under is the writer's argument, not part of the record.

``plain`` is the one conversion of figures to JSON-able Python values (the library's
JSON attributes and the simulation's figures).

Imports only numpy and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["GaitRecord", "PlainRecord", "as_record", "plain"]


def plain(x: Any) -> Any:
    """JSON-safe copy: numpy scalars/arrays to Python, non-finite floats to None, tuples to
    lists, anything else unknown to its ``str``."""
    if isinstance(x, Mapping):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


@runtime_checkable
class GaitRecord(Protocol):
    """The attributes the writer reads of one gait (see ``generator.result.GaitResult`` for
    their meaning).  The arrays are None (or ``t`` empty) for a gait stored without them."""

    @property
    def spec(self) -> Any: ...  # a GaitSpec (.to_json(), .key()), its dict, or its JSON text
    @property
    def status(self) -> str: ...  # one of schema.STATUSES
    @property
    def reason(self) -> str: ...
    @property
    def warm_start(self) -> str: ...
    @property
    def solver(self) -> Mapping[str, Any]: ...
    @property
    def check(self) -> Mapping[str, Any]: ...
    @property
    def simulation(self) -> Mapping[str, Any] | None: ...
    @property
    def slacks(self) -> Mapping[str, Any]: ...
    @property
    def q_names(self) -> Sequence[str]: ...
    @property
    def u_names(self) -> Sequence[str]: ...
    @property
    def contact_names(self) -> Sequence[str]: ...
    @property
    def stance(self) -> Sequence[str]: ...  # (M,) per mode
    @property
    def t(self) -> np.ndarray | None: ...  # (K,) knot times
    @property
    def mode(self) -> np.ndarray | None: ...  # (K,)
    @property
    def virtual(self) -> np.ndarray | None: ...  # (K,)
    @property
    def q(self) -> np.ndarray | None: ...  # (K, nq)
    @property
    def v(self) -> np.ndarray | None: ...  # (K, nq)
    @property
    def vdot(self) -> np.ndarray | None: ...  # (K, nq)
    @property
    def u(self) -> np.ndarray | None: ...  # (K, nu)
    @property
    def forces(self) -> np.ndarray | None: ...  # (K, 4, 2)
    @property
    def interval_knot(self) -> np.ndarray | None: ...  # (C,)
    @property
    def forces_c(self) -> np.ndarray | None: ...  # (C, 4, 2)
    @property
    def gamma_c(self) -> np.ndarray | None: ...  # (C, 3)
    @property
    def impact_knot(self) -> np.ndarray | None: ...  # (I,)
    @property
    def impulses(self) -> np.ndarray | None: ...  # (I, 4, 2)
    @property
    def footholds(self) -> np.ndarray | None: ...  # (M, 2)
    @property
    def stride(self) -> Sequence[float] | np.ndarray | None: ...  # (dx, dz)


@dataclass
class PlainRecord:
    """A ``GaitRecord`` from plain values; every field but ``spec`` and ``status`` is optional
    (a failure that never reached the solver has no arrays)."""

    spec: Any = None
    status: str = ""
    reason: str = ""
    warm_start: str = "default"
    solver: dict[str, Any] = field(default_factory=dict)
    check: dict[str, Any] = field(default_factory=dict)
    simulation: dict[str, Any] | None = None
    slacks: dict[str, Any] = field(default_factory=dict)
    q_names: list[str] = field(default_factory=list)
    u_names: list[str] = field(default_factory=list)
    contact_names: list[str] = field(default_factory=list)
    stance: list[str] = field(default_factory=list)
    t: np.ndarray | None = None
    mode: np.ndarray | None = None
    virtual: np.ndarray | None = None
    q: np.ndarray | None = None
    v: np.ndarray | None = None
    vdot: np.ndarray | None = None
    u: np.ndarray | None = None
    forces: np.ndarray | None = None
    interval_knot: np.ndarray | None = None
    forces_c: np.ndarray | None = None
    gamma_c: np.ndarray | None = None
    impact_knot: np.ndarray | None = None
    impulses: np.ndarray | None = None
    footholds: np.ndarray | None = None
    stride: Any = None

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> PlainRecord:
        """The record of a dict with (some of) these keys (other keys are ignored)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def as_record(record: GaitRecord | Mapping[str, Any]) -> GaitRecord:
    """``record`` itself, or a ``PlainRecord`` of it when it is a dict."""
    return PlainRecord.from_mapping(record) if isinstance(record, Mapping) else record
