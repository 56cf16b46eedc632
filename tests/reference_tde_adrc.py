"""Plain NumPy versions of the TDE and ADRC baselines (absmc/controllers/tde.py, adrc.py)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


class TDE:
    """τ_k = M̄ (q̈_d − K_d ż1 − K_p z1) + τ_{k−1} − M̄ â_k, â_k the low-passed Δq̇/h."""

    observer = None
    d_hat = None
    D_hat_or_none = None

    def __init__(self, robot, gains, dt):
        self.robot, self.dt = robot, float(dt)
        self.g = gains.for_joints(robot.nv)

    def reset(self):
        self.tau_prev = self.v_prev = self.a_hat = None

    def __call__(self, q, v, q_d, v_d, a_d):
        g, dt = self.g, self.dt
        z1, dz1 = pin.difference(self.robot.model, q_d, q), v - v_d
        a = np.zeros(self.robot.nv)
        if self.v_prev is not None:
            a = (v - self.v_prev) / dt
            if self.a_hat is not None:  # the filter starts at its first input
                c = 1.0 - np.array([math.exp(-w * dt) for w in g["omega_f"]])
                a = self.a_hat + c * (a - self.a_hat)
            self.a_hat = a
        h = np.zeros(self.robot.nv) if self.tau_prev is None else self.tau_prev - g["m_bar"] * a
        tau = g["m_bar"] * (a_d - g["kd"] * dz1 - g["kp"] * z1) + h
        self.v_prev = np.array(v, dtype=float)
        self.tau_prev = tau
        return tau.copy()


class ADRC:
    """Linear ADRC per joint: forward-Euler ESO on e = z1, τ = (u0 + q̈_d − ẑ3)/b0."""

    observer = None
    d_hat = None
    D_hat_or_none = None

    def __init__(self, robot, gains, dt):
        self.robot, self.dt = robot, float(dt)
        self.g = gains.for_joints(robot.nv)

    def reset(self):
        self.z = None
        self.tau_prev = self.e_prev = self.ad_prev = None

    def __call__(self, q, v, q_d, v_d, a_d):
        g, h = self.g, self.dt
        e = pin.difference(self.robot.model, q_d, q)
        if self.z is None or self.tau_prev is None:
            z = np.array([e, np.zeros_like(e), np.zeros_like(e)])
        else:
            wo, (z1, z2, z3) = g["omega_o"], self.z
            err = self.e_prev - z1
            z = np.array([z1 + h * (z2 + 3.0 * wo * err),
                          z2 + h * (z3 + g["b0"] * self.tau_prev - self.ad_prev
                                    + 3.0 * wo * wo * err),
                          z3 + h * (wo * wo * wo * err)])
        wc = g["omega_c"]
        u0 = -wc * wc * z[0] - 2.0 * wc * z[1]
        tau = (u0 + a_d - z[2]) / g["b0"]
        self.z, self.e_prev, self.ad_prev = z, e, np.array(a_d, dtype=float)
        self.tau_prev = tau
        return tau.copy()


PLAIN = {"tde": TDE, "adrc": ADRC}
