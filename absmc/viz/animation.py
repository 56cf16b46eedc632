"""Real-time Meshcat animations of joint poses.

A run sampled at the control period h is shown at ``fps`` frames per second: frame
k shows the sample nearest to t = k / fps, so playback runs at real-time speed.
Each animated node gets one clip with a position and a quaternion track.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from meshcat.animation import Animation, AnimationClip, AnimationTrack
from meshcat.path import Path


def frame_samples(t: np.ndarray, fps: float) -> tuple[np.ndarray, float]:
    """The sample index shown at each frame, and the frame rate used.

    Args:
        t: Sample times (N+1,) [s], uniformly spaced.
        fps: Wanted frame rate [1/s]; lowered to the sampling rate if that is slower.

    Returns:
        Indices into ``t`` (K,), one per frame k = 0..K-1 at t[0] + k / fps, and the
        frame rate [1/s].
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return np.zeros(1, dtype=int), float(fps)
    dt = float(t[1] - t[0])
    fps = min(float(fps), 1.0 / dt)
    n_frames = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    idx = np.rint(np.arange(n_frames) / fps / dt).astype(int)
    return np.minimum(idx, len(t) - 1), fps


def _quaternion_xyzw(rotation: np.ndarray) -> list[float]:
    return [float(c) for c in pin.Quaternion(rotation).coeffs()]  # x, y, z, w as three.js


def add_pose_clip(animation: Animation, path: Path, poses: list[np.ndarray], fps: float) -> None:
    """Animate the node at ``path`` through ``poses`` ((4, 4) each), one per frame.

    Args:
        animation: The animation to extend.
        path: The node's Meshcat path.
        poses: Its pose at frames 0, 1, ... (relative to its parent node).
        fps: Frames per second.
    """
    frames = list(range(len(poses)))
    position = AnimationTrack("position", "vector3", frames,
                              [[float(x) for x in T[:3, 3]] for T in poses])
    quaternion = AnimationTrack("quaternion", "quaternion", list(frames),
                                [_quaternion_xyzw(T[:3, :3]) for T in poses])
    animation.clips[path] = AnimationClip(
        tracks={"position": position, "quaternion": quaternion}, fps=fps)
