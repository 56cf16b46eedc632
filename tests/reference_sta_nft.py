"""Plain NumPy versions of the super-twisting and NFTSMC baselines (docs/design.md §12)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from reference_impl import dynamics


class _Plain:
    """Shared parts: z1, ż1, the dynamics, no observer."""

    observer = None
    d_hat = None
    D_hat_or_none = None

    def __init__(self, robot, gains, dt):
        self.robot, self.dt = robot, float(dt)
        self.g = gains.for_joints(robot.nv)

    def _errors(self, q, v, q_d, v_d):
        return pin.difference(self.robot.model, q_d, q), v - v_d, dynamics(self.robot, q, v)


class SuperTwisting(_Plain):
    """s = ż1 + λ z1, τ = M (q̈_d − λ ż1 + ν) + C q̇ + G, ν = −k1 |s|^½ sgn s − k3 s + w."""

    def reset(self):
        self.w = np.zeros(self.robot.nv)

    def __call__(self, q, v, q_d, v_d, a_d):
        z1, dz1, t = self._errors(q, v, q_d, v_d)
        g = self.g
        s = dz1 + g["lam"] * z1
        nu = -g["k1"] * np.sqrt(np.abs(s)) * np.sign(s) - g["k3"] * s + self.w
        tau = t["M"] @ (a_d - g["lam"] * dz1 + nu) + t["nle"]
        self.w = self.w - self.dt * g["k2"] * np.sign(s)
        return tau.copy()


class NFTSMC(_Plain):
    """s = z1 + α|z1|^p1 sgn z1 + β|ż1|^p2 sgn ż1, the law of absmc/controllers/nftsmc.py."""

    def reset(self):
        pass

    def __call__(self, q, v, q_d, v_d, a_d):
        z1, dz1, t = self._errors(q, v, q_d, v_d)
        g = self.g
        a, b = np.abs(z1), np.abs(dz1)
        s = z1 + g["alpha"] * a ** g["p1"] * np.sign(z1) + g["beta"] * b ** g["p2"] * np.sign(dz1)
        fast = 1.0 + g["alpha"] * g["p1"] * a ** (g["p1"] - 1.0)
        eq = b ** (2.0 - g["p2"]) * np.sign(dz1) * fast / (g["beta"] * g["p2"])
        u = a_d - eq - g["k"] * s - g["K"] * np.clip(s / g["phi"], -1.0, 1.0)
        return (t["M"] @ u + t["nle"]).copy()


PLAIN = {"super_twisting": SuperTwisting, "nftsmc": NFTSMC}
