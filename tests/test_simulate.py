"""Closed-loop validation (generator/simulate.py): the checks can pass, and they can fail."""

import math
from dataclasses import replace

import numpy as np
import pytest
from gaitlib.generator.control import CONTROLLERS
from gaitlib.generator.robot import Robot
from gaitlib.generator.sim_eval import SimReport, plot_tracking
from gaitlib.generator.sim_model import Gains, Perturbation, SimSettings, link_poses
from gaitlib.generator.simulate import simulate, standing_samples, terrain_boxes
from gaitlib.generator.terrain import Flat, Piles, Stairs

ZERO = Gains(hip_kp=0, hip_kd=0, knee_kp=0, knee_kd=0, ankle_kp=0, ankle_kd=0)


@pytest.fixture(scope="module")
def robot():
    return Robot()


@pytest.fixture(scope="module")
def stand(robot):
    return standing_samples(knee=0.5, duration=2.0, robot=robot)


def test_standing_pose_is_flat_footed_ik(robot, stand):
    q = stand["q"][0]
    pts = np.array(robot.f_points(q)).reshape(-1, 2)
    np.testing.assert_allclose(pts[:, 1], 0.0, atol=1e-12)  # all four sole points on the ground
    assert q[robot.q_index("left_knee")] == pytest.approx(0.5)
    # The static feed-forward balances gravity with the feet's normal forces; within the rated torque.
    assert np.all(np.abs(stand["u"]) < robot.u_max)
    # The numpy kinematics used by the checks agree with the CasADi model.
    poses = link_poses(robot, stand["q"][:1])
    for k, frame in enumerate(robot.sx_points):
        assert poses[frame][0][0] == pytest.approx(pts[k, 0], abs=1e-12)
        assert poses[frame][1][0] == pytest.approx(pts[k, 1], abs=1e-12)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_standing_still_stays_up(robot, stand, controller):
    r = simulate(stand, Flat(), (0.0, 0.0), strides=1, controller=controller)
    assert r.success, r.failure_reason
    assert r.failure_reason == ""
    assert r.strides_completed == 1
    assert r.sim_time_s == pytest.approx(2.0, abs=2e-3)
    assert abs(r.distance_m) < 0.01 and r.planned_distance_m == 0.0
    assert r.touchdowns == []  # both feet grounded from the start
    assert r.peak_torque_nm <= robot.u_max.max() + 1e-9
    assert max(r.tracking_max_rad.values()) < (0.01 if controller == "pd+ff" else 0.05)
    assert r.min_hip_height_m > 0.7
    d = r.to_dict()
    assert "logs" not in d and d["success"] is True and set(d["tracking_rms_rad"]) == set(robot.u_names)
    assert r.wall_time_s > 0  # measured (speed lives in the benchmarks, not in a timed test)


def test_zero_gains_fall(stand):
    r = simulate(stand, Flat(), (0.0, 0.0), strides=1, controller="pd", gains=ZERO)
    assert not r.success
    assert "fall" in r.failure_reason and "torso" in r.failure_reason
    assert r.strides_completed == 0
    assert r.sim_time_s < 2.0  # the run stops at the fall
    assert r.peak_torque_nm == 0.0


def test_zero_feedforward_without_feedback_falls(robot):
    """Feed-forward alone (gains zero) with the torques zeroed cannot hold the pose either."""
    s = standing_samples(knee=0.5, duration=2.0, robot=robot)
    s["u"] = np.zeros_like(s["u"])
    r = simulate(s, Flat(), (0.0, 0.0), strides=1, controller="pd+ff", gains=ZERO)
    assert not r.success and "fall" in r.failure_reason


def test_standing_on_a_pile_and_a_stair(robot):
    piles, stairs = Piles(length=0.25, gap=0.11), Stairs(rise=0.03, run=0.22)
    on_pile = standing_samples(x=3 * piles.pitch, z=0.0, duration=0.5, robot=robot)
    on_step = standing_samples(x=2 * stairs.run, z=2 * stairs.rise, duration=0.5, robot=robot)
    for s, terrain in ((on_pile, piles), (on_step, stairs)):
        r = simulate(s, terrain, (0.0, 0.0), strides=1)
        assert r.success, r.failure_reason


