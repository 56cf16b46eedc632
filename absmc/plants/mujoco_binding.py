"""Binding the controller's joints and actuators to a MuJoCo model (docs/design.md §9).

Which MuJoCo joint is each controlled joint (by name, ``joint_map`` for renamed ones), of
the same kind and axis; where its coordinates are in MuJoCo's (qpos, qvel); which
actuators are torque inputs and the ranges τ passes through them. Used by
:class:`~absmc.plants.mujoco.MujocoPlant` and by :mod:`~absmc.plants.mjcf_edit`; the
mujoco module is passed in (``mj``), never imported here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from absmc.errors import ConfigurationError, RobotModelError
from absmc.plants import mujoco_log
from absmc.robot import Robot

#: Largest angle [rad] between a controlled joint's axis and its MJCF joint's axis.
AXIS_TOLERANCE = 1e-2

#: Offset [rad or m] of the second configuration the joint axes are compared at.
_CHECK_OFFSET = 0.4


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


@dataclass(frozen=True)
class JointBinding:
    """Where the controlled joints' coordinates are in MuJoCo's model, the controller's order.

    Attributes:
        jid: MuJoCo's joint id of each controlled joint (n,).
        names: MuJoCo's name of each controlled joint.
        dof: MuJoCo's dof index (``qvel``, ``qfrc_*``) of each velocity coordinate (nv,).
        plain_q: The controller's q index of each revolute or prismatic joint (a slice
            when contiguous).
        plain_adr: MuJoCo's ``qpos`` address of each of those (a slice when contiguous).
        cos_q: The controller's q index of each continuous joint's cos θ (sin θ is next).
        cont_adr: MuJoCo's ``qpos`` address of each continuous joint's θ, or ``None``.
    """

    jid: np.ndarray
    names: tuple[str, ...]
    dof: np.ndarray
    plain_q: slice | np.ndarray
    plain_adr: slice | np.ndarray
    cos_q: np.ndarray
    cont_adr: np.ndarray | None


def bind_joints(mj, model, robot: Robot, joint_map: Mapping[str, str]) -> JointBinding:
    """Index maps between the controller's (q, q̇) and MuJoCo's (qpos, qvel).

    Args:
        mj: The mujoco module.
        model: The compiled ``mujoco.MjModel``.
        robot: The controller's model.
        joint_map: {controller joint: MuJoCo joint} for joints named differently.

    Raises:
        ConfigurationError: Two controller joints map to one MuJoCo joint.
        RobotModelError: A controlled joint is missing or of another kind.
    """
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
    return JointBinding(jid=np.array(jid, dtype=int),
                        names=tuple(model.joint(j).name for j in jid),
                        dof=np.array(dof, dtype=int),
                        plain_q=_index(plain_q), plain_adr=_index(plain_adr),
                        cos_q=np.array(cont_q, dtype=int),
                        cont_adr=np.array(cont_adr, dtype=int) if cont_adr else None)


@dataclass(frozen=True)
class ActuatorBinding:
    """How τ reaches each controlled joint (nv,): a torque actuator's ctrl, or as force.

    τ passes, per joint: ctrl = τ / (gear · gain) clipped at the ctrl range, force =
    gain · ctrl clipped at the force range, torque = gear · force clipped at the joint's
    actuator force range; joints without an actuator have gain = gear = 1 and no ctrl
    range. A range without ends is ±inf.

    Attributes:
        gain: The actuator's fixed gain (``gainprm[0]``), 1 without one.
        gear: The actuator's gear ([m] or 1 on a joint), 1 without one.
        ctrl_lo: Lower ends of the ctrl ranges [actuator units].
        ctrl_hi: Upper ends of the ctrl ranges [actuator units].
        force_lo: Lower ends of the actuators' force ranges, or of the torque range given
            on a joint without actuator [N·m or N].
        force_hi: Upper ends of the same ranges [N·m or N].
        act_lo: Lower ends of the joints' actuator force ranges [N·m or N].
        act_hi: Upper ends of the joints' actuator force ranges [N·m or N].
        motor_joint: The joints driven through a torque actuator's ctrl (ascending), or
            ``None``; the others get τ as generalised force.
        motor_ctrl: The ``ctrl`` index of each of those joints' actuators.
    """

    gain: np.ndarray
    gear: np.ndarray
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray
    force_lo: np.ndarray
    force_hi: np.ndarray
    act_lo: np.ndarray
    act_hi: np.ndarray
    motor_joint: np.ndarray | None
    motor_ctrl: np.ndarray


def bind_actuators(mj, model, jid: np.ndarray, torque_range) -> ActuatorBinding:
    """Split the controlled joints into torque actuators (ctrl) and generalised forces.

    Args:
        mj: The mujoco module.
        model: The compiled ``mujoco.MjModel``.
        jid: MuJoCo's joint id of each controlled joint (nv,), the controller's order.
        torque_range: (lower, upper) limits (nv,) [N·m] of τ on joints without a torque
            actuator, or ``None``.

    Raises:
        ConfigurationError: An actuator on a controlled joint is not a torque input, or a
            joint has two torque actuators.
    """
    nv = len(jid)
    gain, gear = np.ones(nv), np.ones(nv)
    ctrl_lo, force_lo, act_lo = (np.full(nv, -np.inf) for _ in range(3))
    ctrl_hi, force_hi, act_hi = (np.full(nv, np.inf) for _ in range(3))
    if torque_range is not None:
        force_lo, force_hi = (np.array(x, dtype=float) for x in torque_range)
    motors: dict[int, int] = {}
    index = {int(j): i for i, j in enumerate(jid)}
    for a in range(model.nu):
        i = _actuated_joint(mj, model, a, index)
        if i is None:
            continue
        what = _not_a_torque_input(mj, model, a)
        if what is not None:
            raise ConfigurationError(_servo_message(mj, model, a, what))
        if i in motors:
            raise ConfigurationError(
                f"MJCF joint {model.joint(int(jid[i])).name!r} has two torque "
                f"actuators ({_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, motors[i])} and "
                f"{_name(mj, model, mj.mjtObj.mjOBJ_ACTUATOR, a)}): keep one")
        motors[i] = a
        gain[i] = model.actuator_gainprm[a, 0]
        gear[i] = model.actuator_gear[a, 0]
        force_lo[i], force_hi[i] = -np.inf, np.inf
        if model.actuator_ctrllimited[a]:
            ctrl_lo[i], ctrl_hi[i] = model.actuator_ctrlrange[a]
        if model.actuator_forcelimited[a]:
            force_lo[i], force_hi[i] = model.actuator_forcerange[a]
        j = int(jid[i])
        if model.jnt_actfrclimited[j]:
            act_lo[i], act_hi[i] = model.jnt_actfrcrange[j]
    ctrl_of = getattr(model, "actuator_ctrladr", np.arange(model.nu))  # MuJoCo < 4: ctrl[a]
    return ActuatorBinding(
        gain=gain, gear=gear, ctrl_lo=ctrl_lo, ctrl_hi=ctrl_hi, force_lo=force_lo,
        force_hi=force_hi, act_lo=act_lo, act_hi=act_hi,
        motor_joint=np.array(sorted(motors), dtype=int) if motors else None,
        motor_ctrl=np.array([ctrl_of[motors[i]] for i in sorted(motors)], dtype=int))


def _index(indices) -> slice | np.ndarray:
    """An index array as a slice when it is a contiguous ascending range (faster to use)."""
    arr = np.asarray(indices, dtype=int)
    if len(arr) and np.array_equal(arr, np.arange(arr[0], arr[0] + len(arr))):
        return slice(int(arr[0]), int(arr[0]) + len(arr))
    return arr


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


def _tool(robot: Robot) -> tuple[str, np.ndarray]:
    """(last joint's name, the tool point in its frame [m]), as :meth:`Robot.with_payload`."""
    model = robot.model
    last = model.njoints - 1
    fid = max(i for i, f in enumerate(model.frames) if f.parentJoint == last)
    return model.names[last], model.frames[fid].placement.translation.copy()
