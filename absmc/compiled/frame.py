"""The frame's pieces of a compiled period: ``start`` and ``commit`` (docs/design.md §8.1).

``start`` checks the call (a given applied torque finite, every input of its size and
finite), forms z1 = q − q_d (on a vector space; else the caller wrote q ⊖ q_d) and
ż1 = q̇ − q̇_d, symmetrises M on the tree's pattern and sets τ_{k−1} for the observer;
``commit`` makes the law's τ the one sent. Their own buffers are the frame's.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from absmc.compiled import pieces
from absmc.compiled.layout import (
    D_OBS,
    DZ1,
    F_MATS,
    F_ROWS,
    FS_APPLIED,
    FS_HAS_PREV,
    FS_HAS_TAU,
    FS_NQ,
    FS_OBSERVED,
    FS_SIZE,
    FS_VECTOR_SPACE,
    M_SYM,
    PARENT,
    TAU,
    TAU_APPLIED,
    TAU_NEW,
    TAU_PREV,
    Z1,
)
from absmc.compiled.linalg import JIT, _symmetrise_upper, _tree_matvec

#: Status codes of a period: done; an input of the wrong size or not finite; a result that
#: is not finite; a given applied torque that is not finite (all but the first leave the
#: state untouched).
OK, BAD_INPUT, NONFINITE, BAD_APPLIED = 0, 1, 2, 3


@nb.njit(**JIT)
def all_finite(x):
    """Whether every entry of the vector ``x`` is finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@nb.njit(**JIT)
def _finite_of_size(x, n):
    return x.shape[0] == n and all_finite(x)


@pieces.piece
def start(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, w, m, s):
    """Check the call; z1, ż1, the symmetric M and τ_{k−1} into the frame; a status."""
    n = fw.shape[1]
    applied = fs[FS_APPLIED] != 0.0
    fs[FS_APPLIED] = 0.0
    if applied and not all_finite(fw[TAU_APPLIED]):
        return BAD_APPLIED
    nq = int(fs[FS_NQ])
    if not (_finite_of_size(q, nq) and _finite_of_size(v, n) and _finite_of_size(q_d, nq)
            and _finite_of_size(v_d, n) and _finite_of_size(a_d, n)):
        return BAD_INPUT
    vector_space = fs[FS_VECTOR_SPACE] != 0.0
    source = TAU_APPLIED if applied else TAU
    for i in range(n):
        if vector_space:
            fw[Z1, i] = q[i] - q_d[i]
        fw[DZ1, i] = v[i] - v_d[i]
        fw[TAU_PREV, i] = fw[source, i]
    fs[FS_HAS_PREV] = 1.0 if applied or fs[FS_HAS_TAU] != 0.0 else 0.0
    _symmetrise_upper(M, fw[PARENT].view(np.int64), fm[M_SYM])
    return OK


@pieces.piece
def commit(q, v, q_d, v_d, a_d, M, C, G, fw, fm, fs, w, m, s):
    """The law's τ becomes the one sent (the safety layer may shape it next)."""
    for i in range(fw.shape[1]):
        fw[TAU, i] = fw[TAU_NEW, i]
    fs[FS_HAS_TAU] = 1.0
    return OK


@nb.njit(**JIT)
def model_torque(u, v, C, G, fw, fm, fs, mu, nle):
    """τ_new = M u + C q̇ + G (− d̂ when observed) for a law's command u; whether it is finite.

    The torque of every law that multiplies an acceleration command by the model (§4, §12);
    ``mu`` and ``nle`` are the law's scratch rows for M u and C q̇ (on the tree's pattern).
    """
    parent = fw[PARENT].view(np.int64)
    _tree_matvec(C, parent, v, nle, False)
    _tree_matvec(fm[M_SYM], parent, u, mu, False)
    observed = fs[FS_OBSERVED] != 0.0
    tau = fw[TAU_NEW]
    ok = True
    for i in range(tau.shape[0]):
        tau[i] = mu[i] + (nle[i] + G[i])
        if observed:
            tau[i] = tau[i] - fw[D_OBS, i]
        ok = ok and math.isfinite(tau[i])
    return ok


def _start_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return start(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, F_ROWS, F_MATS,
                               FS_SIZE))


def _commit_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return commit(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, F_ROWS, F_MATS,
                                FS_SIZE))


#: The frame's stages (its own buffers are the frame's).
STAGES = {"start": pieces.Piece.of(start, _start_raw),
          "commit": pieces.Piece.of(commit, _commit_raw)}
