"""Closed-loop validation: walk a sampled gait in a Drake physics simulation under joint tracking control.

The paper's claim (Chen et al. 2022, Sec. 4) is that its gaits let the robot walk stably
under plain joint PD control.  This module makes that testable for every gait:

* the robot is the URDF in ``models/`` (planar floating base: base_x, base_z, base_pitch),
  simulated by a discrete Drake ``MultibodyPlant`` (1 ms step, point contact, SAP solver)
  with its toe/heel spheres and a sole box between them (``SimSettings.sole``, 2 mm above the
  toe-heel line: it carries the foot only across a tread or tile edge) as its collision geometry,
  friction ``robot_config()['friction']`` on the robot and the terrain (``generator.sim_plant``);
* the terrain is boxes: flat ground, a staircase (``Stairs.tread(i)``) or stepping piles
  (``Piles.tread(i)`` with the gap floor at ``-height``), covering the whole walk and at
  least ``MIN_TREADS`` treads;
* the controller (``generator.control``) is the plant's own PD on each joint actuator (evaluated
  implicitly by the contact solver, so stiff gains stay stable), tracking the six actuated joints
  of the sampled gait repeated ``strides`` times, the total clamped to the rated torque (URDF
  effort limit, ``Robot.u_max``).  The default, ``"phase"``, indexes the reference and the
  planned feed-forward torque by the robot's own progress (hip over stance foot, HZD-style) and
  switches steps on detected touchdowns; ``"pd+ff"`` (PD plus the planned torque on the clock)
  and the paper's plain ``"pd"`` stay selectable.  The gains live in :class:`Gains`;
* robustness conditions (:class:`Perturbation`): a push at mid-stance of stride 2, link masses
  off by a fraction, tread heights off by a few millimetres (seeded);
* every step's end is recorded (the state, the applied torque, the contacts and the reference
  instant) and the run stops when the torso leaves its bounds (:class:`SimSettings`): under
  ``"phase"`` by the controller's own update (one Python call per step), else by a monitor;
  afterwards (``generator.sim_eval``) every touchdown is checked against the treads, every other
  part of the legs against the terrain surface (the sole may rest on it), and the planned
  touchdowns must all happen.

Public API: :func:`simulate`, :func:`simulate_result`, :func:`standing_samples`,
:func:`terrain_boxes`, :func:`sample_field`; the configuration in ``generator.sim_model``
(:class:`Gains`, :class:`SimSettings`, :class:`Perturbation`), the controllers in
``generator.control`` (``CONTROLLERS``, :class:`PhaseSettings`), the report and plots in
``generator.sim_eval`` (:class:`SimReport`, :func:`plot_tracking`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict

import numpy as np
from gaitlib.generator.control import CONTROLLERS, PhaseSettings, make_plan, sample_sides
from gaitlib.generator.robot import Robot
from gaitlib.generator.sim_eval import SimReport, evaluate
from gaitlib.generator.sim_model import (
    FLAT_TILE,
    MIN_TREADS,
    SIDES,
    Gains,
    Perturbation,
    SimSettings,
    SimulationError,
    TreadOffsets,
    _robot,
    _tread_index,
)
from gaitlib.generator.sim_plant import Sim
from gaitlib.generator.terrain import (
    INFINITE,
    Chain,
    Flat,
    Joined,
    Piles,
    Stairs,
    Terrain,
    TerrainError,
    terrain_from_dict,
)

DEFAULT_CONTROLLER = CONTROLLERS[0]


# --------------------------------------------------------------------------- input checks
def sample_field(samples, key: str):
    """One field of a gait's samples (None when absent), whether they come as a mapping or as an
    object with attributes (``generator.restore.sample()``, the library's ``Samples``)."""
    if isinstance(samples, Mapping):
        return samples.get(key)
    return getattr(samples, key, None)


def _array(samples, key: str, shape: tuple) -> np.ndarray:
    raw = sample_field(samples, key)
    if raw is None:
        raise SimulationError(f"samples[{key!r}] is missing; samples needs the keys t, q, v, u")
    try:
        a = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise SimulationError(f"samples[{key!r}] must be a numeric array of shape {shape}") from None
    want = tuple("N" if s is None else s for s in shape)
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        raise SimulationError(f"samples[{key!r}] has shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise SimulationError(f"samples[{key!r}] has a non-finite value (NaN/inf) at index {tuple(bad.tolist())}")
    return a


def _check_samples(samples, robot: Robot) -> dict[str, np.ndarray]:
    if not isinstance(samples, Mapping) and sample_field(samples, "t") is None:
        raise SimulationError(f"samples must be a dict (or an object) with fields t, q, v, u, got "
                              f"{type(samples).__name__}")
    for key, names in (("q_names", robot.q_names), ("u_names", robot.u_names)):
        given = sample_field(samples, key)
        if given is not None and list(given) != list(names):
            raise SimulationError(f"samples[{key!r}] = {list(given)} must be {list(names)}")
    t = _array(samples, "t", (None,))
    n = t.shape[0]
    if n < 2:
        raise SimulationError(f"samples['t'] has {n} sample(s); at least 2 are needed")
    out = {"t": t, "q": _array(samples, "q", (n, robot.nq)), "v": _array(samples, "v", (n, robot.nq)),
           "u": _array(samples, "u", (n, robot.nu))}
    for key, shape in (("mode", (n,)), ("forces", (n, 4, 2))):  # optional: the planned stance per sample
        if sample_field(samples, key) is not None:
            out[key] = _array(samples, key, shape)
    dt = np.diff(t)
    if np.any(dt < 0):
        i = int(np.argmax(dt < 0))
        raise SimulationError(f"samples['t'] must be non-decreasing; t[{i + 1}] = {t[i + 1]:g} < t[{i}] = {t[i]:g}")
    if t[-1] - t[0] <= 0:
        raise SimulationError(f"samples['t'] spans {t[-1] - t[0]:g} s; the gait must last > 0 s")
    # Repeated times (a pre-/post-impact pair): keep the later (post-impact) sample.
    keep = np.append(dt > 1e-12, True)
    out = {k: a[keep] for k, a in out.items()}
    out["t"] = out["t"] - t[0]
    return out


def _check_terrain(terrain) -> Terrain:
    if isinstance(terrain, dict):
        try:
            return terrain_from_dict(terrain)
        except TerrainError as e:
            raise SimulationError(f"terrain: {e}") from None
    if not isinstance(terrain, (Flat, Stairs, Piles, Joined, Chain)):
        raise SimulationError(f"terrain must be a Flat, Stairs, Piles, Joined or Chain (or its dict), got "
                              f"{type(terrain).__name__}")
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


def _periodic(s: dict[str, np.ndarray], stride: tuple[float, float], robot: Robot) -> bool:
    try:
        _check_periodic(s, stride, robot)
    except SimulationError:
        return False
    return True


# --------------------------------------------------------------------------- terrain

def terrain_boxes(terrain: Terrain, x_lo: float, x_hi: float, min_count: int = MIN_TREADS) -> list[tuple[float, ...]]:
    """Boxes (x0, x1, z_top, z_bottom) that build ``terrain`` over [x_lo, x_hi].

    Flat: one slab.  Stairs: a box per tread from a tread before x_lo to one past x_hi
    (at least ``min_count``), the first and last extended 5 m so there is ground beyond.
    Piles: a box per pile (at least ``min_count``) and a floor slab at ``-height`` under all.
    """
    terrain = _check_terrain(terrain)
    if isinstance(terrain, Flat):
        return [(-INFINITE, INFINITE, 0.0, -1.0)]
    if isinstance(terrain, Chain):  # a route's: a box per tread, the ground of each gap between them
        gaps = [(a.x1, b.x0, terrain.height_at(0.5 * (a.x1 + b.x0))) for a, b in zip(terrain.treads, terrain.treads[1:])
                if b.x0 - a.x1 > 1e-9]
        bottom = min([t.z for t in terrain.treads] + [z for *_, z in gaps]) - 1.0
        return [(t.x0, t.x1, t.z, bottom) for t in terrain.treads] + [(x0, x1, z, bottom) for x0, x1, z in gaps]
    if isinstance(terrain, Joined):  # each part's boxes on its side of the join (a transition's terrain)
        xj, dx, dz = terrain.x_join, terrain.dx, terrain.dz
        first = [(x0, min(x1, xj), zt, zb) for x0, x1, zt, zb in terrain_boxes(terrain.first, min(x_lo, xj - 1), xj)
                 if x0 < xj]
        second = [(max(x0 + dx, xj), x1 + dx, zt + dz, zb + dz)
                  for x0, x1, zt, zb in terrain_boxes(terrain.second, xj - dx, max(x_hi, xj + 1) - dx) if x1 + dx > xj]
        return first + second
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


def _perturbed_boxes(terrain: Terrain, x_lo: float, x_hi: float, error: float, rng) -> tuple[list, TreadOffsets | None]:
    """The terrain boxes with every tread (pile, flat tile) raised by U(-error, error), and the offsets."""
    boxes = terrain_boxes(terrain, x_lo, x_hi)
    if not error:
        return boxes, None
    if isinstance(terrain, Chain):
        raise SimulationError("--terrain-error is not offered on a route's terrain (a chain of terrains)")
    if isinstance(terrain, Flat):
        i0, i1 = math.floor(x_lo / FLAT_TILE), math.ceil(x_hi / FLAT_TILE)
        dz = rng.uniform(-error, error, i1 - i0 + 1)
        boxes = [((i - 0.5) * FLAT_TILE - (5.0 if i == i0 else 0.0), (i + 0.5) * FLAT_TILE + (5.0 if i == i1 else 0.0),
                  float(d), -1.0) for i, d in zip(range(i0, i1 + 1), dz)]
        return boxes, TreadOffsets(FLAT_TILE, i0, dz)
    n = len(boxes) - (1 if isinstance(terrain, Piles) else 0)  # piles: the gap floor stays
    dz = rng.uniform(-error, error, n)
    i0 = _tread_index(terrain, x_lo) - 2
    boxes = [(x0, x1, zt + float(d), zb) for (x0, x1, zt, zb), d in zip(boxes[:n], dz)] + boxes[n:]
    return boxes, TreadOffsets(float(terrain.period()[0]), i0, dz)


def _push_time(plan, strides: int) -> float:
    """Plan time of the mid-stance of stride 2: the middle of its longest single-support step
    (of the stride's middle when the steps are unknown)."""
    if strides < 2:
        raise SimulationError(f"push needs strides >= 2 (it acts at mid-stance of stride 2), got strides = {strides}")
    lo, hi = plan.T, 2 * plan.T
    best, mid = -1.0, 1.5 * plan.T
    for a, b, side in zip(plan.starts, plan.ends, plan.side):
        ta, tb = max(plan.t[a], lo), min(plan.t[b], hi)
        if side >= 0 and tb - ta > best:
            best, mid = tb - ta, 0.5 * (ta + tb)
    return float(mid)


def _check_options(controller, gains, settings, phase, perturbation):
    if controller not in CONTROLLERS:
        raise SimulationError(f"controller = {controller!r} is not one of {list(CONTROLLERS)}")
    for name, val, cls in (("gains", gains, Gains), ("settings", settings, SimSettings), ("phase", phase, PhaseSettings),
                           ("perturbation", perturbation, Perturbation)):
        if val is not None and not isinstance(val, cls):
            raise SimulationError(f"{name} must be a {cls.__name__} (or None for the defaults), got {type(val).__name__}")
    return gains or Gains(), settings or SimSettings(), phase or PhaseSettings(), perturbation or Perturbation()


def simulate(
    samples,
    terrain,
    stride: tuple[float, float],
    strides: int = 5,
    controller: str = DEFAULT_CONTROLLER,
    gains: Gains | None = None,
    footholds=None,
    stance=None,
    settings: SimSettings | None = None,
    phase: PhaseSettings | None = None,
    perturbation: Perturbation | None = None,
    periodic: bool | None = None,
) -> SimReport:
    """Track ``samples`` (one periodic gait: t (N,), q (N, 9), v (N, 9), u (N, 6); optionally mode
    (N,) or forces (N, 4, 2), which say the stance side of each sample) for ``strides`` strides on
    ``terrain`` with one of ``CONTROLLERS`` (module docstring), starting from q[0], v[0].
    ``footholds`` (modes, 2) and ``stance`` (side per mode), when given, say which tread each
    touchdown must land on; without them a touchdown must land wholly on whatever tread its contact
    hit.  ``periodic``: whether the samples are one period of a gait (walked on ``settle_strides`` past
    its strides, and judged there); None: told from whether they close up to ``stride``.  A walk that is
    not a gait (a transition's A, T, B, a route) passes False: it ends where its reference ends, and is
    never repeated because its ends happen to look alike.  Raises ``SimulationError`` (a ``ValueError``)
    naming the bad field."""
    wall0 = time.perf_counter()
    robot = _robot()
    s = _check_samples(samples, robot)
    terrain = _check_terrain(terrain)
    stride = _check_stride(stride)
    strides = _check_strides(strides)
    gains, settings, phase, perturbation = _check_options(controller, gains, settings, phase, perturbation)
    footholds, stance = _check_plan(footholds, stance)
    if strides > 1:
        _check_periodic(s, stride, robot)
    s["side"] = sample_sides(s, stance)
    # A periodic walking gait is walked settle_strides past its last stride (and judged there too): a robot
    # that ends its strides falling, or thrown ahead of its plan, has not walked them.
    extend = s["side"] is not None and (strides > 1 or (_periodic(s, stride, robot) if periodic is None else periodic))
    plan = make_plan(s, stride, strides + (1 if extend else 0), robot, phase.min_progress_m)
    t_stop = (strides + (settings.settle_strides if extend else 0.0)) * plan.T
    push_time = _push_time(plan, strides) if perturbation.push_n else None
    x_lo, x_hi = float(plan.q[:, 0].min()) - 1.0, float(plan.q[:, 0].max()) + 1.0
    boxes, offsets = _perturbed_boxes(terrain, x_lo, x_hi, perturbation.terrain_error_m, perturbation.rng("terrain"))
    sim = Sim(robot, boxes, settings, gains, controller, plan, phase, perturbation, push_time)
    t_end = t_stop * (settings.max_time_factor if controller == "phase" else 1.0)
    q0 = s["q"][0].copy()
    if offsets is not None:  # the robot starts standing on its (raised or lowered) first tread
        q0[robot.q_index("base_z")] += float(offsets.at(np.array([plan.foot_x[0]]))[0])
    logs, stop_reason, stop_time, sim_wall = sim.run(q0, s["v"][0], t_end, t_stop)
    report = evaluate(
        robot, terrain, settings, gains, controller, logs, stop_reason, stop_time, plan.T, stride, strides,
        footholds, stance, sim.contact_radius, offsets, t_stop,
    )
    report.perturbation = {**perturbation.__dict__, "push_time_s": push_time, "mass_factors": sim.mass_factors}
    report.phase = asdict(phase) if controller == "phase" else {}
    report.sim_wall_time_s = sim_wall
    report.wall_time_s = time.perf_counter() - wall0
    return report


def simulate_result(result, samples, strides: int = 5, controller: str = DEFAULT_CONTROLLER,
                    gains: Gains | None = None, settings: SimSettings | None = None,
                    perturbation: Perturbation | None = None) -> SimReport:
    """:func:`simulate` for a ``GaitResult``: terrain, stride, footholds and stance come from the
    result; the figures are also stored in ``result.simulation``."""
    report = simulate(
        samples, result.spec.terrain, tuple(result.stride), strides=strides, controller=controller, gains=gains,
        footholds=result.footholds, stance=result.stance, settings=settings, perturbation=perturbation,
    )
    result.simulation = report.to_dict()
    return report
