"""Editing a user's MJCF into the plant: fixed root, held joints, torque-only actuators (§9).

The arm of a user's MJCF (the bodies of the world its controlled joints move) is edited
through ``mujoco.MjSpec`` before the plant compiles it: a free joint at its root removed
(``mount_fixed``) or refused; every other arm joint the controller does not control
removed, its body fixed to its parent at the held position, with the tendons, equalities
and actuators of held joints only; the servos on controlled joints removed
(``replace_actuators``) or refused; a payload body at the controller's tool. Joints outside
the arm's tree (objects of the scene) are left alone. Used by
:meth:`~absmc.plants.mujoco.MujocoPlant.from_mjcf`.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from absmc.errors import ConfigurationError, RobotModelError
from absmc.plants import mujoco_log
from absmc.plants.mujoco_binding import (
    HeldJoint,
    _actuated_joint,
    _check_kind,
    _check_one_to_one,
    _missing_joint,
    _name,
    _not_a_torque_input,
    _pinocchio_kind,
    _servo_message,
    _tendon_joints,
    _tool,
    _vec,
    _world_axes,
    _yaw,
)
from absmc.robot import Robot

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
