"""Compiled kernels of one control period and of one RK4 stage (numba, docs/design.md §8).

A control step on a 6-joint arm is a few dozen operations on 6-vectors and 6×6 matrices.
Done with whole-array NumPy, each operation costs about 1 µs of call overhead and the step
costs 10–20 times what Pinocchio needs for M, C and G. Here the whole step (input checks,
control law, observer and adaptive law) is one compiled call on preallocated buffers, laid
out by :mod:`absmc.compiled.layout` (the only place that says which row holds what).

The arithmetic is the one of the plain NumPy formulas, written element by element in the
same order; only the linear algebra differs in rounding. It follows the kinematic tree
(:mod:`absmc.compiled.linalg`, docs/design.md §8.6): M and C are read on the tree's sparsity
pattern only; M⁻¹ s comes
from M's LᵀDL factors (Featherstone's LTDL) in place of Pinocchio's M⁻¹, and the gain
K = I − M (M + hεX)⁻¹ from factors of M + hεX that keep the tree's pattern, applied to one
vector; both cost O(Σ depth²), not O(n³). The ‖Ṁ‖ and λmax(M) checks decide by LᵀDL
inertia tests whether a sup can rise, and compute an eigenvalue (Jacobi rotations) only
when it does. A 10 s paper run matches the plain version to 1e-13.

This module imports numba, so absmc imports it on first use only (``import absmc`` stays
light). The kernels are compiled once per machine and cached next to this file (or in
numba's user cache when that folder is read-only).
"""

from __future__ import annotations

import atexit
import math
import subprocess
import sys

import numba as nb
import numpy as np

from absmc.compiled.layout import (
    C1,
    CS_ADAPT,
    CS_APPLIED,
    CS_DT,
    CS_HAS_TAU,
    CS_NQ,
    CS_OBSERVE,
    CS_SAT,
    CS_SIZE,
    CS_VECTOR_SPACE,
    D_HAT,
    D_NEW,
    DELTA,
    DZ1,
    ETA,
    FAULT_POSITION,
    FAULT_VELOCITY,
    GAMMA,
    K1,
    M_FACTOR,
    M_G,
    M_SYM,
    NLE,
    O_BNEW,
    O_BPREV,
    O_DHAT,
    O_DNEW,
    O_G,
    O_P,
    O_PARENT,
    O_PPREV,
    O_R,
    O_ROWS,
    O_X,
    OM_A,
    OM_FACTOR,
    OM_MATS,
    OM_Z,
    OS_COUNT,
    OS_DT,
    OS_EVERY,
    OS_HAS_PREV,
    OS_HEPS,
    OS_MDOT_SUP,
    OS_MMAX_SUP,
    OS_SIZE,
    OS_SOLVED,
    PARENT,
    RHO,
    S_NEW,
    SS_COUNT,
    SS_FAULT,
    SS_FAULT_JOINT,
    SS_FAULT_SAMPLE,
    SS_HELD,
    SS_ON,
    SS_SIZE,
    SV_DAMPING,
    SV_EFFORT,
    SV_GRAV,
    SV_LAST,
    SV_LOWER,
    SV_MARGIN,
    SV_N_POS,
    SV_N_RATE,
    SV_N_SAT,
    SV_ROWS,
    SV_STEP,
    SV_UPPER,
    SV_VMAX,
    TAU,
    TAU_APPLIED,
    TAU_NEW,
    TMP,
    W_ROWS,
    WM_MATS,
    XI,
    Z1,
    S,
    U,
)
from absmc.compiled.linalg import (
    JIT,
    _may_exceed,
    _symmetric_eig_extremes,
    _symmetrise_upper,
    _tree_factor,
    _tree_matvec,
    _tree_solve,
)

#: Status codes of the step kernels: done; an input of the wrong size or not finite; a
#: result that is not finite; a given applied torque that is not finite (all but the first
#: leave the state untouched).
OK, BAD_INPUT, NONFINITE, BAD_APPLIED = 0, 1, 2, 3

_JIT = JIT

_vec = nb.float64[:]
_mat = nb.float64[:, :]
_mat3 = nb.float64[:, :, :]


