"""What the closed-loop simulation is configured with and shares: PD gains, pass/fail settings,
the side names, the terrain height/tread helpers and the numpy kinematics the checks use."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np
from gaitlib.generator.robot import Robot
from gaitlib.generator.terrain import Flat, Piles, Stairs, Terrain

HOLDS = ("linear", "zoh")  # how the 100 Hz reference is held between samples
SIDES = ("left", "right")
MIN_TREADS = 12  # at least this many stair treads / piles are built (the brief asks for 10)
SOLE_THICKNESS = 0.004  # m, the sole box (SimSettings.sole) from its underside up
FLAT_TILE = 0.25  # m, flat ground is built of tiles this long when its height is perturbed
PUSH_S = 0.1  # s, how long a push lasts
PUSH_RANGE = (-500.0, 500.0)  # N
MASS_ERROR_RANGE = (0.0, 0.5)  # fraction
TERRAIN_ERROR_RANGE = (0.0, 0.05)  # m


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
    sole: bool = True  # the foot's sole is a collision box between toe and heel (False: toe/heel points only)
    sole_gap: float = 0.002  # m, the sole box's underside above the toe-heel line (flat ground: toe/heel carry)
    grounded_clearance: float = 0.002  # m, a foot this close to the terrain at t=0 starts grounded
    max_time_factor: float = 1.5  # "phase": the run stops after this times the planned time (a stalled robot fails)
    settle_strides: float = 0.5  # a periodic gait is walked (and judged) this many strides past its last one

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if f.name == "sole":
                if not isinstance(val, bool):
                    raise SimulationError(f"settings.sole = {val!r} must be True or False")
                continue
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val < 0:
                raise SimulationError(f"settings.{f.name} = {val!r} must be a finite number >= 0")
        if not 0 < self.time_step <= 1e-3:
            raise SimulationError(f"settings.time_step = {self.time_step!r} must be in (0, 0.001] s")


# --------------------------------------------------------------------------- input checks
def _robot() -> Robot:
    return _cached_robot()


@lru_cache(maxsize=2)
def _cached_robot(name: str = "planar_biped") -> Robot:
    return Robot(name)


# --------------------------------------------------------------------------- terrain
def _period(terrain: Terrain) -> float | None:
    p = terrain.period()
    return None if p is None else float(p[0])


def _tread_index(terrain: Terrain, x: float) -> int:
    """Index of the tread nearest x (treads are centred at i * period; a joined terrain says)."""
    if hasattr(terrain, "tread_index"):
        return terrain.tread_index(float(x))
    p = _period(terrain)
    return 0 if p is None else math.floor(float(x) / p + 0.5)


def _heights(terrain: Terrain, x: np.ndarray, offsets: TreadOffsets | None = None) -> np.ndarray:
    """Vectorized ``terrain.height_at`` (plus the treads' height offsets, when perturbed)."""
    x = np.asarray(x, dtype=float)
    dz = np.zeros_like(x) if offsets is None else offsets.at(x)
    if isinstance(terrain, Flat):
        return dz
    if isinstance(terrain, Stairs):
        return np.floor((x + terrain.run / 2) / terrain.run) * terrain.rise + dz
    if isinstance(terrain, Piles):
        i = np.round(x / terrain.pitch)
        return np.where(np.abs(x - i * terrain.pitch) <= terrain.length / 2, dz, -terrain.height)
    return np.vectorize(terrain.height_at)(x) + dz


@dataclass(frozen=True)
class TreadOffsets:
    """Height offset of every built tread (pile, or flat tile): tread ``i`` is centred at i * pitch."""

    pitch: float
    i0: int  # index of dz[0]
    dz: np.ndarray

    def index(self, x) -> np.ndarray:
        return np.floor(np.asarray(x, dtype=float) / self.pitch + 0.5).astype(int)

    def at(self, x) -> np.ndarray:
        k = np.clip(self.index(x) - self.i0, 0, len(self.dz) - 1)
        return self.dz[k]


@dataclass(frozen=True)
class Perturbation:
    """Robustness conditions of one run (all off by default).

    ``push_n``: a horizontal force (N, either sign) on the torso at its base-frame origin for
    ``PUSH_S`` s, starting at the middle of stride 2's longest single-support step (plan time);
    ``mass_error``: every link's mass (and so its rotational inertia) scaled by 1 + s * fraction,
    the sign s = +-1 drawn per link from ``seed``; ``terrain_error_m``: every tread (pile, or
    ``FLAT_TILE`` tile of flat ground) raised by a value drawn uniformly in +- that many metres
    from ``seed``.  The controller is not told: it tracks the nominal plan."""

    push_n: float = 0.0
    mass_error: float = 0.0
    terrain_error_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("push_n", PUSH_RANGE), ("mass_error", MASS_ERROR_RANGE),
                               ("terrain_error_m", TERRAIN_ERROR_RANGE)):
            val = getattr(self, name)
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not lo <= val <= hi:
                raise SimulationError(f"perturbation.{name} = {val!r} must be a number in [{lo:g}, {hi:g}]")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise SimulationError(f"perturbation.seed = {self.seed!r} must be an integer >= 0")

    @property
    def active(self) -> bool:
        return bool(self.push_n or self.mass_error or self.terrain_error_m)

    def rng(self, what: str) -> np.random.Generator:
        """A generator per perturbation kind, so one option's draws do not move another's."""
        return np.random.default_rng([self.seed, {"mass": 1, "terrain": 2}[what]])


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
