"""One sampled trajectory of a gait, with its hybrid structure.

A ``Trajectory`` is what every part of gaitlib hands around when it means "the gait
over time": the samples restored from a solve (``generator.restore``), the samples
stored in a library (``Gait.samples``), an interpolated blend (``library.interpolate``)
and the CSV export.  It holds the arrays sampled at times ``t``, the names of their
columns, and the hybrid structure: the stance side of each mode, each touchdown instant
(the start time of every mode after the first) and the mode of each sample.  A sample
at a touchdown instant belongs to the post-impact mode (``modes_at``), as in the solver's
virtual knot.

``rate_hz`` is the sampling rate when the samples are uniform from ``t[0]`` (the last
step may be shorter, so the end instant is always included), else None.

Imports only numpy and the standard library.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SIDES", "Trajectory", "modes_at", "touchdowns_from_knots"]

SIDES = ("left", "right")
N_FORCE = 2  # force components per contact point: tangential x, normal z


def modes_at(touchdowns: Sequence[float] | np.ndarray, times: Sequence[float] | np.ndarray) -> np.ndarray:
    """The mode index of each of ``times``: the number of touchdowns at or before it (so a
    time on a touchdown instant takes the post-impact mode; times before the first mode's
    start belong to mode 0, times after the end to the last mode)."""
    td = np.asarray(touchdowns, dtype=float).reshape(-1)
    return np.searchsorted(td, np.asarray(times, dtype=float), side="right").astype(np.int64)


def touchdowns_from_knots(knot_t: np.ndarray, knot_mode: np.ndarray, n_modes: int) -> np.ndarray:
    """The touchdown instants of a solved gait from its knots: the time of the first knot of
    every mode after the first (the virtual knot, at the touchdown)."""
    knot_t, knot_mode = np.asarray(knot_t, dtype=float), np.asarray(knot_mode)
    out = []
    for m in range(1, n_modes):
        idx = np.flatnonzero(knot_mode == m)
        if idx.size == 0:
            raise ValueError(f"no knot belongs to mode {m} of {n_modes}")
        out.append(knot_t[idx[0]])
    return np.asarray(out, dtype=float)


def _shape(name: str, a: np.ndarray, want: tuple[int | None, ...]) -> None:
    ok = a.ndim == len(want)
    for w, n in zip(want, a.shape) if ok else ():  # a loop, not any(): this runs on every lookup
        if w is not None and w != n:
            ok = False
            break
    if not ok:
        shown = "(" + ", ".join("?" if w is None else str(w) for w in want) + ("," if len(want) == 1 else "") + ")"
        raise ValueError(f"Trajectory.{name} has shape {a.shape}, expected {shown}")


@dataclass
class Trajectory:
    """A gait sampled at times ``t`` (see the module docstring).

    ``forces`` are per contact point (``contact_names``) as (tangential x, normal z) in N;
    ``stance[m]`` is the stance side ("left"/"right") of mode ``m``; ``touchdowns[m - 1]``
    the instant mode ``m`` starts; ``mode`` the mode of each sample (derived from
    ``touchdowns`` when not given, and checked against them when given).  An empty
    ``stance`` means the hybrid structure is unknown (a stored gait without knots): then
    every sample is in mode 0 and there are no touchdowns.
    """

    t: np.ndarray  # (N,) s, non-decreasing
    q: np.ndarray  # (N, nq)
    v: np.ndarray  # (N, nq)
    vdot: np.ndarray  # (N, nq)
    u: np.ndarray  # (N, nu) N m
    forces: np.ndarray  # (N, nc, 2) N
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    stance: list[str]  # (M,) stance side per mode
    touchdowns: np.ndarray  # (M - 1,) s, the start of every mode after the first
    mode: np.ndarray | None = None  # (N,) int, mode of each sample (post-impact at a touchdown)
    rate_hz: float | None = None  # uniform sampling rate, None when not uniform

    def __post_init__(self) -> None:
        for name in ("t", "q", "v", "vdot", "u", "forces", "touchdowns"):
            a = getattr(self, name)
            if not isinstance(a, np.ndarray):
                setattr(self, name, np.asarray(a, dtype=float))
        self.q_names, self.u_names = [str(n) for n in self.q_names], [str(n) for n in self.u_names]
        self.contact_names, self.stance = [str(n) for n in self.contact_names], [str(s) for s in self.stance]
        n, nq, nu, nc = len(self.t), len(self.q_names), len(self.u_names), len(self.contact_names)
        _shape("t", self.t, (None,))
        if n < 1:
            raise ValueError("Trajectory.t is empty: a trajectory has at least one sample")
        if n > 1 and np.any(np.diff(self.t) < 0):
            raise ValueError("Trajectory.t must be non-decreasing")
        for name, want in (("q", (n, nq)), ("v", (n, nq)), ("vdot", (n, nq)), ("u", (n, nu)),
                           ("forces", (n, nc, N_FORCE))):
            _shape(name, getattr(self, name), want)
        self._check_hybrid(n)
        if self.rate_hz is not None:
            rate = float(self.rate_hz)
            if not np.isfinite(rate) or rate <= 0.0:
                raise ValueError(f"Trajectory.rate_hz = {self.rate_hz!r} must be a positive number or None")
            self.rate_hz = rate

    def _check_hybrid(self, n: int) -> None:
        bad = [s for s in self.stance if s not in SIDES]
        if bad:
            raise ValueError(f"Trajectory.stance has {bad!r}; each mode's stance is one of {list(SIDES)}")
        _shape("touchdowns", self.touchdowns, (max(len(self.stance) - 1, 0),))
        if np.any(np.diff(self.touchdowns) < 0):
            raise ValueError(f"Trajectory.touchdowns must be non-decreasing, got {self.touchdowns.tolist()}")
        derived = modes_at(self.touchdowns, self.t)
        if self.mode is None:
            self.mode = derived
            return
        self.mode = np.asarray(self.mode)
        _shape("mode", self.mode, (n,))
        if not np.array_equal(self.mode, derived):
            i = int(np.argmax(self.mode != derived))
            raise ValueError(f"Trajectory.mode[{i}] = {self.mode[i]} but t[{i}] = {self.t[i]:.9g} s lies in mode "
                             f"{derived[i]} (touchdowns at {self.touchdowns.tolist()} s)")

    # ------------------------------------------------------------------ figures
    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def n_modes(self) -> int:
        """Number of modes (0 when the hybrid structure is unknown)."""
        return len(self.stance)

    @property
    def mode_starts(self) -> np.ndarray:
        """(M,) the start time of each mode: ``t[0]`` then the touchdowns."""
        return np.r_[self.t[0], self.touchdowns] if self.stance else np.zeros(0)

    @property
    def stance_of_sample(self) -> np.ndarray:
        """(N,) the stance side of each sample ("left"/"right"); ValueError when unknown."""
        if not self.stance:
            raise ValueError("this trajectory carries no hybrid structure (its gait has no knots)")
        return np.asarray(self.stance, dtype=object)[self.mode]

    def as_dict(self) -> dict[str, Any]:
        """The sample arrays and rate, as the writer's plain-dict form of samples."""
        return {"t": self.t, "q": self.q, "v": self.v, "vdot": self.vdot, "u": self.u, "forces": self.forces,
                "rate_hz": self.rate_hz}
