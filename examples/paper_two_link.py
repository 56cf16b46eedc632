"""The paper's 2-link arm from Python: NDO + ABSMC against the paper's two baselines.

Yang, Li & Tan (SPIE 12506, 2022), docs/design.md §5: point masses of 1 kg on 1 m links,
q_d = 0.2 sin(0.35 π t) on both joints from q(0) = (0.1, 0.1) rad, the paper's seeded
disturbance, control at 1 kHz, the plant by RK4 with Pinocchio's ABA. The same study as
``absmc paper`` (which also draws the figures), in a dozen lines of the library's API.

Run: ``python examples/paper_two_link.py [--duration 10]``
"""

import argparse

import numpy as np

import absmc


def main(duration: float) -> None:
    """Run the example (the module docstring says what it shows)."""
    robot = absmc.load_robot("paper")            # robots/two_link_paper.urdf
    reference = absmc.paper_reference()           # q_d = 0.2 sin(0.35 π t)
    gains = absmc.Gains.paper()                   # c1 = 4, k1 = 6, γ = 8, ... (§5)
    for cls in (absmc.SMC, absmc.ABSMC, absmc.NDOABSMC):
        ctrl = cls(robot, gains, dt=1e-3)
        result = absmc.simulate(ctrl, reference, duration=duration, q0=[0.1, 0.1],
                                disturbance=absmc.paper_disturbance(seed=0))
        z1 = result.q - result.q_ref              # the tracking error [rad], (N, 2)
        last = z1[len(z1) // 2:]                  # the second half of the run
        rms = np.sqrt(np.mean(last**2, axis=0))
        print(f"{ctrl.label:34s} RMS z1 over the 2nd half: {rms[0]:.2e}, {rms[1]:.2e} rad;"
              f"  max |τ| {np.abs(result.tau).max():6.1f} N·m  ({ctrl.path.name} path)")

    # The controller is an object with a small loop interface: reset once, call per period.
    ctrl = absmc.NDOABSMC(robot, gains, dt=1e-3)
    q, dq = np.array([0.1, 0.1]), np.zeros(2)
    ctrl.reset(q, dq)
    for k in range(int(round(duration / 1e-3))):  # your 1 kHz loop: measure, call, apply
        q_d, dq_d, ddq_d = reference(k * 1e-3)
        tau = ctrl(q, dq, q_d, dq_d, ddq_d)      # N·m; the observer and adaptive law advance
        ddq = robot.forward_dynamics(q, dq, tau)  # a stand-in plant (explicit Euler)
        q, dq = q + 1e-3 * dq, dq + 1e-3 * ddq
    print(f"hand-written loop: |q − q_d| at t = {duration:g} s: {np.abs(q - q_d).max():.1e} rad")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    main(parser.parse_args().duration)
