"""Closed-loop validation: track a sampled gait with joint PD control in a Drake physics simulation.

The paper's claim (Chen et al. 2022, Sec. 4) is that its gaits let the robot walk stably
under plain joint PD control.  This module makes that testable for every gait:

* the robot is the URDF in ``models/`` (planar floating base: base_x, base_z, base_pitch),
  simulated by a discrete Drake ``MultibodyPlant`` (1 ms step, point contact, SAP solver)
  with its toe/heel spheres as the only collision geometry, friction ``robot_config()['friction']``
  on both the spheres and the terrain;
* the terrain is boxes: flat ground, a staircase (``Stairs.tread(i)``) or stepping piles
  (``Piles.tread(i)`` with the gap floor at ``-height``), covering the whole walk and at
  least ``MIN_TREADS`` treads;
* the controller is the plant's own PD on each joint actuator (evaluated implicitly by
  the contact solver, so stiff gains stay stable), tracking the six actuated joints of the
  sampled gait repeated ``strides`` times, with the planned torque as feed-forward
  (``"pd+ff"``) or without (``"pd"``); the total is clamped to the rated torque (URDF effort
  limit, ``Robot.u_max``).  The gains live in :class:`Gains`;
* a per-step monitor records the state, the applied torque and the contacts, and stops
  the run when the torso leaves its bounds (:class:`SimSettings`); afterwards every
  touchdown is checked against the treads, and every other part of the legs against
  the terrain surface.

Public API: :func:`simulate`, :func:`simulate_result`, :func:`standing_samples`,
:func:`terrain_boxes`, :func:`plot_tracking`, :class:`SimReport`, :class:`Gains`,
:class:`SimSettings`, ``CONTROLLERS``, ``HOLDS``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from gaitlib.generator.robot import Robot
from gaitlib.generator.terrain import INFINITE, Flat, Piles, Stairs, Terrain, TerrainError, terrain_from_dict
from gaitlib.library.record import plain
from gaitlib.library.trajectory import Trajectory

CONTROLLERS = ("pd", "pd+ff")  # joint PD tracking; PD plus the planned torque as feed-forward
HOLDS = ("linear", "zoh")  # how the 100 Hz reference is held between samples
SIDES = ("left", "right")
MIN_TREADS = 12  # at least this many stair treads / piles are built (the brief asks for 10)


class SimulationError(ValueError):
    """A simulation input is invalid; the message names the field and the valid values."""


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class Gains:
    """Joint PD gains of the tracking controller (the one place they live).

    Per actuated joint: ``u = clamp(kp (q_ref - q) + kd (v_ref - v) + u_ff, -u_max, u_max)``,
    with ``u_ff`` the planned torque for ``"pd+ff"`` and 0 for ``"pd"``.  Drake evaluates the
    PD term implicitly inside the contact solver at every 1 ms step (MultibodyPlant PD
    actuators), so the gains may be stiffer than an explicit 1 ms loop would allow.  Units:
    kp in N m/rad, kd in N m s/rad.  Both zero on a joint leaves it unactuated (torque 0 for
    ``"pd"``).  The values are a stiff-but-not-rigid choice for a 13.5 kg robot with 50 N m
    motors: with ``"pd"`` alone a 20 N m gravity load costs the hip/knee ~0.02 rad.  Chosen
    by a sweep on the four paper gaits (BENCHMARKS.md): kp 300 let the pile gait drift off
    its piles by stride 2; kp 1000 walks all four under ``"pd+ff"``.
    """

    hip_kp: float = 1000.0
    hip_kd: float = 20.0
    knee_kp: float = 1000.0
    knee_kd: float = 20.0
    ankle_kp: float = 500.0
    ankle_kd: float = 10.0
    hold: str = "linear"  # one of HOLDS: linear interpolation or zero-order hold of the 100 Hz samples

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "hold":
                continue
            val = getattr(self, f.name)
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val < 0:
                raise SimulationError(f"gains.{f.name} = {val!r} must be a finite number >= 0")
        if self.hold not in HOLDS:
            raise SimulationError(f"gains.hold = {self.hold!r} is not one of {list(HOLDS)}")

    def for_joint(self, joint: str) -> tuple[float, float]:
        """(kp, kd) of an actuated joint, by its kind (the name's suffix: hip, knee, ankle)."""
        kind = joint.rsplit("_", 1)[-1]
        if kind not in ("hip", "knee", "ankle"):
            raise SimulationError(f"joint {joint!r} has no gains: valid kinds are hip, knee, ankle")
        return float(getattr(self, f"{kind}_kp")), float(getattr(self, f"{kind}_kd"))


@dataclass(frozen=True)
class SimSettings:
    """Simulation and pass/fail settings (what counts as a fall, a touchdown, a stray contact)."""

    time_step: float = 1e-3  # s, discrete plant step (the brief: 1 ms or finer)
    max_pitch: float = 0.6  # rad, |torso pitch| beyond this is a fall (the planner keeps 0.15)
    min_hip_height: float = 0.40  # m, hip above the lowest foot point below this is a fall (stands ~0.73)
    min_air_time: float = 0.04  # s, a foot must be off the ground this long before its next contact counts as a touchdown
    min_normal_z: float = 0.7  # a touchdown contact whose normal is flatter than this hit a riser or an edge
    z_tolerance: float = 0.01  # m, a touchdown's contact height must match its tread's height within this
    body_clearance: float = 0.002  # m, legs and soles (but toe/heel) may not go below the terrain by more
    grounded_clearance: float = 0.002  # m, a foot this close to the terrain at t=0 starts grounded

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val < 0:
                raise SimulationError(f"settings.{f.name} = {val!r} must be a finite number >= 0")
        if not 0 < self.time_step <= 1e-3:
            raise SimulationError(f"settings.time_step = {self.time_step!r} must be in (0, 0.001] s")


# --------------------------------------------------------------------------- report
@dataclass
class SimReport:
    """Figures of one closed-loop run; ``logs`` holds the time series (not in ``to_dict``)."""

    success: bool
    failure_reason: str  # "" on success
    controller: str
    strides: int  # strides commanded
    strides_completed: int  # whole strides before the first failure (all of them on success)
    sim_time_s: float  # simulated time reached
    planned_time_s: float  # strides * gait duration
    distance_m: float  # base x, end - start
    planned_distance_m: float  # strides * stride[0]
    tracking_rms_rad: dict[str, float]  # per actuated joint, simulated vs planned
    tracking_max_rad: dict[str, float]
    peak_torque_nm: float  # max |applied torque| over all joints (PD + feed-forward, after clamping)
    peak_torque_by_joint_nm: dict[str, float]
    max_abs_pitch_rad: float
    min_hip_height_m: float  # hip above the lowest foot point
    touchdowns: list[dict[str, Any]]  # time, side, contact x/z, toe/heel x, tread, ok, why
    touchdowns_planned: int | None  # strides * (stance changes per gait), when ``stance`` is given
    max_foothold_error_m: float | None  # |foot centre - planned foothold| at touchdown, when footholds given
    wall_time_s: float  # whole call (build + simulate + checks)
    sim_wall_time_s: float  # the time-stepping alone
    time_step_s: float
    gains: dict[str, Any]
    terrain: dict[str, Any]
    logs: dict[str, Any] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The figures as plain JSON-able types (``GaitResult.simulation``); logs left out."""
        d = asdict(self)
        d.pop("logs")
        return plain(d)


# --------------------------------------------------------------------------- input checks
def _robot() -> Robot:
    return _cached_robot()


@lru_cache(maxsize=2)
def _cached_robot(name: str = "planar_biped") -> Robot:
    return Robot(name)


def _array(samples: dict, key: str, shape: tuple) -> np.ndarray:
    if key not in samples:
        raise SimulationError(f"samples[{key!r}] is missing; samples needs the keys t, q, v, u")
    try:
        a = np.asarray(samples[key], dtype=float)
    except (TypeError, ValueError):
        raise SimulationError(f"samples[{key!r}] must be a numeric array of shape {shape}") from None
    want = tuple("N" if s is None else s for s in shape)
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        raise SimulationError(f"samples[{key!r}] has shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise SimulationError(f"samples[{key!r}] has a non-finite value (NaN/inf) at index {tuple(bad.tolist())}")
    return a


def _check_samples(samples: dict | Trajectory, robot: Robot) -> dict[str, np.ndarray]:
    if isinstance(samples, Trajectory):
        samples = samples.as_dict()
    if not isinstance(samples, dict):
        raise SimulationError(f"samples must be a dict with keys t, q, v, u, got {type(samples).__name__}")
    for key, names in (("q_names", robot.q_names), ("u_names", robot.u_names)):
        if key in samples and list(samples[key]) != list(names):
            raise SimulationError(f"samples[{key!r}] = {list(samples[key])} must be {list(names)}")
    t = _array(samples, "t", (None,))
    n = t.shape[0]
    if n < 2:
        raise SimulationError(f"samples['t'] has {n} sample(s); at least 2 are needed")
    q = _array(samples, "q", (n, robot.nq))
    v = _array(samples, "v", (n, robot.nq))
    u = _array(samples, "u", (n, robot.nu))
    dt = np.diff(t)
    if np.any(dt < 0):
        i = int(np.argmax(dt < 0))
        raise SimulationError(f"samples['t'] must be non-decreasing; t[{i + 1}] = {t[i + 1]:g} < t[{i}] = {t[i]:g}")
    if t[-1] - t[0] <= 0:
        raise SimulationError(f"samples['t'] spans {t[-1] - t[0]:g} s; the gait must last > 0 s")
    # Repeated times (a pre-/post-impact pair): keep the later (post-impact) sample.
    keep = np.append(dt > 1e-12, True)
    return {"t": t[keep] - t[0], "q": q[keep], "v": v[keep], "u": u[keep]}


def _check_terrain(terrain) -> Terrain:
    if isinstance(terrain, dict):
        try:
            return terrain_from_dict(terrain)
        except TerrainError as e:
            raise SimulationError(f"terrain: {e}") from None
    if not isinstance(terrain, (Flat, Stairs, Piles)):
        raise SimulationError(f"terrain must be a Flat, Stairs or Piles (or its dict), got {type(terrain).__name__}")
    return terrain


def _check_stride(stride) -> tuple[float, float]:
    try:
        dx, dz = (float(s) for s in stride)
    except (TypeError, ValueError):
        raise SimulationError(f"stride must be a pair (dx, dz) of numbers in m, got {stride!r}") from None
    if not (math.isfinite(dx) and math.isfinite(dz)):
        raise SimulationError(f"stride = {stride!r} must be finite")
    return dx, dz


def _check_strides(strides) -> int:
    if not isinstance(strides, (int, np.integer)) or isinstance(strides, bool) or not 1 <= strides <= 1000:
        raise SimulationError(f"strides = {strides!r} must be an integer in [1, 1000]")
    return int(strides)


def _check_plan(footholds, stance) -> tuple[np.ndarray | None, list[str] | None]:
    if stance is not None:
        stance = list(stance)
        if not stance or any(s not in SIDES for s in stance):
            raise SimulationError(f"stance = {stance!r} must be a non-empty list of {list(SIDES)}")
    if footholds is None:
        return None, stance
    fh = np.asarray(footholds, dtype=float)
    if fh.ndim != 2 or fh.shape[1] != 2 or fh.shape[0] < 1:
        raise SimulationError(f"footholds has shape {fh.shape}, expected (modes, 2) of (x, z)")
    if not np.all(np.isfinite(fh)):
        raise SimulationError("footholds has a non-finite value (NaN/inf)")
    if stance is None:
        raise SimulationError("footholds needs stance (the side standing in each mode, e.g. ['left', 'right', 'left'])")
    if len(stance) != fh.shape[0]:
        raise SimulationError(f"stance has {len(stance)} entries but footholds has {fh.shape[0]} modes: they must match")
    return fh, stance


PERIODIC_TOL = 0.05  # rad / m: how far the gait's end may be from its start (shifted) to be repeated


def _check_periodic(s: dict[str, np.ndarray], stride: tuple[float, float], robot: Robot) -> None:
    """Repeating a gait needs its end = its start shifted by the stride (joints and base x/z)."""
    q0, q1 = s["q"][0], s["q"][-1]
    for name in robot.u_names:
        i = robot.q_index(name)
        if abs(q1[i] - q0[i]) > PERIODIC_TOL:
            raise SimulationError(
                f"samples['q'] is not periodic: {name} ends at {q1[i]:.3f} rad but starts at {q0[i]:.3f} rad "
                f"(tolerance {PERIODIC_TOL} rad); repeating it for strides > 1 needs one periodic gait"
            )
    for k, name in enumerate(("base_x", "base_z")):
        i = robot.q_index(name)
        if abs(q1[i] - q0[i] - stride[k]) > PERIODIC_TOL:
            raise SimulationError(
                f"stride[{k}] = {stride[k]:g} m does not match the gait's {name} shift {q1[i] - q0[i]:.3f} m "
                f"(tolerance {PERIODIC_TOL} m)"
            )


# --------------------------------------------------------------------------- terrain
def _period(terrain: Terrain) -> float | None:
    p = terrain.period()
    return None if p is None else float(p[0])


def _tread_index(terrain: Terrain, x: float) -> int:
    """Index of the tread nearest x (treads are centred at i * period)."""
    p = _period(terrain)
    return 0 if p is None else math.floor(float(x) / p + 0.5)


def _heights(terrain: Terrain, x: np.ndarray) -> np.ndarray:
    """Vectorized ``terrain.height_at``."""
    x = np.asarray(x, dtype=float)
    if isinstance(terrain, Flat):
        return np.zeros_like(x)
    if isinstance(terrain, Stairs):
        return np.floor((x + terrain.run / 2) / terrain.run) * terrain.rise
    if isinstance(terrain, Piles):
        i = np.round(x / terrain.pitch)
        return np.where(np.abs(x - i * terrain.pitch) <= terrain.length / 2, 0.0, -terrain.height)
    return np.vectorize(terrain.height_at)(x)


def terrain_boxes(terrain: Terrain, x_lo: float, x_hi: float, min_count: int = MIN_TREADS) -> list[tuple[float, ...]]:
    """Boxes (x0, x1, z_top, z_bottom) that build ``terrain`` over [x_lo, x_hi].

    Flat: one slab.  Stairs: a box per tread from a tread before x_lo to one past x_hi
    (at least ``min_count``), the first and last extended 5 m so there is ground beyond.
    Piles: a box per pile (at least ``min_count``) and a floor slab at ``-height`` under all.
    """
    terrain = _check_terrain(terrain)
    if isinstance(terrain, Flat):
        return [(-INFINITE, INFINITE, 0.0, -1.0)]
    i0 = _tread_index(terrain, x_lo) - 2
    i1 = max(_tread_index(terrain, x_hi) + 2, i0 + min_count - 1)
    treads = [terrain.tread(i) for i in range(i0, i1 + 1)]
    boxes = []
    if isinstance(terrain, Stairs):
        bottom = min(t.z for t in treads) - 1.0
        for k, t in enumerate(treads):
            x0 = t.x0 - (5.0 if k == 0 else 0.0)
            x1 = t.x1 + (5.0 if k == len(treads) - 1 else 0.0)
            boxes.append((x0, x1, t.z, bottom))
        return boxes
    if isinstance(terrain, Piles):
        floor = -terrain.height
        for t in treads:
            boxes.append((t.x0, t.x1, t.z, floor - 0.5))
        boxes.append((treads[0].x0 - 5.0, treads[-1].x1 + 5.0, floor, floor - 1.0))
        return boxes
    raise SimulationError(f"terrain kind {getattr(terrain, 'kind', type(terrain).__name__)!r} cannot be built")


# --------------------------------------------------------------------------- kinematics (numpy, from the URDF)
def link_poses(robot: Robot, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """World (x, z, pitch) of every link frame for a batch of configurations q (N, nq)."""
    return robot._poses(q, numeric=True)


def _leg_chain(robot: Robot, side: str) -> tuple[str, str, str, str]:
    """(thigh, shank, foot) links of a leg and the foot's parent-joint name, from the URDF tree."""
    by_parent = {}
    for j in robot.joints:
        by_parent.setdefault(j.parent, []).append(j)
    hip = next(j for j in robot.joints if j.name == f"{side}_hip")
    thigh = hip.child
    shank = next(j.child for j in by_parent[thigh] if j.kind != "fixed")
    foot = next(j.child for j in by_parent[shank] if j.kind != "fixed")
    return thigh, shank, foot, hip.name


# --------------------------------------------------------------------------- standing pose
def standing_samples(
    knee: float = 0.5, duration: float = 2.0, x: float = 0.0, z: float = 0.0, rate: float = 100.0,
    robot: Robot | None = None,
) -> dict[str, np.ndarray]:
    """A constant standing pose sampled at ``rate``: both feet flat side by side, knees bent
    ``knee`` rad, torso upright, foot centres at ``x`` with the soles at height ``z``; ``u`` is the
    gravity-compensating torque (static balance with normal forces only, least squares)."""
    import casadi as ca

    robot = robot or _robot()
    q = np.zeros(robot.nq)
    for side in SIDES:
        q[robot.q_index(f"{side}_hip")] = -knee / 2
        q[robot.q_index(f"{side}_knee")] = knee
        q[robot.q_index(f"{side}_ankle")] = -knee / 2  # hip + knee + ankle = 0: foot level
    pts = np.array(robot.f_points(q)).reshape(-1, 2)
    q[robot.q_index("base_x")] = x - pts[:, 0].mean()
    q[robot.q_index("base_z")] = z - pts[:, 1].min()
    qs = ca.SX.sym("q", robot.nq)
    J = np.array(ca.Function("J", [qs], [ca.jacobian(robot.f_points(qs), qs)])(q))  # (2 * points, nq)
    Jz = J[1::2]  # normal rows (world z)
    tau = np.array(robot.f_inverse_dynamics(q, np.zeros(robot.nq), np.zeros(robot.nq))).ravel()
    A = np.hstack([robot.B, Jz.T / robot.mg])
    sol = np.linalg.lstsq(A, tau, rcond=None)[0]
    u = sol[: robot.nu]
    n = round(duration * rate) + 1
    return {
        "t": np.arange(n) / rate,
        "q": np.tile(q, (n, 1)),
        "v": np.zeros((n, robot.nq)),
        "u": np.tile(u, (n, 1)),
        "q_names": list(robot.q_names),
        "u_names": list(robot.u_names),
    }


# --------------------------------------------------------------------------- the simulation
def _repeat(s: dict[str, np.ndarray], stride: tuple[float, float], strides: int, robot: Robot):
    """The gait repeated ``strides`` times, base x/z shifted by k * stride (one shared sample at each seam)."""
    T = float(s["t"][-1])
    ix, iz = robot.q_index("base_x"), robot.q_index("base_z")
    ts, qs, vs, us = [], [], [], []
    for k in range(strides):
        sl = slice(0 if k == 0 else 1, None)
        q = s["q"][sl].copy()
        q[:, ix] += k * stride[0]
        q[:, iz] += k * stride[1]
        ts.append(s["t"][sl] + k * T)
        qs.append(q)
        vs.append(s["v"][sl])
        us.append(s["u"][sl])
    return T, np.concatenate(ts), np.concatenate(qs), np.concatenate(vs), np.concatenate(us)


def _interp(t_plan: np.ndarray, y: np.ndarray, t: np.ndarray, hold: str = "linear") -> np.ndarray:
    if hold == "zoh":
        idx = np.clip(np.searchsorted(t_plan, t, side="right") - 1, 0, len(t_plan) - 1)
        return y[idx]
    return np.stack([np.interp(t, t_plan, y[:, j]) for j in range(y.shape[1])], axis=1)


def simulate(
    samples: dict,
    terrain,
    stride: tuple[float, float],
    strides: int = 5,
    controller: str = "pd+ff",
    gains: Gains | None = None,
    footholds=None,
    stance=None,
    settings: SimSettings | None = None,
) -> SimReport:
    """Track ``samples`` (one periodic gait: t (N,), q (N, 9), v (N, 9), u (N, 6)) for ``strides``
    strides on ``terrain`` with joint PD (``controller="pd"``) or PD plus the planned torque
    (``"pd+ff"``), starting from q[0], v[0].  ``footholds`` (modes, 2) and ``stance`` (side per
    mode), when given, say which tread each touchdown must land on; without them a touchdown
    must land wholly on whatever tread its contact hit.  Raises ``SimulationError`` (a
    ``ValueError``) naming the bad field."""
    wall0 = time.perf_counter()
    robot = _robot()
    s = _check_samples(samples, robot)
    terrain = _check_terrain(terrain)
    stride = _check_stride(stride)
    strides = _check_strides(strides)
    if controller not in CONTROLLERS:
        raise SimulationError(f"controller = {controller!r} is not one of {list(CONTROLLERS)}")
    if gains is None:
        gains = Gains()
    elif not isinstance(gains, Gains):
        raise SimulationError(f"gains must be a Gains (or None for the defaults), got {type(gains).__name__}")
    settings = settings or SimSettings()
    if not isinstance(settings, SimSettings):
        raise SimulationError(f"settings must be a SimSettings (or None), got {type(settings).__name__}")
    footholds, stance = _check_plan(footholds, stance)
    if strides > 1:
        _check_periodic(s, stride, robot)

    T, t_plan, q_plan, v_plan, u_plan = _repeat(s, stride, strides, robot)
    sim = _Sim(robot, terrain, settings, gains, controller, t_plan, q_plan, v_plan, u_plan)
    logs, stop_reason, stop_time, sim_wall = sim.run(s["q"][0], s["v"][0], strides * T)
    report = _evaluate(
        robot, terrain, settings, gains, controller, logs, stop_reason, stop_time, T, stride, strides,
        footholds, stance, sim.contact_radius,
    )
    report.sim_wall_time_s = sim_wall
    report.wall_time_s = time.perf_counter() - wall0
    return report


def simulate_result(result, samples: dict, strides: int = 5, controller: str = "pd+ff", gains: Gains | None = None,
                    settings: SimSettings | None = None) -> SimReport:
    """:func:`simulate` for a ``GaitResult``: terrain, stride, footholds and stance come from the
    result; the figures are also stored in ``result.simulation``."""
    report = simulate(
        samples, result.spec.terrain, tuple(result.stride), strides=strides, controller=controller, gains=gains,
        footholds=result.footholds, stance=result.stance, settings=settings,
    )
    result.simulation = report.to_dict()
    return report


class _Sim:
    """The Drake diagram: plant + scene graph + terrain + reference sources, and a monitor."""

    def __init__(self, robot, terrain, settings, gains, controller, t_plan, q_plan, v_plan, u_plan):
        from pydrake.geometry import Box, ProximityProperties, RoleAssign
        from pydrake.math import RigidTransform
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import (
            AddMultibodyPlantSceneGraph,
            ContactModel,
            CoulombFriction,
            DiscreteContactApproximation,
        )
        from pydrake.multibody.tree import PdControllerGains
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial

        self.robot, self.settings = robot, settings
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, settings.time_step)
        plant.set_contact_model(ContactModel.kPoint)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
        (model,) = Parser(plant).AddModels(robot.cfg["urdf_path"])
        mu = float(robot.cfg["friction"])
        friction = CoulombFriction(mu, mu)
        # Terrain boxes over the planned walk (base x +- a leg) with the robot's friction.
        x_lo, x_hi = float(q_plan[:, 0].min()) - 1.0, float(q_plan[:, 0].max()) + 1.0
        self.boxes = terrain_boxes(terrain, x_lo, x_hi)
        for k, (x0, x1, zt, zb) in enumerate(self.boxes):
            X = RigidTransform([(x0 + x1) / 2, 0.0, (zt + zb) / 2])
            plant.RegisterCollisionGeometry(plant.world_body(), X, Box(x1 - x0, 1.0, zt - zb), f"terrain_{k}", friction)
        # Contact points: the toe/heel spheres of the URDF, friction replaced by the robot's mu.
        inspector = scene_graph.model_inspector()
        self.point_of_body: dict[int, tuple[str, str]] = {}
        radius = []
        for side in SIDES:
            for frame in robot.contact_frames[side]:
                body = plant.GetBodyByName(frame)
                self.point_of_body[int(body.index())] = (side, frame)
                for gid in plant.GetCollisionGeometriesForBody(body):
                    props = ProximityProperties(inspector.GetProximityProperties(gid))
                    props.UpdateProperty("material", "coulomb_friction", friction)
                    scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
                    radius.append(inspector.GetShape(gid).radius())
        self.contact_radius = float(max(radius))
        # PD on every actuator (gains by joint kind), effort limit = rated torque.
        self.act_joints = []
        for a in plant.GetJointActuatorIndices():  # (the per-model overload is empty before Finalize)
            act = plant.get_joint_actuator(a)
            if act.model_instance() != model:
                continue
            jname = act.joint().name()
            self.act_joints.append(jname)
            act.set_effort_limit(float(robot.u_max[robot.u_names.index(jname)]))
            kp, kd = gains.for_joint(jname)
            if kp > 0 or kd > 0:
                act.set_controller_gains(PdControllerGains(p=kp, d=kd))
        plant.Finalize()
        self.plant, self.model = plant, model
        # Reference: desired [q; v] of the actuated joints (actuator order) and feed-forward u.
        jq = [robot.q_index(n) for n in self.act_joints]
        ju = [robot.u_names.index(n) for n in self.act_joints]
        make = PiecewisePolynomial.ZeroOrderHold if gains.hold == "zoh" else PiecewisePolynomial.FirstOrderHold
        xd = np.hstack([q_plan[:, jq], v_plan[:, jq]])
        src = builder.AddSystem(TrajectorySource(make(t_plan, xd.T)))
        builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(model))
        if controller == "pd+ff":
            ff = builder.AddSystem(TrajectorySource(make(t_plan, u_plan[:, ju].T)))
        else:
            ff = builder.AddSystem(ConstantVectorSource(np.zeros(len(ju))))
        builder.Connect(ff.get_output_port(), plant.get_actuation_input_port(model))
        self.diagram = builder.Build()
        self.t_plan, self.q_plan, self.u_plan = t_plan, q_plan, u_plan
        self.ju = ju

    def run(self, q0: np.ndarray, v0: np.ndarray, t_end: float):
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import EventStatus

        plant, robot, st = self.plant, self.robot, self.settings
        simulator = Simulator(self.diagram)
        root = simulator.get_mutable_context()
        pc = plant.GetMyMutableContextFromRoot(root)
        # Drake's position order is the URDF joint order; map by name anyway.
        pos = [plant.GetJointByName(n).position_start() for n in robot.q_names]
        vel = [plant.GetJointByName(n).velocity_start() for n in robot.q_names]
        qd, vd = np.zeros(plant.num_positions()), np.zeros(plant.num_velocities())
        qd[pos], vd[vel] = q0, v0
        plant.SetPositions(pc, qd)
        plant.SetVelocities(pc, vd)
        act_port = plant.get_net_actuation_output_port()
        contact_port = plant.get_contact_results_output_port()
        # u_names order of the net actuation vector.
        act_start = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).input_start()
                     for a in plant.GetJointActuatorIndices()}
        u_cols = [act_start[n] for n in robot.u_names]
        foot_bodies = {
            side: [plant.GetBodyByName(f) for f in robot.contact_frames[side]] for side in SIDES
        }
        ts, qs, vs, us, contacts = [], [], [], [], []
        state = {"reason": "", "time": None}
        diagram = self.diagram
        side_of = {b: SIDES.index(who[0]) for b, who in self.point_of_body.items()}
        i_pitch, i_z = robot.q_index("base_pitch"), robot.q_index("base_z")
        bodies = [b for bs in foot_bodies.values() for b in bs]

        def monitor(ctx):
            t = ctx.get_time()
            q = plant.GetPositions(pc)[pos]
            ts.append(t)
            qs.append(q)
            vs.append(plant.GetVelocities(pc)[vel])
            us.append(act_port.Eval(pc)[u_cols])
            cr = contact_port.Eval(pc)
            for i in range(cr.num_point_pair_contacts()):
                info = cr.point_pair_contact_info(i)
                si = side_of.get(int(info.bodyB_index()))
                if si is None:
                    si = side_of.get(int(info.bodyA_index()))
                    if si is None:
                        continue
                p = info.contact_point()
                n = info.point_pair().nhat_BA_W
                f = info.contact_force()
                fn = abs(f[0] * n[0] + f[1] * n[1] + f[2] * n[2])
                contacts.append((t, si, p[0], p[2], abs(n[2]), fn))
            # Fall checks (cheap, every step): stop the run at the first one.
            pitch = q[i_pitch]
            low = min(plant.EvalBodyPoseInWorld(pc, b).translation()[2] for b in bodies)
            hip = q[i_z] - low
            why = ""
            if abs(pitch) > st.max_pitch:
                why = f"torso pitch {pitch:+.3f} rad left the bound +-{st.max_pitch:g} rad at t={t:.3f} s (fall)"
            elif hip < st.min_hip_height:
                why = (f"torso height {hip:.3f} m above the lowest foot fell below {st.min_hip_height:g} m "
                       f"at t={t:.3f} s (fall)")
            if why:
                state["reason"], state["time"] = why, t
                return EventStatus.ReachedTermination(diagram, why)
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
        w0 = time.perf_counter()
        simulator.Initialize()
        if not state["reason"]:
            simulator.AdvanceTo(t_end)
        sim_wall = time.perf_counter() - w0
        logs = {
            "t": np.asarray(ts),
            "q": np.asarray(qs),
            "v": np.asarray(vs),
            "u": np.asarray(us),
            "contacts": np.asarray(contacts, dtype=float).reshape(-1, 6),  # t, side, x, z, |n_z|, f_n
            "t_plan": self.t_plan,
            "q_plan": self.q_plan,
            "u_plan": self.u_plan,
            "q_names": list(robot.q_names),
            "u_names": list(robot.u_names),
        }
        return logs, state["reason"], state["time"], sim_wall