def test_touchdown_in_a_gap_is_detected(robot):
    """Feet 1 cm above the pile tops but over a 30 cm gap: they land on the gap floor."""
    piles = Piles(length=0.25, gap=0.3, height=0.3)
    s = standing_samples(x=piles.pitch / 2, z=0.01, duration=1.0, robot=robot)
    r = simulate(s, piles, (0.0, 0.0), strides=1)
    assert not r.success
    assert "outside every pile" in r.failure_reason
    bad = [d for d in r.touchdowns if not d["ok"]]
    assert bad and bad[0]["z"] == pytest.approx(-0.3, abs=0.01)
    assert piles.length / 2 < bad[0]["x"] < piles.pitch - piles.length / 2


def test_foot_straddling_a_gap_is_detected(robot):
    """Over the centre of an 11 cm gap the 14 cm foot lands on both pile edges: an overhang."""
    piles = Piles(length=0.25, gap=0.11)
    s = standing_samples(x=piles.pitch / 2, z=0.01, duration=0.5, robot=robot)
    r = simulate(s, piles, (0.0, 0.0), strides=1)
    assert not r.success and "overhangs pile" in r.failure_reason


def test_drop_onto_flat_ground_is_a_good_touchdown(robot):
    s = standing_samples(z=0.02, duration=0.5, robot=robot)
    r = simulate(s, Flat(), (0.0, 0.0), strides=1)
    assert r.success, r.failure_reason
    assert {d["side"] for d in r.touchdowns} == {"left", "right"} and all(d["ok"] for d in r.touchdowns)


def test_touchdown_off_the_planned_tread_is_detected(robot):
    """The foot lands well on tread 0, but the plan put it on tread 1."""
    stairs = Stairs(rise=0.03, run=0.22)
    s = standing_samples(x=0.0, z=0.02, duration=0.5, robot=robot)
    fh = np.array([[0.0, 0.0], [0.22, 0.03], [0.44, 0.06]])
    r = simulate(s, stairs, (0.44, 0.06), strides=1, footholds=fh, stance=["right", "left", "right"])
    assert not r.success and "planned tread 1" in r.failure_reason
    assert r.touchdowns_planned == 2


def test_level_stairs_foot_across_a_seam_is_a_good_touchdown(robot):
    """On a level staircase a foot across the seam between two treads stands on level ground,
    and landing a tread away from the planned one is no failure either."""
    s = standing_samples(x=0.11, z=0.03, duration=0.5, robot=robot)
    r = simulate(s, Stairs(rise=0.0, run=0.22), (0.0, 0.0), strides=1)
    assert r.success, r.failure_reason
    assert all(d["ok"] for d in r.touchdowns) and r.touchdowns
    r = simulate(s, Stairs(rise=0.02, run=0.22), (0.0, 0.0), strides=1)
    assert not r.success and ("overhangs tread" in r.failure_reason or "edge" in r.failure_reason), r.failure_reason
    on0 = standing_samples(x=0.0, z=0.02, duration=0.5, robot=robot)
    fh = np.array([[0.22, 0.0], [0.44, 0.0], [0.66, 0.0]])
    r = simulate(on0, Stairs(rise=0.0, run=0.22), (0.44, 0.0), strides=1, footholds=fh, stance=["right", "left", "right"])
    assert r.success, r.failure_reason


def test_terrain_has_enough_treads():
    stairs = terrain_boxes(Stairs(rise=-0.03, run=0.22), 0.0, 1.0)
    assert len(stairs) >= 10
    tops = [b[2] for b in stairs]
    assert all(np.diff(tops) < 0)  # stairs down
    piles = Piles(length=0.25, gap=0.11)
    boxes = terrain_boxes(piles, 0.0, 3.0)
    assert len(boxes) - 1 >= 10  # piles + the gap floor
    assert boxes[-1][2] == pytest.approx(-piles.height)
    assert all(b[1] - b[0] == pytest.approx(0.25) for b in boxes[:-1])
    assert len(terrain_boxes(Flat(), 0, 1)) == 1


def test_repeated_strides_shift_the_base(robot):
    """Strides are the gait repeated with the base shifted: a 'walk' of a standing pose in place."""
    s = standing_samples(duration=0.3, robot=robot)
    r = simulate(s, Flat(), (0.0, 0.0), strides=3)
    assert r.success and r.strides_completed == 3
    assert r.sim_time_s == pytest.approx(0.9, abs=2e-3)
    tp, qp = r.logs["t_plan"], r.logs["q_plan"]
    assert np.all(np.diff(tp) > 0) and qp.shape == (len(tp), robot.nq)


