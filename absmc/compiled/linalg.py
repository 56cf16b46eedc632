"""Linear algebra along the kinematic tree, compiled (numba; docs/design.md §8.6).

M and C of a tree-structured arm vanish unless one of i, j is an ancestor of the other. The
kernels of :mod:`absmc.compiled.kernels` read them on that pattern only: symmetrising M,
products with M, C and Cᵀ, the LᵀDL factors of M (Featherstone's LTDL) and of M + hεX
without fill-in, the solves with them, an inertia test (whether λmax of a symmetric matrix
may exceed a bound) and, when it may, the extreme eigenvalues by Jacobi rotations. Each
costs O(Σ depth) or O(Σ depth²) instead of O(n³).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

#: numba's options for every compiled kernel of absmc: cached on disk, without the GIL,
#: NumPy's error model (a division by zero gives inf or NaN, which the kernels check).
JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
_JIT = JIT


@nb.njit(**_JIT)
def _symmetrise_upper(A, parent, out):
    """Out = triu(A) + triu(A, 1)ᵀ on the tree's pattern (CRBA fills the upper triangle).

    M_ij = 0 unless one of i, j is an ancestor of the other; ``out`` keeps its zeros there.
    """
    for i in range(A.shape[0]):
        out[i, i] = A[i, i]
        j = parent[i]
        while j >= 0:
            out[i, j] = out[j, i] = A[j, i]
            j = parent[j]


@nb.njit(**_JIT)
def _tree_matvec(A, parent, x, out, transpose):
    """Out = A x (or Aᵀ x) for A zero off the tree's pattern; O(Σ depth) (docs/design.md §8.6)."""
    n = A.shape[0]
    for i in range(n):
        out[i] = A[i, i] * x[i]
    for i in range(n):
        j = parent[i]
        while j >= 0:
            a, b = (A[j, i], A[i, j]) if transpose else (A[i, j], A[j, i])
            out[i] += a * x[j]
            out[j] += b * x[i]
            j = parent[j]


@nb.njit(**_JIT)
def _tree_factor(A, parent, heps, F, g):
    """F, g ← the factors of A + hεX, X the lower-triangular ones (docs/design.md §8.6).

    A is symmetric and zero off the tree's pattern; only the pattern is read (A may be F).
    Eliminating from the last coordinate to the first (leaves first, the order of
    Featherstone's LTDL) gives A + hεX = U D L without fill-in: U unit upper triangular with
    the tree's pattern (in F above the diagonal), D⁻¹ in F's diagonal, L unit lower triangular
    with L_jm = F_jm for m an ancestor of j, plus g_j for every m < j. A Schur complement
    keeps the form T + (hε + w_i) in row i left of and on the diagonal, T + w_i right of it
    (T with the tree's pattern), so each coordinate costs (its depth)² operations. With
    hε = 0 it is Featherstone's LTDL, M = Lᵀ D L on the lower triangle (half the work;
    U = Lᵀ is copied above the diagonal, g = 0).

    Returns whether every pivot was positive (so for A + hεX with a positive definite
    symmetric part); else stops at the first that is not, leaving a NaN in D⁻¹ (a solve with
    these factors is not finite).
    """
    n = A.shape[0]
    symmetric = heps == 0.0
    for i in range(n):
        F[i, i] = A[i, i]
        g[i] = 0.0  # w_i while row i is not eliminated, then g_i
        j = parent[i]
        while j >= 0:
            F[i, j] = A[i, j]
            if not symmetric:
                F[j, i] = A[j, i]
            j = parent[j]
    for j in range(n - 1, -1, -1):
        shift = heps + g[j]  # on row j left of the diagonal
        pivot = F[j, j] + shift
        if not pivot > 0.0:
            F[j, j] = np.nan
            return False
        inverse = 1.0 / pivot
        if symmetric:
            i = parent[j]
            while i >= 0:  # L_ji, and the lower triangle of the Schur complement
                f = F[j, i] * inverse
                m = i
                while m >= 0:
                    F[i, m] -= f * F[j, m]
                    m = parent[m]
                F[j, i] = F[i, j] = f
                i = parent[i]
        else:
            i = parent[j]
            while i >= 0:  # U's column j
                F[i, j] = (F[i, j] + g[i]) * inverse
                i = parent[i]
            i = parent[j]
            while i >= 0:  # the Schur complement, on the ancestors of j
                f = F[i, j]
                m = parent[j]
                while m >= 0:
                    F[i, m] -= f * F[j, m]
                    m = parent[m]
                g[i] -= f * shift
                i = parent[i]
            m = parent[j]
            while m >= 0:  # L's row j
                F[j, m] *= inverse
                m = parent[m]
        F[j, j] = inverse
        g[j] = shift * inverse
    return True


