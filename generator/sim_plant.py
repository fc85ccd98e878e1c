"""The Drake diagram of one closed-loop run and its time-stepping.

A discrete ``MultibodyPlant`` (point contact, the toe/heel spheres and, by default, a sole box
between them a little above the toe-heel line as the robot's collision geometry) on terrain boxes, PD actuators on the six joints fed by the chosen
controller (``generator.control``), an optional push (a generalized force on ``base_x``, i.e. a
horizontal force at the base-frame origin) and per-run link masses, and a per-step record
of state, applied torque, contacts and the reference instant that stops the run at a fall.

Speed (the simulation is most of a nightly's wall time): the phase controller's reference is a
state output port (read in C++), and the record runs inside its update, so a step makes one
Python call; the time-indexed controllers are C++ sources and a monitor records.
"""

from __future__ import annotations

import time

import numpy as np
from gaitlib.generator.control import TIME_INDEXED, PhaseReference, PhaseSettings, Plan, read_contacts
from gaitlib.generator.sim_model import PUSH_S, SIDES, SOLE_THICKNESS, Gains, Perturbation, SimSettings, _leg_chain


class Sim:
    """Plant + scene graph + terrain + controller (+ push), built once, run once."""

    def __init__(self, robot, boxes, settings: SimSettings, gains: Gains, controller: str, plan: Plan,
                 phase: PhaseSettings, perturbation: Perturbation, push_time: float | None):
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ContactModel, DiscreteContactApproximation
        from pydrake.systems.framework import DiagramBuilder

        self.robot, self.settings, self.plan, self.perturbation = robot, settings, plan, perturbation
        self.boxes = boxes
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, settings.time_step)
        plant.set_contact_model(ContactModel.kPoint)
        plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
        self.plant, self.scene_graph = plant, scene_graph
        self._add_robot_and_terrain()
        self._add_actuators(gains)
        plant.Finalize()
        self.pos = [plant.GetJointByName(n).position_start() for n in robot.q_names]
        self.vel = [plant.num_positions() + plant.GetJointByName(n).velocity_start() for n in robot.q_names]
        self.controller = None
        self._add_controller(builder, controller, gains, phase)
        if push_time is not None and perturbation.push_n:
            self._add_push(builder, push_time, perturbation.push_n)
        self.diagram = builder.Build()

    def _add_robot_and_terrain(self) -> None:
        from pydrake.geometry import Box, ProximityProperties, RoleAssign
        from pydrake.math import RigidTransform
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import CoulombFriction

        plant, robot, scene_graph = self.plant, self.robot, self.scene_graph
        (self.model,) = Parser(plant).AddModels(robot.cfg["urdf_path"])
        mu = float(robot.cfg["friction"])
        friction = CoulombFriction(mu, mu)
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
        self.side_of = {b: SIDES.index(who[0]) for b, who in self.point_of_body.items()}
        self.sole_of = self._add_soles(friction) if self.settings.sole else {}

    def _add_soles(self, friction) -> dict[int, int]:
        """A sole box on each foot, from heel to toe, its underside ``sole_gap`` above the toe-heel
        line: on level ground the toe/heel carry the foot as before; across a tread or tile edge the
        foot rests on the edge as a real sole would.  Returns foot body index -> side index."""
        from pydrake.geometry import Box
        from pydrake.math import RigidTransform

        plant, robot, gap = self.plant, self.robot, self.settings.sole_gap
        by_child = {j.child: j for j in robot.joints}
        out = {}
        for si, side in enumerate(SIDES):
            foot = plant.GetBodyByName(_leg_chain(robot, side)[2])
            (tx, tz), (hx, hz) = (by_child[f].origin for f in robot.contact_frames[side])
            z = min(tz, hz) + gap + SOLE_THICKNESS / 2
            X = RigidTransform([(tx + hx) / 2, 0.0, z])
            plant.RegisterCollisionGeometry(foot, X, Box(abs(tx - hx), 0.05, SOLE_THICKNESS), f"{side}_sole", friction)
            out[int(foot.index())] = si
        return out

    def _add_actuators(self, gains: Gains) -> None:
        """PD on every actuator (gains by joint kind), effort limit = rated torque."""
        from pydrake.multibody.tree import PdControllerGains

        plant, robot = self.plant, self.robot
        self.act_joints = []
        for a in plant.GetJointActuatorIndices():  # (the per-model overload is empty before Finalize)
            act = plant.get_joint_actuator(a)
            if act.model_instance() != self.model:
                continue
            jname = act.joint().name()
            self.act_joints.append(jname)
            act.set_effort_limit(float(robot.u_max[robot.u_names.index(jname)]))
            kp, kd = gains.for_joint(jname)
            if kp > 0 or kd > 0:
                act.set_controller_gains(PdControllerGains(p=kp, d=kd))

    def _add_controller(self, builder, controller: str, gains: Gains, phase: PhaseSettings) -> None:
        """The reference: desired [q; v] of the actuated joints (actuator order) and feed-forward u."""
        from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial

        plant, robot, p, model = self.plant, self.robot, self.plan, self.model
        jq = [robot.q_index(n) for n in self.act_joints]
        ju = [robot.u_names.index(n) for n in self.act_joints]
        desired, actuation = plant.get_desired_state_input_port(model), plant.get_actuation_input_port(model)
        if controller in TIME_INDEXED:
            make = PiecewisePolynomial.ZeroOrderHold if gains.hold == "zoh" else PiecewisePolynomial.FirstOrderHold
            src = builder.AddSystem(TrajectorySource(make(p.t, np.hstack([p.q[:, jq], p.v[:, jq]]).T)))
            builder.Connect(src.get_output_port(), desired)
            if controller == "pd+ff":
                ff = builder.AddSystem(TrajectorySource(make(p.t, p.u[:, ju].T)))
            else:
                ff = builder.AddSystem(ConstantVectorSource(np.zeros(len(ju))))
            builder.Connect(ff.get_output_port(), actuation)
            return
        ctrl = builder.AddSystem(PhaseReference(p, robot, jq, ju, self.pos, self.vel, self.side_of, phase,
                                                 self.settings.time_step, gains.hold, self.sole_of))
        split = builder.AddSystem(Demultiplexer([2 * len(jq), len(ju)]))
        builder.Connect(plant.get_state_output_port(), ctrl.state_in)
        builder.Connect(plant.get_contact_results_output_port(), ctrl.contact_in)
        builder.Connect(ctrl.reference_out, split.get_input_port())
        builder.Connect(split.get_output_port(0), desired)
        builder.Connect(split.get_output_port(1), actuation)
        self.controller = ctrl

    def _add_push(self, builder, t0: float, force: float) -> None:
        from pydrake.systems.primitives import TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial

        plant = self.plant
        nv = plant.num_velocities()
        k = plant.GetJointByName("base_x").velocity_start()
        vals = np.zeros((nv, 4))
        vals[k, 1] = force
        breaks = [0.0, t0, t0 + PUSH_S, t0 + PUSH_S + 1.0]
        if t0 <= 0:
            raise ValueError("push time must be > 0")
        src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, vals)))
        builder.Connect(src.get_output_port(), plant.get_applied_generalized_force_input_port())

    def _set_masses(self, pc) -> dict[str, float]:
        """Every link's mass scaled by 1 +- mass_error (sign per link, seeded); the factors by link."""
        f = self.perturbation.mass_error
        if not f:
            return {}
        plant, rng = self.plant, self.perturbation.rng("mass")
        out = {}
        for bi in plant.GetBodyIndices(self.model):
            body = plant.get_body(bi)
            m = body.default_mass()
            s = float(rng.choice([-1.0, 1.0]))
            if m > 0:
                body.SetMass(pc, m * (1.0 + s * f))
                out[body.name()] = 1.0 + s * f
        return out

    def run(self, q0: np.ndarray, v0: np.ndarray, t_end: float, t_stop: float):
        """Simulate from (q0, v0) until t_end, a fall, or (phase) the reference reaching t_stop:
        logs, stop reason ("" unless a fall), stop time, wall time of the stepping."""
        from pydrake.systems.analysis import Simulator
        from pydrake.systems.framework import EventStatus

        plant, diagram, ctrl = self.plant, self.diagram, self.controller
        simulator = Simulator(diagram)
        root = simulator.get_mutable_context()
        pc = plant.GetMyMutableContextFromRoot(root)
        x0 = np.zeros(plant.num_multibody_states())
        x0[self.pos], x0[self.vel] = q0, v0
        plant.SetPositionsAndVelocities(pc, x0)
        self.mass_factors = self._set_masses(pc)
        logs, state, record = self._recorder(pc, t_stop)
        contact_port = plant.get_contact_results_output_port()

        def sample() -> str:
            """Record the plant as it is now (what the controller's update reads at this instant)."""
            t = root.get_time()
            tau = t if ctrl is None else ctrl.GetMyContextFromRoot(root).get_discrete_state(0).GetAtIndex(0)
            return record(t, plant.GetPositionsAndVelocities(pc), tau, read_contacts(contact_port.Eval(pc), self.side_of, self.sole_of)[0])

        if ctrl is None:  # time-indexed: a monitor after every step
            simulator.set_monitor(lambda ctx: EventStatus.ReachedTermination(diagram, why)
                                  if (why := sample()) else EventStatus.Succeeded())
        else:  # the controller's update records every step's end: one Python call per step
            ctrl.on_step = record
        w0 = time.perf_counter()
        simulator.Initialize()
        if ctrl is not None:
            sample()  # the initial instant (a monitor's call in Initialize)
        if not state["reason"] and not state["done"]:
            simulator.AdvanceTo(t_end)
        sim_wall = time.perf_counter() - w0
        if ctrl is not None:
            ctrl.on_step = None
        for key in ("t", "q", "v", "u", "tau"):
            logs[key] = np.asarray(logs[key])
        logs["contacts"] = np.asarray(logs["contacts"], dtype=float).reshape(-1, 6)  # t, side, x, z, |n_z|, f_n
        p = self.plan
        logs.update(t_plan=p.t, q_plan=p.q, u_plan=p.u, q_names=list(self.robot.q_names),
                    u_names=list(self.robot.u_names))
        return logs, state["reason"], state["time"], sim_wall

    def _recorder(self, pc, t_stop: float):
        """The per-step record (logging and fall checks) and what it fills: ``record(t, x, tau,
        contact_rows)`` returns why the run stops there ("" to go on)."""
        plant, robot, st = self.plant, self.robot, self.settings
        act_port = plant.get_net_actuation_output_port()
        act_start = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).input_start()
                     for a in plant.GetJointActuatorIndices()}
        u_cols = [act_start[n] for n in robot.u_names]
        bodies = [plant.GetBodyByName(f) for s in SIDES for f in robot.contact_frames[s]]
        i_pitch, i_z = robot.q_index("base_pitch"), robot.q_index("base_z")
        logs = {"t": [], "q": [], "v": [], "u": [], "tau": [], "contacts": []}
        state = {"reason": "", "time": None, "done": False}
        phase = self.controller is not None
        pos, vel, contacts = self.pos, self.vel, logs["contacts"]

        def record(t: float, x: np.ndarray, tau: float, rows) -> str:
            q = x[pos]
            logs["t"].append(t)
            logs["q"].append(q)
            logs["v"].append(x[vel])
            logs["u"].append(act_port.Eval(pc)[u_cols])
            logs["tau"].append(tau)
            for row in rows:
                contacts.append((t, *row))
            low = min(plant.EvalBodyPoseInWorld(pc, b).translation()[2] for b in bodies)
            why = _fall(q[i_pitch], q[i_z] - low, t, st)
            if why:
                state["reason"], state["time"] = why, t
                return why
            if phase and tau >= t_stop - 1e-9:
                state["done"] = True
                return "the reference reached the end of the run"
            return ""

        return logs, state, record


def _fall(pitch: float, hip: float, t: float, st: SimSettings) -> str:
    """Why the robot has fallen at this instant ("" when it has not)."""
    if abs(pitch) > st.max_pitch:
        return f"torso pitch {pitch:+.3f} rad left the bound +-{st.max_pitch:g} rad at t={t:.3f} s (fall)"
    if hip < st.min_hip_height:
        return (f"torso height {hip:.3f} m above the lowest foot fell below {st.min_hip_height:g} m "
                f"at t={t:.3f} s (fall)")
    return ""