def _fixed(signature):
    """Njit a kernel that has one signature, compiled on first use (:func:`entry_point`).

    Compiling only what a run uses keeps the first start after install short: the path
    through absmc._native never needs the step kernels' own entry points.
    """
    def decorate(fn):
        kernel = nb.njit(**_JIT)(fn)
        kernel.fixed_signature = signature
        return kernel
    return decorate


def entry_point(kernel):
    """The compiled function behind a kernel of :func:`_fixed`, compiled (or loaded) now.

    Calling it skips numba's per-call type dispatch (about 0.4 µs of a 14-argument
    call); an argument of the wrong type raises TypeError, as calling the kernel itself
    then does (no other signature is compiled). The kernel itself when numba does not
    expose the entry point.
    """
    signature = kernel.fixed_signature
    if signature.args not in kernel.overloads:
        kernel.compile(signature)
        kernel.disable_compile()
    try:
        return kernel.overloads[signature.args].entry_point
    except AttributeError:
        return kernel


# ---------------------------------------------------------------------------- helpers
@nb.njit(**_JIT)
def _finite_of_size(x, n):
    if x.shape[0] != n:
        return False
    for i in range(n):
        if not math.isfinite(x[i]):
            return False
    return True


@nb.njit(**_JIT)
def _inputs_ok(q, v, q_d, v_d, a_d, nq, nv):
    return (_finite_of_size(q, nq) and _finite_of_size(v, nv) and _finite_of_size(q_d, nq)
            and _finite_of_size(v_d, nv) and _finite_of_size(a_d, nv))


# ---------------------------------------------------------------------------- observer
@nb.njit(**_JIT)
def _eig_checks(M, C, parent, ov, om, os):
    """Raise the sups of ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ and λmax(M) with this sample's values.

    An eigenvalue problem (Jacobi rotations) is solved only when :func:`_may_exceed` says
    the value may exceed its sup (docs/design.md §3.4): for λmax(M), and for λmax(±(C + Cᵀ));
    ``os[OS_SOLVED]`` counts them.
    """
    n = M.shape[0]
    A, Z, g = om[OM_A], om[OM_Z], ov[O_R]
    if _may_exceed(M, 0.5, parent, os[OS_MMAX_SUP], Z, g):
        _, m_max = _symmetric_eig_extremes(M, Z)
        os[OS_MMAX_SUP] = max(os[OS_MMAX_SUP], m_max)
        os[OS_SOLVED] += 1.0
    sup = os[OS_MDOT_SUP]
    if (_may_exceed(C, 1.0, parent, sup, Z, g)
            or _may_exceed(C, -1.0, parent, sup, Z, g)):
        for i in range(n):
            for j in range(n):
                A[i, j] = C[i, j] + C[j, i]
        mdot_norm, _ = _symmetric_eig_extremes(A, Z)
        os[OS_MDOT_SUP] = max(sup, mdot_norm)
        os[OS_SOLVED] += 1.0


@nb.njit(**_JIT)
def _ndo_estimate(v, M, C, G, tau_prev, has_tau, ov, om, os):
    """This sample's NDO estimate, not yet committed (docs/design.md §3.3, momentum form).

    p_k = M_k q̇_k; y = (p_k − p_{k−1})/h − τ_{k−1} − β_{k−1}; with r = y − d̂,
    d̂_k = d̂ + K_{k−1} r = d̂ + r − M_{k−1} x = d̂ + hεX x with x = (M_{k−1} + hεX)⁻¹ r (from
    the kept factors, docs/design.md §8.6), into ``ov[O_DNEW]``, and β_k = C_kᵀ q̇_k − G_k
    into ``ov[O_BNEW]``; only scratch rows are written. Returns whether they are finite.
    """
    n = v.shape[0]
    dt = os[OS_DT]
    parent = ov[O_PARENT].view(np.int64)
    d_hat, p, r, x, d_new = ov[O_DHAT], ov[O_P], ov[O_R], ov[O_X], ov[O_DNEW]
    _tree_matvec(M, parent, v, p, False)
    if os[OS_HAS_PREV] != 0.0 and has_tau:
        p_prev, beta_prev = ov[O_PPREV], ov[O_BPREV]
        for i in range(n):
            y = (p[i] - p_prev[i]) / dt - tau_prev[i] - beta_prev[i]
            r[i] = y - d_hat[i]
        _tree_solve(om[OM_FACTOR], parent, ov[O_G], r, x)
        heps = os[OS_HEPS]
        acc = 0.0
        for i in range(n):  # hε (X x)_i = hε Σ_{m≤i} x_m
            acc += x[i]
            d_new[i] = d_hat[i] + heps * acc
    else:
        for i in range(n):
            d_new[i] = d_hat[i]
    beta = ov[O_BNEW]
    _tree_matvec(C, parent, v, beta, True)
    ok = True
    for i in range(n):
        beta[i] -= G[i]
        ok = ok and math.isfinite(beta[i]) and math.isfinite(d_new[i]) and math.isfinite(p[i])
    return ok


