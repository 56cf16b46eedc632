"""Simple shapes for a robot without meshes: its joints, links and frames.

Spheres at the joint origins, cylinders between consecutive joint origins and from
a joint to each of its fixed frames (tool flanges, end-effectors), small spheres at
those frames. Sizes follow the robot's length.
"""

from __future__ import annotations

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from absmc.viz.geometry import Part

JOINT_RGBA = (0.9, 0.45, 0.1, 1.0)
LINK_RGBA = (0.45, 0.5, 0.6, 1.0)
FRAME_RGBA = (0.2, 0.6, 0.3, 1.0)


def _segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose (4, 4) of a Meshcat cylinder (axis y, centred) spanning a → b."""
    axis = b - a
    y = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    T[:3, 3] = 0.5 * (a + b)
    return T


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def skeleton_parts(model: pin.Model) -> list[Part]:
    """Parts that draw ``model`` as joints, links and frames.

    Args:
        model: A Pinocchio model.
    """
    segments = []  # (name, joint the segment is fixed to, start, end) in that joint's frame
    for j in range(1, model.njoints):
        p = model.jointPlacements[j].translation
        if np.linalg.norm(p) > 1e-9:
            segments.append((f"link_{model.names[j]}", model.parents[j], np.zeros(3), p.copy()))
    tips = []  # (name, joint, position) of fixed frames away from their joint
    for frame in model.frames:
        p = frame.placement.translation
        if frame.type == pin.FrameType.FIXED_JOINT and np.linalg.norm(p) > 1e-9:
            segments.append((f"link_{frame.name}", frame.parentJoint, np.zeros(3), p.copy()))
            tips.append((f"frame_{frame.name}", frame.parentJoint, p.copy()))
    lengths = [np.linalg.norm(b - a) for _, _, a, b in segments]
    size = max(lengths) if lengths else 0.2
    r_joint = float(np.clip(0.08 * size, 0.01, 0.08))
    parts = [Part(f"joint_{model.names[j]}", j, np.eye(4), mg.Sphere(r_joint), JOINT_RGBA)
             for j in range(1, model.njoints)]
    for (name, joint, a, b), length in zip(segments, lengths, strict=True):
        parts.append(Part(name, joint, _segment(a, b),
                          mg.Cylinder(float(length), 0.4 * r_joint), LINK_RGBA))
    parts += [Part(name, joint, _translation(p), mg.Sphere(0.6 * r_joint), FRAME_RGBA)
              for name, joint, p in tips]
    return [Part(part.name.replace("/", "_"), part.joint, part.placement, part.geometry,
                 part.rgba) for part in parts]
