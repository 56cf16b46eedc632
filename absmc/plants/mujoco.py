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
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from absmc.disturbances import Disturbance
from absmc.errors import (
    AbsmcError,
    ConfigurationError,
    DivergenceError,
    PlantError,
    RobotModelError,
)
from absmc.forcing import Forcing
from absmc.plants import mujoco_log
from absmc.plants.base import RobotPlant
from absmc.plants.mujoco_log import MujocoWarning
from absmc.plants.pinocchio import _check_state, _checked_disturbance, _torque_limit
from absmc.robot import Robot

#: Smallest mass [kg] or principal inertia [kg·m²] left for MuJoCo to read from a URDF on a
#: moving link; below it (MuJoCo's own floor is 1e-15) the exact value is written after
#: compilation.
_TINY = 1e-12

#: Largest angle [rad] between a controlled joint's axis and its MJCF joint's axis.
AXIS_TOLERANCE = 1e-2

#: Offset [rad or m] of the second configuration the joint axes are compared at.
_CHECK_OFFSET = 0.4

_INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")

__all__ = ["APPLIED_TOLERANCE", "AXIS_TOLERANCE", "MAX_SUBSTEPS", "HeldJoint", "MujocoPlant",
           "MujocoWarning", "parse_joint_map"]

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


def parse_joint_map(text: str) -> dict[str, str]:
    """The ``--joint-map`` option: ``"ctrl_name=mj_name,..."`` as {controller name: MJCF name}.

    Raises:
        ConfigurationError: An entry is not ``name=name`` or a name is mapped twice.
    """
    out: dict[str, str] = {}
    for entry in filter(None, (e.strip() for e in text.split(","))):
        ctrl, sep, mj = (part.strip() for part in entry.partition("="))
        if not sep or not ctrl or not mj:
            raise ConfigurationError(f"joint map entry {entry!r} is not ctrl_name=mjcf_name")
        if ctrl in out:
            raise ConfigurationError(f"joint map names controller joint {ctrl!r} twice")
        out[ctrl] = mj
    return out


