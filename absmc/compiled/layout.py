"""The compiled state's layout: the frame every step shares, and the trees (design.md §8.2).

A compiled control period (docs/design.md §8.1) works on preallocated float64 buffers: the
*frame* that every law, observer and the safety layer share (this module), and each one's
own buffers, laid out in its own file: ``absmc/controllers/<law>.py``,
``absmc/observers/<observer>.py``, ``absmc/safety/state.py``. Each owner's buffers are
three: rows (R, nv), matrices (K, nv, nv) and scalars (S,) (:class:`Buffers`), and each
reads them through named views. The kernels index the buffers with the owners' constants;
the C++ step (``absmc._native``) receives the buffers themselves, so it holds no copy of
any layout.

The kinematic tree (docs/design.md §8.6) is a row of the frame, ``fw[PARENT]``: the parent
of each velocity coordinate, −1 for a root, as int64 values in the row's bytes (read
through ``.view(np.int64)``; an integer index costs the kernels' inner loops less than a
float's conversion).
"""

from __future__ import annotations

import numpy as np

from absmc.errors import ShapeError

# Frame rows ``fw`` (F_ROWS, nv): z1 = q ⊖ q_d, ż1 = q̇ − q̇_d, τ sent at the last step, this
# step's law τ before it is committed, τ_{k−1} as the observer takes it (the applied one when
# the caller gave it, else the τ sent), the applied torque the caller gave, the observer's
# estimate d̂_k of this sample (0 without one; the law subtracts it), Δτ = τ_sent − τ_law of
# the safety layer (for a law's hedge, docs/design.md §8.5), the kinematic tree (int64).
Z1, DZ1, TAU, TAU_NEW, TAU_PREV, TAU_APPLIED, D_OBS, DELTA_TAU, PARENT = range(9)
F_ROWS = PARENT + 1
# Frame matrices ``fm`` (F_MATS, nv, nv): the symmetrised M (on the tree's pattern).
M_SYM = 0
F_MATS = M_SYM + 1
# Frame scalars ``fs``: h [s]; whether a τ was sent (τ_{k−1} exists); nq; whether q lives in
# a vector space (then ``start`` forms z1 = q − q_d, else the caller writes q ⊖ q_d into
# fw[Z1] first); whether the caller put an applied torque in fw[TAU_APPLIED] for this call
# (cleared by ``start``); whether τ_{k−1} exists for this step's observer; whether an
# observer writes fw[D_OBS]; whether the safety layer changed τ at this step.
FS_DT, FS_HAS_TAU, FS_NQ, FS_VECTOR_SPACE, FS_APPLIED, FS_HAS_PREV, FS_OBSERVED, FS_LIMITED = \
    range(8)
FS_SIZE = FS_LIMITED + 1


def lower_triangular_ones(n: int) -> np.ndarray:
    """X: the n×n lower-triangular matrix of ones (paper eq. 5 for n = 2; design.md §3.1)."""
    return np.tril(np.ones((n, n)))


def tree_parents(model) -> np.ndarray:
    """The parent of each velocity coordinate in a Pinocchio model's tree (docs/design.md §8.6).

    Coordinate i's parent is the coordinate before it in its own joint (a joint with nv > 1
    is a chain), or else the last coordinate of its parent joint; −1 for a coordinate of a
    joint on the universe (Pinocchio's ``parents_fromRow``). M_ij and C_ij vanish unless one
    of i, j is an ancestor of the other. A URDF's model numbers its coordinates depth first;
    a model that does not (joints added out of that order) gets the chain of
    :func:`chain_parents`, which fits any M.

    Args:
        model: A ``pinocchio.Model`` (its ``njoints``, ``parents``, ``idx_vs`` and ``nvs``).

    Returns:
        (nv,) int64 parents.
    """
    parents = np.full(model.nv, -1, dtype=np.int64)
    for joint in range(1, model.njoints):
        first, count, parent = model.idx_vs[joint], model.nvs[joint], model.parents[joint]
        if parent > 0:
            parents[first] = model.idx_vs[parent] + model.nvs[parent] - 1
        parents[first + 1:first + count] = np.arange(first, first + count - 1)
    return parents if is_depth_first(parents) else chain_parents(model.nv)


def is_depth_first(parents) -> bool:
    """Whether ``parents`` numbers a tree in depth-first preorder (docs/design.md §8.6).

    Each coordinate is a root, or the child of the coordinate before it or of one of that
    one's ancestors; then every subtree is a run of consecutive coordinates, which the
    factors of M + hεX need to have no fill-in.
    """
    for k in range(1, len(parents)):
        if parents[k] < 0:
            continue
        j = k - 1
        while j > parents[k]:
            j = parents[j]
        if j != parents[k]:
            return False
    return True


def chain_parents(n: int) -> np.ndarray:
    """Parents of a chain of n coordinates, each the child of the one before (dense M)."""
    return np.arange(n, dtype=np.int64) - 1


