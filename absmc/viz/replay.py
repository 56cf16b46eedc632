"""``show`` a robot at a configuration and ``replay`` simulation results in Meshcat.

Scene layout (Meshcat paths): ``/meshcat/absmc/<slot>`` per shown run, moved
side by side along x, holding ``robot`` (the run), ``ghost`` (the reference,
translucent), ``path/actual`` and ``path/reference`` (end-effector paths) and
``label``.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from absmc.errors import ConfigurationError, ShapeError
from absmc.robot import Robot
from absmc.simulate import SimulationResult
from absmc.viz.animation import add_pose_clip, frame_samples
from absmc.viz.errors import VizError
from absmc.viz.html import legend_html
from absmc.viz.output import ReplayOutput, publish
from absmc.viz.recorder import SceneRecorder
from absmc.viz.scene import (
    draw_label,
    draw_path,
    draw_robot,
    frame_scene,
    joint_poses,
    robot_parts,
    set_robot_pose,
)
from absmc.viz.server import DEFAULT_PORT

if TYPE_CHECKING:
    from pathlib import Path

    import meshcat
    from numpy.typing import ArrayLike

#: Colours of the runs' actual end-effector paths, in order.
PALETTE = ("#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")
#: The reference: ghost robot (RGBA) and path colour.
GHOST_RGBA = (0.1, 0.7, 0.3, 0.3)
REFERENCE_COLOUR = "#1a9641"
#: Default animation frame rate [1/s].
DEFAULT_FPS = 30.0


def show(robot: Robot, q: ArrayLike | None = None, *, viewer: meshcat.Visualizer | None = None,
         html_path: str | Path | None = None, live: bool = False, open_browser: bool = False,
         port: int = DEFAULT_PORT) -> ReplayOutput:
    """Show ``robot`` at configuration ``q`` (its ``q_home`` by default).

    Args:
        robot: Any absmc robot; without drawable meshes it is drawn as simple shapes.
        q: Configuration (nq,).
        viewer: A ``meshcat.Visualizer`` to draw into; then no server is started.
        html_path: Also write the self-contained page here.
        live: Start a Meshcat server on 127.0.0.1 and show the robot there.
        open_browser: Open the live viewer (else the page) in a browser, if possible.
        port: Wanted web port of the live server.

    Returns:
        The scene; shown inline when it ends a notebook cell.

    Raises:
        ShapeError, NonFiniteError: ``q`` is not a configuration of ``robot``.
        OutputError: ``html_path`` cannot be written.
    """
    q = robot.check_q(robot.q_home if q is None else q, "q")
    parts, skeleton = robot_parts(robot)
    model, data = robot.model, robot.model.createData()
    recorder = SceneRecorder()
    node = recorder.visualizer[f"absmc/{_key(robot.name)}/robot"]
    joints = draw_robot(node, model, parts)
    moving = [j for j in joints if j > 0]
    set_robot_pose(node, model, moving, joint_poses(model, data, q, moving))
    lower, upper = _extent(model, data, [q])
    frame_scene(recorder.visualizer, lower, upper, azimuth=0.5)
    note = [("#888", "drawn as joints and links (no meshes)")] if skeleton else []
    out = ReplayOutput(scene=recorder, title=f"absmc · {robot.name}",
                       legend=legend_html(robot.name, note), slots=(f"absmc/{_key(robot.name)}",),
                       n_frames=0, fps=0.0, duration=0.0, skeleton=skeleton)
    return publish(out, html_path=html_path, live=live, open_browser=open_browser,
                   viewer=viewer, port=port)


def replay(robot: Robot, results: SimulationResult | Sequence[SimulationResult],
           labels: Sequence[str] | None = None, *, html_path: str | Path | None = None,
           live: bool = False, open_browser: bool = False, fps: float = DEFAULT_FPS,
           frame: str | None = None, viewer: meshcat.Visualizer | None = None,
           port: int = DEFAULT_PORT, title: str | None = None) -> ReplayOutput:
    """Replay runs of ``robot`` as a Meshcat animation at real-time speed.

    Each run gets its own robot, side by side along x and labelled: the robot follows
    ``q``, a translucent ghost follows ``q_ref``, and lines trace the end effector's
    actual and reference paths. The page's panel plays, pauses and scrubs.

    Args:
        robot: The robot the runs were simulated on.
        results: One run or several (e.g. the paper's three controllers).
        labels: One label per run; the controllers' names by default.
        html_path: Write the self-contained page here (no server needed to view it).
        live: Start a Meshcat server on 127.0.0.1 and play the replay there; if it
            cannot start, the static page is written instead (to a temporary file
            when ``html_path`` is not given) and a one-line message says where.
        open_browser: Open the live viewer (else the page) in a browser, if possible.
        fps: Animation frame rate [1/s], at most the runs' sampling rate.
        frame: Name of the end-effector frame; the model's last frame by default.
        viewer: A ``meshcat.Visualizer`` to play into; then no server is started.
        port: Wanted web port of the live server; the next free one if it is busy.
        title: Page title.

    Returns:
        The scene, its animation's size and where it went.

    Raises:
        ConfigurationError: No runs, bad ``labels`` or ``fps``.
        ShapeError: A run's q does not fit ``robot``.
        VizError: ``frame`` is not a frame of the robot.
        OutputError: ``html_path`` cannot be written.
    """
    runs, labels = _checked_runs(robot, results, labels, fps)
    fid = _frame_id(robot.model, frame)
    rate, sampled = _sampled(runs, fps)

    parts, skeleton = robot_parts(robot)
    model, data = robot.model, robot.model.createData()
    moving = [j for j in sorted({p.joint for p in parts}) if j > 0]
    lower, upper, spacing, label_width = _layout(model, data, sampled)

    recorder = SceneRecorder()
    vis = recorder.visualizer
    animation = Animation()
    slots = []
    for i, (label, (qs, qs_ref)) in enumerate(zip(_unique_keys(labels), sampled, strict=True)):
        slot = f"absmc/{label}"
        slots.append(slot)
        offset = np.eye(4)
        offset[0, 3] = i * spacing
        vis[slot].set_transform(offset)
        colour = PALETTE[i % len(PALETTE)]
        for part, q_series, rgba in (("robot", qs, None), ("ghost", qs_ref, GHOST_RGBA)):
            _animate_robot(vis[f"{slot}/{part}"], animation, model, data, parts, moving,
                           q_series, rgba, rate)
        draw_path(vis[f"{slot}/path/reference"], _frame_path(model, data, fid, qs_ref),
                  int(REFERENCE_COLOUR[1:], 16))
        draw_path(vis[f"{slot}/path/actual"], _frame_path(model, data, fid, qs),
                  int(colour[1:], 16))
        centre_x = 0.5 * (lower[0] + upper[0])
        draw_label(vis[f"{slot}/label"], labels[i], label_width,
                   np.array([centre_x, 0.5 * (lower[1] + upper[1]), upper[2] + 0.1 * label_width]))
    n_frames = max(len(qs) for qs, _ in sampled)
    vis.set_animation(animation, play=True, repetitions=1)
    scene_upper = upper + np.array([(len(runs) - 1) * spacing, 0.0, 0.4 * label_width])
    frame_scene(vis, lower, scene_upper, azimuth=0.0 if len(runs) > 1 else 0.5)

    name = model.frames[fid].name
    out = ReplayOutput(
        scene=recorder, title=title or f"absmc · {robot.name} · {', '.join(labels)}",
        legend=legend_html(f"{robot.name}: end-effector frame {name!r}",
                           _legend_entries(labels, skeleton)),
        slots=tuple(slots), n_frames=n_frames, fps=rate, duration=(n_frames - 1) / rate,
        skeleton=skeleton)
    return publish(out, html_path=html_path, live=live, open_browser=open_browser,
                   viewer=viewer, port=port)


def _checked_runs(robot: Robot, results: SimulationResult | Sequence[SimulationResult],
                  labels: Sequence[str] | None, fps: float
                  ) -> tuple[list[SimulationResult], list[str]]:
    """The runs of :func:`replay` and one label each, checked against ``robot`` and ``fps``.

    Raises:
        ConfigurationError: No runs, bad ``labels`` or ``fps``.
        ShapeError: A run's q or q_ref does not fit ``robot``.
    """
    runs = [results] if isinstance(results, SimulationResult) else list(results)
    if not runs:
        raise ConfigurationError("replay needs at least one SimulationResult")
    labels = [r.controller for r in runs] if labels is None else [str(x) for x in labels]
    if len(labels) != len(runs):
        raise ConfigurationError(f"{len(labels)} labels for {len(runs)} results")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigurationError(f"fps = {fps!r} must be a finite number > 0 [1/s]")
    for run, label in zip(runs, labels, strict=True):
        for name in ("q", "q_ref"):
            shape = getattr(run, name).shape
            if len(shape) != 2 or shape[1] != robot.nq or shape[0] != len(run.t):
                raise ShapeError(f"result {label!r}: {name}.shape={shape} does not fit "
                                 f"{len(run.t)} samples of robot {robot.name!r} (nq={robot.nq})")
    return runs, labels


def _sampled(runs: list[SimulationResult], fps: float) -> tuple[float, list[tuple]]:
    """The animation's frame rate [1/s], at most ``fps``, and each run's (q, q_ref) at it."""
    rate = min([fps] + [1.0 / r.dt for r in runs if r.dt > 0])
    sampled = []
    for run in runs:
        idx, _ = frame_samples(run.t, rate)
        sampled.append((run.q[idx], run.q_ref[idx]))
    return rate, sampled


def _layout(model: pin.Model, data: pin.Data, sampled: list[tuple]
            ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Where the runs go: the box [lower, upper] [m] around every sampled pose.

    Returns:
        ``lower``, ``upper``, the runs' spacing along x [m] and the labels' width [m].
    """
    lower, upper = _extent(model, data, [q for qs in sampled for q in np.vstack(qs)])
    width = upper[0] - lower[0]
    return lower, upper, 1.25 * width + 0.2, min(0.5 * width, 1.0)


def _animate_robot(node, animation: Animation, model: pin.Model, data: pin.Data, parts,
                   moving: list[int], q_series: np.ndarray, rgba, rate: float) -> None:
    """Draw the robot at ``node`` and animate it along ``q_series`` at ``rate`` [1/s].

    ``rgba`` is one colour for every part (the ghost), or ``None`` for the parts' own; each
    moving joint gets its clip in ``animation``.
    """
    draw_robot(node, model, parts, rgba)
    poses = [joint_poses(model, data, q, moving) for q in q_series]
    set_robot_pose(node, model, moving, poses[0])
    for k, j in enumerate(moving):
        add_pose_clip(animation, node[model.names[j]].path, [p[k] for p in poses], rate)


def _legend_entries(labels: list[str], skeleton: bool) -> list[tuple[str, str]]:
    """The legend's (colour, text): each run's, the reference's, and a skeleton's note."""
    entries = [(PALETTE[i % len(PALETTE)], label) for i, label in enumerate(labels)]
    entries.append((REFERENCE_COLOUR, "reference (ghost, path)"))
    if skeleton:
        entries.append(("#888", "drawn as joints and links (no meshes)"))
    return entries


def _frame_id(model: pin.Model, frame: str | None) -> int:
    if frame is None:
        return model.nframes - 1
    if not model.existFrame(frame):
        names = [f.name for f in model.frames]
        close = difflib.get_close_matches(frame, names, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise VizError(f"robot has no frame {frame!r}{hint}")
    return model.getFrameId(frame)


def _frame_path(model: pin.Model, data: pin.Data, fid: int, qs: np.ndarray) -> np.ndarray:
    """World positions (K, 3) [m] of frame ``fid`` along ``qs``."""
    points = np.empty((len(qs), 3))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        points[k] = data.oMf[fid].translation
    return points


def _extent(model: pin.Model, data: pin.Data, qs) -> tuple[np.ndarray, np.ndarray]:
    """Box [lower, upper] [m] around every frame origin over ``qs``, with a margin."""
    lower, upper = np.full(3, np.inf), np.full(3, -np.inf)
    for q in qs:
        pin.framesForwardKinematics(model, data, q)
        points = np.array([f.translation for f in data.oMf])
        lower, upper = np.minimum(lower, points.min(0)), np.maximum(upper, points.max(0))
    margin = 0.1 * max(float(np.max(upper - lower)), 0.5)
    return lower - margin, upper + margin


def _key(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text) or "run"


def _unique_keys(labels: list[str]) -> list[str]:
    keys: list[str] = []
    for label in labels:
        key, n = _key(label), 2
        while key in keys:
            key, n = f"{_key(label)}_{n}", n + 1
        keys.append(key)
    return keys
