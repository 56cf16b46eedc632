"""The compiled state's layout, defined once (docs/design.md §8.2).

A compiled control step works on preallocated float64 buffers: the controller's work rows
``w`` (nv values each), its matrices ``wm``, its scalars ``cs``, and the NDO's rows ``ov``,
matrices ``om`` and scalars ``os``. This module is the only place that says which row holds
what. The kernels (:mod:`absmc.compiled.kernels`) index the buffers with its constants;
controllers and observers build their state here (:class:`ControllerState`,
:class:`ObserverState`) and read it through named views (``state.tau``, ``state.D_hat``,
``observer_state.d_hat``); the kernels' argument tuple is :attr:`ControllerState.args`, and
the C++ step (``absmc._native``) receives the buffers themselves as arguments, so it holds
no copy of the layout.

To add a gain: give it a row below (before ``D_HAT``; ``W_ROWS`` follows), add its name to
:data:`GAIN_ROWS`, and read ``w[ITS_ROW, i]`` in the law's kernel. :class:`absmc.Gains`
must carry a field of that name.

The kinematic tree (docs/design.md §8.6) is a row of each state, ``w[PARENT]`` and
``ov[O_PARENT]``: the parent of each velocity coordinate, −1 for a root, as int64 values in
the row's bytes (the kernels and :attr:`ControllerState.parents` read it through
``.view(np.int64)``; an integer index costs the kernels' inner loops less than a float's
conversion).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from absmc.errors import ShapeError

# Controller work rows ``w`` (W_ROWS, nv): the gains, D̂, τ of the last step, the sliding
# variable s, z1 = q ⊖ q_d, then scratch (ż1, the acceleration command u, one temporary,
# C q̇, and this step's s, τ and D̂ before they are committed: a step whose result is not
# finite leaves the state as it was), the torque applied over the last period when the
# caller gives it (else the observer takes the τ this controller commanded), ξ: the part
# of s the safety layer caused, which the adaptive law does not integrate (docs/design.md
# §8.5, no wind-up), the kinematic tree (int64 parents, fixed at construction) and the row
# g of M's factors (scratch; zero, as M has no hεX term).
(C1, K1, GAMMA, DELTA, ETA, RHO, D_HAT, TAU, S, Z1, DZ1, U, TMP, NLE, S_NEW, TAU_NEW, D_NEW,
 TAU_APPLIED, XI, PARENT, M_G) = range(21)
W_ROWS = M_G + 1
#: Work row of each gain of :class:`absmc.Gains`, filled from ``Gains.for_joints``.
GAIN_ROWS = {"c1": C1, "k1": K1, "gamma": GAMMA, "delta": DELTA, "eta": ETA, "rho": RHO}

# Controller scalars ``cs``: h [s]; whether τ_{k−1} exists; nq; whether q lives in a vector
# space (then the kernel forms z1 = q − q_d itself, else the caller writes q ⊖ q_d into
# w[Z1] first); sat (1) or sgn (0) switching; whether the NDO runs inside the step; whether
# this call's caller put the applied torque into w[TAU_APPLIED] (cleared by the step);
# whether the law adapts D̂ from s (then the safety layer keeps ξ, docs/design.md §8.5).
CS_DT, CS_HAS_TAU, CS_NQ, CS_VECTOR_SPACE, CS_SAT, CS_OBSERVE, CS_APPLIED, CS_ADAPT = range(8)
CS_SIZE = CS_ADAPT + 1

# Controller matrices ``wm`` (WM_MATS, nv, nv): symmetrised M (on the tree's pattern; zero
# elsewhere, as Pinocchio's), scratch for its factors (docs/design.md §8.6).
M_SYM, M_FACTOR = range(2)
WM_MATS = M_FACTOR + 1

# NDO rows ``ov`` (O_ROWS, nv): d̂, p_{k−1}, β_{k−1} = C_{k−1}ᵀ q̇_{k−1} − G_{k−1}, the
# kinematic tree (int64 parents: the controller's once attached, else a chain), the row g of
# the factors of M_{k−1} + hεX, then scratch (p_k, two temporaries, and this sample's d̂ and
# β before they are committed).
O_DHAT, O_PPREV, O_BPREV, O_PARENT, O_G, O_P, O_R, O_X, O_DNEW, O_BNEW = range(10)
O_ROWS = O_BNEW + 1
# NDO matrices ``om`` (OM_MATS, nv, nv): the factors of M_{k−1} + hεX (docs/design.md §8.6),
# then scratch of the eigenvalue checks (C + Cᵀ, and the work of a test or of Jacobi).
OM_FACTOR, OM_A, OM_Z = range(3)
OM_MATS = OM_Z + 1
# NDO scalars ``os``: h [s]; samples taken; whether a previous sample exists; sup ‖Ṁ‖₂ and
# sup λmax(M) so far; the check period in samples; hε [kg·m²]; the eigenvalue problems
# solved (the checks at which a sup rose, docs/design.md §3.4).
OS_DT, OS_COUNT, OS_HAS_PREV, OS_MDOT_SUP, OS_MMAX_SUP, OS_EVERY, OS_HEPS, OS_SOLVED = range(8)
OS_SIZE = OS_SOLVED + 1


# Safety rows ``sv`` (SV_ROWS, nv) (docs/design.md §8.5): effort limits [N·m] (inf: none),
# the largest change of τ in one period [N·m] (rate limit × h; inf: none), position limits
# per velocity coordinate and the guard's margin [rad] (±inf where a joint has none), the
# velocity guard [rad/s], the fault's damping gain [N·m·s/rad], the τ sent last, G at the
# last good measurement, and the interventions counted per joint: saturated, rate-limited,
# position-guarded, held.
(SV_EFFORT, SV_STEP, SV_LOWER, SV_UPPER, SV_MARGIN, SV_VMAX, SV_DAMPING, SV_LAST, SV_GRAV,
 SV_N_SAT, SV_N_RATE, SV_N_POS, SV_N_HOLD) = range(13)
SV_ROWS = SV_N_HOLD + 1
# Safety scalars ``ss``: whether the layer is on; the fault (0 none, else a FAULT_* cause),
# its joint and its sample; the sample count; the measurements held in a row, and how many
# may be. (The τ sent last exists from reset on: the torque the arm holds, §8.5.)
SS_ON, SS_FAULT, SS_FAULT_JOINT, SS_FAULT_SAMPLE, SS_COUNT, SS_HELD, SS_HOLD_MAX = range(7)
SS_SIZE = SS_HOLD_MAX + 1
#: Fault causes in ``ss[SS_FAULT]``.
FAULT_NONE, FAULT_POSITION, FAULT_VELOCITY, FAULT_MEASUREMENT, FAULT_LATE = range(5)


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


def _store_tree(row: np.ndarray, parents) -> None:
    """Write ``parents`` into a float64 row as the int64 values the kernels read."""
    parents = np.asarray(parents)
    n = row.shape[0]
    if (parents.shape != (n,) or np.any(parents >= np.arange(n)) or np.any(parents < -1)
            or not is_depth_first(parents)):
        raise ValueError(f"a kinematic tree of {n} coordinates needs {n} parents, each −1 or "
                         "an earlier coordinate, in depth-first order")
    row.view(np.int64)[:] = parents


class ObserverState:
    """The NDO's compiled state for ``nv`` joints: buffers ``ov``, ``om``, ``os``.

    Its tree is a chain (M dense) until :meth:`use_tree` gives the controller's.

    Args:
        nv: Number of joints.
        dt: Control period h in [s].
        eps: Observer gain ε in [kg·m²/s].
        check_every: Evaluate ‖Ṁ‖₂ and λmax(M) every this many samples; 0 for never.
    """

    def __init__(self, nv: int, dt: float, eps: float, check_every: int):
        self.nv = nv
        self.ov = np.zeros((O_ROWS, nv))
        self.om = np.zeros((OM_MATS, nv, nv))
        self.os = np.zeros(OS_SIZE)
        self._dt, self._heps, self._every = dt, dt * eps, check_every
        self.reset()

    @classmethod
    def unused(cls, nv: int) -> ObserverState:
        """Zero buffers for a step that runs without the NDO (the kernels never touch them)."""
        state = cls.__new__(cls)
        state.nv = nv
        state.ov, state.om, state.os = (np.zeros((O_ROWS, nv)), np.zeros((OM_MATS, nv, nv)),
                                        np.zeros(OS_SIZE))
        return state

    def reset(self) -> None:
        """Forget the past in place: d̂ = 0, no previous sample, no sup seen yet, a chain."""
        self.ov[:] = 0.0
        _store_tree(self.ov[O_PARENT], chain_parents(self.nv))
        self.om[:] = 0.0
        self.os[:] = 0.0
        self.os[OS_DT] = self._dt
        self.os[OS_HEPS] = self._heps
        self.os[OS_EVERY] = self._every

    def forget_previous(self) -> None:
        """No previous sample: the next update keeps d̂ and only takes its sample."""
        self.os[OS_HAS_PREV] = 0.0

    def use_tree(self, parents) -> None:
        """Take M and C with the sparsity of this kinematic tree (:func:`tree_parents`).

        Until the next :meth:`reset`; only for the matrices of a robot of that tree (a
        standalone observer keeps the chain, which fits any M).
        """
        _store_tree(self.ov[O_PARENT], parents)

    @property
    def args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ov, om, os): the observer's part of a kernel's arguments."""
        return self.ov, self.om, self.os

    @property
    def d_hat(self) -> np.ndarray:
        """d̂ (nv,) in [N·m]: a view the update writes in place."""
        return self.ov[O_DHAT]

    @property
    def mdot_sup(self) -> float:
        """The largest ‖Ṁ‖₂ = ‖C + Cᵀ‖₂ over the checked samples since reset."""
        return float(self.os[OS_MDOT_SUP])

    @property
    def m_max_sup(self) -> float:
        """The largest λmax(M) in [kg·m²] over the checked samples since reset."""
        return float(self.os[OS_MMAX_SUP])

    @property
    def eigenproblems_solved(self) -> int:
        """How many checks since reset solved an eigenvalue problem (a sup rose)."""
        return int(self.os[OS_SOLVED])