@nb.njit(**_JIT)
def _ndo_commit(M, C, ov, om, os):
    """Commit :func:`_ndo_estimate`'s d̂_k, and keep this sample for the next.

    p_k, β_k and the factors of M_k + hεX are kept; ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ and λmax(M) are
    checked every ``os[OS_EVERY]`` samples.
    """
    n = M.shape[0]
    parent = ov[O_PARENT].view(np.int64)
    for i in range(n):
        ov[O_DHAT, i] = ov[O_DNEW, i]
        ov[O_PPREV, i] = ov[O_P, i]
        ov[O_BPREV, i] = ov[O_BNEW, i]
    _tree_factor(M, parent, os[OS_HEPS], om[OM_FACTOR], ov[O_G])
    every = int(os[OS_EVERY])
    count = int(os[OS_COUNT])
    if every > 0 and count % every == 0:
        _eig_checks(M, C, parent, ov, om, os)
    os[OS_COUNT] = count + 1
    os[OS_HAS_PREV] = 1.0


@nb.njit(**_JIT)
def ndo_update(v, M, C, G, tau_prev, has_tau, ov, om, os):
    """One NDO update for a standalone observer: d̂_k (a view of ``ov``), or ``None``.

    ``None``, leaving the observer as it was, when the sample's estimate is not finite.
    """
    if not _ndo_estimate(v, M, C, G, tau_prev, has_tau, ov, om, os):
        return None
    _ndo_commit(M, C, ov, om, os)
    return ov[O_DHAT]


# ---------------------------------------------------------------------------- control laws
@nb.njit(**_JIT)
def _start_step(q, v, q_d, v_d, a_d, M_pin, w, wm, cs):
    """Check the inputs; then z1, ż1 = q̇ − q̇_d into ``w`` and the symmetric M into ``wm``."""
    n = w.shape[1]
    if not _inputs_ok(q, v, q_d, v_d, a_d, int(cs[CS_NQ]), n):
        return False
    vector_space = cs[CS_VECTOR_SPACE] != 0.0
    for i in range(n):
        if vector_space:
            w[Z1, i] = q[i] - q_d[i]
        w[DZ1, i] = v[i] - v_d[i]
    _symmetrise_upper(M_pin, w[PARENT].view(np.int64), wm[M_SYM])
    return True


@nb.njit(**_JIT)
def _all_finite(x):
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@nb.njit(**_JIT)
def _sigma(s, rho, sat):
    """The switching function σ(s): sat(s/ρ) (``sat``) or sgn(s) (docs/design.md §2)."""
    if sat:
        return min(max(s / rho, -1.0), 1.0)
    return np.sign(s)