# --------------------------------------------------------------------------- evaluation
def _touchdowns(robot, terrain, settings, logs, poses, radius, footholds, stance, stride, strides):
    """Touchdowns from the contact log, each checked against its tread: list of dicts."""
    t = logs["t"]
    c = logs["contacts"]
    out = []
    planned = {}
    if footholds is not None:
        for side in SIDES:
            xs = [footholds[m, 0] + k * stride[0] for k in range(-1, strides + 2) for m in range(len(stance))
                  if stance[m] == side]
            planned[side] = np.array(xs)
    for si, side in enumerate(SIDES):
        toe_f, heel_f = robot.contact_frames[side]
        toe_x, toe_z = poses[toe_f][0], poses[toe_f][1]
        heel_x, heel_z = poses[heel_f][0], poses[heel_f][1]
        # Grounded at t=0?
        clear0 = min(toe_z[0] - _heights(terrain, toe_x[:1])[0], heel_z[0] - _heights(terrain, heel_x[:1])[0])
        last_contact = 0.0 if clear0 < settings.grounded_clearance else -np.inf
        cs = c[c[:, 1] == si]
        times = np.unique(cs[:, 0])
        for tc in times:
            if tc - last_contact >= settings.min_air_time + 0.5 * settings.time_step:
                rows = cs[cs[:, 0] == tc]
                j = int(np.clip(np.searchsorted(t, tc), 0, len(t) - 1))
                out.append(_check_touchdown(terrain, settings, side, tc, rows, toe_x[j], heel_x[j],
                                            planned.get(side), radius))
            last_contact = tc
    out.sort(key=lambda d: d["t"])
    return out