class SafetyState:
    """The safety layer's compiled state for ``nv`` joints: ``sv`` rows, ``ss`` scalars.

    Off (every limit infinite, ``ss[SS_ON] = 0``) until :meth:`configure`.
    """

    def __init__(self, nv: int):
        self.nv = nv
        self.sv = np.zeros((SV_ROWS, nv))
        self.ss = np.zeros(SS_SIZE)
        self.sv[[SV_EFFORT, SV_STEP, SV_UPPER, SV_VMAX]] = np.inf
        self.sv[SV_LOWER] = -np.inf

    def configure(self, *, effort, step, lower, upper, margin, vmax, damping,
                  hold_max: int) -> None:
        """Switch the layer on with these per-joint limits (nv,) (see the row comments)."""
        for row, values in ((SV_EFFORT, effort), (SV_STEP, step), (SV_LOWER, lower),
                            (SV_UPPER, upper), (SV_MARGIN, margin), (SV_VMAX, vmax),
                            (SV_DAMPING, damping)):
            self.sv[row] = values
        self.ss[SS_HOLD_MAX] = hold_max
        self.ss[SS_ON] = 1.0

    def reset(self, tau_start=None) -> None:
        """Start a run: no fault, counters at zero, the arm holding ``tau_start``.

        Args:
            tau_start: The torque (nv,) [N·m] the arm holds at the start, the one the rate
                limit starts from (docs/design.md §8.5), clipped to the effort limits; 0
                when ``None``.
        """
        self.sv[[SV_GRAV, SV_N_SAT, SV_N_RATE, SV_N_POS, SV_N_HOLD]] = 0.0
        start = 0.0 if tau_start is None else tau_start
        self.sv[SV_LAST] = np.clip(start, -self.sv[SV_EFFORT], self.sv[SV_EFFORT])
        self.ss[[SS_FAULT, SS_FAULT_JOINT, SS_FAULT_SAMPLE, SS_COUNT, SS_HELD]] = 0.0

    @property
    def on(self) -> bool:
        """Whether the layer is configured."""
        return bool(self.ss[SS_ON])

    @property
    def args(self) -> tuple[np.ndarray, np.ndarray]:
        """(sv, ss): the safety part of a step kernel's arguments."""
        return self.sv, self.ss