@nb.njit(**_JIT)
def _absmc_law(v, a_d, C, G, w, wm, cs, ov, om, os):
    """The law of docs/design.md §2 (z1, ż1 in ``w``, M in ``wm``): τ into ``w[TAU]``, D̂ advanced.

    τ = C q̇ + G − D̂ + M u (− d̂ with the NDO when ``cs[CS_OBSERVE]``), then
    D̂ += h η M⁻¹ (s − ξ) (forward Euler of dD̂/dt = η M⁻ᵀ (s − ξ); M = Mᵀ; ξ = 0 unless a
    safety layer changed τ, docs/design.md §8.5). Everything is computed into scratch rows
    first and committed only when τ, D̂ (and the NDO's estimate) are finite; returns
    whether it was.
    """
    n = w.shape[1]
    M = wm[M_SYM]
    parent = w[PARENT].view(np.int64)
    sat, observe = cs[CS_SAT] != 0.0, cs[CS_OBSERVE] != 0.0
    z1, dz1, u, s = w[Z1], w[DZ1], w[U], w[S_NEW]
    for i in range(n):
        c1, k1, gamma = w[C1, i], w[K1, i], w[GAMMA, i]
        z2 = dz1[i] + c1 * z1[i]
        s[i] = k1 * z1[i] + z2
        u[i] = (-k1 * (z2 - c1 * z1[i]) + a_d[i] - c1 * dz1[i] - gamma * s[i]
                - w[DELTA, i] * gamma * _sigma(s[i], w[RHO, i], sat))
    nle, mu, tau = w[NLE], w[TMP], w[TAU_NEW]
    _tree_matvec(C, parent, v, nle, False)
    _tree_matvec(M, parent, u, mu, False)
    ok = True
    if observe:  # τ_{k−1}: the applied one when the caller gave it, else w[TAU]
        applied = cs[CS_APPLIED] != 0.0
        ok = _ndo_estimate(v, M, C, G, w[TAU_APPLIED] if applied else w[TAU],
                           applied or cs[CS_HAS_TAU] != 0.0, ov, om, os)
    for i in range(n):
        tau[i] = (nle[i] + G[i]) - w[D_HAT, i] + mu[i]
        if observe:
            tau[i] = tau[i] - ov[O_DNEW, i]
    x = w[TMP]  # M⁻¹ (s − ξ) from M = LᵀDL (§8.6); not finite unless M is SPD
    for i in range(n):
        u[i] = s[i] - w[XI, i]  # u is used (in M u) and free
    _tree_factor(M, parent, 0.0, wm[M_FACTOR], w[M_G])
    _tree_solve(wm[M_FACTOR], parent, w[M_G], u, x)
    dt = cs[CS_DT]
    D_new = w[D_NEW]
    for i in range(n):
        D_new[i] = w[D_HAT, i] + dt * w[ETA, i] * x[i]
        ok = ok and math.isfinite(tau[i]) and math.isfinite(D_new[i])
    if not ok:
        return False
    for i in range(n):
        w[TAU, i] = tau[i]
        w[S, i] = s[i]
        w[D_HAT, i] = D_new[i]
    if observe:
        _ndo_commit(M, C, ov, om, os)
    cs[CS_HAS_TAU] = 1.0
    return True


@nb.njit(**_JIT)
def _smc_law(v, a_d, C, G, w, wm, cs):
    """The SMC of docs/design.md §4: τ = M (q̈_d − λ ż1 − K sgn s) + C q̇ + G into ``w[TAU]``.

    Committed only when τ is finite; returns whether it was.
    """
    n = w.shape[1]
    M = wm[M_SYM]
    parent = w[PARENT].view(np.int64)
    z1, dz1, s, u = w[Z1], w[DZ1], w[S_NEW], w[U]
    for i in range(n):
        lam = w[C1, i] + w[K1, i]
        s[i] = dz1[i] + lam * z1[i]
        u[i] = a_d[i] - lam * dz1[i] - w[DELTA, i] * w[GAMMA, i] * np.sign(s[i])
    nle, mu, tau = w[NLE], w[TMP], w[TAU_NEW]
    _tree_matvec(C, parent, v, nle, False)
    _tree_matvec(M, parent, u, mu, False)
    for i in range(n):
        tau[i] = mu[i] + (nle[i] + G[i])
    if not _all_finite(tau):
        return False
    for i in range(n):
        w[TAU, i] = tau[i]
        w[S, i] = s[i]
    cs[CS_HAS_TAU] = 1.0
    return True


# ---------------------------------------------------------------------------- safety layer
@nb.njit(**_JIT)
def _clip(x, limit):
    return min(max(x, -limit), limit)


@nb.njit(**_JIT)
def _rate_limited(t, sv, i):
    """τ_i = ``t`` moved no further than the rate limit allows from the τ sent last."""
    last, step = sv[SV_LAST, i], sv[SV_STEP, i]
    return last + _clip(t - last, step)


