"""Evaluation of one closed-loop run: touchdowns against the treads, stray body contacts,
the tracking figures (:class:`SimReport`) and the tracking plots (the paper's Figs. 5-6)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gaitlib.generator.control import interp
from gaitlib.generator.sim_model import (
    SIDES,
    SimulationError,
    TreadOffsets,
    _heights,
    _leg_chain,
    _tread_index,
    link_poses,
)
from gaitlib.generator.terrain import Piles
from gaitlib.library.record import plain


@dataclass
class SimReport:
    """Figures of one closed-loop run; ``logs`` holds the time series (not in ``to_dict``)."""

    success: bool
    failure_reason: str  # "" on success
    controller: str
    strides: int  # strides commanded
    strides_completed: int  # whole strides before the first failure (all of them on success)
    sim_time_s: float  # simulated time reached
    planned_time_s: float  # strides * gait duration (the run goes on settle_strides more: SimSettings)
    distance_m: float  # base x at the end of the strides (the settle excluded) - start
    planned_distance_m: float  # strides * stride[0]
    tracking_rms_rad: dict[str, float]  # per actuated joint, simulated vs the reference tracked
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
    reference_time_s: float = 0.0  # plan time the reference reached (the clock's for "pd"/"pd+ff")
    perturbation: dict[str, Any] = field(default_factory=dict)  # push, mass, terrain errors of the run
    phase: dict[str, Any] = field(default_factory=dict)  # the "phase" controller's PhaseSettings ({} for the others)
    logs: dict[str, Any] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The figures as plain JSON-able types (``GaitResult.simulation``); logs left out."""
        d = asdict(self)
        d.pop("logs")
        return plain(d)


# --------------------------------------------------------------------------- evaluation
@dataclass
class _Run:
    """What the checks of one run read."""

    robot: Any
    terrain: Any
    settings: Any
    logs: dict
    poses: dict
    radius: float
    offsets: TreadOffsets | None


def _planned_footholds(footholds, stance, stride, strides) -> dict[str, np.ndarray]:
    if footholds is None:
        return {}
    return {side: np.array([footholds[m, 0] + k * stride[0] for k in range(-1, strides + 2)
                            for m in range(len(stance)) if stance[m] == side]) for side in SIDES}


def _touchdowns(run: _Run, planned: dict[str, np.ndarray]) -> list[dict]:
    """Touchdowns from the contact log, each checked against its tread: list of dicts."""
    robot, settings, poses = run.robot, run.settings, run.poses
    t, c = run.logs["t"], run.logs["contacts"]
    out = []
    for si, side in enumerate(SIDES):
        toe_f, heel_f = robot.contact_frames[side]
        toe_x, toe_z = poses[toe_f][0], poses[toe_f][1]
        heel_x, heel_z = poses[heel_f][0], poses[heel_f][1]
        # Grounded at t=0?
        clear0 = min(toe_z[0] - _heights(run.terrain, toe_x[:1], run.offsets)[0],
                     heel_z[0] - _heights(run.terrain, heel_x[:1], run.offsets)[0])
        last_contact = 0.0 if clear0 < settings.grounded_clearance else -np.inf
        cs = c[c[:, 1] == si]
        for tc in np.unique(cs[:, 0]):
            if tc - last_contact >= settings.min_air_time + 0.5 * settings.time_step:
                rows = cs[cs[:, 0] == tc]
                j = int(np.clip(np.searchsorted(t, tc), 0, len(t) - 1))
                out.append(_check_touchdown(run, side, tc, rows, toe_x[j], heel_x[j], planned.get(side)))
            last_contact = tc
    out.sort(key=lambda d: d["t"])
    return out