def test_plot_tracking_writes_figures(tmp_path, robot):
    s = standing_samples(duration=0.3, robot=robot)
    r = simulate(s, Flat(), (0.0, 0.0), strides=1)
    paths = plot_tracking(r, tmp_path)
    files = [p for ps in paths.values() for p in ps]
    assert len(files) == 4 and all(p.exists() and p.stat().st_size > 1000 for p in files)
    assert {p.suffix for p in files} == {".png", ".svg"}


# ----------------------------------------------------------------------------- bad inputs
def _bad(stand, **changes):
    s = {k: np.array(v, copy=True) if isinstance(v, np.ndarray) else v for k, v in stand.items()}
    args = {"terrain": Flat(), "stride": (0.0, 0.0), "strides": 1, "controller": "pd+ff"}
    for k, v in changes.items():
        if k in ("t", "q", "v", "u"):
            s[k] = v(s[k]) if callable(v) else v
        else:
            args[k] = v
    return s, args


@pytest.mark.parametrize(
    "change, words",
    [
        ({"q": lambda a: a[:, :8]}, ["samples['q']", "(", "9)"]),
        ({"u": lambda a: a[:, :5]}, ["samples['u']", "6)"]),
        ({"v": lambda a: a[:-1]}, ["samples['v']", "expected"]),
        ({"t": lambda a: a.reshape(-1, 1)}, ["samples['t']", "expected"]),
        ({"q": lambda a: np.where(np.arange(a.size).reshape(a.shape) == 5, np.nan, a)}, ["samples['q']", "NaN"]),
        ({"t": lambda a: a[::-1]}, ["samples['t']", "non-decreasing"]),
        ({"controller": "lqr"}, ["controller", "'pd'", "'pd+ff'"]),
        ({"strides": 0}, ["strides", "[1, 1000]"]),
        ({"strides": 2.5}, ["strides", "integer"]),
        ({"stride": (math.nan, 0.0)}, ["stride", "finite"]),
        ({"terrain": "mars"}, ["terrain", "Flat, Stairs, Piles, Joined or Chain"]),
        ({"terrain": {"kind": "lava"}}, ["terrain", "kind"]),
        ({"gains": {"kp": 1}}, ["gains", "Gains"]),
        ({"footholds": np.zeros((3, 2))}, ["footholds", "stance"]),
        ({"footholds": np.zeros((3, 2)), "stance": ["left", "up", "left"]}, ["stance", "'left'", "'right'"]),
    ],
)
def test_bad_inputs_name_the_field(stand, change, words):
    s, args = _bad(stand, **change)
    with pytest.raises(ValueError) as e:
        simulate(s, **args)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_missing_key_and_bad_gains_and_settings(stand):
    s = {k: v for k, v in stand.items() if k != "u"}
    with pytest.raises(ValueError, match=r"samples\['u'\] is missing.*t, q, v, u"):
        simulate(s, Flat(), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"gains.knee_kp = -1.*>= 0"):
        Gains(knee_kp=-1)
    with pytest.raises(ValueError, match=r"gains.hold = 'cubic'.*'linear', 'zoh'"):
        Gains(hold="cubic")
    with pytest.raises(ValueError, match=r"settings.time_step .*\(0, 0.001\]"):
        SimSettings(time_step=0.01)


def test_repeating_needs_a_periodic_gait_and_its_stride(robot):
    s = standing_samples(duration=0.3, robot=robot)
    with pytest.raises(ValueError, match=r"stride\[0\] = 0.5 m does not match the gait's base_x shift"):
        simulate(s, Flat(), (0.5, 0.0), strides=2)
    s["q"][-1, robot.q_index("left_knee")] += 0.3
    with pytest.raises(ValueError, match=r"samples\['q'\] is not periodic: left_knee"):
        simulate(s, Flat(), (0.0, 0.0), strides=2)


def test_report_type(stand):
    r = simulate(stand, Flat(), (0.0, 0.0), strides=1, gains=Gains(hold="zoh"))
    assert isinstance(r, SimReport) and r.success and r.gains["hold"] == "zoh"


