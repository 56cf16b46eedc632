"""The arm as MuJoCo simulates it: its own integrator under a held torque (docs/design.md §9).

A :class:`MujocoPlant` steps a MuJoCo model in the controller's coordinates. Two sources:

- :meth:`MujocoPlant.from_robot`: the controller's own URDF compiled by MuJoCo, so that
  both models are one model: every body kept (no fusion), inertias from the URDF (never
  from geoms; visuals and collisions dropped, so no meshes and no contacts), no joint
  limits, damping, friction or armature beyond the controller's model's own armature,
  gravity of the controller's model. Joints the controller's model locks become fixed
  joints of the URDF at their locked value before MuJoCo compiles it. MuJoCo refuses
  some inertias that Pinocchio takes (a moving body with zero mass or with a zero
  principal inertia, as the paper's point masses have; inertias that break the triangle
  inequality or have a negative principal moment): such a link compiles with a stand-in
  inertia and then gets the URDF's exact one written into the compiled model (mass,
  centre, principal moments and axes), so M and C q̇ + G stay Pinocchio's to round-off.
- :meth:`MujocoPlant.from_mjcf`: a user's MJCF, joints matched to the controller's by name
  (``joint_map`` for renamed ones). Its damping, armature, friction loss, joint limits,
  actuator force ranges and contacts are the plant's and unknown to the controller.

**Joints.** Every controlled joint must be a hinge (revolute or continuous) or a slide
(prismatic) of the same axis. The other joints of the arm (fingers, a passive wheel) are
held: removed from the MuJoCo model with their body fixed to its parent at the held
position (the value the controller's model locks the joint at, else the MJCF's reference
position), as Pinocchio's reduced model holds them. :attr:`MujocoPlant.held_joints` says
which. Joints outside the arm's tree (objects of the scene) are left alone.

**State.** q is in Pinocchio's convention: a continuous joint is (cos θ, sin θ) for MuJoCo's
angle θ (θ = atan2(sin, cos) at reset); q̇ is MuJoCo's qvel in the controller's order.

**Torque.** Over a period τ (after the plant's limits) is held: on a joint driven by a
torque actuator (``motor``, or ``general`` with fixed gain and no bias), ctrl = τ / (gear ·
gain), and MuJoCo's ctrl range, force range and the joint's actuator force range clip it;
the applied torque is read back from ``qfrc_actuator`` and must be the one sent (an
actuator MuJoCo would not apply as such is refused). On any other controlled joint τ is
a generalised force (``qfrc_applied``). Servos (``position``, ``velocity``, ``general``
with a bias, any actuator with dynamics) are not torque inputs: they are refused, or
removed with ``replace_actuators=True``, their force range kept as the joint's limit.

**Integration.** ``substeps`` steps of MuJoCo's integrator of dt / substeps per period (RK4
for the same-URDF plant, as absmc's Pinocchio plant; the MJCF's own otherwise). Every
MuJoCo warning ends the run with an error (docs/design.md §9); MuJoCo's messages are kept
from its log file in the working directory (:mod:`absmc.plants.mujoco_log`).

**Disturbance.** d(t, q, q̇) is recorded once per sample, like
:class:`~absmc.plants.PinocchioPlant`. MuJoCo holds ``qfrc_applied`` over the four RK4
stages of a step, where the Pinocchio plant evaluates d at each stage, so d is split
(:class:`~absmc.forcing.Forcing`): viscous friction −k q̇ becomes MuJoCo joint damping
(evaluated at every stage, as in the Pinocchio plant); the time-only part is held over
each substep at its Simpson mean (d(t) + 4 d(t + h/2) + d(t + h)) / 6 over the stage times;
any other state-dependent term is evaluated at each substep's start and held over it. The
last two differ from the Pinocchio plant by O(h_s³) per substep; on the paper's arm over 2 s
at 2 substeps the two plants' closed loops agree to 2e-8 rad with the paper's disturbance
and to 4e-8 rad with a smooth state-dependent one (bit-level without a disturbance).

MuJoCo is an optional dependency (``pip install 'absmc[mujoco]'``); it is imported when a
plant is built, never by ``import absmc``.

The plant's jobs are four modules: converting the URDF (:mod:`~absmc.plants.mjcf_from_urdf`),
editing a user's MJCF (:mod:`~absmc.plants.mjcf_edit`), binding the controlled joints and
actuators (:mod:`~absmc.plants.mujoco_binding`) and, here, stepping; MuJoCo's private API is
in :mod:`~absmc.plants.mujoco_private`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from absmc.disturbances import Disturbance
from absmc.errors import (
    AbsmcError,
    ConfigurationError,
    DivergenceError,
    PlantError,
    RobotModelError,
)
from absmc.forcing import Forcing
from absmc.plants import mujoco_log, mujoco_private
from absmc.plants.base import RobotPlant
from absmc.plants.mjcf_edit import _check_finite, _MjcfEdit
from absmc.plants.mjcf_from_urdf import _urdf_for_mujoco, complete_urdf_model
from absmc.plants.mujoco_binding import (
    AXIS_TOLERANCE,
    HeldJoint,
    _check_axes,
    _index,
    _name,
    bind_actuators,
    bind_joints,
    parse_joint_map,
)
from absmc.plants.mujoco_log import MujocoWarning
from absmc.plants.pinocchio import _check_state, _checked_disturbance, _torque_limit
from absmc.robot import Robot

if TYPE_CHECKING:
    import mujoco
    from numpy.typing import ArrayLike

    from absmc.controllers.base import Controller
    from absmc.plants.compiled_loop import CompiledPeriods
    from absmc.sensors import SensorStream

__all__ = ["APPLIED_TOLERANCE", "AXIS_TOLERANCE", "MAX_SUBSTEPS", "HeldJoint", "MujocoPlant",
           "MujocoWarning", "parse_joint_map"]

_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")

#: What MuJoCo's warnings of a bad state (after which it resets the state) are about.
_BAD_STATE_WHAT = ("acceleration", "velocity", "position")

#: MuJoCo's mjMAXVAL: a control above it (or not finite) makes MuJoCo zero every control.
_MJ_MAXVAL = 1e10

#: Largest difference between the torque MuJoCo applied through an actuator and the one
#: absmc sent, relative to |τ| + 1 N·m (round-off of gear · gain · ctrl is ~1e-15).
APPLIED_TOLERANCE = 1e-9

#: Most MuJoCo steps per control period (a smaller MJCF time step is refused).
MAX_SUBSTEPS = 10_000


def _mujoco():
    """The mujoco module, or the ConfigurationError that says how to install it."""
    try:
        import mujoco
    except ImportError:
        raise ConfigurationError("MuJoCo plants need the mujoco package: "
                                 "pip install 'absmc[mujoco]'") from None
    return mujoco


class MujocoPlant(RobotPlant):
    """A MuJoCo model stepped by MuJoCo's integrator under a held torque.

    Build one with :meth:`from_robot` or :meth:`from_mjcf`; the constructor takes a compiled
    model whose arm joints are exactly the controller's.

    Args:
        model: The compiled ``mujoco.MjModel``; the plant owns it (it sets its time step,
            integrator and joint damping).
        robot: The controller's model: names, coordinates and sizes of the controlled joints.
        dt: Control period h in [s].
        joint_map: {controller joint: MuJoCo joint} for joints named differently.
        disturbance: d(t, q, q̇) acting on the arm [N·m], or ``None``.
        substeps: MuJoCo steps per control period (time step dt / substeps).
        integrator: ``"RK4"``, ``"Euler"``, ``"implicit"``, ``"implicitfast"``, or ``None`` for
            the model's own.
        velocity_bound: |q̇_i| above this [rad/s] counts as divergence.
        torque_range: (lower, upper) limits (nv,) [N·m] of τ on joints without a torque
            actuator (an actuator's limits are its own); unlimited by default.
        held_joints: The arm joints removed from the model and held, for the record.
        notes: One-line facts about how the model was built, for the run's report.

    Raises:
        ConfigurationError: Invalid dt, substeps, bound or integrator, or an actuator on a
            controlled joint that is not a torque input.
        RobotModelError: A controlled joint is missing, of another kind or axis.
    """

    def __init__(self, model: mujoco.MjModel, robot: Robot, dt: float, *,
                 joint_map: Mapping[str, str] | None = None,
                 disturbance: Disturbance | None = None, substeps: int = 4,
                 integrator: str | None = "RK4", velocity_bound: float = 1e3,
                 torque_range: tuple[np.ndarray, np.ndarray] | None = None,
                 held_joints: Mapping[str, HeldJoint] | None = None,
                 notes: tuple[str, ...] = ()) -> None:
        mujoco = _mujoco()
        _check_options(dt, substeps, velocity_bound, integrator)
        self._mj = mujoco
        self.model = model
        self.data = mujoco_log.compiled(mujoco.MjData, model)
        self._hook = mujoco_private.log_hook()  # MuJoCo's messages kept from the working dir
        self.robot = robot
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.velocity_bound = float(velocity_bound)
        self.joint_names = robot.dof_joint_names
        self.disturbance_model = disturbance
        #: The arm joints that MuJoCo's model does not move, {MuJoCo name: HeldJoint}.
        self.held_joints: dict[str, HeldJoint] = dict(held_joints or {})
        #: How the model was built (held joints, removed actuators, inertias written).
        self.notes: tuple[str, ...] = tuple(notes)
        model.opt.timestep = self.dt / self.substeps
        if integrator is not None:
            model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        self._bind(joint_map or {})
        self._actuate(torque_range)
        _check_axes(mujoco, model, robot, self._jid)
        self._base_damping = model.dof_damping[self._dof].copy()
        self._q = self._v = None
        self._tau_applied = np.zeros(robot.nv)
        self._saturated = False
        self._forcing = None
        self._held = True
        self._k, self._d = 0, None

    # ------------------------------------------------------------------ building
    @classmethod
    def from_robot(cls, robot: Robot, dt: float, *, disturbance: Disturbance | None = None,
                   substeps: int = 4, torque_limit: bool | np.ndarray = False,
                   velocity_bound: float = 1e3, payload: float = 0.0,
                   integrator: str = "RK4") -> MujocoPlant:
        """The controller's own URDF compiled in MuJoCo: the same model, another simulator.

        Args:
            robot: The controller's model, loaded from a URDF (``robot.urdf``).
            dt: Control period h in [s].
            disturbance: d(t, q, q̇) acting on the arm [N·m], or ``None``.
            substeps: MuJoCo steps per period.
            torque_limit: ``True`` clips τ at the URDF's effort limits, an (nv,) array at
                those limits [N·m], ``False`` not at all (as :class:`PinocchioPlant`).
            velocity_bound: |q̇_i| above this [rad/s] counts as divergence.
            payload: A point mass [kg] at the tool (where :meth:`Robot.with_payload` puts
                it), as a body of the MuJoCo model.
            integrator: MuJoCo's integrator; RK4 by default, as absmc's Pinocchio plant.

        Raises:
            ConfigurationError: The mujoco package is missing, or an option is invalid.
            RobotModelError: The robot has no URDF, locks a joint of a kind MuJoCo's URDF
                reader cannot fix, or MuJoCo cannot compile the URDF.
        """
        mujoco = _mujoco()
        _check_options(dt, substeps, velocity_bound, integrator)
        if robot.urdf is None:
            raise RobotModelError(f"robot {robot.name!r} was not loaded from a URDF: a MuJoCo "
                                  "plant of the same model compiles the URDF file")
        mass = _payload_mass(payload)
        xml, exact = _urdf_for_mujoco(robot, mass)
        try:
            model = mujoco_log.compiled(mujoco.MjModel.from_xml_string, xml)
        except ValueError as exc:
            raise RobotModelError(f"MuJoCo cannot compile {robot.urdf.path.name}: "
                                  f"{_first_line(exc)}") from None
        held, notes = complete_urdf_model(mujoco, model, robot, exact)
        limit = _torque_limit(robot, torque_limit)
        plant = cls(model, robot, dt, disturbance=disturbance, substeps=substeps,
                    integrator=integrator, velocity_bound=velocity_bound,
                    torque_range=None if limit is None else (-limit, limit),
                    held_joints=held, notes=tuple(notes))
        model.dof_armature[plant.dof_index] = robot.model.armature  # the model's own, if any
        mujoco_log.compiled(mujoco.mj_setConst, model, plant.data)  # of the inertias written
        return plant

    @classmethod
    def from_mjcf(cls, path: str | Path, robot: Robot, dt: float, *,
                  joint_map: Mapping[str, str] | None = None, replace_actuators: bool = False,
                  mount_fixed: bool = False, disturbance: Disturbance | None = None,
                  substeps: int | None = None, integrator: str | None = None,
                  velocity_bound: float = 1e3, payload: float = 0.0) -> MujocoPlant:
        """A user's MJCF as the plant, its joints matched to the controller's by name.

        Args:
            path: The MJCF file.
            robot: The controller's model; its controlled joints must be in the MJCF, of the
                same kind and axis.
            dt: Control period h in [s].
            joint_map: {controller joint: MJCF joint} for joints named differently
                (:func:`parse_joint_map` reads ``--joint-map``).
            replace_actuators: Remove the servos (and any actuator that is not a torque
                input) on controlled joints and apply τ there as generalised force, limited
                by the removed actuator's force range.
            mount_fixed: Fix an arm whose root body has a free joint where the MJCF puts it.
            disturbance: d(t, q, q̇) acting on the arm [N·m], or ``None``.
            substeps: MuJoCo steps per period; by default at least 4, and enough that the
                step is no longer than the MJCF's own time step.
            integrator: MuJoCo's integrator; the MJCF's own by default.
            velocity_bound: |q̇_i| above this [rad/s] counts as divergence.
            payload: A point mass [kg] at the tool: where the controller's tool frame is,
                relative to its last joint, on the MJCF body of that joint.

        Raises:
            ConfigurationError: The mujoco package is missing, an option is invalid, or an
                actuator on a controlled joint is not a torque input (names it and the fix).
            RobotModelError: The MJCF cannot be read, a controlled joint is missing, of
                another kind or axis, the arm's root is free without ``mount_fixed``, or a
                tendon or equality ties a held joint to a moving one.
        """
        mujoco = _mujoco()
        mass = _payload_mass(payload)
        path = Path(path)
        if not path.is_file():
            raise RobotModelError(f"no MJCF file at {path}")
        try:
            spec = mujoco_log.compiled(mujoco.MjSpec.from_file, str(path))
            original = mujoco_log.compiled(spec.compile)
        except ValueError as exc:
            raise RobotModelError(f"MuJoCo cannot read {path.name}: {_first_line(exc)}") from None
        _check_options(dt, 1 if substeps is None else substeps, velocity_bound, integrator)
        substeps = _mjcf_substeps(dt, float(original.opt.timestep), substeps, path.name)
        edit = _MjcfEdit(mujoco, spec, original, robot, path.name, dict(joint_map or {}))
        edit.fix_root(mount_fixed)
        edit.hold_joints()
        edit.drop_actuators(replace_actuators)
        if mass > 0:
            edit.add_payload(mass)
        try:
            model = mujoco_log.compiled(spec.compile)
        except ValueError as exc:
            raise RobotModelError(f"MuJoCo cannot compile {path.name} with the held joints "
                                  f"removed: {_first_line(exc)}") from None
        _check_finite(mujoco, model, path.name)
        return cls(model, robot, dt, joint_map=edit.joint_map, disturbance=disturbance,
                   substeps=substeps, integrator=integrator, velocity_bound=velocity_bound,
                   torque_range=edit.torque_range(), held_joints=edit.held,
                   notes=tuple(edit.notes))

    def _bind(self, joint_map: Mapping[str, str]) -> None:
        """Index maps between the controller's (q, q̇) and MuJoCo's (qpos, qvel)."""
        joints = bind_joints(self._mj, self.model, self.robot, joint_map)
        self._nv = self.robot.nv
        self._jid = joints.jid
        #: MuJoCo's joint for each controlled joint (the controller's order).
        self.mujoco_joint_names: tuple[str, ...] = joints.names
        #: MuJoCo's dof index (``qvel``, ``qfrc_*``) of each velocity coordinate (nv,).
        self.dof_index = joints.dof
        self._dof = self.dof_index
        self._dof_at = _index(self._dof)
        self._plain_q, self._plain_adr = joints.plain_q, joints.plain_adr
        self._cos_q = joints.cos_q
        self._sin_q = self._cos_q + 1
        self._cont_adr = joints.cont_adr
        self._warnings = self.data.warning.number  # a view: MuJoCo's counts of this data
        warn = self._mj.mjtWarning
        self._bad_state = np.array([int(warn.mjWARN_BADQACC), int(warn.mjWARN_BADQVEL),
                                    int(warn.mjWARN_BADQPOS)])

    def _actuate(self, torque_range) -> None:
        """The torque actuators, the ranges τ passes through them and the effort limits."""
        act = bind_actuators(self._mj, self.model, self._jid, torque_range)
        nv = self.robot.nv
        self._gain, self._gear = act.gain, act.gear
        self._ctrl_lo, self._ctrl_hi = act.ctrl_lo, act.ctrl_hi
        self._force_lo, self._force_hi = act.force_lo, act.force_hi
        self._act_lo, self._act_hi = act.act_lo, act.act_hi
        #: Joints driven through a torque actuator's ctrl, or ``None``; the others get τ
        #: as generalised force.
        self._motor_joint, self._motor_ctrl = act.motor_joint, act.motor_ctrl
        self._inv_scale = 1.0 / (self._gain * self._gear)
        self._limited = bool(np.isfinite(np.r_[self._ctrl_lo, self._ctrl_hi, self._force_lo,
                                                self._force_hi, self._act_lo,
                                                self._act_hi]).any())
        ends = np.array([self._chain(np.full(nv, -np.inf))[0],
                         self._chain(np.full(nv, np.inf))[0]])
        self._effort_limit = np.min(np.abs(ends), axis=0)

    # ------------------------------------------------------------------ the Plant interface
    @property
    def effort_limit(self) -> np.ndarray:
        """Torques the plant can apply (nv,) [N·m]: the smaller end of each joint's range.

        From the actuators' ctrl and force ranges (times gear and gain), the joints'
        actuator force ranges and the torque limits given; ``inf`` where none.
        """
        return self._effort_limit.copy()

    def compiled_periods(self, controller: Controller, rec: dict, *, feed_applied: bool,
                         sensor: SensorStream | None = None,
                         momentum: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> CompiledPeriods | None:
        """The run's periods in one compiled loop (:mod:`absmc.plants.mujoco_loop`), or None.

        ``None`` when the loop does not apply (:func:`~absmc.plants.mujoco_loop.why_not`).
        """
        from absmc.plants import mujoco_loop

        if mujoco_loop.why_not(self, controller):
            return None
        return mujoco_loop.MujocoPeriods(self, controller, rec, feed_applied=feed_applied,
                                         sensor=sensor, momentum=momentum)

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """τ after the plant's ranges (ctrl, force, actuator force); τ itself within them."""
        if not self._limited:
            return tau
        out, hit = self._chain(tau)
        return out if hit else tau

    def _chain(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """τ through the ctrl, force and actuator-force ranges, and whether any clipped."""
        ctrl = tau * self._inv_scale
        clipped = np.clip(ctrl, self._ctrl_lo, self._ctrl_hi)
        hit = np.any(clipped != ctrl)
        force = self._gain * clipped
        clipped = np.clip(force, self._force_lo, self._force_hi)
        hit |= np.any(clipped != force)
        torque = self._gear * clipped
        clipped = np.clip(torque, self._act_lo, self._act_hi)
        hit |= np.any(clipped != torque)
        return clipped, bool(hit)

    def reset(self, q0: ArrayLike, v0: ArrayLike, *, periods: int | None = None) -> None:
        """Start at (q0, q̇0) at t = 0: held and scene joints at their reference, at rest.

        Raises:
            ShapeError, NonFiniteError: q0 or v0 is not a finite vector of its size.
            PlantError, DivergenceError: MuJoCo stopped with an error of its own, or
                warned at the start state.
        """
        mj, model, data = self._mj, self.model, self.data
        q0 = self.robot.check_q(q0, "q0")
        v0 = self.robot.check_v(v0, "v0")
        mj.mj_resetData(model, data)
        data.qpos[self._plain_adr] = q0[self._plain_q]
        if self._cont_adr is not None:
            data.qpos[self._cont_adr] = np.arctan2(q0[self._sin_q], q0[self._cos_q])
        data.qvel[self._dof_at] = v0
        self._forcing = (None if self.disturbance_model is None else
                         Forcing(self.disturbance_model, self.dt, self.substeps, self.joint_names,
                                 periods))
        damping = self._base_damping.copy()
        forcing = self._forcing
        if forcing is not None:
            damping += forcing.viscous  # d = −k q̇ at every stage, as MuJoCo damping
        # whether qfrc_applied stays τ over the period (d is friction at most)
        self._held = forcing is None or (not forcing.timed and forcing.state is None)
        model.dof_damping[self._dof_at] = damping
        mujoco_log.take()  # messages of earlier calls on this thread are not this run's
        self._mujoco(mj.mj_forward, 0.0)
        if self._warnings.any() or mujoco_log.pending():  # a start MuJoCo refuses
            raise self._warned(0.0)
        self._check_forces()
        self._q, self._v = q0.copy(), v0.copy()
        self._k = 0
        self._d = None
        self._saturated = False
        self._tau_applied = np.zeros(self.nv)

    def _check_forces(self) -> None:
        """Refuse a start at which MuJoCo's C q̇ + G or passive forces are not finite.

        Raises:
            DivergenceError: At t = 0, naming the first such dof's joint.
        """
        data = self.data
        bad = ~(np.isfinite(data.qfrc_bias) & np.isfinite(data.qfrc_passive))
        if bad.any():
            raise DivergenceError(0.0, self._name_of_dof(int(np.flatnonzero(bad)[0])),
                                  "MuJoCo's C q̇ + G or passive force is not finite at the "
                                  "start state (a mass, inertia or position of the MJCF out of "
                                  "range?)")

    def _unaccelerated_torque(self) -> np.ndarray:
        """MuJoCo's C q̇ + G less its passive forces (q̈ = 0), the viscous part of d kept in d.

        The disturbance's viscous friction −k q̇ runs as MuJoCo damping (:meth:`reset`), so
        it is in ``qfrc_passive`` and also in the d that :meth:`holding_torque` subtracts.
        """
        dof, data = self._dof_at, self.data
        viscous = 0.0 if self._forcing is None else self._forcing.viscous * self._v
        return data.qfrc_bias[dof] - data.qfrc_passive[dof] - viscous

    def advance(self, tau: np.ndarray) -> None:
        """Hold τ (after the plant's ranges) and d over one period: ``substeps`` MuJoCo steps.

        The state is checked at the period's end (MuJoCo's own checks run at every step),
        and so is the torque of each torque actuator, read back from ``qfrc_actuator``.

        Raises:
            DivergenceError: The state became non-finite, MuJoCo found it unstable, or some
                |q̇_i| passed the bound.
            PlantError: MuJoCo stopped with an error of its own (mju_error), warned (any
                other of its warnings: a bad control, a singular inertia, full memory), or
                applied another torque than the one sent.
        """
        data = self.data
        applied = self.saturate(tau)
        self._saturated = applied is not tau
        motor = self._motor_joint
        if motor is None:
            force = applied
        else:
            data.ctrl[self._motor_ctrl] = applied[motor] * self._inv_scale[motor]
            force = np.array(applied, dtype=float)
            force[motor] = 0.0
        if self._held:
            data.qfrc_applied[self._dof_at] = force
            self._mj_steps(self.substeps)
        else:
            self._step_forced(force, self.disturbance)
        self._k += 1
        self._d = None
        self._read_state(self._q, self._v)
        t = self.dt * self._k
        self._check(t)
        if motor is None:
            self._tau_applied = applied
        else:
            self._tau_applied = np.array(applied, dtype=float)
            self._tau_applied[motor] = data.qfrc_actuator[self._dof[motor]]
            self._check_applied(applied, t)

    def _step_forced(self, force: np.ndarray, d: np.ndarray) -> None:
        """The period's substeps, the time-only and other state terms of d held per step.

        Args:
            force: The torque applied as generalised force (nv,) [N·m].
            d: The disturbance recorded at the sample (nv,) [N·m].
        """
        data, forcing = self.data, self._forcing
        timed = forcing.period(self._k)
        state = forcing.state
        t, hs = self.dt * self._k, self.dt / self.substeps
        if state is not None:  # the state part at the sample, from the recorded d
            other = d + forcing.viscous * self._v
            if timed is not None:
                other -= timed[0, 0]
            q, v = np.empty(self.robot.nq), np.empty(self._nv)
        for i in range(self.substeps):
            total = force.copy()
            if timed is not None:  # the Simpson mean over the step's stage times
                total += forcing.substep_mean(timed[i])
            if state is not None:
                if i > 0:
                    self._read_state(q, v)
                    other = _checked_disturbance(state(t + i * hs, q, v), t + i * hs, self.robot)
                total += other
            data.qfrc_applied[self._dof_at] = total
            self._mj_steps(1)

    def _mj_steps(self, n: int) -> None:
        """``n`` MuJoCo steps in the present period."""
        self._mujoco(self._mj.mj_step, self.dt * self._k, n)

    def _mujoco(self, function, t: float, *args) -> None:
        """MuJoCo's ``function`` on this model and data (and ``args``).

        MuJoCo's warnings go to :mod:`~absmc.plants.mujoco_log` (never to its log file in
        the working directory) for :meth:`_check`.

        Raises:
            PlantError: MuJoCo's own error (mju_error), at time ``t`` [s].
        """
        hook = self._hook
        previous = None if hook is None else hook(mujoco_log.HANDLER)
        try:
            function(self.model, self.data, *args)
        except self._mj.FatalError as exc:
            raise PlantError(t, f"MuJoCo: {_first_line(exc)}") from None
        finally:
            if hook is not None:
                hook(previous)

    def _read_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """MuJoCo's (qpos, qvel) into the controller's (q, q̇) buffers."""
        qpos = self.data.qpos
        q[self._plain_q] = qpos[self._plain_adr]
        if self._cont_adr is not None:
            theta = qpos[self._cont_adr]
            q[self._cos_q] = np.cos(theta)
            q[self._sin_q] = np.sin(theta)
        v[:] = self.data.qvel[self._dof_at]

    def _check(self, t: float) -> None:
        """Raise the error of a bad state at time t [s]; MuJoCo's warnings first.

        Every MuJoCo warning ends the run (docs/design.md §9): after one, MuJoCo has reset
        the state, zeroed the controls or dropped contacts or constraints.
        """
        if self._warnings.any() or mujoco_log.pending():
            raise self._warned(t)
        q, v = self._q, self._v
        if not (math.isfinite(q.dot(q)) and (np.abs(v) <= self.velocity_bound).all()):
            _check_state(self.robot, q, v, t, self.velocity_bound)  # names the joint

    def _warned(self, t: float) -> AbsmcError:
        """The error of MuJoCo's first warning at time t [s]: its counts, else its message.

        A bad state is a :class:`DivergenceError` naming the joint; any other warning
        (a bad control, a singular inertia, full memory) a :class:`PlantError` in MuJoCo's
        words.
        """
        mj, counts = self._mj, self._warnings
        messages = mujoco_log.take()
        lastinfo = self.data.warning.lastinfo
        for kind, what in zip(self._bad_state, _BAD_STATE_WHAT, strict=True):
            if counts[kind]:  # MuJoCo reset the state after a bad value
                dof = int(lastinfo[kind])
                joint = self._name_of_dof(dof) if 0 <= dof < self.model.nv else "?"
                return DivergenceError(t, joint, f"MuJoCo found a non-finite or huge {what} "
                                                 "(the simulation is unstable)")
        kinds = np.flatnonzero(counts)
        if not len(kinds):
            return PlantError(t, f"MuJoCo warned: {messages[0] if messages else '?'}")
        kind, info = int(kinds[0]), int(lastinfo[kinds[0]])
        if kind == int(mj.mjtWarning.mjWARN_BADCTRL) and 0 <= info < self.model.nu:
            return PlantError(t, self._bad_control(info))
        return PlantError(t, f"MuJoCo warned: {mj.mju_warningText(kind, info)}")

    def _bad_control(self, a: int) -> str:
        """What MuJoCo's bad-control warning of actuator ``a`` means, in one line."""
        mj, model = self._mj, self.model
        scale = float(model.actuator_gear[a, 0] * model.actuator_gainprm[a, 0])
        ctrl_of = getattr(model, "actuator_ctrladr", np.arange(model.nu))
        return (f"MuJoCo refused the control {float(self.data.ctrl[ctrl_of[a]]):.3g} of "
                f"actuator {_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, a)} (not finite or "
                f"beyond {_MJ_MAXVAL:g}; ctrl = τ / (gear · gain), gear · gain = {scale:.3g}) "
                "and zeroed every control of the step: the torque was not applied")

    def _check_applied(self, sent: np.ndarray, t: float) -> None:
        """Refuse a period whose actuator torques (read back) are not those sent.

        Args:
            sent: The torque sent (nv,) [N·m], after the plant's ranges.
            t: The period's end [s].

        Raises:
            PlantError: On a joint with a torque actuator, |applied − sent| passed
                :data:`APPLIED_TOLERANCE` · (|sent| + 1 N·m).
        """
        motor = self._motor_joint
        applied, want = self._tau_applied[motor], sent[motor]
        close = np.abs(applied - want) <= APPLIED_TOLERANCE * (np.abs(want) + 1.0)
        if close.all():
            return
        i = int(motor[int(np.flatnonzero(~close)[0])])
        raise PlantError(t, f"MuJoCo applied {self._tau_applied[i]:.6g} N·m on joint "
                            f"{self.joint_names[i]!r} where absmc sent {sent[i]:.6g} N·m "
                            "through its actuator (actuation disabled, an actuator group "
                            "disabled, gravity compensation or a gain out of range?)")

    def _name_of_dof(self, dof: int) -> str:
        """The controller's name of a MuJoCo dof, or MuJoCo's joint name for a scene dof."""
        hits = np.flatnonzero(self._dof == dof)
        if len(hits):
            return self.robot.dof_joint_names[int(hits[0])]
        return self.model.joint(int(self.model.dof_jntid[dof])).name


# ---------------------------------------------------------------------- options
def _check_options(dt, substeps, velocity_bound, integrator) -> None:
    """Refuse an invalid period, substep count, velocity bound or integrator name."""
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigurationError(f"control period dt = {dt!r} must be a finite number > 0 [s]")
    if not (isinstance(substeps, (int, np.integer)) and not isinstance(substeps, bool)
            and 1 <= substeps <= MAX_SUBSTEPS):
        raise ConfigurationError(f"substeps = {substeps!r} must be an integer from 1 to "
                                 f"{MAX_SUBSTEPS}")
    if not velocity_bound > 0:
        raise ConfigurationError(f"velocity_bound = {velocity_bound!r} must be > 0 [rad/s] "
                                 "(inf for no bound)")
    if integrator is not None and integrator not in _INTEGRATORS:
        raise ConfigurationError(f"integrator {integrator!r} is not one of "
                                 f"{', '.join(_INTEGRATORS)}")


def _mjcf_substeps(dt: float, timestep: float, substeps: int | None, filename: str) -> int:
    """MuJoCo steps per period of dt [s]: ``substeps``, else enough for the MJCF's (≥ 4).

    Raises:
        RobotModelError: The MJCF's ``<option timestep>`` is not a finite number > 0 [s],
            or (by default) so small that a period would take more than
            :data:`MAX_SUBSTEPS` steps.
    """
    if not (math.isfinite(timestep) and timestep > 0):
        raise RobotModelError(f"{filename}: <option timestep=\"{timestep:g}\"> must be a finite "
                              "number > 0 [s]")
    if substeps is not None:
        return substeps
    steps = dt / timestep
    if steps > MAX_SUBSTEPS:
        raise RobotModelError(f"{filename}: <option timestep=\"{timestep:g}\"> would take "
                              f"{steps:.3g} MuJoCo steps per control period of {dt:g} s (at most "
                              f"{MAX_SUBSTEPS}); lengthen it or pass substeps")
    return max(4, math.ceil(steps - 1e-9))


def _payload_mass(payload) -> float:
    """A payload option as a mass [kg] ≥ 0, or ConfigurationError."""
    if not (np.isfinite(payload) and payload >= 0):
        raise ConfigurationError(f"payload mass = {payload!r} must be a finite number ≥ 0 [kg]")
    return float(payload)


def _first_line(exc: Exception) -> str:
    """The first non-empty line of an error's text."""
    return next((line.strip() for line in str(exc).splitlines() if line.strip()), repr(exc))