def _check_touchdown(run: _Run, side, tc, rows, toe_x, heel_x, planned) -> dict:
    terrain, settings, radius = run.terrain, run.settings, run.radius
    k = int(np.argmax(rows[:, 5]))
    xc, zc = float(rows[k, 2]), float(rows[k, 3])
    i = _tread_index(terrain, xc)
    tread = terrain.tread(i)
    z_tread = tread.z + (0.0 if run.offsets is None else float(run.offsets.at(xc)))
    s0, s1 = terrain.support(i)  # level ground around the tread (a level staircase: all of it)
    lo, hi = s0 - radius, s1 + radius
    centre = 0.5 * (toe_x + heel_x)
    d = {"t": float(tc), "side": side, "x": xc, "z": zc, "toe_x": float(toe_x), "heel_x": float(heel_x),
         "centre_x": float(centre), "tread": i, "ok": True, "why": ""}
    kind = "pile" if isinstance(terrain, Piles) else "tread"
    if float(rows[:, 4].min()) < settings.min_normal_z:
        d["ok"], d["why"] = False, (f"{side} foot struck a riser or edge at t={tc:.3f} s, x={xc:.3f} m "
                                    f"(contact normal |n_z| = {rows[:, 4].min():.2f})")
    elif not lo <= xc <= hi or abs(zc - z_tread) > settings.z_tolerance:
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


def _body_contact(run: _Run):
    """First time a leg or sole point other than toe/heel goes below the terrain: (t, message) or None.

    With the sole modelled (``SimSettings.sole``) the sole may rest on the terrain (a tread or tile
    edge under the midfoot) as its collision box does, ``sole_gap`` above the toe-heel line: a
    sole point then fails only below that box's underside by more than ``body_clearance``."""
    robot, poses, t, st = run.robot, run.poses, run.logs["t"], run.settings
    sole_clearance = st.body_clearance + (st.sole_gap if st.sole else 0.0)
    pts = []
    for side in SIDES:
        thigh, shank, foot, _ = _leg_chain(robot, side)
        toe_f, heel_f = robot.contact_frames[side]
        for a, b, name in ((thigh, shank, f"{side} thigh"), (shank, foot, f"{side} shank")):
            for s in np.linspace(0.0, 1.0, 6):
                pts.append((name, (1 - s) * poses[a][0] + s * poses[b][0], (1 - s) * poses[a][1] + s * poses[b][1]))
        for s in (0.25, 0.5, 0.75):
            pts.append((f"{side} sole", (1 - s) * poses[heel_f][0] + s * poses[toe_f][0],
                        (1 - s) * poses[heel_f][1] + s * poses[toe_f][1]))
    first = None
    for name, x, z in pts:
        clearance = sole_clearance if name.endswith("sole") else st.body_clearance
        bad = np.nonzero(z < _heights(run.terrain, x, run.offsets) - clearance)[0]
        if bad.size and (first is None or t[bad[0]] < first[0]):
            j = bad[0]
            may = "only the toe/heel and the sole's box may" if st.sole else "only the toe/heel may"
            first = (float(t[j]), f"the {name} touched the terrain at t={t[j]:.3f} s, x={x[j]:.3f} m ({may})")
    return first


def _failures(run: _Run, stop_reason, stop_time, tds, n_planned, t_plan_end) -> list[tuple[float, str]]:
    """Every reason the run failed, as (time, message), earliest first."""
    t, tau = run.logs["t"], run.logs["tau"]
    failures = []
    if stop_reason:
        failures.append((stop_time, stop_reason))
    bad_td = [d for d in tds if not d["ok"]]
    if bad_td:
        failures.append((bad_td[0]["t"], bad_td[0]["why"]))
    bc = _body_contact(run)
    if bc:
        failures.append(bc)
    t_end = float(t[-1]) if len(t) else 0.0
    if not failures and len(tau) and tau[-1] < t_plan_end - 0.02:
        failures.append((t_end, f"the robot fell behind its plan: the reference reached {tau[-1]:.3f} of "
                                f"{t_plan_end:.3f} s when the run stopped at t={t_end:.3f} s"))
    ok = sum(1 for d in tds if d["ok"])
    if not failures and n_planned is not None and ok < n_planned:
        failures.append((t_end, f"{ok} good touchdowns of the {n_planned} planned: the robot did not walk its steps"))
    return sorted(failures, key=lambda f: f[0])