def _check_touchdown(terrain, settings, side, tc, rows, toe_x, heel_x, planned, radius) -> dict:
    k = int(np.argmax(rows[:, 5]))
    xc, zc = float(rows[k, 2]), float(rows[k, 3])
    i = _tread_index(terrain, xc)
    tread = terrain.tread(i)
    s0, s1 = terrain.support(i)  # level ground around the tread (a level staircase: all of it)
    lo, hi = s0 - radius, s1 + radius
    centre = 0.5 * (toe_x + heel_x)
    d = {"t": float(tc), "side": side, "x": xc, "z": zc, "toe_x": float(toe_x), "heel_x": float(heel_x),
         "centre_x": float(centre), "tread": i, "ok": True, "why": ""}
    kind = "pile" if isinstance(terrain, Piles) else "tread"
    if float(rows[:, 4].min()) < settings.min_normal_z:
        d["ok"], d["why"] = False, (f"{side} foot struck a riser or edge at t={tc:.3f} s, x={xc:.3f} m "
                                    f"(contact normal |n_z| = {rows[:, 4].min():.2f})")
    elif not lo <= xc <= hi or abs(zc - tread.z) > settings.z_tolerance:
        d["ok"], d["why"] = False, (f"{side} foot touched down outside every {kind} at t={tc:.3f} s: "
                                    f"contact at x={xc:.3f} m, z={zc:.3f} m (e.g. in a gap)")
    elif not (lo <= min(toe_x, heel_x) and max(toe_x, heel_x) <= hi):
        d["ok"], d["why"] = False, (f"{side} foot overhangs {kind} {i} [{tread.x0:.3f}, {tread.x1:.3f}] m at "
                                    f"touchdown t={tc:.3f} s: heel x={heel_x:.3f}, toe x={toe_x:.3f} m")
    if planned is not None and planned.size:
        xp = float(planned[np.argmin(np.abs(planned - centre))])
        d["planned_x"] = xp
        d["foothold_error"] = float(abs(centre - xp))
        ip = _tread_index(terrain, xp)
        if d["ok"] and ip != i and terrain.support(ip) != (s0, s1):
            d["ok"], d["why"] = False, (f"{side} foot landed on {kind} {i} at t={tc:.3f} s, planned {kind} {ip} "
                                        f"(foothold x={xp:.3f} m)")
    return d