@dataclass(frozen=True)
class HeldJoint:
    """A joint of the MuJoCo arm that the controller does not control, held rigid.

    Attributes:
        value: Its held position in MuJoCo's coordinates ([rad] or [m]; a quaternion for a
            ball joint).
        source: Where the value comes from: ``"locked in the controller's model"`` or
            ``"the MJCF's reference position"``.
    """

    value: np.ndarray
    source: str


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

    def __init__(self, model, robot: Robot, dt: float, *,
                 joint_map: Mapping[str, str] | None = None,
                 disturbance: Disturbance | None = None, substeps: int = 4,
                 integrator: str | None = "RK4", velocity_bound: float = 1e3,
                 torque_range: tuple[np.ndarray, np.ndarray] | None = None,
                 held_joints: Mapping[str, HeldJoint] | None = None,
                 notes: tuple[str, ...] = ()):
        mujoco = _mujoco()
        _check_options(dt, substeps, velocity_bound, integrator)
        self._mj = mujoco
        self.model = model
        self.data = mujoco_log.compiled(mujoco.MjData, model)
        self._hook = mujoco_log.set_handler()  # MuJoCo's messages kept from the working dir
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
        extra = [model.joint(j).name for j in range(model.njnt)
                 if model.joint(j).name not in robot.joint_names]
        if extra:  # a joint MuJoCo's URDF reader moves that Pinocchio's does not
            raise RobotModelError(f"MuJoCo's model of {robot.urdf.path.name} moves joint "
                                  f"{extra[0]!r}, which the controller's model has not")
        for link, inertial in exact.items():
            inertial.write(mujoco, model, link)
        model.opt.gravity[:] = robot.model.gravity.linear
        model.dof_damping[:] = 0.0
        model.dof_frictionloss[:] = 0.0
        model.jnt_limited[:] = 0
        model.dof_armature[:] = 0.0
        limit = _torque_limit(robot, torque_limit)
        notes = []
        if exact:
            notes.append(f"inertias MuJoCo refuses to read, written exactly after compiling: "
                         f"{', '.join(exact)}")
        held = {name: HeldJoint(np.array([math.atan2(value[1], value[0]) if len(value) == 2
                                          else value[0]]), "locked in the controller's model")
                for name, value in _held_urdf_joints(robot).items()}
        if held:
            notes.append(f"held as the controller's model locks them: {', '.join(held)}")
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
        mj, model, robot = self._mj, self.model, self.robot
        pm = robot.model
        _check_one_to_one(robot, joint_map)
        jid, plain_q, plain_adr, cont_q, cont_adr, dof = [], [], [], [], [], []
        for name in robot.joint_names:
            jm = pm.joints[pm.getJointId(name)]
            kind = _pinocchio_kind(jm, name)
            mj_name = joint_map.get(name, name)
            j = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, mj_name)
            if j < 0:
                raise RobotModelError(_missing_joint(name, mj_name, model, mj))
            _check_kind(mj, model, j, name, kind)
            jid.append(j)
            dof.append(model.jnt_dofadr[j])
            if kind == "continuous":
                cont_q.append(jm.idx_q)
                cont_adr.append(model.jnt_qposadr[j])
            else:
                plain_q.append(jm.idx_q)
                plain_adr.append(model.jnt_qposadr[j])
        self._nv = robot.nv
        self._jid = np.array(jid, dtype=int)
        #: MuJoCo's joint for each controlled joint (the controller's order).
        self.mujoco_joint_names: tuple[str, ...] = tuple(model.joint(j).name for j in jid)
        #: MuJoCo's dof index (``qvel``, ``qfrc_*``) of each velocity coordinate (nv,).
        self.dof_index = np.array(dof, dtype=int)
        self._dof = self.dof_index
        self._dof_at = _index(self._dof)
        self._plain_q, self._plain_adr = _index(plain_q), _index(plain_adr)
        self._cos_q = np.array(cont_q, dtype=int)
        self._sin_q = self._cos_q + 1
        self._cont_adr = np.array(cont_adr, dtype=int) if cont_adr else None
        self._warnings = self.data.warning.number  # a view: MuJoCo's counts of this data
        warn = mj.mjtWarning
        self._bad_state = np.array([int(warn.mjWARN_BADQACC), int(warn.mjWARN_BADQVEL),
                                    int(warn.mjWARN_BADQPOS)])

    def _actuate(self, torque_range) -> None:
        """Split the joints into torque actuators (ctrl) and generalised forces; the limits.

        τ passes, per joint: ctrl = τ·inv_scale clipped at the ctrl range, force = gain·ctrl
        clipped at the force range, torque = gear·force clipped at the joint's actuator
        force range; joints without an actuator have gain = gear = 1 and no ctrl range.
        """
        mj, model, robot = self._mj, self.model, self.robot
        nv = robot.nv
        self._gain, self._gear = np.ones(nv), np.ones(nv)
        self._ctrl_lo, self._force_lo, self._act_lo = (np.full(nv, -np.inf) for _ in range(3))
        self._ctrl_hi, self._force_hi, self._act_hi = (np.full(nv, np.inf) for _ in range(3))
        if torque_range is not None:
            self._force_lo, self._force_hi = (np.array(x, dtype=float) for x in torque_range)
        motors: dict[int, int] = {}
        index = {int(j): i for i, j in enumerate(self._jid)}
        for a in range(model.nu):
            i = _actuated_joint(mj, model, a, index)
            if i is None:
                continue
            what = _not_a_torque_input(mj, model, a)
            if what is not None:
                raise ConfigurationError(_servo_message(mj, model, a, what))
            if i in motors:
                raise ConfigurationError(
                    f"MJCF joint {model.joint(int(self._jid[i])).name!r} has two torque "
                    f"actuators ({_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, motors[i])} and "
                    f"{_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, a)}): keep one")
            motors[i] = a
            self._gain[i] = model.actuator_gainprm[a, 0]
            self._gear[i] = model.actuator_gear[a, 0]
            self._force_lo[i], self._force_hi[i] = -np.inf, np.inf
            if model.actuator_ctrllimited[a]:
                self._ctrl_lo[i], self._ctrl_hi[i] = model.actuator_ctrlrange[a]
            if model.actuator_forcelimited[a]:
                self._force_lo[i], self._force_hi[i] = model.actuator_forcerange[a]
            j = int(self._jid[i])
            if model.jnt_actfrclimited[j]:
                self._act_lo[i], self._act_hi[i] = model.jnt_actfrcrange[j]
        ctrl_of = getattr(model, "actuator_ctrladr", np.arange(model.nu))  # MuJoCo < 4: ctrl[a]
        #: Joints driven through a torque actuator's ctrl, or ``None``; the others get τ
        #: as generalised force.
        self._motor_joint = np.array(sorted(motors), dtype=int) if motors else None
        self._motor_ctrl = np.array([ctrl_of[motors[i]] for i in sorted(motors)], dtype=int)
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

    def compiled_periods(self, controller, rec: dict, *, feed_applied: bool, sensed: bool,
                         momentum=None):
        """The run's periods in one compiled loop (:mod:`absmc.plants.mujoco_loop`), or None.

        ``None`` when the loop does not apply (:func:`~absmc.plants.mujoco_loop.why_not`).
        """
        from absmc.plants import mujoco_loop

        if mujoco_loop.why_not(self, controller, sensed):
            return None
        return mujoco_loop.CompiledPeriods(self, controller, rec, feed_applied=feed_applied,
                                           momentum=momentum)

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

    def reset(self, q0, v0, *, periods: int | None = None) -> None:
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
def _index(indices) -> slice | np.ndarray:
    """An index array as a slice when it is a contiguous ascending range (faster to use)."""
    arr = np.asarray(indices, dtype=int)
    if len(arr) and np.array_equal(arr, np.arange(arr[0], arr[0] + len(arr))):
        return slice(int(arr[0]), int(arr[0]) + len(arr))
    return arr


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


#: The compiled model's numbers the dynamics of the arm use, by the element they belong to.
_FINITE = {"body": ("body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass",
                    "body_inertia", "body_gravcomp"),
           "joint": ("jnt_pos", "jnt_axis", "jnt_stiffness", "jnt_range", "jnt_actfrcrange"),
           "dof": ("dof_damping", "dof_armature", "dof_frictionloss"),
           "actuator": ("actuator_gear", "actuator_gainprm", "actuator_biasprm",
                        "actuator_ctrlrange", "actuator_forcerange"),
           "geom": ("geom_pos", "geom_quat", "geom_size")}


