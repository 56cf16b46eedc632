"""The safety layer's compiled pieces: ``guard`` before the law, ``shape`` after (§8.5).

Their own buffers are :class:`absmc.safety.state.SafetyState`'s; the torque they write is
the frame's τ (:mod:`absmc.compiled.layout`). A controller's step includes them only when
it has a safety layer.
"""

from __future__ import annotations

import numba as nb

from absmc.compiled import pieces
from absmc.compiled.layout import DELTA_TAU, FS_LIMITED, FS_VECTOR_SPACE, TAU
from absmc.compiled.linalg import JIT
from absmc.safety.state import (
    FAULT_POSITION,
    FAULT_VELOCITY,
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
    SV_MATS,
    SV_N_POS,
    SV_N_RATE,
    SV_N_SAT,
    SV_ROWS,
    SV_STEP,
    SV_UPPER,
    SV_VMAX,
)


@nb.njit(**JIT)
def _clip(x, limit):
    return min(max(x, -limit), limit)


@nb.njit(**JIT)
def _rate_limited(t, sv, i):
    """τ_i = ``t`` moved no further than the rate limit allows from the τ sent last."""
    last, step = sv[SV_LAST, i], sv[SV_STEP, i]
    return last + _clip(t - last, step)


@nb.njit(**JIT)
def safe_torque(v, G, tau, sv):
    """The fault torque into ``tau``: G − K_d q̇ within the effort and rate limits (§8.5)."""
    for i in range(tau.shape[0]):
        target = _clip(G[i] - sv[SV_DAMPING, i] * v[i], sv[SV_EFFORT, i])
        tau[i] = sv[SV_LAST, i] = _rate_limited(target, sv, i)


@pieces.piece
def guard(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, sv, m, ss):
    """Before the law: fault on a joint past its position limit or its velocity guard.

    Returns 1 when the layer is in its fault state (then the fault torque is the frame's τ
    and the law is not run), else 0. Off (``ss[SS_ON] = 0``): 0, nothing done.
    """
    if ss[SS_ON] == 0.0:
        return 0
    n = v.shape[0]
    count = ss[SS_COUNT]
    for i in range(n):
        sv[SV_GRAV, i] = G[i]
    if ss[SS_FAULT] == 0.0:
        vector_space = fs[FS_VECTOR_SPACE] != 0.0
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
        return 0
    safe_torque(v, G, fw[TAU], sv)
    ss[SS_COUNT] = count + 1.0
    return 1


@pieces.piece
def shape(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, sv, m, ss):
    """After the commit: the τ sent, into the frame's τ (what the observer takes next).

    Per joint: inside the position margin and moving toward the limit, G − K_d q̇ (oppose
    further motion); then saturation at the effort limit; then the rate limit from the τ
    sent last (from reset on, which sets the torque the arm holds). Each intervention is
    counted; Δτ = τ_sent − τ_law goes to the frame (``fw[DELTA_TAU]``, ``fs[FS_LIMITED]``)
    for a law's hedge (no wind-up, docs/design.md §8.5).
    """
    if ss[SS_ON] == 0.0:
        fs[FS_LIMITED] = 0.0
        return 0
    tau, change = fw[TAU], fw[DELTA_TAU]
    vector_space = fs[FS_VECTOR_SPACE] != 0.0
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
    fs[FS_LIMITED] = 1.0 if limited else 0.0
    ss[SS_HELD] = 0.0  # a good measurement ends a run of held ones
    ss[SS_COUNT] += 1.0
    return 0


def _guard_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return guard(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, SV_ROWS, SV_MATS,
                               SS_SIZE))


def _shape_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return shape(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, SV_ROWS, SV_MATS,
                               SS_SIZE))


#: The safety layer's stages.
STAGES = {"guard": pieces.Piece.of(guard, _guard_raw),
          "shape": pieces.Piece.of(shape, _shape_raw)}