# ----------------------------------------------------------------------------- a real gait (slow)
@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_solved_flat_gait_walks_five_strides(robot, controller, tmp_path):
    """The paper's claim on flat ground: the solved gait walks under joint PD (plain, with the
    planned torque, and indexed by phase) for 5 strides, every touchdown on its planned foothold."""
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.spec import experiment

    result, samples = _flat_gait(solve_gait, experiment)
    r = simulate(samples, result.spec.terrain, result.stride, strides=5, controller=controller,
                 footholds=result.footholds, stance=result.stance)
    assert r.success, r.failure_reason
    assert r.strides_completed == 5 and r.touchdowns_planned == 10
    assert len([d for d in r.touchdowns if d["ok"]]) >= 10
    assert r.distance_m == pytest.approx(r.planned_distance_m, rel=0.15)
    assert r.peak_torque_nm <= robot.u_max.max() + 1e-9
    assert max(r.tracking_max_rad.values()) < (0.15 if controller == "pd" else 0.05)
    assert r.wall_time_s > 0  # measured (speed lives in the benchmarks, not in a timed test)
    plot_tracking(r, tmp_path)


_FLAT = {}


def _flat_gait(solve_gait, experiment):
    if "gait" not in _FLAT:
        result, samples = solve_gait(experiment("flat"))
        assert result.status == "solved", result.reason
        _FLAT["gait"] = (result, samples)
    return _FLAT["gait"]


# ----------------------------------------------------------------------------- a real (coarse) gait
@pytest.mark.parametrize("controller", ["phase", "pd+ff"])
def test_small_solved_gait_walks_and_scrambled_falls(small_flat, controller):
    """The coarse flat gait walks; scrambled in time it does not, and is never counted as walking."""
    from gaitlib.generator.simulate import simulate_result

    result, samples = small_flat
    rep = simulate_result(result, samples, strides=3, controller=controller)
    assert rep.success, rep.failure_reason
    assert abs(rep.distance_m - rep.planned_distance_m) < 0.1
    assert rep.touchdowns_planned == 6 and sum(d["ok"] for d in rep.touchdowns) >= 6
    rng = np.random.default_rng(0)
    order = np.r_[0, 1 + rng.permutation(len(samples.t) - 2), len(samples.t) - 1]
    scrambled = replace(samples, q=samples.q[order], v=samples.v[order], u=samples.u[order])
    bad = simulate_result(result, scrambled, strides=3, controller=controller)
    assert not bad.success and bad.failure_reason
    assert result.simulation["success"] is False  # what the library would store


# ----------------------------------------------------------------------------- robustness options
def _standing(robot, **kw):
    return simulate(standing_samples(duration=0.6, robot=robot), Flat(), (0.0, 0.0), strides=2, **kw)


def test_a_large_push_makes_the_robot_fall_and_a_small_one_moves_it(robot):
    nominal = _standing(robot)
    assert nominal.success, nominal.failure_reason
    small = _standing(robot, perturbation=Perturbation(push_n=20.0))
    assert small.success, small.failure_reason
    assert small.perturbation["push_time_s"] == pytest.approx(0.9)  # mid-stance of stride 2 (stride's middle)
    ix = robot.q_index("base_x")
    k = np.searchsorted(small.logs["t"], 1.0)
    assert small.logs["q"][k, ix] > nominal.logs["q"][k, ix] + 1e-4  # pushed forward
    for push in (400.0, -400.0):
        big = _standing(robot, perturbation=Perturbation(push_n=push))
        assert not big.success and big.failure_reason
        assert big.sim_time_s > 0.9  # it stood until the push


def test_mass_and_terrain_errors_change_the_simulation(robot):
    nominal = _standing(robot)
    heavy = _standing(robot, perturbation=Perturbation(mass_error=0.2, seed=3))
    factors = heavy.perturbation["mass_factors"]
    assert factors and set(np.round(list(factors.values()), 6)) <= {0.8, 1.2}
    assert not np.allclose(heavy.logs["u"][-1], nominal.logs["u"][-1], atol=0.05)  # other torques hold it
    assert heavy.perturbation["mass_factors"] == _standing(robot, perturbation=Perturbation(mass_error=0.2, seed=3)
                                                           ).perturbation["mass_factors"]  # seeded
    bumpy = _standing(robot, perturbation=Perturbation(terrain_error_m=0.005, seed=1))
    assert not np.allclose(bumpy.logs["q"][-1], nominal.logs["q"][-1], atol=1e-4)


