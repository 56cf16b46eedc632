"""Compiled kernels of the simulator: one RK4 stage and the forcing (numba, design.md §8).

The control period's kernels are its stages, each in its owner's file (the laws under
``absmc/controllers/``, the observers under ``absmc/observers/``, the safety layer in
:mod:`absmc.safety.kernels`), composed by :mod:`absmc.compiled.pieces`. What is here is the
plant's: the arithmetic of the plain formulas, written element by element in the same
order.

This module imports numba, so absmc imports it on first use only. The kernels are compiled
once per machine and cached next to this file (or in numba's user cache when that folder
is read-only).
"""

from __future__ import annotations

import math

import numba as nb

from absmc.compiled.pieces import entry_point, fixed

__all__ = ["add_forcing", "entry_point", "rk4_stage"]

_vec = nb.float64[:]
_mat = nb.float64[:, :]


# ---------------------------------------------------------------------------- simulator
@fixed(nb.void(_vec, _vec, _vec, _vec, _vec))
def add_forcing(tau, d_time, k, v, out):
    """Out = τ + d_t − k ∘ q̇: torque, the time-only disturbance and viscous friction."""
    for i in range(out.shape[0]):
        out[i] = tau[i] + d_time[i] - k[i] * v[i]


@fixed(nb.boolean(nb.int64, nb.float64, _vec, _vec, _vec, _mat, nb.float64))
def rk4_stage(stage, h, q, v, a, r, velocity_bound):
    """Advance classical RK4 on a vector space (q ⊕ dq = q + dq) past one stage's q̈ = ``a``.

    The arithmetic is the plain formulas' (k1…k4 at t, t + h/2, t + h/2, t + h).
    ``r`` rows: 0 q_s, 1 q̇_s (the state of the next stage), 2 q̇₂, 3 q̇₃, 4 a₁, 5 a₂, 6 a₃,
    7 q_next, 8 q̇_next. After stage 3 (the last), rows 7 and 8 hold the step's result and
    the return value says whether it is finite with every |q̇_i| ≤ ``velocity_bound``.
    q and q̇ may be rows 7 and 8 themselves (entry i is read before it is written).
    """
    n = v.shape[0]
    if stage == 0:
        for i in range(n):
            r[4, i] = a[i]
            r[0, i] = q[i] + 0.5 * h * v[i]
            r[1, i] = v[i] + 0.5 * h * a[i]
            r[2, i] = r[1, i]
    elif stage == 1:
        for i in range(n):
            r[5, i] = a[i]
            r[0, i] = q[i] + 0.5 * h * r[2, i]
            r[1, i] = v[i] + 0.5 * h * a[i]
            r[3, i] = r[1, i]
    elif stage == 2:
        for i in range(n):
            r[6, i] = a[i]
            r[0, i] = q[i] + h * r[3, i]
            r[1, i] = v[i] + h * a[i]
    else:
        ok = True
        for i in range(n):
            r[7, i] = q[i] + h / 6.0 * (v[i] + 2 * r[2, i] + 2 * r[3, i] + r[1, i])
            r[8, i] = v[i] + h / 6.0 * (r[4, i] + 2 * r[5, i] + 2 * r[6, i] + a[i])
            ok = ok and math.isfinite(r[7, i]) and abs(r[8, i]) <= velocity_bound
        return ok
    return True