@nb.njit(**_JIT)
def safe_torque(v, G, w, sv):
    """The fault torque into ``w[TAU]``: G − K_d q̇ within the effort and rate limits (§8.5)."""
    tau = w[TAU]
    for i in range(tau.shape[0]):
        target = _clip(G[i] - sv[SV_DAMPING, i] * v[i], sv[SV_EFFORT, i])
        tau[i] = sv[SV_LAST, i] = _rate_limited(target, sv, i)


@nb.njit(**_JIT)
def _safety_guard(q, v, G, w, cs, sv, ss):
    """Before the law: fault on a joint past its position limit or its velocity guard.

    Returns whether the layer is in its fault state (then the fault torque is in
    ``w[TAU]`` and the law is not run). Off (``ss[SS_ON] = 0``): False, nothing done.
    """
    if ss[SS_ON] == 0.0:
        return False
    n = v.shape[0]
    count = ss[SS_COUNT]
    for i in range(n):
        sv[SV_GRAV, i] = G[i]
    if ss[SS_FAULT] == 0.0:
        vector_space = cs[CS_VECTOR_SPACE] != 0.0
        for i in range(n):
            cause = 0
            if abs(v[i]) > sv[SV_VMAX, i]:
                cause = FAULT_VELOCITY
            elif vector_space and (q[i] < sv[SV_LOWER, i] or q[i] > sv[SV_UPPER, i]):
                cause = FAULT_POSITION
            if cause != 0:
                ss[SS_FAULT], ss[SS_FAULT_JOINT], ss[SS_FAULT_SAMPLE] = cause, i, count
                break
    if ss[SS_FAULT] == 0.0:
        return False
    safe_torque(v, G, w, sv)
    ss[SS_COUNT] = count + 1.0
    return True


@nb.njit(**_JIT)
def _safety_shape(q, v, G, w, wm, cs, sv, ss):
    """After the law: the τ sent, into ``w[TAU]`` (what the observer takes next period).

    Per joint: inside the position margin and moving toward the limit, G − K_d q̇ (oppose
    further motion); then saturation at the effort limit; then the rate limit from the τ
    sent last (from reset on, which sets the torque the arm holds). Each intervention is
    counted; Δτ = τ_sent − τ_law goes to :func:`_hedge` when the law adapts (no wind-up).
    """
    if ss[SS_ON] == 0.0:
        return
    tau, change = w[TAU], w[U]  # u is free after the law
    vector_space = cs[CS_VECTOR_SPACE] != 0.0
    limited = False
    for i in range(tau.shape[0]):
        t = tau[i]
        if vector_space:
            margin = sv[SV_MARGIN, i]
            if ((q[i] < sv[SV_LOWER, i] + margin and v[i] < 0.0)
                    or (q[i] > sv[SV_UPPER, i] - margin and v[i] > 0.0)):
                t = G[i] - sv[SV_DAMPING, i] * v[i]
                sv[SV_N_POS, i] += 1.0
        effort = sv[SV_EFFORT, i]
        if abs(t) > effort:
            t = _clip(t, effort)
            sv[SV_N_SAT, i] += 1.0
        if abs(t - sv[SV_LAST, i]) > sv[SV_STEP, i]:
            t = _rate_limited(t, sv, i)
            sv[SV_N_RATE, i] += 1.0
        change[i] = t - tau[i]
        limited = limited or t != tau[i]
        tau[i] = t
        sv[SV_LAST, i] = t
    if cs[CS_ADAPT] != 0.0:
        _hedge(w, wm, cs, limited)
    ss[SS_HELD] = 0.0  # a good measurement ends a run of held ones
    ss[SS_COUNT] += 1.0


@nb.njit(**_JIT)
def _hedge(w, wm, cs, limited):
    """ξ_{k+1}: the part of s that the layer's Δτ = τ_sent − τ_law caused (§8.5).

    ξ̇ = −γ ξ − δγ [σ(s) − σ(s − ξ)] + M⁻¹ Δτ by forward Euler at h, Δτ in ``w[U]``, M⁻¹
    from the law's LᵀDL factors of this step. The adaptive law integrates s − ξ, whose
    dynamics are the unconstrained loop's, so D̂ neither winds up nor stalls.
    """
    n = w.shape[1]
    x = w[TMP]
    if limited:
        _tree_solve(wm[M_FACTOR], w[PARENT].view(np.int64), w[M_G], w[U], x)
    sat, dt = cs[CS_SAT] != 0.0, cs[CS_DT]
    for i in range(n):
        xi = w[XI, i]
        push = x[i] if limited else 0.0
        if xi == 0.0 and push == 0.0:
            continue
        s, rho, gamma = w[S, i], w[RHO, i], w[GAMMA, i]
        switch = _sigma(s, rho, sat) - _sigma(s - xi, rho, sat)
        w[XI, i] = xi + dt * (-gamma * xi - w[DELTA, i] * gamma * switch + push)


