"""Plain NumPy versions of the computed-torque and Slotine–Li baselines (design.md §12)."""

from __future__ import annotations

import numpy as np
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
    "slotine_li": lambda r, g, dt: SlotineLi(r, g, dt),
    "computed_torque": ComputedTorque,
    "computed_torque_mo": lambda r, g, dt: ComputedTorque(r, g, dt, MO(g.k_o, dt)),
    "computed_torque_ndo": lambda r, g, dt: ComputedTorque(r, g, dt, NDO(g.eps, dt)),
}


class SlotineLi:
    """τ = Y(q, q̇, q̇_r, q̈_r) θ̂ − K_D s + armature q̈_r, θ̂ −= h Γ Yᵀ s (design.md §12.9).

    Y from Pinocchio's RNEA regressor by polarization, written out here once more.
    """

    def __init__(self, robot, gains, dt):
        self.robot, self.dt, self.observer = robot, float(dt), None
        self.g = gains.for_joints(robot.nv)
        model = robot.model
        self.theta0 = np.concatenate([model.inertias[i].toDynamicParameters()
                                      for i in range(1, model.njoints)])
        self.Gamma = gains.gamma_theta * (np.abs(self.theta0) + 0.01) ** 2
        self.data = model.createData()

    def reset(self):
        self.theta = self.theta0.copy()

    def __call__(self, q, v, q_d, v_d, a_d):
        m, d = self.robot.model, self.data
        z1, dz1 = pin.difference(m, q_d, q), v - v_d
        lam = self.g["lam"]
        v_r, a_r, s = v_d - lam * z1, a_d - lam * dz1, dz1 + lam * z1
        zero = np.zeros(m.nv)
        Y = pin.computeJointTorqueRegressor(m, d, q, zero, a_r).copy()
        Y += 0.25 * pin.computeJointTorqueRegressor(m, d, q, v + v_r, zero)
        Y -= 0.25 * pin.computeJointTorqueRegressor(m, d, q, v - v_r, zero)
        tau = Y @ self.theta - self.g["kd"] * s + m.armature * a_r
        self.theta = self.theta - self.dt * self.Gamma * (Y.T @ s)
        return tau

    d_hat = None
    D_hat_or_none = None
