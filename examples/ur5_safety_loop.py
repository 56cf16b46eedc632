"""The UR5 behind the safety layer, run by absmc's fixed-rate loop on a simulated arm.

What a real torque-controlled arm gets (docs/design.md §8.5): the safety layer inside the
controller's step (saturation at the URDF's effort limits, a 1000 N·m/s torque-rate limit,
a brake inside 0.3 rad of a position limit, the URDF's velocity limits as a fault) and
:func:`absmc.loop.run_loop`, which calls it once per period on an absolute time grid and
measures its jitter. Here the "robot" is :class:`absmc.loop.SimulatedInterface`: a
Pinocchio plant carrying a 1 kg payload the controller does not know, paced at wall-clock
rate. A real arm is a class with ``read()`` and ``write(tau)`` in its place
(docs/guide/safety-loop.md).

Run: ``python examples/ur5_safety_loop.py [--duration 3] [--unpaced]``. Paced at 1 kHz the
loop needs a quiet core: on a busy machine it stops with a fault after 5 late periods in a
row, as it would on a robot (``--unpaced`` runs the periods back to back instead).
"""

import argparse

import numpy as np

import absmc
from absmc.loop import SimulatedInterface, run_loop
from absmc.plants import PinocchioPlant
from absmc.trajectories import QuinticMove


def main(duration: float, realtime: bool) -> None:
    """Run the example (the module docstring says what it shows)."""
    ur5 = absmc.load_robot("ur5")
    dt = 1e-3
    safety = absmc.Safety(effort_limit=True,         # saturate at the URDF's effort limits
                          torque_rate_limit=1000.0,  # N·m/s per joint
                          position_margin=0.3,       # rad: brake inside this margin
                          velocity_limit=True,       # fault above the URDF's velocity limits
                          hold_periods=5)            # NaN measurement: hold τ, then fault
    ctrl = absmc.NDOABSMC(ur5, dt=dt, safety=safety)  # gains by the rule: Gains.for_robot

    # A minimum-jerk move from home over 2 s (peak speed 0.9 rad/s), then held.
    home = ur5.q_home
    goal = home + np.array([0.5, -0.3, 0.4, 0.2, -0.2, 0.3])
    reference = QuinticMove(home, goal, 2.0, ur5)

    # The simulated arm: the UR5 with 1 kg at the tool, saturating at its effort limits.
    plant = PinocchioPlant(ur5.with_payload(1.0), dt, torque_limit=True)
    arm = SimulatedInterface(plant, home, realtime=realtime)

    worst = np.zeros(1)

    def record(k, t, q, v, tau):                     # called after each write
        q_d, _, _ = reference(t)
        worst[0] = max(worst[0], float(np.abs(q - q_d).max()))

    # Paced, 5 late periods in a row are a fault (the default); back to back, lateness
    # measures only the machine's load, so it is not one.
    loop = run_loop(ctrl, reference, arm, duration=duration, on_period=record,
                    late_limit=5 if realtime else 10**9)
    print(loop.text())                             # rate, jitter, compute, late periods
    print(f"largest |q − q_d| {worst[0]:.2e} rad; fault: {ctrl.fault}")
    report = ctrl.safety_report()                    # {kind: {joint: periods}, "fault": ...}
    for kind, joints in report.items():
        if kind != "fault" and any(joints.values()):
            print(f"  {kind}: {sum(joints.values())} periods "
                  f"({', '.join(f'{j} {n}' for j, n in joints.items() if n)})")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="run length [s]")
    parser.add_argument("--unpaced", action="store_true", help="periods back to back")
    args = parser.parse_args()
    main(args.duration, realtime=not args.unpaced)
