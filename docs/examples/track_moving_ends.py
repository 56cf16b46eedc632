"""Track docs/examples/ur5_moving_ends.csv and the same shape as a function; print both.

The file is q = home + 0.3 sin(π t / 4) on every joint over 4 s, 81 rows, positions only
(``make_ur5_moving_ends.py``). Both runs are ndo_absmc behind ``absmc track``'s default
safety layer (effort saturation, 1000 N·m/s), from rest at home, joined the same way
(docs/design.md §11.2), for the file's run length (its stop included, + 1 s, as ``absmc
track`` runs it). Printed: the steady RMS z1 of each (worst joint, §6), their ratio, and
the largest per-period torque change |τ_k − τ_{k−1}| near the file's start (t ≤ 0.6 s)
and end (t ≥ 3.9 s) against the interior's and against the torque the file's own
acceleration needs, max |M(q_d) q̈_d| over the file.

Run: ``.venv/bin/python docs/examples/track_moving_ends.py``.
"""

from pathlib import Path

import numpy as np

import absmc
from absmc.references import SinusoidReference
from absmc.track import DEFAULT_SAFETY, TrackScenario, run_track, track_metrics
from absmc.trajectories import load_trajectory

FILE = Path(__file__).with_name("ur5_moving_ends.csv")


def run(robot, trajectory, duration):
    """(steady RMS z1 [rad] of the worst joint, the run's result) of ndo_absmc."""
    scenario = TrackScenario(duration=duration, controllers=("ndo_absmc",),
                             safety=DEFAULT_SAFETY, trajectory=trajectory)
    setup, _, results = run_track(robot, scenario)
    return max(track_metrics(setup, results)["ndo_absmc"].rms_error_rad), results["ndo_absmc"]


def main() -> None:
    """Run both and print the figures."""
    robot = absmc.load_robot("ur5")
    trajectory = load_trajectory(FILE, robot)
    duration = trajectory.duration + 1.0  # absmc track's default run length
    shape = SinusoidReference(0.3, np.pi / 4, center=robot.q_home, robot=robot)
    rms_file, res = run(robot, trajectory, duration)
    rms_function, _ = run(robot, shape, duration)
    t, step = res.t[1:], np.abs(np.diff(res.tau, axis=0)).max(axis=1)
    q, _, a = trajectory.sample(np.linspace(0.0, 4.0, 401), robot.nq, robot.nv)
    needs = max(np.abs(robot.mass_matrix(qk) @ ak).max() for qk, ak in zip(q, a, strict=True))
    print(f"steady RMS z1: file {rms_file:.3g} rad, function {rms_function:.3g} rad, "
          f"ratio {rms_file / rms_function:.3g}")
    print(f"largest |Δτ| per period: start {step[t <= 0.6].max():.3g} N·m, end "
          f"{step[t >= 3.9].max():.3g} N·m, interior {step[(t > 0.6) & (t < 3.9)].max():.3g}"
          f" N·m; the file's own max |M q̈_d| = {needs:.3g} N·m")
    layer = res.info["safety"]
    print(f"rate-limited periods: {sum(layer['rate_limited'].values())}; fault: "
          f"{layer['fault']}; final |z1| {np.abs(res.z1[-1]).max():.2g} rad")


if __name__ == "__main__":
    main()