def test_terrain_error_moves_every_tread(robot):
    from gaitlib.generator.simulate import _perturbed_boxes

    stairs = Stairs(rise=0.03, run=0.22)
    nominal = terrain_boxes(stairs, 0.0, 2.0)
    boxes, offsets = _perturbed_boxes(stairs, 0.0, 2.0, 0.005, Perturbation(seed=4).rng("terrain"))
    dz = np.array([b[2] - n[2] for b, n in zip(boxes, nominal)])
    assert len(boxes) == len(nominal) and np.all(np.abs(dz) <= 0.005) and np.std(dz) > 1e-4
    assert offsets.at(np.array([nominal[3][0] + 0.01]))[0] == pytest.approx(dz[3])


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"push_n": 600.0}, ["perturbation.push_n", "[-500, 500]"]),
        ({"mass_error": -0.1}, ["perturbation.mass_error", "[0, 0.5]"]),
        ({"terrain_error_m": 0.2}, ["perturbation.terrain_error_m", "[0, 0.05]"]),
        ({"seed": -1}, ["perturbation.seed", ">= 0"]),
    ],
)
def test_bad_perturbations_name_the_field(kw, words):
    with pytest.raises(ValueError) as e:
        Perturbation(**kw)
    for w in words:
        assert w in str(e.value)


def test_push_needs_a_second_stride(stand):
    with pytest.raises(ValueError, match=r"push needs strides >= 2"):
        simulate(stand, Flat(), (0.0, 0.0), strides=1, perturbation=Perturbation(push_n=10.0))


def test_phase_settings_and_the_clock_variable(robot):
    from gaitlib.generator.control import PhaseSettings

    with pytest.raises(ValueError, match=r"phase.variable = 'time' is not one of \['hip', 'clock'\]"):
        PhaseSettings(variable="time")
    with pytest.raises(ValueError, match=r"phase.foothold_gain = -1.*>= 0"):
        PhaseSettings(foothold_gain=-1)
    s = standing_samples(duration=0.3, robot=robot)
    r = simulate(s, Flat(), (0.0, 0.0), strides=2, phase=PhaseSettings(variable="clock"))
    assert r.success and r.controller == "phase"
    assert np.allclose(r.logs["tau"], r.logs["t"], atol=2e-3)  # standing: the reference runs on its clock


def test_phase_run_records_every_step_from_the_initial_state(robot):
    """The phase controller's update records each step's end (one Python call per step): the log
    starts at the initial state at t = 0 and has one row per 1 ms step, as a monitor's would."""
    s = standing_samples(duration=0.3, robot=robot)
    r = simulate(s, Flat(), (0.0, 0.0), strides=1)
    t, q = r.logs["t"], r.logs["q"]
    assert t[0] == 0.0 and np.allclose(np.diff(t), r.time_step_s, atol=1e-12)
    assert np.array_equal(q[0], s["q"][0]) and np.array_equal(r.logs["v"][0], s["v"][0])
    assert len(r.logs["u"]) == len(r.logs["tau"]) == len(t)
    assert r.logs["tau"][0] == 0.0 and np.all(np.diff(r.logs["tau"]) >= 0)


def test_early_contact_lift_settings():
    from gaitlib.generator.control import PhaseSettings

    assert PhaseSettings().early_contact_m == 0.0  # off by default (BENCHMARKS: 2 of 18 failing runs rescued)
    assert PhaseSettings().conform_rad == 0.0  # the stance ankle's give: off by default (BENCHMARKS)
    with pytest.raises(ValueError, match=r"phase.conform_rad = -0.1 must be a finite number >= 0"):
        PhaseSettings(conform_rad=-0.1)
    with pytest.raises(ValueError, match=r"phase.max_lift_m = -0.01 must be a finite number >= 0"):
        PhaseSettings(max_lift_m=-0.01)


@pytest.fixture(scope="module")
def slow_flat():
    """The flat experiment at 0.3 m/s with coarse knots (5+9+5): a real solve of a few seconds."""
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.spec import EXPERIMENTS

    result, samples = solve_gait(EXPERIMENTS["flat"].with_(knots=(5, 9, 5), speed=0.3))
    assert result.status == "solved", result.reason
    return result, samples


