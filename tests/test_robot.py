"""The planner's CasADi model against Drake's MultibodyPlant on the same URDF."""

import numpy as np
import pytest
from gaitlib.generator.robot import Robot
from gaitlib.models.gen_urdf import URDF_PATH, build
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces


@pytest.fixture(scope="module")
def robot():
    return Robot()



def test_urdf_matches_its_generator():
    assert URDF_PATH.read_text() == build(), "run `python models/gen_urdf.py` after editing it"


def test_paper_masses(robot, plant):
    assert robot.mass == pytest.approx(13.5)
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(13.5)


@pytest.mark.parametrize("seed", range(5))
def test_dynamics_and_kinematics_match_drake(robot, plant, seed):
    rng = np.random.default_rng(seed)
    ctx = plant.CreateDefaultContext()
    q, v, vd = rng.uniform(-1, 1, (3, robot.nq))
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, v)
    M_drake = plant.CalcMassMatrix(ctx)
    np.testing.assert_allclose(np.array(robot.f_mass_matrix(q)), M_drake, atol=1e-10)
    # Drake: M vd + C v - tau_g = tau.
    tau_drake = plant.CalcInverseDynamics(ctx, vd, MultibodyForces(plant)) - plant.CalcGravityGeneralizedForces(ctx)
    np.testing.assert_allclose(np.array(robot.f_inverse_dynamics(q, v, vd)).ravel(), tau_drake, atol=1e-9)
    pts = np.array(robot.f_points(q)).reshape(-1, 2)
    for k, frame in enumerate(robot.sx_points):
        body = plant.GetBodyByName(frame)
        p = plant.EvalBodyPoseInWorld(ctx, body).translation()
        np.testing.assert_allclose(pts[k], p[[0, 2]], atol=1e-12)
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        assert np.allclose(J[1], 0.0)
    assert [plant.get_joint(plant.GetJointByName(n).index()).position_start() for n in robot.q_names] == list(
        range(robot.nq)
    )
    np.testing.assert_allclose(plant.MakeActuationMatrix(), robot.B)


def test_mirror_map(robot):
    q = np.arange(robot.nq, dtype=float)
    m = robot.mirror_q(q)
    assert list(m[:3]) == [0, 1, 2]
    assert list(m[3:6]) == list(q[6:9]) and list(m[6:9]) == list(q[3:6])
    np.testing.assert_array_equal(robot.mirror_q(m), q)