def _body_contact(robot, terrain, settings, t, poses):
    """First time a leg or sole point other than toe/heel goes below the terrain: (t, message) or None."""
    pts = []
    for side in SIDES:
        thigh, shank, foot, _ = _leg_chain(robot, side)
        toe_f, heel_f = robot.contact_frames[side]
        for a, b, name in ((thigh, shank, f"{side} thigh"), (shank, foot, f"{side} shank")):
            for s in np.linspace(0.0, 1.0, 6):
                x = (1 - s) * poses[a][0] + s * poses[b][0]
                z = (1 - s) * poses[a][1] + s * poses[b][1]
                pts.append((name, x, z))
        for s in (0.25, 0.5, 0.75):
            x = (1 - s) * poses[heel_f][0] + s * poses[toe_f][0]
            z = (1 - s) * poses[heel_f][1] + s * poses[toe_f][1]
            pts.append((f"{side} sole", x, z))
    first = None
    for name, x, z in pts:
        bad = np.nonzero(z < _heights(terrain, x) - settings.body_clearance)[0]
        if bad.size and (first is None or t[bad[0]] < first[0]):
            j = bad[0]
            first = (float(t[j]), (f"the {name} touched the terrain at t={t[j]:.3f} s, x={x[j]:.3f} m "
                                  f"(only the toe/heel may)"))
    return first


