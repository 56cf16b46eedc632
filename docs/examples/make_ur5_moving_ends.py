"""Write docs/examples/ur5_moving_ends.csv: a timed UR5 trajectory that starts and ends moving.

q = home + 0.3 sin(π t / 4) [rad] on every joint, t = 0 … 4 s in 81 rows, positions only
(no velocity or acceleration columns): at both ends each joint moves at ±0.3 π/4 ≈
0.236 rad/s. The README's trajectory section tracks it (``absmc track ur5 --trajectory``)
and compares it with the same shape given as a function.

Run: ``.venv/bin/python docs/examples/make_ur5_moving_ends.py``.
"""

from pathlib import Path

import numpy as np

import absmc
from absmc.trajectories import JointChart

AMPLITUDE = 0.3  # [rad]
OMEGA = np.pi / 4  # [rad/s]
DURATION = 4.0  # [s]
ROWS = 81


def main() -> Path:
    """Write the file next to this script and return its path."""
    robot = absmc.load_robot("ur5")
    chart = JointChart.of(robot)
    t = np.linspace(0.0, DURATION, ROWS)
    theta = chart.angles(robot.q_home) + AMPLITUDE * np.sin(OMEGA * t)[:, None]
    path = Path(__file__).with_name("ur5_moving_ends.csv")
    header = ",".join(["time", *chart.names])
    np.savetxt(path, np.column_stack([t, theta]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    return path


if __name__ == "__main__":
    print(f"wrote {main()}")
