"""``absmc info ROBOT``: what a user checks before running a robot."""

from __future__ import annotations

import numpy as np

from absmc.controllers import CONTROLLERS, NDOABSMC
from absmc.gains import Gains
from absmc.joints import mimic_joints
from absmc.robot import Robot


def _fmt(x: float) -> str:
    return "none" if not np.isfinite(x) else f"{x:.4g}"


def robot_info(robot: Robot) -> str:
    """A text report of a robot.

    Joints with their slices and limits, masses, controlled and locked joints, the
    default gains and the registered controllers.
    """
    m = robot.model
    lines = [f"robot {robot.name}: nq = {robot.nq}, nv = {robot.nv}, "
             f"gravity {robot.gravity_magnitude:.3g} m/s²"]
    if robot.urdf is not None:
        lines.append(f"URDF: {robot.urdf.path}")
    lines.append("")
    lines.append(f"{'controlled joint':<28s} {'type':<24s} {'q slice':>8s} {'v slice':>8s} "
                 f"{'lower':>9s} {'upper':>9s} {'vel':>7s} {'effort':>7s} {'body kg':>8s}")
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    vel, eff = robot.velocity_limit, robot.effort_limit
    for i in range(1, m.njoints):
        j = m.joints[i]
        qs = f"{j.idx_q}:{j.idx_q + j.nq}"
        vs = f"{j.idx_v}:{j.idx_v + j.nv}"
        if j.nq == 1:
            lim = f"{_fmt(lo[j.idx_q]):>9s} {_fmt(hi[j.idx_q]):>9s}"
        else:
            lim = f"{'—':>9s} {'—':>9s}"
        lines.append(f"{m.names[i]:<28s} {j.shortname():<24s} {qs:>8s} {vs:>8s} {lim} "
                     f"{_fmt(vel[j.idx_v]):>7s} {_fmt(eff[j.idx_v]):>7s} "
                     f"{m.inertias[i].mass:8.3f}")
    total = sum(m.inertias[i].mass for i in range(m.njoints))
    lines.append(f"total mass {total:.3f} kg (locked joints' bodies included)")
    no_limit = [robot.dof_joint_names[i] for i in range(robot.nv) if not np.isfinite(eff[i])]
    if no_limit:
        lines.append(f"no effort limit (0, missing or inf): {', '.join(no_limit)}")
    if robot.locked_joints:
        lines.append("")
        lines.append("locked (not controlled; rigid at):")
        for name, value in robot.locked_joints.items():
            lines.append(f"  {name} = {np.round(value, 4).tolist()}")
    mimics = mimic_joints(robot.urdf)
    if mimics:
        lines.append("mimic joints (always locked): " + ", ".join(
            f"{f} follows {lead} (×{mult:g} + {off:g})" for f, (lead, mult, off) in mimics.items()))
    lines.append("")
    lines.append(f"home configuration: {np.round(robot.q_home, 4).tolist()}")
    gains = Gains.for_robot(robot)
    path = NDOABSMC(robot, gains).path
    lines.append(f"control step: {path.name}: {_PATHS[path.name]}"
                 + (f" ({path.reason})" if path.reason else ""))
    lines.append("default gains (Gains.for_robot, docs/design.md §7 rule): "
                 + ", ".join(f"{k}={_gain(v)}" for k, v in gains.to_dict().items()))
    lines.append("controllers (--controller), each with its default gains:")
    for name, cls in CONTROLLERS.items():
        label = f" ({cls.label})" if cls.label else ""
        if cls.gains_class is Gains:
            lines.append(f"  {name}{label}: the gains above")
        else:
            own = cls.gains_class.for_robot(robot).to_dict()
            lines.append(f"  {name}{label}: {cls.gains_class.__name__}.for_robot: "
                         + ", ".join(f"{k}={_gain(v)}" for k, v in own.items()))
    return "\n".join(lines)


#: What runs a control step on each path (docs/design.md §8.1).
_PATHS = {"native": "absmc._native runs Pinocchio's passes and the compiled stages in one call",
          "bindings": "Pinocchio's Python bindings, then the compiled stages",
          "python": "the law in Python"}


def _gain(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.4g}"