def _evaluate(robot, terrain, settings, gains, controller, logs, stop_reason, stop_time, T, stride, strides,
              footholds, stance, radius) -> SimReport:
    t, q, u = logs["t"], logs["q"], logs["u"]
    poses = link_poses(robot, q)
    failures = []
    if stop_reason:
        failures.append((stop_time, stop_reason))
    tds = _touchdowns(robot, terrain, settings, logs, poses, radius, footholds, stance, stride, strides)
    bad_td = [d for d in tds if not d["ok"]]
    if bad_td:
        failures.append((bad_td[0]["t"], bad_td[0]["why"]))
    bc = _body_contact(robot, terrain, settings, t, poses)
    if bc:
        failures.append(bc)
    failures.sort(key=lambda f: f[0])
    reason = failures[0][1] if failures else ""
    t_fail = failures[0][0] if failures else None
    success = not failures
    # Tracking of the actuated joints against the planned (linearly interpolated) reference.
    q_ref = _interp(logs["t_plan"], logs["q_plan"], t)
    logs["q_ref"] = q_ref
    logs["u_ref"] = _interp(logs["t_plan"], logs["u_plan"], t, gains.hold)
    ju = [robot.q_index(n) for n in robot.u_names]
    err = q[:, ju] - q_ref[:, ju]
    rms = np.sqrt(np.mean(err**2, axis=0)) if len(t) else np.zeros(len(ju))
    mx = np.max(np.abs(err), axis=0) if len(t) else np.zeros(len(ju))
    peak = np.max(np.abs(u), axis=0) if len(u) else np.zeros(len(ju))
    # Toe/heel lowest point, for the hip height figure.
    low = np.min(np.stack([poses[f][1] for s in SIDES for f in robot.contact_frames[s]]), axis=0)
    hip = q[:, robot.q_index("base_z")] - low
    ix = robot.q_index("base_x")
    n_changes = None
    if stance is not None:
        n_changes = sum(1 for m in range(1, len(stance)) if stance[m] != stance[m - 1])
    errs = [d["foothold_error"] for d in tds if "foothold_error" in d]
    completed = strides if success else math.floor(t_fail / T + 1e-9)
    return SimReport(
        success=success,
        failure_reason=reason,
        controller=controller,
        strides=strides,
        strides_completed=completed,
        sim_time_s=float(t[-1]) if len(t) else 0.0,
        planned_time_s=strides * T,
        distance_m=float(q[-1, ix] - q[0, ix]) if len(t) else 0.0,
        planned_distance_m=strides * stride[0],
        tracking_rms_rad={n: float(v) for n, v in zip(robot.u_names, rms)},
        tracking_max_rad={n: float(v) for n, v in zip(robot.u_names, mx)},
        peak_torque_nm=float(peak.max()) if peak.size else 0.0,
        peak_torque_by_joint_nm={n: float(v) for n, v in zip(robot.u_names, peak)},
        max_abs_pitch_rad=float(np.max(np.abs(q[:, robot.q_index("base_pitch")]))) if len(t) else 0.0,
        min_hip_height_m=float(hip.min()) if len(t) else 0.0,
        touchdowns=tds,
        touchdowns_planned=None if n_changes is None else strides * n_changes,
        max_foothold_error_m=max(errs) if errs else None,
        wall_time_s=0.0,
        sim_wall_time_s=0.0,
        time_step_s=settings.time_step,
        gains=asdict(gains),
        terrain=terrain.to_dict(),
        logs=logs,
    )