# The step kernels have fixed signatures (:func:`_fixed`): an input of another dtype or rank
# is a TypeError (the controller then converts it) instead of a new compilation.
_STEP_SIG = nb.int64(_vec, _vec, _vec, _vec, _vec, _mat, _mat, _vec, _mat, _mat3, _vec, _mat,
                     _mat3, _vec, _mat, _vec)
@nb.njit(**_JIT)
def _applied_ok(w, cs):
    """Whether the applied torque the caller gave (if any) is finite; the flag is cleared."""
    if cs[CS_APPLIED] == 0.0:
        return True
    if _all_finite(w[TAU_APPLIED]):
        return True
    cs[CS_APPLIED] = 0.0
    return False


@nb.njit(**_JIT)
def _absmc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss):
    if not _applied_ok(w, cs):
        return BAD_APPLIED
    if not _start_step(q, v, q_d, v_d, a_d, M_pin, w, wm, cs):
        return BAD_INPUT
    if _safety_guard(q, v, G, w, cs, sv, ss):
        cs[CS_APPLIED] = 0.0
        return OK  # the fault torque, the law's state untouched
    ok = _absmc_law(v, a_d, C, G, w, wm, cs, ov, om, os)
    cs[CS_APPLIED] = 0.0
    if not ok:
        return NONFINITE
    _safety_shape(q, v, G, w, wm, cs, sv, ss)
    return OK


@_fixed(_STEP_SIG)
def absmc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss):
    """One whole adaptive backstepping SMC period from the measured state and reference.

    Returns BAD_INPUT when an input has the wrong size or is not finite, NONFINITE when the
    result is not (an overflow), in both cases leaving the controller's state untouched.
    """
    return _absmc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss)


@nb.njit(**_JIT)
def absmc_law(v, a_d, C, G, w, wm, cs, ov, om, os):
    """:func:`_absmc_law` alone, for the python path; returns whether it committed."""
    ok = _absmc_law(v, a_d, C, G, w, wm, cs, ov, om, os)
    cs[CS_APPLIED] = 0.0
    return ok


@nb.njit(**_JIT)
def _smc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss):
    if not _applied_ok(w, cs):
        return BAD_APPLIED
    if not _start_step(q, v, q_d, v_d, a_d, M_pin, w, wm, cs):
        return BAD_INPUT
    cs[CS_APPLIED] = 0.0  # no observer: the applied torque is not needed
    if _safety_guard(q, v, G, w, cs, sv, ss):
        return OK
    if not _smc_law(v, a_d, C, G, w, wm, cs):
        return NONFINITE
    _safety_shape(q, v, G, w, wm, cs, sv, ss)
    return OK


@_fixed(_STEP_SIG)
def smc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss):
    """One whole conventional SMC period; BAD_INPUT and NONFINITE as :func:`absmc_step`.

    Takes (and ignores) the observer buffers, so that every step kernel has one signature.
    """
    return _smc_step(q, v, q_d, v_d, a_d, M_pin, C, G, w, wm, cs, ov, om, os, sv, ss)


@nb.njit(**_JIT)
def safety_guard(q, v, G, w, cs, sv, ss):
    """:func:`_safety_guard` alone, for the python path."""
    return _safety_guard(q, v, G, w, cs, sv, ss)


@nb.njit(**_JIT)
def safety_shape(q, v, G, w, wm, cs, sv, ss):
    """:func:`_safety_shape` alone, for the python path."""
    _safety_shape(q, v, G, w, wm, cs, sv, ss)


@nb.njit(**_JIT)
def smc_law(v, a_d, C, G, w, wm, cs):
    """:func:`_smc_law` alone, for the python path; returns whether it committed."""
    return _smc_law(v, a_d, C, G, w, wm, cs)