class ControllerState:
    """A controller's compiled state: buffers ``w``, ``wm``, ``cs`` and its observer's.

    Args:
        gains: Per-joint gains by name (``Gains.for_joints(nv)``): every key of
            :data:`GAIN_ROWS`, each an (nv,) array.
        dt: Control period h in [s].
        nq: Configuration size.
        nv: Number of joints (velocity size).
        vector_space: Whether z1 = q − q_d (every joint a vector space).
        sat: sat(s/ρ) switching (``True``) or sgn(s).
        adapt: Whether the law adapts D̂ from s (the safety layer then keeps ξ, the part
            of s it caused, out of the adaptation: docs/design.md §8.5).
        observer: The NDO's state when the NDO runs inside the step, else ``None``.
        parents: The kinematic tree (:func:`tree_parents`) whose sparsity M and C have; a
            chain (dense) when ``None``.
    """

    def __init__(self, gains: Mapping[str, np.ndarray], dt: float, nq: int, nv: int,
                 vector_space: bool, *, sat: bool = False, adapt: bool = False,
                 observer: ObserverState | None = None, parents=None):
        self.nq, self.nv = nq, nv
        self.w = np.zeros((W_ROWS, nv))
        for name, row in GAIN_ROWS.items():
            self.w[row] = gains[name]
        _store_tree(self.w[PARENT], chain_parents(nv) if parents is None else parents)
        self.wm = np.zeros((WM_MATS, nv, nv))
        self.cs = np.zeros(CS_SIZE)
        self.cs[CS_DT] = dt
        self.cs[CS_NQ] = nq
        self.cs[CS_VECTOR_SPACE] = vector_space
        self.cs[CS_SAT] = sat
        self.cs[CS_ADAPT] = adapt
        self.safety = SafetyState(nv)
        self.attach(observer)

    def attach(self, observer: ObserverState | None) -> None:
        """Run the step with this NDO state inside it, or (``None``) without an observer.

        The NDO state takes this state's kinematic tree (:meth:`ObserverState.use_tree`).
        """
        self.observer = ObserverState.unused(self.nv) if observer is None else observer
        self.cs[CS_OBSERVE] = observer is not None
        if observer is not None:
            observer.use_tree(self.parents)

    def reset(self) -> None:
        """Start a run: D̂ = 0, τ = 0, s = 0, ξ = 0, no τ_{k−1}, no fault.

        The observer resets itself; the safety layer starts from τ = 0 until the controller
        gives it the torque the arm holds (:meth:`SafetyState.reset`).
        """
        for row in (D_HAT, TAU, S, XI):
            self.w[row] = 0.0
        self.cs[CS_HAS_TAU] = 0.0
        self.safety.reset()

    @property
    def args(self) -> tuple[np.ndarray, ...]:
        """(w, wm, cs, ov, om, os, sv, ss): what a step kernel takes after q, …, M, C, G."""
        return (self.w, self.wm, self.cs, *self.observer.args, *self.safety.args)

    def give_applied(self, tau_applied) -> None:
        """Let this call's NDO take ``tau_applied`` (nv,) as τ_{k−1}, not the commanded τ.

        Raises:
            ShapeError: ``tau_applied`` does not have nv entries.
        """
        if np.shape(tau_applied) != (self.nv,):
            raise ShapeError(f"tau_applied.shape={np.shape(tau_applied)} but the controller has "
                             f"nv={self.nv}")
        self.w[TAU_APPLIED] = tau_applied
        self.cs[CS_APPLIED] = 1.0

    def forget_applied(self) -> None:
        """Undo :meth:`give_applied` for a call that did not run."""
        self.cs[CS_APPLIED] = 0.0

    @property
    def tau(self) -> np.ndarray:
        """τ (nv,) in [N·m] of the last step: a view the step writes in place."""
        return self.w[TAU]

    @property
    def s(self) -> np.ndarray:
        """The sliding variable s (nv,) of the last step (a view)."""
        return self.w[S]

    @property
    def z1(self) -> np.ndarray:
        """z1 = q ⊖ q_d (nv,) of the last step (a view; the caller writes it on manifolds)."""
        return self.w[Z1]

    @property
    def dz1(self) -> np.ndarray:
        """ż1 = q̇ − q̇_d (nv,) of the last step (a view)."""
        return self.w[DZ1]

    @property
    def D_hat(self) -> np.ndarray:
        """The adaptive estimate D̂ (nv,) in [N·m] for the next step (a view)."""
        return self.w[D_HAT]

    @property
    def xi(self) -> np.ndarray:
        """ξ (nv,) [rad/s]: the part of s the safety layer caused (a view, docs/design.md §8.5)."""
        return self.w[XI]

    @property
    def M(self) -> np.ndarray:
        """The symmetrised M (nv, nv) of the last step (a view)."""
        return self.wm[M_SYM]

    @property
    def parents(self) -> np.ndarray:
        """The kinematic tree (nv,): each coordinate's parent, −1 for a root (an int64 view)."""
        return self.w[PARENT].view(np.int64)

    def check_sizes(self) -> None:
        """Raise ValueError unless every buffer has the size the layout gives it.

        A compiled step that received a smaller buffer would write past its end.
        """
        n = self.nv
        sizes = (W_ROWS * n, WM_MATS * n * n, CS_SIZE, O_ROWS * n, OM_MATS * n * n, OS_SIZE,
                 SV_ROWS * n, SS_SIZE)
        for name, buffer, size in zip(("w", "wm", "cs", "ov", "om", "os", "sv", "ss"),
                                      self.args, sizes, strict=True):
            if (buffer.size != size or buffer.dtype != np.float64
                    or not buffer.flags.c_contiguous):
                raise ValueError(f"compiled state: {name} holds {buffer.size} {buffer.dtype} "
                                 f"values, the layout needs {size} contiguous float64")
