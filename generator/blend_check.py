"""The dense judge of any sampled gait (a blend, a stored gait's samples) on Drake's plant.

``judge(trajectory, terrain)`` evaluates every sample of a ``library.trajectory.Trajectory``
with the independent checker's Drake evaluator (``generator.check``: the same plant, the
same residual and normalization by m g, the same swing-clearance geometry) and returns a
``Verdict``: per figure the worst value, the time of its sample and which point or joint,
and whether it is within ``THRESHOLDS`` (issue 16's targets):

* ``residual``: ``max |M vdot + C - tau_g - B u - sum J^T f| / (m g)``;
* ``stance_drift``: how far a stance contact point moved since the first sample of its mode
  (its touchdown), m; ``stance_speed``: its speed, m/s;
* ``swing_force``: the force on a contact point of the foot not in stance, N;
* ``penetration``: the lowest clearance of either foot (both points and the sole against every
  riser corner, ``check.swing_clearance``) above the real terrain, m (negative: below);
* ``friction``: the worst ``|f_t| - mu f_n`` or ``-f_n`` of a stance point, / (m g);
* ``torque``: the worst ``|u| - u_max``, N m; ``joint_speed``: the worst ``|v| / v_max`` of an
  actuated joint; ``position``: the worst joint-limit violation, rad.

A trajectory without hybrid structure (no ``stance``) cannot be judged.  This is what the
per-cell certificates call; ``terrain_of(library, blend)`` is the terrain a blend stands on;
``check_answer(blend, terrain)`` is the check of one lookup answer at its exact point as every
interface reports it (``gaitlib query --check``, REST ``check=true``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from gaitlib.generator.check import _Eval, swing_clearance
from gaitlib.generator.terrain import Terrain, terrain_from_dict
from gaitlib.library.trajectory import SIDES, Trajectory

__all__ = ["THRESHOLDS", "Verdict", "Worst", "check_answer", "judge", "terrain_of"]

GRAVITY = 9.81
# name -> (limit, "max" if the figure must stay at or below it, "min" if at or above)
THRESHOLDS: dict[str, tuple[float, str]] = {
    "residual": (5e-3, "max"),  # / (m g)
    "stance_drift": (1e-3, "max"),  # m
    "stance_speed": (1e-2, "max"),  # m/s
    "swing_force": (1.0, "max"),  # N
    "penetration": (-1e-3, "min"),  # m
    "friction": (1e-6, "max"),  # / (m g), as generator.check
    "torque": (1e-6, "max"),  # N m over the rated torque
    "joint_speed": (1.02, "max"),  # fraction of the speed limit (generator.check allows 2 % densely)
    "position": (1e-3, "max"),  # rad outside the joint limits
}


@dataclass
class Worst:
    """The worst value of one figure over the samples, the time of that sample, and which
    contact point or joint it was (``""`` when the figure is not about one)."""

    value: float
    t: float
    which: str = ""


@dataclass
class Verdict:
    """The judge's figures (``Worst`` each), the names of those outside ``THRESHOLDS`` and the
    sample count."""

    figures: dict[str, Worst]
    failures: list[str]
    samples: int
    thresholds: dict[str, tuple[float, str]] = field(default_factory=lambda: dict(THRESHOLDS))

    @property
    def passed(self) -> bool:
        return not self.failures

    def __getitem__(self, name: str) -> Worst:
        return self.figures[name]

    def to_dict(self) -> dict:
        """Plain data: ``passed``, ``failures``, ``samples`` and ``{figure: {value, t, which}}``."""
        return {"passed": self.passed, "failures": list(self.failures), "samples": self.samples,
                "figures": {k: asdict(w) for k, w in self.figures.items()}}

    def summary(self) -> str:
        """One line: each figure's worst value, where (t) and which."""
        return ", ".join(f"{k} {w.value:.3g} at t={w.t:.3f}" + (f" ({w.which})" if w.which else "")
                         for k, w in self.figures.items())


class _Worst:
    """Running worst of each figure ("max" keeps the largest, "min" the smallest)."""

    def __init__(self) -> None:
        self.best: dict[str, Worst] = {}

    def add(self, name: str, value: float, t: float, which: str = "") -> None:
        sense = THRESHOLDS[name][1]
        cur = self.best.get(name)
        if cur is None or (value > cur.value if sense == "max" else value < cur.value):
            self.best[name] = Worst(float(value), float(t), which)


def _points(ev: _Eval, side: str) -> list[str]:
    return [n for n in ev.names if n.startswith(side + "_")]