# --------------------------------------------------------------------------- plots
def plot_tracking(report_or_logs, out_dir, stem: str = "sim") -> dict[str, list[Path]]:
    """The paper's Figures 5 and 6 for one run: the planned inputs (with the applied torque)
    and planned vs tracked joint positions of the six actuated joints.  Writes
    ``<stem>_inputs.{png,svg}`` and ``<stem>_tracking.{png,svg}`` into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    logs = report_or_logs.logs if isinstance(report_or_logs, SimReport) else report_or_logs
    for key in ("t", "q", "u", "t_plan", "q_plan", "u_plan", "q_names", "u_names"):
        if key not in logs:
            raise SimulationError(f"logs[{key!r}] is missing: pass a SimReport or its .logs")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    q_names, u_names = list(logs["q_names"]), list(logs["u_names"])
    t, tp = np.asarray(logs["t"]), np.asarray(logs["t_plan"])
    t_end = t[-1] if len(t) else tp[-1]
    keep = tp <= t_end + 1e-9
    paths: dict[str, list[Path]] = {}

    def grid(title):
        fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
        fig.suptitle(title)
        return fig, axes.ravel()

    def panel(key, title, plan, sim, ylabel, plan_style, sim_lw):
        """One 2x3 figure of the six actuated joints: planned against simulated."""
        fig, axes = grid(title)
        for k, n in enumerate(u_names):
            ax = axes[k]
            ax.plot(tp[keep], plan(k, n), plan_style, lw=1.6, label="planned")
            if len(t):
                ax.plot(t, sim(k, n), lw=sim_lw, alpha=0.85, label="simulated")
            ax.set_title(n)
            ax.grid(alpha=0.3)
            if k % 3 == 0:
                ax.set_ylabel(ylabel)
            if k >= 3:
                ax.set_xlabel("time (s)")
        axes[0].legend(loc="best", fontsize=8)
        fig.tight_layout()
        paths[key] = [out_dir / f"{stem}_{key}.{ext}" for ext in ("png", "svg")]
        for p in paths[key]:
            fig.savefig(p, dpi=120)
        plt.close(fig)

    panel("inputs", "Planned inputs (solid) and applied torques in simulation (thin)",
          lambda k, n: np.asarray(logs["u_plan"])[keep, k], lambda k, n: np.asarray(logs["u"])[:, k],
          "torque (N m)", "-", 0.7)
    panel("tracking", "Joint positions: planned (dashed) vs tracked in simulation (solid)",
          lambda k, n: np.asarray(logs["q_plan"])[keep, q_names.index(n)],
          lambda k, n: np.asarray(logs["q"])[:, q_names.index(n)], "angle (rad)", "--", 1.0)
    return paths