def _check_finite(mj, model, filename: str) -> None:
    """Refuse a compiled MJCF with a non-finite number in the arm's dynamics.

    Raises:
        RobotModelError: Names the field and its element (and MuJoCo's options).
    """
    for field in ("gravity", "wind", "magnetic", "density", "viscosity"):
        if not np.isfinite(getattr(model.opt, field)).all():
            raise RobotModelError(f"{filename}: <option {field}> is not finite")
    for kind, fields in _FINITE.items():
        for field in fields:
            values = getattr(model, field)
            finite = np.isfinite(values)
            rows = np.flatnonzero(~(finite.all(axis=1) if values.ndim > 1 else finite))
            if len(rows):
                i = int(rows[0])
                obj, j = ((mj.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[i])) if kind == "dof" else
                          (getattr(mj.mjtObj, f"mjOBJ_{kind.upper()}"), i))
                owner = "joint" if kind == "dof" else kind
                raise RobotModelError(f"{filename}: MuJoCo's {field} of {owner} "
                                      f"{_name(mj, model, obj, j)} is "
                                      f"{_vec(np.atleast_1d(values[i]))}: an "
                                      "MJCF number is not finite or out of range")


def _payload_mass(payload) -> float:
    """A payload option as a mass [kg] ≥ 0, or ConfigurationError."""
    if not (np.isfinite(payload) and payload >= 0):
        raise ConfigurationError(f"payload mass = {payload!r} must be a finite number ≥ 0 [kg]")
    return float(payload)


def _first_line(exc: Exception) -> str:
    """The first non-empty line of an error's text."""
    return next((line.strip() for line in str(exc).splitlines() if line.strip()), repr(exc))


# ---------------------------------------------------------------------- joints
def _pinocchio_kind(jm, name: str) -> str:
    """"revolute", "continuous" or "prismatic" for a Pinocchio joint, else RobotModelError."""
    short = jm.shortname()
    if jm.nv == 1 and (short.startswith("JointModelR") or short == "JointModelRevoluteUnaligned"):
        return "continuous" if jm.nq == 2 else "revolute"
    if jm.nv == 1 and jm.nq == 1 and short.startswith("JointModelP"):
        return "prismatic"
    raise RobotModelError(f"controlled joint {name!r} is a {short}: MuJoCo plants drive "
                          "revolute, continuous and prismatic joints")


def _check_kind(mj, model, j: int, name: str, kind: str) -> None:
    """Refuse a MuJoCo joint whose type does not match the controller's joint."""
    want = mj.mjtJoint.mjJNT_SLIDE if kind == "prismatic" else mj.mjtJoint.mjJNT_HINGE
    have = mj.mjtJoint(int(model.jnt_type[j]))
    if have != want:
        kinds = {mj.mjtJoint.mjJNT_FREE: "free", mj.mjtJoint.mjJNT_BALL: "ball",
                 mj.mjtJoint.mjJNT_SLIDE: "slide", mj.mjtJoint.mjJNT_HINGE: "hinge"}
        raise RobotModelError(
            f"MJCF joint {model.joint(j).name!r} is a {kinds[have]} joint but the "
            f"controller's {name!r} is {kind}: it needs a {kinds[want]} joint")


def _check_one_to_one(robot: Robot, joint_map: Mapping[str, str]) -> None:
    """Refuse two controller joints (controlled, or named in the map) on one MuJoCo joint.

    Raises:
        ConfigurationError: Names both and the MuJoCo joint.
    """
    names = list(robot.joint_names) + [n for n in joint_map if n not in robot.joint_names]
    seen: dict[str, str] = {}
    for name in names:
        target = joint_map.get(name, name)
        if target in seen:
            raise ConfigurationError(
                f"controller joints {seen[target]!r} and {name!r} both map to MuJoCo joint "
                f"{target!r}: map each to a joint of its own (joint_map, --joint-map)")
        seen[target] = name


def _missing_joint(name: str, mj_name: str, model, mj) -> str:
    """The one-line message of a controlled joint the MuJoCo model does not have."""
    names = [model.joint(j).name for j in range(model.njnt)]
    which = f"{name!r}" if mj_name == name else f"{name!r} (mapped to {mj_name!r})"
    return (f"controlled joint {which} is not in the MuJoCo model (its joints: "
            f"{', '.join(n or '(unnamed)' for n in names)}); map it with "
            f"joint_map={{{name!r}: 'mjcf_name'}} (--joint-map {name}=mjcf_name)")