# ---------------------------------------------------------------------------- C entry points
# For absmc._native, which runs Pinocchio's passes in C++ and then calls a step kernel at its
# C address (docs/design.md §8.3): the same steps on raw buffers, M and C in Pinocchio's
# column-major layout, the state as an array of pointers to the buffers of
# :attr:`ControllerState.args <absmc.compiled.layout.ControllerState.args>`, in order. The C++
# side passes them through without knowing their layout. ``native_law`` compiles them on
# first use (cached like the others).
_ptr = nb.types.CPointer(nb.float64)
_NATIVE_SIG = nb.int64(_ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, _ptr, nb.types.CPointer(_ptr),
                       nb.int64, nb.int64)


@nb.njit(**_JIT)
def _views(q, v, q_d, v_d, a_d, M, C, G, state, nq, nv):
    """The step's buffers as arrays of their layouts (absmc._native's argument order)."""
    return (nb.carray(q, nq), nb.carray(v, nv), nb.carray(q_d, nq), nb.carray(v_d, nv),
            nb.carray(a_d, nv), nb.farray(M, (nv, nv)), nb.farray(C, (nv, nv)),
            nb.carray(G, nv), nb.carray(state[0], (W_ROWS, nv)),
            nb.carray(state[1], (WM_MATS, nv, nv)), nb.carray(state[2], CS_SIZE),
            nb.carray(state[3], (O_ROWS, nv)), nb.carray(state[4], (OM_MATS, nv, nv)),
            nb.carray(state[5], OS_SIZE), nb.carray(state[6], (SV_ROWS, nv)),
            nb.carray(state[7], SS_SIZE))


def _absmc_step_c(q, v, q_d, v_d, a_d, M, C, G, state, nq, nv):
    return _absmc_step(*_views(q, v, q_d, v_d, a_d, M, C, G, state, nq, nv))


def _smc_step_c(q, v, q_d, v_d, a_d, M, C, G, state, nq, nv):
    return _smc_step(*_views(q, v, q_d, v_d, a_d, M, C, G, state, nq, nv))


_C_ENTRIES = {"absmc_step": _absmc_step_c, "smc_step": _smc_step_c}
_compiled_entries: dict = {}
#: Child processes compiling a raw-buffer twin into numba's cache, by kernel name.
_compiling: dict[str, subprocess.Popen] = {}


def native_law(kernel) -> int:
    """The C address of ``kernel``'s raw-buffer twin (:data:`_NATIVE_SIG`), compiled once.

    When :func:`compile_in_background` started a child for it, the child is waited for
    first and its result loaded from numba's cache.
    """
    name = kernel.__name__
    if name not in _compiled_entries:
        child = _compiling.pop(name, None)
        if child is not None:
            child.wait()
        _compiled_entries[name] = nb.cfunc(_NATIVE_SIG, cache=True)(_C_ENTRIES[name])
    return _compiled_entries[name].address


def compile_in_background(kernel) -> None:
    """Start compiling ``kernel``'s raw-buffer twin in a child process, into numba's cache.

    For a command that will need two kernels: on a cold cache (the first run after install,
    about 10 s of compiling) they are compiled on two cores at once, this process compiling
    the one it needs first; on a warm cache the child only loads it (about 1 s, on the
    other core). The child is killed if this process exits before :func:`native_law` waited
    for it; if it fails, :func:`native_law` compiles here. Nothing is started when this
    process has the kernel already.
    """
    name = kernel.__name__
    if name in _compiled_entries or name in _compiling:
        return
    code = f"from absmc.compiled import kernels; kernels.native_law(kernels.{name})"
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    atexit.register(child.kill)  # no-op once it has exited
    _compiling[name] = child


# ---------------------------------------------------------------------------- simulator
@_fixed(nb.void(_vec, _vec, _vec, _vec, _vec))
def add_forcing(tau, d_time, k, v, out):
    """Out = τ + d_t − k ∘ q̇: torque, the time-only disturbance and viscous friction."""
    for i in range(out.shape[0]):
        out[i] = tau[i] + d_time[i] - k[i] * v[i]


@_fixed(nb.boolean(nb.int64, nb.float64, _vec, _vec, _vec, _mat, nb.float64))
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
