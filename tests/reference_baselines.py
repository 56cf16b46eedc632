"""Plain NumPy versions of the computed-torque baselines (docs/design.md §12.2–12.3)."""

from __future__ import annotations

import pinocchio as pin
from reference_impl import MO, NDO, dynamics


class ComputedTorque:
    """τ = M (q̈_d − K_d ż1 − K_p z1) + C q̇ + G (− d̂)."""

    def __init__(self, robot, gains, dt, observer=None):
        self.robot, self.dt, self.observer = robot, float(dt), observer
        self.g = gains.for_joints(robot.nv)

    def reset(self):
        self.tau_prev = None
        if self.observer is not None:
            self.observer.reset(self.robot.nv)

    def __call__(self, q, v, q_d, v_d, a_d):
        z1, dz1 = pin.difference(self.robot.model, q_d, q), v - v_d
        t = dynamics(self.robot, q, v)
        tau = t["M"] @ (a_d - self.g["kd"] * dz1 - self.g["kp"] * z1) + t["nle"]
        if self.observer is not None:
            tau = tau - self.observer.update(v, t, self.tau_prev)
        self.tau_prev = tau
        return tau.copy()

    @property
    def d_hat(self):
        return None if self.observer is None else self.observer.d_hat.copy()

    D_hat_or_none = None


PLAIN = {
    "computed_torque": ComputedTorque,
    "computed_torque_mo": lambda r, g, dt: ComputedTorque(r, g, dt, MO(g.k_o, dt)),
    "computed_torque_ndo": lambda r, g, dt: ComputedTorque(r, g, dt, NDO(g.eps, dt)),
}