def _sample(ev: _Eval, traj: Trajectory, i: int, side: str, ref: dict[str, np.ndarray], terrain: Terrain,
            mg: float, w: _Worst) -> None:
    """The figures of sample ``i`` standing on ``side`` (``ref``: the stance points at its mode's start)."""
    t, f = traj.t[i], traj.forces[i]
    res = ev.residual(traj.q[i], traj.v[i], traj.vdot[i], traj.u[i], f)  # sets the context to (q, v)
    k = int(np.argmax(np.abs(res)))
    w.add("residual", float(np.abs(res[k])) / mg, t, traj.q_names[k])
    col = {n: traj.contact_names.index(n) for n in ev.names}
    for side_b in SIDES:
        toe, heel = (ev.point(n) for n in _points(ev, side_b))
        w.add("penetration", swing_clearance(terrain, toe, heel), t, f"{side_b} foot")
    for n in _points(ev, side):
        p = ev.point(n)
        w.add("stance_drift", float(np.linalg.norm(p - ref[n])), t, n)
        w.add("stance_speed", float(np.linalg.norm(ev.jac(n) @ traj.v[i])), t, n)
        ft, fn = f[col[n]]
        w.add("friction", max(abs(ft) - ev.mu * fn, -fn) / mg, t, n)
    for n in ev.names:
        if not n.startswith(side + "_"):
            w.add("swing_force", float(np.linalg.norm(f[col[n]])), t, n)


def _limits(ev: _Eval, traj: Trajectory, w: _Worst) -> None:
    """Torque, joint-speed and joint-position limits over all samples."""
    over = np.abs(traj.u) - ev.u_max
    i, k = np.unravel_index(int(np.argmax(over)), over.shape)
    w.add("torque", float(over[i, k]), traj.t[i], traj.u_names[k])
    joints = [traj.q_names.index(n) for n in traj.u_names]
    ratio = np.abs(traj.v[:, joints]) / ev.v_max[joints]
    i, k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    w.add("joint_speed", float(ratio[i, k]), traj.t[i], traj.u_names[k])
    qj = traj.q[:, joints]
    viol = np.maximum(ev.q_lo[joints] - qj, qj - ev.q_hi[joints])
    i, k = np.unravel_index(int(np.argmax(viol)), viol.shape)
    w.add("position", max(float(viol[i, k]), 0.0), traj.t[i], traj.u_names[k])


def judge(traj: Trajectory, terrain: Terrain) -> Verdict:
    """Judge every sample of ``traj`` on ``terrain`` (see the module docstring)."""
    if not traj.stance:
        raise ValueError("the trajectory carries no hybrid structure (stance sequence): it cannot be judged")
    ev = _Eval(list(traj.q_names), list(traj.u_names))
    missing = [n for n in ev.names if n not in traj.contact_names]
    if missing:
        raise ValueError(f"the trajectory has no forces for the robot's contact points {missing}")
    mg = ev.mass * GRAVITY
    w = _Worst()
    ref: dict[str, np.ndarray] = {}
    last_mode = -1
    for i in range(traj.n):
        m = int(traj.mode[i])
        side = traj.stance[m]
        if m != last_mode:  # the first sample of a mode: where its stance foot touched down
            ev.set(traj.q[i])
            ref = {n: ev.point(n) for n in _points(ev, side)}
            last_mode = m
        _sample(ev, traj, i, side, ref, terrain, mg, w)
    _limits(ev, traj, w)
    figures = {name: w.best[name] for name in THRESHOLDS}
    failures = [name for name, (limit, sense) in THRESHOLDS.items()
                if not (figures[name].value <= limit if sense == "max" else figures[name].value >= limit)]
    return Verdict(figures=figures, failures=failures, samples=traj.n)


def terrain_of(library, blend) -> Terrain:
    """The real terrain a blend stands on: its first source's stored terrain with the blend's
    point on the terrain axes (a family's other terrain fields are fixed over its grid)."""
    g = library.get(blend.sources[0][0], arrays=False)
    d = dict(g.spec["terrain"])
    for k, v in blend.point.items():
        if k in d:
            d[k] = v
    return terrain_from_dict(d)


def check_answer(blend: Trajectory, terrain: Terrain) -> dict:
    """The independent dense check of one answer at its exact point, as the CLI (``query --check``)
    and the REST lookup (``check=true``) report it: ``judge(blend, terrain).to_dict()``, i.e.
    ``{passed, failures, samples, figures}``.  ``terrain``: ``terrain_of(library, blend)`` (a library
    read, which the server runs in its read pool, apart from this CPU-bound judge)."""
    return judge(blend, terrain).to_dict()
