"""The plain, slow reference implementation of one control step and of the simulator.

This is absmc's controller, NDO and simulator as they were before the speed work (issue 5),
written with whole-array NumPy and one Pinocchio call per term. It lives in the tests only:
tests/test_speed_equivalence.py runs it beside the library and requires the same results.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def dynamics(robot, q, v):
    """M, M⁻¹, C, G and C q̇ + G at (q, q̇), each by its own Pinocchio call, symmetrised."""
    m, d = robot.model, robot.data
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    Minv = pin.computeMinverse(m, d, q)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    C = pin.computeCoriolisMatrix(m, d, q, v).copy()
    G = pin.computeGeneralizedGravity(m, d, q).copy()
    return {"M": M, "Minv": Minv, "C": C, "G": G, "nle": C @ v + G}


class NDO:
    """docs/design.md §3, the momentum form, K = I − M (M + hεX)⁻¹."""

    def __init__(self, eps, dt, mdot_check_every=10):
        self.eps, self.dt, self.every = float(eps), float(dt), mdot_check_every

    def reset(self, nv):
        self.hepsX = self.dt * self.eps * np.tril(np.ones((nv, nv)))
        self.d_hat = np.zeros(nv)
        self.p_prev = self.beta_prev = self.K_prev = None
        self.count = 0
        self.mdot_norm_sup = self.m_max_sup = 0.0

    def update(self, v, t, tau_prev):
        p = t["M"] @ v
        if self.p_prev is not None and tau_prev is not None:
            y = (p - self.p_prev) / self.dt - tau_prev - self.beta_prev
            self.d_hat = self.d_hat + self.K_prev @ (y - self.d_hat)
        self.p_prev = p
        self.beta_prev = t["C"].T @ v - t["G"]
        M = t["M"]
        self.K_prev = np.eye(M.shape[0]) - np.linalg.solve((M + self.hepsX).T, M.T).T
        if self.every and self.count % self.every == 0:
            mdot = t["C"] + t["C"].T
            self.mdot_norm_sup = max(self.mdot_norm_sup,
                                     float(np.max(np.abs(np.linalg.eigvalsh(mdot)))))
            self.m_max_sup = max(self.m_max_sup, float(np.linalg.eigvalsh(M)[-1]))
        self.count += 1
        return self.d_hat


class MO:
    """The momentum observer's exact discrete form (absmc/observers/momentum.py docstring)."""

    def __init__(self, K_O, dt):
        self.K_O, self.dt = K_O, float(dt)

    def reset(self, nv):
        self.decay = np.exp(-self.dt * np.broadcast_to(np.asarray(self.K_O, float), (nv,)))
        self.d_hat = np.zeros(nv)
        self.p_prev = self.beta_prev = None

    def update(self, v, t, tau_prev):
        p = t["M"] @ v
        if self.p_prev is not None and tau_prev is not None:
            y = (p - self.p_prev) / self.dt - tau_prev - self.beta_prev
            self.d_hat = self.decay * self.d_hat + (1.0 - self.decay) * y
        self.p_prev = p
        self.beta_prev = t["C"].T @ v - t["G"]
        return self.d_hat


#: Modules of plain versions of the baselines (docs/design.md §12); each defines
#: ``PLAIN = {name: class}``, classes of :class:`Controller`'s interface.
BASELINE_MODULES = ("reference_baselines", "reference_tde_adrc", "reference_sta_nft")


def make(name, robot, gains, dt):
    """The plain version of controller ``name`` with ``gains`` (its own class's)."""
    if name in ("smc", "smc_boundary", "absmc", "ndo_absmc", "pd_gravity"):
        return Controller(name, robot, gains, dt)
    import importlib

    for module in BASELINE_MODULES:
        try:
            plain = importlib.import_module(module).PLAIN
        except ModuleNotFoundError:
            continue
        if name in plain:
            return plain[name](robot, gains, dt)
    raise KeyError(f"no plain version of {name!r}")


class Controller:
    """smc, smc_boundary, absmc, ndo_absmc or pd_gravity (docs/design.md §2, §4, §12)."""

    def __init__(self, name, robot, gains, dt):
        self.name, self.robot, self.dt = name, robot, float(dt)
        self.g = gains.for_joints(robot.nv)
        self.observer = NDO(gains.eps, dt) if name == "ndo_absmc" else None

    def reset(self):
        n = self.robot.nv
        self.D_hat = np.zeros(n)
        self.tau_prev = None
        if self.observer is not None:
            self.observer.reset(n)

    def __call__(self, q, v, q_d, v_d, a_d):
        z1 = pin.difference(self.robot.model, q_d, q)
        dz1 = v - v_d
        t = dynamics(self.robot, q, v)
        g = self.g
        if self.name == "pd_gravity":
            tau = t["G"] - g["kp"] * z1 - g["kd"] * dz1
        elif self.name in ("smc", "smc_boundary"):
            lam = g["c1"] + g["k1"]
            s = dz1 + lam * z1
            sigma = np.clip(s / g["rho"], -1.0, 1.0) if self.name == "smc_boundary" else np.sign(s)
            tau = t["M"] @ (a_d - lam * dz1 - g["delta"] * g["gamma"] * sigma) + t["nle"]
        else:
            c1, k1, gamma = g["c1"], g["k1"], g["gamma"]
            z2 = dz1 + c1 * z1
            s = k1 * z1 + z2
            sigma = np.clip(s / g["rho"], -1.0, 1.0) if self.observer else np.sign(s)
            u = -k1 * (z2 - c1 * z1) + a_d - c1 * dz1 - gamma * s - g["delta"] * gamma * sigma
            tau = t["nle"] - self.D_hat + t["M"] @ u
            if self.observer is not None:
                tau = tau - self.observer.update(v, t, self.tau_prev)
            self.D_hat = self.D_hat + self.dt * g["eta"] * (t["Minv"].T @ s)
        self.tau_prev = tau
        return tau.copy()

    @property
    def d_hat(self):
        return None if self.observer is None else self.observer.d_hat.copy()

    @property
    def D_hat_or_none(self):
        return None if self.name in ("smc", "smc_boundary", "pd_gravity") else self.D_hat.copy()


