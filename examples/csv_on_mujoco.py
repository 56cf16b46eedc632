"""A timed CSV trajectory tracked on a MuJoCo plant, checked before it runs.

The file (``docs/examples/ur5_moving_ends.csv``: a ``time`` column and one column per joint
by name, 81 rows, moving at both ends) becomes a C² spline with the data's own end
conditions, brought to rest after its last point (docs/design.md §11). The run as it will
be tracked (joined from the arm's state at home, the file, the stop) is checked against the
URDF's limits, the torque the model needs and a 1000 N·m/s torque-rate limit; then
``ndo_absmc`` tracks it on the same URDF compiled in MuJoCo, or on a MuJoCo model of your
own (``--mjcf docs/examples/ur5_mismatched.xml``: armature, damping and friction the
controller does not know). Needs ``pip install 'absmc[mujoco]'``.

Run: ``python examples/csv_on_mujoco.py [--trajectory FILE.csv] [--mjcf FILE.xml] [--duration S]``
"""

import argparse
from pathlib import Path

import numpy as np

import absmc
from absmc.feasibility import check
from absmc.plants import MujocoPlant
from absmc.trajectories import joined, load_trajectory

DOCS = Path(__file__).resolve().parent.parent / "docs" / "examples"


def main(trajectory: Path, mjcf: Path | None, duration: float | None) -> None:
    """Run the example (the module docstring says what it shows)."""
    ur5 = absmc.load_robot("ur5")
    dt = 1e-3
    # The file as a reference: not-a-knot spline, a minimum-jerk stop after its last point.
    planned = load_trajectory(trajectory, ur5)
    # Joined from where the arm is (at rest at home), matching q, q̇ and q̈: no step.
    reference = joined(planned, ur5.q_home, np.zeros(ur5.nv), ur5)
    report = check(ur5, reference, torque_rate_limit=1000.0)
    print(f"{trajectory.name}: {report.headline()}")
    if not report.ok:
        raise SystemExit(1)

    # The plant: the controller's URDF compiled in MuJoCo, or a user's MJCF.
    if mjcf is None:
        plant = MujocoPlant.from_robot(ur5, dt, torque_limit=True)
    else:
        plant = MujocoPlant.from_mjcf(mjcf, ur5, dt)
    ctrl = absmc.NDOABSMC(ur5, dt=dt, safety=absmc.Safety(torque_rate_limit=1000.0))
    run_time = reference.duration + 1.0 if duration is None else duration
    result = absmc.simulate(ctrl, reference, duration=run_time, plant=plant, q0=ur5.q_home)

    z1 = result.q - result.q_ref                  # the tracking error [rad], (N, 6)
    rms = np.sqrt(np.mean(z1**2, axis=0))
    print(f"{run_time:.2f} s on {'MuJoCo, ' + (mjcf.name if mjcf else 'the same URDF')}:")
    for name, value in zip(ur5.dof_joint_names, rms, strict=True):
        print(f"  {name:22s} RMS z1 {value:.2e} rad")
    print(f"  max |τ| {np.abs(result.tau).max():.1f} N·m, "
          f"{result.torque_limit_violations} torque-limit violations")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectory", type=Path, default=DOCS / "ur5_moving_ends.csv")
    parser.add_argument("--mjcf", type=Path, default=None, help="a MuJoCo model of your own")
    parser.add_argument("--duration", type=float, default=None,
                        help="run length [s]; the trajectory and its stop + 1 s by default")
    args = parser.parse_args()
    main(args.trajectory, args.mjcf, args.duration)