def evaluate(robot, terrain, settings, gains, controller, logs, stop_reason, stop_time, T, stride, strides,
             footholds, stance, radius, offsets=None, t_stop: float | None = None) -> SimReport:
    """The report of one run: its failures (the earliest is the reason) and its figures."""
    t, q, u, tau = logs["t"], logs["q"], logs["u"], logs["tau"]
    run = _Run(robot, terrain, settings, logs, link_poses(robot, q), radius, offsets)
    tds = _touchdowns(run, _planned_footholds(footholds, stance, stride, strides))
    n_changes = None if stance is None else sum(1 for m in range(1, len(stance)) if stance[m] != stance[m - 1])
    n_planned = None if n_changes is None else strides * n_changes
    t_stop = float(logs["t_plan"][-1]) if t_stop is None else t_stop
    failures = _failures(run, stop_reason, stop_time, tds, n_planned, t_stop)
    reason = failures[0][1] if failures else ""
    # Tracking of the actuated joints against the reference tracked (the plan at tau).
    q_ref = interp(logs["t_plan"], logs["q_plan"], tau)
    logs["q_ref"] = q_ref
    logs["u_ref"] = interp(logs["t_plan"], logs["u_plan"], tau, gains.hold)
    ju = [robot.q_index(n) for n in robot.u_names]
    err = q[:, ju] - q_ref[:, ju]
    rms = np.sqrt(np.mean(err**2, axis=0)) if len(t) else np.zeros(len(ju))
    mx = np.max(np.abs(err), axis=0) if len(t) else np.zeros(len(ju))
    peak = np.max(np.abs(u), axis=0) if len(u) else np.zeros(len(ju))
    low = np.min(np.stack([run.poses[f][1] for s in SIDES for f in robot.contact_frames[s]]), axis=0)
    hip = q[:, robot.q_index("base_z")] - low
    ix = robot.q_index("base_x")
    errs = [d["foothold_error"] for d in tds if "foothold_error" in d]
    k_end = min(int(np.searchsorted(tau, strides * T - 1e-9)), len(t) - 1) if len(t) else 0  # the strides' end
    if failures:
        k = int(np.clip(np.searchsorted(t, failures[0][0]), 0, len(t) - 1)) if len(t) else 0
        completed = min(strides, math.floor(float(tau[k]) / T + 1e-9)) if len(t) else 0
    else:
        completed = strides
    return SimReport(
        success=not failures,
        failure_reason=reason,
        controller=controller,
        strides=strides,
        strides_completed=completed,
        sim_time_s=float(t[-1]) if len(t) else 0.0,
        planned_time_s=strides * T,
        distance_m=float(q[k_end, ix] - q[0, ix]) if len(t) else 0.0,
        planned_distance_m=strides * stride[0],
        tracking_rms_rad={n: float(v) for n, v in zip(robot.u_names, rms)},
        tracking_max_rad={n: float(v) for n, v in zip(robot.u_names, mx)},
        peak_torque_nm=float(peak.max()) if peak.size else 0.0,
        peak_torque_by_joint_nm={n: float(v) for n, v in zip(robot.u_names, peak)},
        max_abs_pitch_rad=float(np.max(np.abs(q[:, robot.q_index("base_pitch")]))) if len(t) else 0.0,
        min_hip_height_m=float(hip.min()) if len(t) else 0.0,
        touchdowns=tds,
        touchdowns_planned=n_planned,
        max_foothold_error_m=max(errs) if errs else None,
        wall_time_s=0.0,
        sim_wall_time_s=0.0,
        time_step_s=settings.time_step,
        gains=asdict(gains),
        terrain=terrain.to_dict(),
        reference_time_s=float(tau[-1]) if len(tau) else 0.0,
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

    if "q_ref" in logs and len(t):  # the reference as tracked (the plan at the reference instant)
        tp, keep = t, np.ones(len(t), dtype=bool)
        q_plan, u_plan = np.asarray(logs["q_ref"]), np.asarray(logs["u_ref"])
    else:
        q_plan, u_plan = np.asarray(logs["q_plan"]), np.asarray(logs["u_plan"])
    panel("inputs", "Planned inputs (solid) and applied torques in simulation (thin)",
          lambda k, n: u_plan[keep, k], lambda k, n: np.asarray(logs["u"])[:, k],
          "torque (N m)", "-", 0.7)
    panel("tracking", "Joint positions: planned (dashed) vs tracked in simulation (solid)",
          lambda k, n: q_plan[keep, q_names.index(n)],
          lambda k, n: np.asarray(logs["q"])[:, q_names.index(n)], "angle (rad)", "--", 1.0)
    return paths
