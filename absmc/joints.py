"""Which joints absmc controls, and locking the others (docs/design.md §7).

By default every actuated joint is controlled except gripper fingers and mimic joints,
which are locked at a set position: Pinocchio's ``buildReducedModel`` removes them from
the model, so M, C, G and the simulation see them as rigid. Mimic joints are always
locked: Pinocchio 4.1's CRBA and ABA do not support ``JointModelMimic``, so absmc does not
couple a mimic joint to its leader; it holds it where its leader's locked position puts it.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin

from absmc.errors import RobotModelError
from absmc.urdf import UrdfInfo

#: Joint-name words that mark a gripper or hand joint, or a wheel or suspension joint of
#: a mobile base mounted fixed (locked by default).
FINGER_PATTERN = re.compile(
    r"finger|gripper|grip|hand|thumb|index|middle|ring|pinky|little|knuckle|jaw|claw|"
    r"palm|digit|tip|wheel|caster|suspension",
    re.IGNORECASE,
)


def is_finger(name: str) -> bool:
    """Whether a joint name looks like a gripper, hand or wheel joint."""
    return bool(FINGER_PATTERN.search(name))


def mimic_joints(urdf: UrdfInfo | None) -> dict[str, tuple[str, float, float]]:
    """Mimic joints of a URDF: {follower: (leader, multiplier, offset)}."""
    if urdf is None:
        return {}
    return {j.name: (j.mimic, j.mimic_multiplier, j.mimic_offset) for j in urdf.joints
            if j.mimic is not None}


def default_controlled_joints(model: pin.Model, urdf: UrdfInfo | None) -> list[str]:
    """Every joint with a degree of freedom except fingers and mimic joints.

    A model whose joints are all fingers (a hand) keeps them all, mimic joints aside.
    """
    mimics = mimic_joints(urdf)
    names = [model.names[i] for i in range(1, model.njoints)
             if model.joints[i].nv > 0 and model.names[i] not in mimics]
    arm = [n for n in names if not is_finger(n)]
    return arm or names


def lock_joints(model: pin.Model, visual_model, controlled: list[str], q_lock: np.ndarray,
                urdf: UrdfInfo | None):
    """Remove every joint not in ``controlled`` from the model, fixed at ``q_lock``.

    Mimic joints are set from their leader's locked value before locking.

    Returns:
        (reduced model, reduced visual model or None, {locked joint: its q values}).

    Raises:
        RobotModelError: An unknown or mimic joint is asked for, or nothing is left.
    """
    movable = [model.names[i] for i in range(1, model.njoints) if model.joints[i].nv > 0]
    mimics = mimic_joints(urdf)
    unknown = [n for n in controlled if n not in movable]
    if unknown:
        raise RobotModelError(f"no movable joint named {unknown[0]!r}; the robot's joints are "
                              f"{', '.join(movable)}")
    mimic_asked = [n for n in controlled if n in mimics]
    if mimic_asked:
        n = mimic_asked[0]
        raise RobotModelError(f"joint {n!r} mimics {mimics[n][0]!r} and cannot be controlled "
                              "on its own; control its leader")
    if not controlled:
        raise RobotModelError("no joint left to control: choose at least one joint")
    q_lock = np.array(q_lock, dtype=float)
    for follower, (leader, mult, offset) in mimics.items():
        if model.existJointName(follower) and model.existJointName(leader):
            jf, jl = model.joints[model.getJointId(follower)], model.joints[
                model.getJointId(leader)]
            if jf.nq == 1 and jl.nq == 1:
                q_lock[jf.idx_q] = mult * q_lock[jl.idx_q] + offset
    locked_ids = [model.getJointId(n) for n in movable if n not in controlled]
    if not locked_ids:
        return model, visual_model, {}
    locked = {}
    for jid in locked_ids:
        j = model.joints[jid]
        locked[model.names[jid]] = q_lock[j.idx_q:j.idx_q + j.nq].copy()
    try:
        if visual_model is not None:
            reduced, reduced_visual = pin.buildReducedModel(model, visual_model, locked_ids,
                                                            q_lock)
        else:
            reduced, reduced_visual = pin.buildReducedModel(model, locked_ids, q_lock), None
    except (ValueError, RuntimeError) as exc:  # e.g. duplicate frame names in the URDF
        raise RobotModelError(f"Pinocchio cannot lock {', '.join(locked)}: "
                              f"{str(exc).splitlines()[0]}") from None
    return reduced, reduced_visual, locked