@nb.njit(**_JIT)
def _tree_solve(F, parent, g, b, x):
    """X = (A + hεX)⁻¹ b from the factors of :func:`_tree_factor`; O(Σ depth)."""
    n = F.shape[0]
    for i in range(n):
        x[i] = b[i]
    for j in range(n - 1, -1, -1):  # U z = b
        i = parent[j]
        while i >= 0:
            x[i] -= F[i, j] * x[j]
            i = parent[i]
    before = 0.0  # Σ_{m<j} x_m
    for j in range(n):  # L x = D⁻¹ z
        acc = x[j] * F[j, j] - g[j] * before
        m = parent[j]
        while m >= 0:
            acc -= F[j, m] * x[m]
            m = parent[m]
        x[j] = acc
        before += acc


@nb.njit(**_JIT)
def _symmetric_eig_extremes(A, work):
    """(max |λ|, max λ) of a symmetric matrix A, by cyclic Jacobi rotations on ``work``."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += work[i, i] * work[i, i]
            for j in range(i + 1, n):
                off += work[i, j] * work[i, j]
        if off <= 1e-30 * diag or off == 0.0:
            break
        for p in range(n - 1):
            for r in range(p + 1, n):
                apr = work[p, r]
                if apr == 0.0:
                    continue
                theta = (work[r, r] - work[p, p]) / (2.0 * apr)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = work[k, p]
                    akr = work[k, r]
                    work[k, p] = c * akp - s * akr
                    work[k, r] = s * akp + c * akr
                for k in range(n):
                    apk = work[p, k]
                    ark = work[r, k]
                    work[p, k] = c * apk - s * ark
                    work[r, k] = s * apk + c * ark
    norm = 0.0
    top = -np.inf
    for i in range(n):
        norm = max(norm, abs(work[i, i]))
        top = max(top, work[i, i])
    return norm, top


@nb.njit(**_JIT)
def _may_exceed(P, scale, parent, sup, Z, g):
    """Whether λmax(S) > ``sup`` may hold, S = scale (P + Pᵀ) zero off the tree's pattern.

    No when Gershgorin's bound max_i (S_ii + Σ_{j≠i} |S_ij|) is at most ``sup``, nor when
    sup·I − S is positive definite: its LᵀDL factors (:func:`_tree_factor`, into ``Z``) have
    positive pivots (Sylvester's law of inertia). Exact to rounding.
    """
    n = P.shape[0]
    for i in range(n):
        g[i] = 0.0
    for i in range(n):
        j = parent[i]
        while j >= 0:
            a = abs(scale * (P[i, j] + P[j, i]))
            g[i] += a
            g[j] += a
            j = parent[j]
    bound = -np.inf
    for i in range(n):
        bound = max(bound, 2.0 * scale * P[i, i] + g[i])
    if not bound > sup:
        return False
    for i in range(n):  # the lower triangle, all that LTDL reads
        Z[i, i] = sup - 2.0 * scale * P[i, i]
        j = parent[i]
        while j >= 0:
            Z[i, j] = -scale * (P[i, j] + P[j, i])
            j = parent[j]
    return not _tree_factor(Z, parent, 0.0, Z, g)