def _world_axes(mj, model, data, robot: Robot, jid: np.ndarray, q: np.ndarray):
    """(Pinocchio's, MuJoCo's) world axes (n, 3) of the controlled joints at configuration q."""
    pm = robot.model
    pd = pm.createData()
    pin.computeJointJacobians(pm, pd, q)
    mine = []
    for name in robot.joint_names:
        i = pm.getJointId(name)
        J = pin.getJointJacobian(pm, pd, i, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        col = J[:, pm.joints[i].idx_v]
        mine.append(col[3:] if np.linalg.norm(col[3:]) > 0 else col[:3])
    qpos = data.qpos
    mj.mj_resetData(model, data)
    qpos[model.jnt_qposadr[jid]] = _angles(robot, q)
    mujoco_log.compiled(mj.mj_kinematics, model, data)
    return np.array(mine), data.xaxis[jid].copy()


def _angles(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The controlled joints' MuJoCo positions (one per joint) of a configuration q."""
    pm = robot.model
    out = []
    for name in robot.joint_names:
        jm = pm.joints[pm.getJointId(name)]
        out.append(math.atan2(q[jm.idx_q + 1], q[jm.idx_q]) if jm.nq == 2 else q[jm.idx_q])
    return np.array(out)


def _yaw(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The rotation about z that best takes the vectors u (n, 3) to v (n, 3)."""
    s = float(np.sum(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]))
    c = float(np.sum(u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]))
    psi = math.atan2(s, c) if math.hypot(s, c) > 1e-9 else 0.0
    cs, sn = math.cos(psi), math.sin(psi)
    return np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])


def _check_axes(mj, model, robot: Robot, jid: np.ndarray) -> None:
    """Refuse a controlled joint whose MuJoCo axis is not the controller's.

    The world axes of both models are compared at the home configuration and at one with
    every joint moved by 0.4 (rad or m), which also catches a joint whose zero differs; the
    MuJoCo world may be turned about the vertical against Pinocchio's (a base mounted at
    another yaw), the rotation fitted at the home configuration.
    """
    data = mujoco_log.compiled(mj.MjData, model)
    home = robot.q_home
    mine, theirs = _world_axes(mj, model, data, robot, jid, home)
    R = _yaw(mine, theirs)
    moved = robot.integrate(home, np.full(robot.nv, _CHECK_OFFSET))
    for q in (home, moved):
        mine, theirs = _world_axes(mj, model, data, robot, jid, q)
        mine = mine @ R.T
        for i, name in enumerate(robot.joint_names):
            if float(np.dot(mine[i], theirs[i])) < math.cos(AXIS_TOLERANCE):
                where = "home configuration" if q is home else "home configuration + 0.4"
                raise RobotModelError(
                    f"MuJoCo joint {model.joint(int(jid[i])).name!r} turns about another axis "
                    f"than the controller's {name!r}: {_vec(theirs[i])} against {_vec(mine[i])} "
                    f"(world frame, at the {where}); fix the MJCF's axis or zero, or map "
                    "another joint")


def _vec(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{c:.3g}" for c in x + 0.0) + ")"


# ---------------------------------------------------------------------- actuators
def _name(mj, model, obj, i: int) -> str:
    """An element's name in quotes, or its kind and index when unnamed."""
    name = mj.mj_id2name(model, obj, i)
    return repr(name) if name else f"#{i}"


def _actuated_joint(mj, model, a: int, index: dict[int, int]) -> int | None:
    """The controller's joint index an actuator acts on, or ``None`` if none of them.

    Raises:
        ConfigurationError: The actuator acts on controlled joints through a tendon, site,
            body or slider-crank: not a joint torque.
    """
    trn = mj.mjtTrn(int(model.actuator_trntype[a]))
    target = int(model.actuator_trnid[a, 0])
    if trn in (mj.mjtTrn.mjTRN_JOINT, mj.mjtTrn.mjTRN_JOINTINPARENT):
        return index.get(target)
    if trn == mj.mjtTrn.mjTRN_TENDON:
        joints = _tendon_joints(mj, model, target)
        touched = sorted(index[j] for j in joints if j in index)
    else:
        body = (model.site_bodyid[target] if trn in (mj.mjtTrn.mjTRN_SITE,
                                                      mj.mjtTrn.mjTRN_SLIDERCRANK)
                else target)
        chain = set()
        while body > 0:
            chain.update(range(model.body_jntadr[body],
                               model.body_jntadr[body] + model.body_jntnum[body]))
            body = model.body_parentid[body]
        touched = sorted(index[j] for j in chain if j in index)
    if not touched:
        return None
    raise ConfigurationError(_servo_message(mj, model, a, "not a joint actuator"))


def _tendon_joints(mj, model, tendon: int) -> set[int]:
    """The joints a fixed tendon's length depends on."""
    adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
    return {int(model.wrap_objid[w]) for w in range(adr, adr + num)
            if model.wrap_type[w] == mj.mjtWrap.mjWRAP_JOINT}


def _not_a_torque_input(mj, model, a: int) -> str | None:
    """Why an actuator on a joint is not a torque input (a servo...), or ``None``."""
    dyn, bias, gain = (int(x[a]) for x in (model.actuator_dyntype, model.actuator_biastype,
                                           model.actuator_gaintype))
    if dyn != mj.mjtDyn.mjDYN_NONE:
        return f"an actuator with {mj.mjtDyn(dyn).name[6:].lower()} dynamics"
    if bias != mj.mjtBias.mjBIAS_NONE:
        kp, kv = (-model.actuator_biasprm[a, 1:3] + 0.0).tolist()
        if bias == mj.mjtBias.mjBIAS_AFFINE and kp != 0:
            return f"a position servo (kp={kp:g}, kv={kv:g})"
        if bias == mj.mjtBias.mjBIAS_AFFINE and kv != 0:
            return f"a velocity servo (kv={kv:g})"
        return f"an actuator whose bias is {mj.mjtBias(bias).name[7:].lower()}"
    if gain != mj.mjtGain.mjGAIN_FIXED:
        return f"an actuator whose gain is {mj.mjtGain(gain).name[7:].lower()}"
    unapplied = _not_applied(mj, model, a)
    if unapplied is not None:
        return unapplied
    scale = float(model.actuator_gainprm[a, 0]) * float(model.actuator_gear[a, 0])
    if scale == 0:
        return "an actuator of zero gain or gear"
    if not (math.isfinite(scale) and math.isfinite(1.0 / scale)):
        return f"an actuator whose gear · gain = {scale:.3g} cannot scale a torque"
    return None


def _not_applied(mj, model, a: int) -> str | None:
    """Why MuJoCo would not apply an actuator's force as its own (or ``None``)."""
    group = int(model.actuator_group[a])
    if model.opt.disableflags & int(mj.mjtDisableBit.mjDSBL_ACTUATION):
        return "an actuator MuJoCo does not apply (<flag actuation=\"disable\"/>)"
    if 0 <= group < 31 and model.opt.disableactuator & (1 << group):
        return f"an actuator MuJoCo does not apply (its group {group} is disabled)"
    trn = mj.mjtTrn(int(model.actuator_trntype[a]))
    joint = int(model.actuator_trnid[a, 0])
    if (trn in (mj.mjtTrn.mjTRN_JOINT, mj.mjtTrn.mjTRN_JOINTINPARENT)
            and model.jnt_actgravcomp[joint]):
        return "an actuator that MuJoCo adds gravity compensation to (actuatorgravcomp)"
    return None


def _servo_message(mj, model, a: int, what: str) -> str:
    """The one-line refusal of an actuator that is not a torque input, with the fix."""
    trn, target = mj.mjtTrn(int(model.actuator_trntype[a])), int(model.actuator_trnid[a, 0])
    on = ""
    if trn in (mj.mjtTrn.mjTRN_JOINT, mj.mjtTrn.mjTRN_JOINTINPARENT):
        on = f" on joint {_name(mj, model, mj.mjtObj.mjOBJ_JOINT, target)}"
    elif trn == mj.mjtTrn.mjTRN_TENDON:
        on = f" on tendon {_name(mj, model, mj.mjtObj.mjOBJ_TENDON, target)}"
    return (f"MJCF actuator {_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, a)}{on} is {what}: "
            "absmc sends torques; pass replace_actuators=True (--replace-actuators) to remove "
            "it and apply τ as generalised force")


# ---------------------------------------------------------------------- URDF → MuJoCo
@dataclass(frozen=True)
class _Inertial:
    """A link's inertia as the URDF gives it, to write into a compiled MuJoCo model.

    Attributes:
        mass: [kg].
        com: Centre of mass in the link frame (3,) [m].
        moments: Principal moments (3,) [kg·m²], any sign.
        axes: Principal axes as columns of a rotation (3, 3) in the link frame.
    """

    mass: float
    com: np.ndarray
    moments: np.ndarray
    axes: np.ndarray

    def write(self, mj, model, link: str) -> None:
        """Set the body of ``link`` to this inertia in a compiled model."""
        b = model.body(link).id
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, self.axes.reshape(9))
        model.body_mass[b] = self.mass
        model.body_ipos[b] = self.com
        model.body_iquat[b] = quat
        model.body_inertia[b] = self.moments


def _read_inertial(element) -> _Inertial:
    """A URDF ``<inertial>`` element (or ``None``: no mass) as an :class:`_Inertial`."""
    if element is None:
        return _Inertial(0.0, np.zeros(3), np.zeros(3), np.eye(3))
    xyz, R = _origin(element.find("origin"))
    mass_el, tensor = element.find("mass"), element.find("inertia")
    mass = float(mass_el.get("value", 0)) if mass_el is not None else 0.0
    get = (lambda k: float(tensor.get(k, 0))) if tensor is not None else (lambda k: 0.0)
    inertia = np.array([[get("ixx"), get("ixy"), get("ixz")],
                        [get("ixy"), get("iyy"), get("iyz")],
                        [get("ixz"), get("iyz"), get("izz")]])
    moments, axes = np.linalg.eigh(R @ inertia @ R.T)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    return _Inertial(mass, xyz, moments, axes)


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, rotation) of a URDF ``<origin>`` element (identity when absent)."""
    if element is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array([float(x) for x in element.get("xyz", "0 0 0").split()])
    rpy = np.array([float(x) for x in element.get("rpy", "0 0 0").split()])
    return xyz, pin.rpy.rpyToMatrix(rpy)


def _mujoco_reads(inertial: _Inertial, moving: bool, present: bool) -> bool:
    """Whether MuJoCo accepts a URDF inertia as it is (else it is written after compiling)."""
    lo, mid, hi = inertial.moments
    if moving and (inertial.mass <= _TINY or lo <= _TINY):
        return False
    if not present or not np.any(inertial.moments):
        return True
    return lo > _TINY and lo + mid >= hi * (1 + 1e-9)


def _urdf_for_mujoco(robot: Robot, payload: float) -> tuple[str, dict[str, _Inertial]]:
    """The robot's URDF as MuJoCo should compile it, and the inertias to write after.

    Visuals, collisions, limits, dynamics and mimic tags go; the joints the controller's
    model locks become fixed joints at their locked value; a payload is a massive link on a
    fixed joint at the tool.

    Raises:
        RobotModelError: A locked joint is neither revolute, continuous nor prismatic.
    """
    root = ElementTree.parse(robot.urdf.path).getroot()
    for old in root.findall("mujoco"):
        root.remove(old)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in _held_urdf_joints(robot).items():
        _fix_joint(joints[name], value, name)
    for joint in root.findall("joint"):
        for tag in ("limit", "dynamics", "mimic", "safety_controller", "calibration"):
            for child in joint.findall(tag):
                joint.remove(child)
    moving = {j.find("child").get("link") for j in root.findall("joint")
              if j.get("type") != "fixed"}
    exact = {}
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for child in link.findall(tag):
                link.remove(child)
        element = link.find("inertial")
        inertial = _read_inertial(element)
        if not _mujoco_reads(inertial, link.get("name") in moving, element is not None):
            exact[link.get("name")] = inertial
            _stand_in(link, element)
    if payload > 0:
        _add_payload_link(root, robot, payload)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", discardvisual="true", fusestatic="false",
                           inertiafromgeom="false", balanceinertia="false", angle="radian")
    return ElementTree.tostring(root, encoding="unicode"), exact


def _held_urdf_joints(robot: Robot) -> dict[str, np.ndarray]:
    """{URDF joint: its held value (Pinocchio's nq convention)}, every joint not controlled.

    The controller's locked joints at their locked values; a joint with a degree of freedom
    that its model neither controls nor lists as locked (a mimic joint removed when a
    floating base was mounted fixed) where Pinocchio's neutral configuration holds it: a
    mimic joint at its offset (its leader at 0), any other at 0.
    """
    held = {name: np.asarray(value, dtype=float) for name, value in robot.locked_joints.items()}
    for joint in robot.urdf.joints:
        if (joint.type not in ("revolute", "continuous", "prismatic")
                or joint.name in held or joint.name in robot.joint_names):
            continue
        value = joint.mimic_offset if joint.mimic is not None else 0.0
        held[joint.name] = (np.array([math.cos(value), math.sin(value)])
                            if joint.type == "continuous" else np.array([value]))
    return held


def _stand_in(link, element) -> None:
    """Give a link an inertia MuJoCo accepts (replaced by the exact one after compiling)."""
    if element is None:
        element = ElementTree.SubElement(link, "inertial")
    for child in list(element):
        if child.tag != "origin":
            element.remove(child)
    ElementTree.SubElement(element, "mass", value="1")
    ElementTree.SubElement(element, "inertia", ixx="1", iyy="1", izz="1", ixy="0", ixz="0",
                           iyz="0")


def _fix_joint(joint, value: np.ndarray, name: str) -> None:
    """Turn a URDF joint into a fixed joint at ``value`` (Pinocchio's nq convention)."""
    kind = joint.get("type")
    xyz, R = _origin(joint.find("origin"))
    axis_el = joint.find("axis")
    axis = np.array([float(x) for x in (axis_el.get("xyz", "1 0 0") if axis_el is not None
                                        else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    if kind in ("revolute", "continuous"):
        angle = math.atan2(value[1], value[0]) if kind == "continuous" else float(value[0])
        R = R @ pin.exp3(axis * angle)
    elif kind == "prismatic":
        xyz = xyz + R @ (axis * float(value[0]))
    else:
        raise RobotModelError(f"locked joint {name!r} is {kind}: a MuJoCo plant holds only "
                              "revolute, continuous and prismatic joints")
    for child in joint.findall("origin"):
        joint.remove(child)
    ElementTree.SubElement(joint, "origin", xyz=_numbers(xyz),
                           rpy=_numbers(pin.rpy.matrixToRpy(R)))
    joint.set("type", "fixed")


def _numbers(x) -> str:
    return " ".join(repr(float(c)) for c in x)


def _tool(robot: Robot) -> tuple[str, np.ndarray]:
    """(last joint's name, the tool point in its frame [m]), as :meth:`Robot.with_payload`."""
    model = robot.model
    last = model.njoints - 1
    fid = max(i for i, f in enumerate(model.frames) if f.parentJoint == last)
    return model.names[last], model.frames[fid].placement.translation.copy()


def _add_payload_link(root, robot: Robot, mass: float) -> None:
    """A point-mass link on a fixed joint at the tool of a URDF tree."""
    joint_name, point = _tool(robot)
    parent = next(j for j in root.findall("joint") if j.get("name") == joint_name)
    link = ElementTree.SubElement(root, "link", name="absmc_payload")
    inertial = ElementTree.SubElement(link, "inertial")
    ElementTree.SubElement(inertial, "mass", value=repr(mass))
    ElementTree.SubElement(inertial, "inertia", ixx="0", iyy="0", izz="0", ixy="0", ixz="0",
                           iyz="0")
    joint = ElementTree.SubElement(root, "joint", name="absmc_payload_joint", type="fixed")
    ElementTree.SubElement(joint, "parent", link=parent.find("child").get("link"))
    ElementTree.SubElement(joint, "child", link="absmc_payload")
    ElementTree.SubElement(joint, "origin", xyz=_numbers(point), rpy="0 0 0")


# ---------------------------------------------------------------------- MJCF editing
class _MjcfEdit:
    """A user's MJCF made into the plant: fixed root, held joints, torque-only actuators.

    Edits ``spec`` (an ``mujoco.MjSpec``) using ``original``, the model it compiles to as
    given, to find what is where.
    """

    def __init__(self, mj, spec, original, robot: Robot, filename: str,
                 joint_map: dict[str, str]):
        self.mj, self.spec, self.m0, self.robot, self.filename = (mj, spec, original, robot,
                                                                  filename)
        pm = robot.model
        known = set(robot.joint_names) | set(robot.locked_joints)
        for name in joint_map:
            if name not in known:
                raise ConfigurationError(f"joint_map names {name!r}, which is not a joint of "
                                         f"the controller's robot {robot.name!r}")
        _check_one_to_one(robot, joint_map)
        self.joint_map = joint_map
        self.controlled: dict[int, str] = {}  # MJCF joint id -> controller name
        for name in robot.joint_names:
            mj_name = joint_map.get(name, name)
            j = mj.mj_name2id(original, mj.mjtObj.mjOBJ_JOINT, mj_name)
            if j < 0:
                raise RobotModelError(_missing_joint(name, mj_name, original, mj))
            _check_kind(mj, original, j, name,
                        _pinocchio_kind(pm.joints[pm.getJointId(name)], name))
            self.controlled[j] = name
        roots = {int(original.body_rootid[original.jnt_bodyid[j]]) for j in self.controlled}
        if len(roots) > 1:
            raise RobotModelError(f"the controlled joints of {filename} lie on "
                                  f"{len(roots)} separate bodies of the world: one arm only")
        self.root = roots.pop()
        self.arm_joints = [j for j in range(original.njnt)
                           if original.body_rootid[original.jnt_bodyid[j]] == self.root]
        self.joints = {j.id: j for j in spec.joints}
        self.actuators = {a.id: a for a in spec.actuators}
        self.held: dict[str, HeldJoint] = {}
        self.removed_joints: set[int] = set()
        self.servo_limits: dict[int, tuple[float, float]] = {}  # controller dof -> range
        self.notes: list[str] = []

    def fix_root(self, mount_fixed: bool) -> None:
        """Remove a free joint at the arm's root (``mount_fixed``) or refuse it."""
        m0, mj = self.m0, self.mj
        for j in self.arm_joints:
            if m0.jnt_type[j] != mj.mjtJoint.mjJNT_FREE:
                continue
            name = _name(mj, m0, mj.mjtObj.mjOBJ_JOINT, j)
            if not mount_fixed:
                raise RobotModelError(
                    f"MJCF joint {name} of {self.filename} is a free joint at the arm's root: "
                    "absmc controls fixed-base arms; pass mount_fixed=True (--mount-fixed) to "
                    "fix the base where the MJCF places it")
            self.spec.delete(self.joints[j])
            self.removed_joints.add(j)
            self.notes.append(f"base mounted fixed: free joint {name} removed")

    def hold_joints(self) -> None:
        """Remove every arm joint the controller does not control, its body fixed in place.

        A joint the controller's model locks is held at the locked value, any other at the
        MJCF's reference position. Tendons and equalities over held joints only go with
        them.

        Raises:
            RobotModelError: A held joint follows a moving joint in the same body, is of
                another kind than the controller's locked joint, or a tendon or equality
                ties it to a joint that moves.
        """
        m0 = self.m0
        inverse = {v: k for k, v in self.joint_map.items()}
        held = [j for j in self.arm_joints
                if j not in self.controlled and j not in self.removed_joints]
        for j in held:
            body = m0.jnt_bodyid[j]
            earlier = range(m0.body_jntadr[body], j)
            if any(k in self.controlled for k in earlier):
                raise RobotModelError(
                    f"MJCF joint {m0.joint(j).name!r} is held but follows a controlled joint in "
                    "its body: put it in a body of its own")
            name = m0.joint(j).name
            ctrl = inverse.get(name, name)
            value = self._held_value(j, ctrl)
            source = ("locked in the controller's model" if ctrl in self.robot.locked_joints
                      else "the MJCF's reference position")
            self._bake(j, value)
            self.spec.delete(self.joints[j])
            self.removed_joints.add(j)
            self.held[name] = HeldJoint(value, source)
        if self.held:
            self.notes.append("held (not controlled): " + ", ".join(
                f"{n} at {_vec(h.value)} ({h.source})" for n, h in self.held.items()))
        self._drop_ties()

    def _held_value(self, j: int, ctrl: str) -> np.ndarray:
        """The MuJoCo position a held joint is held at."""
        m0, mj = self.m0, self.mj
        adr, kind = m0.jnt_qposadr[j], int(m0.jnt_type[j])
        size = {mj.mjtJoint.mjJNT_BALL: 4, mj.mjtJoint.mjJNT_FREE: 7}.get(mj.mjtJoint(kind), 1)
        locked = self.robot.locked_joints.get(ctrl)
        if locked is None:
            return m0.qpos0[adr:adr + size].copy()
        urdf_kind = ("continuous" if len(locked) == 2 else
                     self.robot.urdf.joint(ctrl).type if self.robot.urdf is not None
                     else "revolute")
        want = mj.mjtJoint.mjJNT_SLIDE if urdf_kind == "prismatic" else mj.mjtJoint.mjJNT_HINGE
        if kind != want or len(locked) not in (1, 2):
            raise RobotModelError(f"MJCF joint {m0.joint(j).name!r} is held where the "
                                  f"controller's model locks {ctrl!r}, a joint of another kind")
        angle = math.atan2(locked[1], locked[0]) if len(locked) == 2 else float(locked[0])
        return np.array([angle])

    def _bake(self, j: int, value: np.ndarray) -> None:
        """Move a held hinge or slide's body by its displacement from the reference."""
        m0, mj = self.m0, self.mj
        kind = mj.mjtJoint(int(m0.jnt_type[j]))
        if kind not in (mj.mjtJoint.mjJNT_HINGE, mj.mjtJoint.mjJNT_SLIDE):
            return  # a ball or free joint is held at its reference: the body's own pose
        body = self.joints[j].parent
        axis, anchor = m0.jnt_axis[j], m0.jnt_pos[j]
        delta = float(value[0] - m0.qpos0[m0.jnt_qposadr[j]])
        spec = self.spec
        local = (np.array(body.quat, dtype=float)
                 if body.alt.type == mj.mjtOrientation.mjORIENTATION_QUAT
                 else np.array(spec.resolve_orientation(spec.compiler.degree,
                                                        spec.compiler.eulerseq, body.alt)))
        local /= np.linalg.norm(local)
        R = np.zeros(9)
        mj.mju_quat2Mat(R, local)
        R = R.reshape(3, 3)
        if kind == mj.mjtJoint.mjJNT_HINGE:
            turn = np.r_[math.cos(delta / 2), math.sin(delta / 2) * axis]
            T = np.zeros(9)
            mj.mju_quat2Mat(T, turn)
            shift = anchor - T.reshape(3, 3) @ anchor
            quat = np.zeros(4)
            mj.mju_mulQuat(quat, local, turn)
        else:
            shift, quat = axis * delta, local
        body.pos = np.array(body.pos, dtype=float) + R @ shift
        body.quat = quat
        body.alt.type = mj.mjtOrientation.mjORIENTATION_QUAT

    def _drop_ties(self) -> None:
        """Delete tendons, equalities and actuators of held joints only; refuse mixed ones."""
        m0, mj, spec = self.m0, self.mj, self.spec
        gone = self.removed_joints
        arm = set(self.arm_joints)
        dropped_tendons, dropped = set(), []
        tendons = {t.id: t for t in spec.tendons}
        for t in range(m0.ntendon):
            joints = _tendon_joints(mj, m0, t)
            if not joints & gone:
                continue
            if joints - gone:
                raise RobotModelError(
                    f"MJCF tendon {_name(mj, m0, mj.mjtObj.mjOBJ_TENDON, t)} couples held joint(s) "
                    f"to moving ones: hold them all or control them all")
            spec.delete(tendons[t])
            dropped_tendons.add(t)
            dropped.append(f"tendon {_name(mj, m0, mj.mjtObj.mjOBJ_TENDON, t)}")
        equalities = {e.id: e for e in spec.equalities}
        for e in range(m0.neq):
            kind = m0.eq_type[e]
            if kind == mj.mjtEq.mjEQ_JOINT:
                joints = {int(m0.eq_obj1id[e]), int(m0.eq_obj2id[e])} - {-1}
                if not joints & gone:
                    continue
                if joints - gone:
                    raise RobotModelError(
                        f"MJCF equality {_name(mj, m0, mj.mjtObj.mjOBJ_EQUALITY, e)} ties a held "
                        "joint to a moving one: hold them all or control them all")
            elif not (kind == mj.mjtEq.mjEQ_TENDON and int(m0.eq_obj1id[e]) in dropped_tendons):
                continue
            spec.delete(equalities[e])
            dropped.append(f"equality {_name(mj, m0, mj.mjtObj.mjOBJ_EQUALITY, e)}")
        for a in range(m0.nu):
            trn, target = mj.mjtTrn(int(m0.actuator_trntype[a])), int(m0.actuator_trnid[a, 0])
            if (trn in (mj.mjtTrn.mjTRN_JOINT, mj.mjtTrn.mjTRN_JOINTINPARENT) and target in gone
                    and target in arm) or (trn == mj.mjtTrn.mjTRN_TENDON
                                           and target in dropped_tendons):
                spec.delete(self.actuators.pop(a))
                dropped.append(f"actuator {_name(mj, m0, mj.mjtObj.mjOBJ_ACTUATOR, a)}")
        if dropped:
            self.notes.append(f"removed with the held joints: {', '.join(dropped)}")
        for element in list(spec.sensors) + list(spec.keys):  # they may name what went
            spec.delete(element)

    def drop_actuators(self, replace: bool) -> None:
        """Remove (``replace``) or refuse actuators on controlled joints that are not torques."""
        m0, mj = self.m0, self.mj
        index = {j: i for i, j in enumerate(self.controlled)}
        removed = []
        for a, element in list(self.actuators.items()):
            try:
                i = _actuated_joint(mj, m0, a, index)
                what = None if i is None else _not_a_torque_input(mj, m0, a)
            except ConfigurationError:
                if not replace:
                    raise
                i, what = None, "not a joint actuator"
            if what is None:
                continue
            if not replace:
                raise ConfigurationError(_servo_message(mj, m0, a, what))
            if i is not None:  # its force range (and the joint's) limits τ there
                ends = (sorted(m0.actuator_gear[a, 0] * m0.actuator_forcerange[a])
                        if m0.actuator_forcelimited[a] else (-np.inf, np.inf))
                self.servo_limits[i] = (float(ends[0]), float(ends[1]))
            self.spec.delete(element)
            removed.append(f"{_name(mj, m0, mj.mjtObj.mjOBJ_ACTUATOR, a)} ({what})")
        if removed:
            self.notes.append(f"actuators replaced by generalised force: {', '.join(removed)}")

    def torque_range(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) τ limits [N·m] kept from replaced servos (and joint force ranges)."""
        m0, nv = self.m0, self.robot.nv
        lo, hi = np.full(nv, -np.inf), np.full(nv, np.inf)
        for i, (a, b) in self.servo_limits.items():
            lo[i], hi[i] = a, b
        for i, j in enumerate(self.controlled):
            if i in self.servo_limits and m0.jnt_actfrclimited[j]:
                lo[i] = max(lo[i], m0.jnt_actfrcrange[j, 0])
                hi[i] = min(hi[i], m0.jnt_actfrcrange[j, 1])
        return (lo, hi) if np.isfinite(np.r_[lo, hi]).any() else None

    def add_payload(self, mass: float) -> None:
        """A point-mass body at the controller's tool, on the MJCF body of its last joint.

        The tool point is carried over relative to the last joint's anchor, with the two
        worlds aligned about the vertical by the joint axes at the home configuration.
        """
        mj, m0, robot = self.mj, self.m0, self.robot
        last, point = _tool(robot)
        pm = robot.model
        pd = pm.createData()
        pin.forwardKinematics(pm, pd, robot.q_home)
        placement = pd.oMi[pm.getJointId(last)]
        tool_world, anchor = placement.act(point), placement.translation
        jid = np.array(list(self.controlled), dtype=int)
        data = mujoco_log.compiled(mj.MjData, m0)
        mine, theirs = _world_axes(mj, m0, data, robot, jid, robot.q_home)
        R = _yaw(mine, theirs)
        j = jid[list(self.controlled.values()).index(last)]
        body = m0.jnt_bodyid[j]
        target = data.xanchor[j] + R @ (tool_world - anchor)
        local = data.xmat[body].reshape(3, 3).T @ (target - data.xpos[body])
        parent = self.joints[j].parent
        parent.add_body(name="absmc_payload", pos=local, ipos=np.zeros(3), mass=mass,
                        inertia=np.zeros(3), explicitinertial=True)
        self.notes.append(f"payload {mass:g} kg at the tool, on body {parent.name!r}")