def test_a_stalled_hip_still_drives_the_reference(slow_flat):
    """A slow gait on tiles of +-5 mm (seed 0): a tile higher under the new stance foot stops the hip
    short of the foot.  Indexed by hip progress alone (``min_rate=0``) the reference stops with it,
    every joint holds, and the robot stands until it fails as "fell behind its plan"; with the default
    ``min_rate`` the reference goes on at that fraction of the clock, the stance leg's joints carry
    the hip over the foot and the robot walks its 6 strides."""
    from gaitlib.generator.control import PhaseSettings

    result, samples = slow_flat
    bumpy = Perturbation(terrain_error_m=0.005, seed=0)
    kw = dict(strides=6, footholds=result.footholds, stance=result.stance, perturbation=bumpy)
    hip_only = simulate(samples, result.spec.terrain, result.stride, phase=PhaseSettings(min_rate=0.0), **kw)
    assert not hip_only.success and "fell behind its plan" in hip_only.failure_reason
    driven = simulate(samples, result.spec.terrain, result.stride, **kw)
    assert PhaseSettings().min_rate > 0
    assert driven.success, driven.failure_reason
    assert driven.to_dict()["phase"]["min_rate"] == PhaseSettings().min_rate  # stored with the walk
    assert driven.reference_time_s > 2 * hip_only.reference_time_s


def _tile_step_seed(robot, s, lo: float, hi: float) -> int:
    """A terrain seed whose 25 cm tile under ``hi`` is 4-5 mm above the one under ``lo``."""
    from gaitlib.generator.simulate import _perturbed_boxes

    ix = robot.q_index("base_x")
    x_lo, x_hi = s["q"][:, ix].min() - 1.0, s["q"][:, ix].max() + 1.0
    for seed in range(200):
        _, off = _perturbed_boxes(Flat(), x_lo, x_hi, 0.005, Perturbation(seed=seed).rng("terrain"))
        d_lo, d_hi = off.at(np.array([lo, hi]))
        if d_hi - d_lo > 0.004:
            return seed
    raise AssertionError("no seed gives a 4 mm tile step")


def test_a_sole_on_a_tile_edge_is_no_fall(robot):
    """Both feet land straddling the edge at x = 0.125 m between two flat tiles, the toe side 4-5 mm
    higher: with the sole modelled the foot rests on the edge (a walk goes on); with toe/heel points
    only, the sole sinks into the higher tile and the run is a fall."""
    s = standing_samples(x=0.165, z=0.005, duration=1.0, robot=robot)  # heel x 0.095 (tile 0), toe 0.235 (tile 1)
    seed = _tile_step_seed(robot, s, 0.05, 0.2)
    bumpy = Perturbation(terrain_error_m=0.005, seed=seed)
    r = simulate(s, Flat(), (0.0, 0.0), strides=1, perturbation=bumpy)
    assert r.success, r.failure_reason
    assert r.touchdowns and all(d["ok"] for d in r.touchdowns)
    points_only = simulate(s, Flat(), (0.0, 0.0), strides=1, settings=SimSettings(sole=False), perturbation=bumpy)
    assert not points_only.success and "sole touched the terrain" in points_only.failure_reason
    with pytest.raises(ValueError, match=r"settings.sole = 1 must be True or False"):
        SimSettings(sole=1)


def test_a_leg_touching_the_terrain_still_falls_with_a_sole(robot, stand):
    """The sole may rest on the terrain, a shank may not: the standing pose sunk 6 cm (the ankles
    1 cm under the ground) fails on the shank, with or without the sole modelled; sunk 3 mm (within
    the sole box's gap + clearance) only the toe/heel-points-only model fails."""
    from gaitlib.generator.sim_eval import _body_contact, _Run

    q = stand["q"][:3].copy()
    t = np.array([0.0, 1e-3, 2e-3])

    def first(sink, sole):
        qs = q.copy()
        qs[:, robot.q_index("base_z")] -= sink
        run = _Run(robot, Flat(), SimSettings(sole=sole), {"t": t}, link_poses(robot, qs), 0.005, None)
        return _body_contact(run)

    for sole in (True, False):
        hit = first(0.06, sole)
        assert hit is not None and "shank touched the terrain" in hit[1], hit
    assert first(0.003, True) is None
    hit = first(0.003, False)
    assert hit is not None and "sole touched the terrain" in hit[1]
