"""Drawing into a Meshcat tree: robots, end-effector paths, labels, camera.

A robot is drawn as one node per joint, ``<robot>/<joint>/<part>``: the parts keep
their fixed placement in the joint's frame, so moving the robot (or animating it)
only sets one transform per joint.
"""

from __future__ import annotations

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from absmc.robot import Robot
from absmc.viz.geometry import Part, material, visual_parts
from absmc.viz.skeleton import skeleton_parts

#: Meshcat's default camera: vertical field of view [deg].
CAMERA_FOV_DEG = 75.0
#: Camera elevation above the horizon, looking at the scene's centre [rad].
CAMERA_ELEVATION = 0.3


def robot_parts(robot: Robot) -> tuple[list[Part], bool]:
    """The robot's visual parts, or its skeleton when it has no drawable geometry.

    Returns:
        The parts and whether they are the skeleton fallback.
    """
    parts = visual_parts(robot.visual_model)
    if parts:
        return parts, False
    return skeleton_parts(robot.model), True


def draw_robot(node: meshcat.Visualizer, model: pin.Model, parts: list[Part],
               rgba: tuple[float, float, float, float] | None = None) -> list[int]:
    """Send the robot's parts once under ``node``, one child node per joint.

    Args:
        node: The robot's Meshcat node.
        model: Its Pinocchio model (joint names).
        parts: What to draw.
        rgba: One colour for every part (a ghost), or ``None`` for the parts' own.

    Returns:
        The joints that carry parts, in increasing order.
    """
    for part in parts:
        child = node[f"{model.names[part.joint]}/{part.name}"]
        child.set_object(mg.Mesh(part.geometry, material(rgba or part.rgba)))
        child.set_transform(part.placement)
    return sorted({part.joint for part in parts})


def joint_poses(model: pin.Model, data: pin.Data, q: np.ndarray,
                joints: list[int]) -> list[np.ndarray]:
    """World poses (4, 4) of ``joints`` at configuration ``q``."""
    pin.forwardKinematics(model, data, q)
    return [data.oMi[j].homogeneous for j in joints]


def set_robot_pose(node: meshcat.Visualizer, model: pin.Model, joints: list[int],
                   poses: list[np.ndarray]) -> None:
    """Place a robot drawn by :func:`draw_robot` (one transform per joint)."""
    for j, pose in zip(joints, poses, strict=True):
        node[model.names[j]].set_transform(pose)


def draw_path(node: meshcat.Visualizer, points: np.ndarray, colour: int) -> None:
    """A polyline through ``points`` (n, 3) [m] in colour ``0xRRGGBB``."""
    geometry = mg.PointsGeometry(np.asarray(points, dtype=np.float32).T)
    node.set_object(mg.Line(geometry, mg.LineBasicMaterial(color=colour, linewidth=2)))


class _PlaneGeometry(mg.Geometry):
    """three.js PlaneGeometry (meshcat 0.3.2 has no Python class for it)."""

    def __init__(self, width: float, height: float):
        super().__init__()
        self.width, self.height = width, height

    def lower(self, object_data) -> dict:
        return {"uuid": self.uuid, "type": "PlaneGeometry",
                "width": self.width, "height": self.height}


def draw_label(node: meshcat.Visualizer, text: str, width: float, position: np.ndarray) -> None:
    """Black text on a square plane ``width`` [m] wide, upright and facing −y.

    Meshcat's viewer draws "_text" textures on a 256 px canvas, text centred and
    shrunk to fit its width.
    """
    texture = mg.GenericTexture({"type": "_text", "text": text, "font_size": 40,
                                 "font_face": "sans-serif"})
    face = mg.MeshBasicMaterial(map=texture, transparent=True, depthWrite=False)
    node.set_object(mg.Mesh(_PlaneGeometry(width, width), face))
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.0)  # plane xy → world xz
    T[:3, 3] = position
    node.set_transform(T)


def _floor_grid(lower: np.ndarray, upper: np.ndarray) -> mg.LineSegments:
    """Grey grid lines in the plane z = 0 over the box's x-y extent, 10-20 cells across."""
    size = float(max(upper[0] - lower[0], upper[1] - lower[1]))
    step = 10.0 ** np.floor(np.log10(size / 10))
    step *= 5 if size / step > 50 else 2 if size / step > 20 else 1
    xs = np.arange(np.floor(lower[0] / step), np.ceil(upper[0] / step) + 1) * step
    ys = np.arange(np.floor(lower[1] / step), np.ceil(upper[1] / step) + 1) * step
    ends = [((x, ys[0], 0.0), (x, ys[-1], 0.0)) for x in xs]
    ends += [((xs[0], y, 0.0), (xs[-1], y, 0.0)) for y in ys]
    points = np.array([p for pair in ends for p in pair], dtype=np.float32).T
    return mg.LineSegments(mg.PointsGeometry(points), mg.LineBasicMaterial(color=0x999999))


def frame_scene(vis: meshcat.Visualizer, lower: np.ndarray, upper: np.ndarray,
                azimuth: float = 0.0, root: str = "absmc") -> None:
    """Centre the box [lower, upper] [m] at the origin and aim the camera at it.

    Meshcat's orbit controls turn about the world origin, so the scene (``root``)
    is moved rather than the camera's target. Meshcat's grid and axes, which would
    no longer mark the robots' floor and origin, are replaced by a grid on z = 0 of
    ``root``. The camera looks from −y (the front), turned by ``azimuth`` [rad]
    about z towards +x, from slightly above, at a distance that fits the box in a
    4:3 view.
    """
    centre = 0.5 * (lower + upper)
    half = np.maximum(0.5 * (upper - lower), 0.05)
    shift = np.eye(4)
    shift[:3, 3] = -centre
    vis[root].set_transform(shift)
    vis[f"{root}/floor"].set_object(_floor_grid(lower, upper))
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    tan_v = np.tan(np.radians(CAMERA_FOV_DEG) / 2)
    tan_h = tan_v * 4.0 / 3.0  # a 4:3 window
    across = half[0] * np.cos(azimuth) + half[1] * abs(np.sin(azimuth))  # seen width / 2
    depth = half[0] * abs(np.sin(azimuth)) + half[1] * np.cos(azimuth)
    distance = 1.1 * max(across / tan_h, half[2] / tan_v) + depth
    x, y, z = distance * np.array([np.sin(azimuth) * np.cos(CAMERA_ELEVATION),
                                   -np.cos(azimuth) * np.cos(CAMERA_ELEVATION),
                                   np.sin(CAMERA_ELEVATION)])
    # The camera sits in Meshcat's y-up "rotated" frame (x, y, z)_world = (x, −z, y)_camera,
    # so world (x, y, z) is camera (x, z, −y).
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])
    vis["/Background"].set_property("top_color", [0.97, 0.97, 0.98])
    vis["/Background"].set_property("bottom_color", [0.74, 0.77, 0.82])