def _rk4_step(plant, q, v, tau, t, h, disturbance):
    m, d = plant.model, plant.data

    def accel(tq, qq, vv):
        dist = disturbance(tq, qq, vv) if disturbance is not None else 0.0
        return pin.aba(m, d, qq, vv, tau + dist).copy()

    a1 = accel(t, q, v)
    q2, v2 = pin.integrate(m, q, 0.5 * h * v), v + 0.5 * h * a1
    a2 = accel(t + 0.5 * h, q2, v2)
    q3, v3 = pin.integrate(m, q, 0.5 * h * v2), v + 0.5 * h * a2
    a3 = accel(t + 0.5 * h, q3, v3)
    q4, v4 = pin.integrate(m, q, h * v3), v + h * a3
    a4 = accel(t + h, q4, v4)
    q_next = pin.integrate(m, q, h / 6.0 * (v + 2 * v2 + 2 * v3 + v4))
    v_next = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return q_next, v_next


def simulate(name, robot, gains, reference, *, duration, dt=1e-3, disturbance=None, q0=None,
             v0=None, substeps=4):
    """The closed loop of absmc.simulate (no torque limit), recorded as a dict of arrays."""
    ctrl = make(name, robot, gains, dt)
    plant = robot.copy()
    n_steps = int(round(duration / dt))
    q_d, _, _ = reference(0.0)
    q = np.array(q_d if q0 is None else q0, dtype=float)
    v = np.zeros(robot.nv) if v0 is None else np.array(v0, dtype=float)
    ctrl.reset()
    rows = n_steps + 1
    rec = {k: [] for k in ("q", "v", "z1", "tau", "d", "d_hat", "D_hat")}
    t_rec = dt * np.arange(rows)
    hs = dt / int(substeps)
    for k in range(rows):
        t = t_rec[k]
        q_d, v_d, a_d = reference(t)
        tau = ctrl(q, v, q_d, v_d, a_d)
        rec["q"].append(q)
        rec["v"].append(v)
        rec["z1"].append(pin.difference(robot.model, q_d, q))
        rec["tau"].append(tau)
        rec["d"].append(disturbance(t, q, v) if disturbance is not None else np.zeros(robot.nv))
        d_hat, D_hat = ctrl.d_hat, ctrl.D_hat_or_none
        rec["d_hat"].append(np.full(robot.nv, np.nan) if d_hat is None else d_hat)
        rec["D_hat"].append(np.full(robot.nv, np.nan) if D_hat is None else D_hat)
        if k == n_steps:
            break
        for i in range(int(substeps)):
            q, v = _rk4_step(plant, q, v, tau, t + i * hs, hs, disturbance)
    out = {k: np.array(x) for k, x in rec.items()}
    ndo = isinstance(ctrl.observer, NDO)
    out["mdot_norm_sup"] = ctrl.observer.mdot_norm_sup if ndo else None
    out["m_max_sup"] = ctrl.observer.m_max_sup if ndo else None
    return out


#: Agreement expected between two ways of computing the same closed loop (another path,
#: or this module): 1e-12 absolute for every law but these, relative to each signal's size
#: (max(1, max |x|)) for these. ADRC's ESO multiplies its estimate's error by ω_o³ ≈ 7e5 1/s³
#: (relative differences measured ≤ 5e-14). The super-twisting term |s|^{1/2} and NFTSMC's
#: |ż1|^{2−p2} (p2 = 5/3) are not Lipschitz (their slope is unbounded at 0), so a rounding
#: difference of 1e-16 near s = 0 or ż1 = 0 grows: measured up to 5e-11 (super-twisting, 1 s
#: UR5 run under the paper's disturbance, native against bindings) and 5.3e-4 (NFTSMC, the
#: same run: |ż1|^{1/3} maps 1e-15 rad/s to 1e-5 rad/s², docs/design.md §12.6), relative.
#: Without a disturbance NFTSMC agrees to 1e-12 over 0.5 s (tests/test_sta_nft.py).
AGREEMENT = {"adrc": 1e-12, "super_twisting": 1e-9, "nftsmc": 1e-3}
#: Laws whose disturbed runs from two computations part by more than any tolerance that
#: says "the same numbers": NFTSMC's 1 s UR5 run under the paper's disturbance with the
#: test's η differs from this module's by 0.9 % of τ (measured); it is compared here over
#: shorter or undisturbed runs only.
DIVERGING = {"nftsmc"}


def agreement(name, x):
    """The absolute tolerance for signal ``x`` of controller ``name`` (:data:`AGREEMENT`)."""
    if name not in AGREEMENT:
        return 1e-12
    x = np.asarray(x, dtype=float)
    size = np.nanmax(np.abs(x)) if x.size and not np.isnan(x).all() else 0.0
    return AGREEMENT[name] * max(1.0, float(size))


def every_controller():
    """pytest params of every registered controller: the paper's three in the fast suite,
    the baselines marked slow (the fast suite checks each baseline in
    tests/test_baselines.py, tests/test_sta_nft.py, tests/test_tde_adrc.py and
    tests/test_composition.py)."""
    import pytest

    import absmc

    return [name if name in ("smc", "absmc", "ndo_absmc")
            else pytest.param(name, marks=pytest.mark.slow) for name in absmc.CONTROLLERS]