def store_tree(row: np.ndarray, parents) -> None:
    """Write ``parents`` into a float64 row as the int64 values the kernels read."""
    parents = np.asarray(parents)
    n = row.shape[0]
    if (parents.shape != (n,) or np.any(parents >= np.arange(n)) or np.any(parents < -1)
            or not is_depth_first(parents)):
        raise ValueError(f"a kinematic tree of {n} coordinates needs {n} parents, each −1 or "
                         "an earlier coordinate, in depth-first order")
    row.view(np.int64)[:] = parents


class Buffers:
    """One owner's compiled buffers for nv joints: rows ``w``, matrices ``m``, scalars ``s``.

    Args:
        nv: Number of joints.
        rows: R, the rows of (R, nv).
        mats: K, the matrices of (K, nv, nv).
        size: S, the scalars.
        name: The owner, in the refusal of :meth:`check_sizes`.
    """

    def __init__(self, nv: int, rows: int, mats: int, size: int, name: str = "state"):
        self.nv, self.name, self._layout = nv, name, (rows, mats, size)
        self.w = np.zeros((rows, nv))
        self.m = np.zeros((mats, nv, nv))
        self.s = np.zeros(size)

    @property
    def args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w, m, s): the owner's part of every piece's arguments."""
        return self.w, self.m, self.s

    def check_sizes(self) -> None:
        """Raise ValueError unless every buffer is contiguous float64 of its layout's size.

        A compiled step that received a smaller buffer would write past its end.
        """
        n, name, (rows, mats, size) = self.nv, self.name, self._layout
        for part, buffer, count in (("w", self.w, rows * n), ("m", self.m, mats * n * n),
                                    ("s", self.s, size)):
            if (buffer.size != count or buffer.dtype != np.float64
                    or not buffer.flags.c_contiguous):
                raise ValueError(f"compiled state: {name}.{part} holds {buffer.size} "
                                 f"{buffer.dtype} values, the layout needs {count} "
                                 "contiguous float64")


class FrameState(Buffers):
    """The frame every piece of a step shares (the constants above say what it holds).

    Args:
        dt: Control period h in [s].
        nq: Configuration size.
        nv: Number of joints (velocity size).
        vector_space: Whether z1 = q − q_d (every joint a vector space).
        parents: The kinematic tree (:func:`tree_parents`) whose sparsity M and C have; a
            chain (dense) when ``None``.
    """

    def __init__(self, dt: float, nq: int, nv: int, vector_space: bool, parents=None):
        super().__init__(nv, F_ROWS, F_MATS, FS_SIZE, "frame")
        self.nq = nq
        store_tree(self.w[PARENT], chain_parents(nv) if parents is None else parents)
        self.s[FS_DT] = dt
        self.s[FS_NQ] = nq
        self.s[FS_VECTOR_SPACE] = vector_space

    def reset(self) -> None:
        """Start a run: τ = 0, no τ_{k−1}, no estimate."""
        for row in (TAU, TAU_NEW, TAU_PREV, D_OBS, DELTA_TAU):
            self.w[row] = 0.0
        self.s[[FS_HAS_TAU, FS_APPLIED, FS_HAS_PREV, FS_LIMITED]] = 0.0

    def observe(self, on: bool) -> None:
        """Whether an observer writes its estimate into :attr:`d_obs` at each step."""
        self.s[FS_OBSERVED] = on
        if not on:
            self.w[D_OBS] = 0.0

    def give_applied(self, tau_applied) -> None:
        """Let this call's observer take ``tau_applied`` (nv,) as τ_{k−1}, not the τ sent.

        Raises:
            ShapeError: ``tau_applied`` does not have nv entries.
        """
        if np.shape(tau_applied) != (self.nv,):
            raise ShapeError(f"tau_applied.shape={np.shape(tau_applied)} but the controller has "
                             f"nv={self.nv}")
        self.w[TAU_APPLIED] = tau_applied
        self.s[FS_APPLIED] = 1.0

    def forget_applied(self) -> None:
        """Undo :meth:`give_applied` for a call that did not run."""
        self.s[FS_APPLIED] = 0.0

    @property
    def tau(self) -> np.ndarray:
        """τ (nv,) in [N·m] sent at the last step: a view the step writes in place."""
        return self.w[TAU]

    @property
    def z1(self) -> np.ndarray:
        """z1 = q ⊖ q_d (nv,) of the last step (a view; the caller writes it on manifolds)."""
        return self.w[Z1]

    @property
    def dz1(self) -> np.ndarray:
        """ż1 = q̇ − q̇_d (nv,) of the last step (a view)."""
        return self.w[DZ1]

    @property
    def d_obs(self) -> np.ndarray:
        """The observer's estimate of this step, which the law subtracts (a view)."""
        return self.w[D_OBS]

    @property
    def M(self) -> np.ndarray:
        """The symmetrised M (nv, nv) of the last step (a view)."""
        return self.m[M_SYM]

    @property
    def parents(self) -> np.ndarray:
        """The kinematic tree (nv,): each coordinate's parent, −1 for a root (an int64 view)."""
        return self.w[PARENT].view(np.int64)
