"""The bridge to ``absmc._native``: Pinocchio's passes and the stages in one call (§8.3).

``absmc._native`` is a small C++ extension, built at install from Pinocchio's headers when a
C++ compiler is there (``setup.py``). With it, one control period is one Python call: the
extension runs CRBA, the Coriolis matrix and gravity on its own copy of the model, then the
step's compiled stages (law, observer, safety layer) through their C addresses. Without it,
or with ``ABSMC_NATIVE=0`` in the environment, the controllers call Pinocchio's Python
bindings and the same stages one after the other; both paths compute the same numbers (the
tests compare them, and both with the plain NumPy implementation, to 1e-12).

The extension's model is rebuilt from the numbers of the Python one (:func:`flatten`), so
nothing of Pinocchio's binary interface is shared with the installed ``pin``. Before it is
used for a robot, its M, C and G are compared with the bindings' at two states
(:func:`native_model`); a robot with a joint kind it does not know (a spherical or planar
joint, say) keeps the Python path.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pinocchio as pin

try:
    from absmc import _native
except ImportError:  # not built (no C++ compiler at install): the Python path
    _native = None

#: Joint kinds the extension rebuilds, by Pinocchio's short names (it takes them by name).
JOINT_KINDS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
               "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
               "JointModelRevoluteUnboundedUnaligned", "JointModelPX", "JointModelPY",
               "JointModelPZ", "JointModelPrismaticUnaligned")
_WITH_AXIS = {"JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned",
              "JointModelPrismaticUnaligned"}

#: Largest difference from the bindings' M, C, G accepted, relative to their size.
MATCH_TOLERANCE = 1e-9


class NativeMismatchWarning(UserWarning):
    """The compiled model's dynamics differ from Pinocchio's bindings; it is not used."""


def enabled() -> bool:
    """Whether the compiled step is built and not switched off (``ABSMC_NATIVE=0``)."""
    return _native is not None and os.environ.get("ABSMC_NATIVE", "1") != "0"


#: Why a model has no compiled copy, as :func:`unavailable_reason` says it.
NOT_BUILT = "absmc._native is not built (no C++ compiler at install: install g++ and reinstall)"
SWITCHED_OFF = "ABSMC_NATIVE=0"


def unavailable_reason(model: pin.Model) -> str:
    """Why :func:`native_model` gives no compiled copy of ``model`` (for messages)."""
    if _native is None:
        return NOT_BUILT
    if not enabled():
        return SWITCHED_OFF
    if flatten(model) is None:
        kinds = sorted({model.joints[i].shortname() for i in range(1, model.njoints)}
                       - set(JOINT_KINDS))
        return f"absmc._native has no joint kind {', '.join(kinds)}"
    return "absmc._native's dynamics did not match Pinocchio's bindings (NativeMismatchWarning)"


def fixable(reason: str) -> bool:
    """Whether a user can remove ``reason`` (an install without the extension)."""
    return reason == NOT_BUILT


def flatten(model: pin.Model) -> dict[str, np.ndarray] | None:
    """The numbers that rebuild ``model``'s dynamics, or ``None`` for an unknown joint kind.

    Per joint after the universe: its kind (a name of :data:`JOINT_KINDS`), parent, axis
    (unaligned kinds; zeros otherwise), placement in its parent (rotation row by row, then
    translation [m]) and body inertia (mass [kg], centre of mass [m], rotational inertia
    about it xx, xy, yy, xz, yz, zz [kg·m²]); then the armature [kg·m²] and gravity [m/s²].
    """
    n = model.njoints - 1
    kinds, parents = [], np.zeros(n, np.int64)
    axes, placements, inertias = np.zeros((n, 3)), np.zeros((n, 12)), np.zeros((n, 10))
    for k, i in enumerate(range(1, model.njoints)):
        joint = model.joints[i]
        kind = joint.shortname()
        if kind not in JOINT_KINDS:
            return None
        kinds.append(kind)
        parents[k] = model.parents[i]
        if kind in _WITH_AXIS:
            axes[k] = _axis(model, i)
        placement = model.jointPlacements[i]
        placements[k, :9] = placement.rotation.ravel()
        placements[k, 9:] = placement.translation
        inertia = model.inertias[i]
        J = inertia.inertia
        inertias[k] = (inertia.mass, *inertia.lever, J[0, 0], J[0, 1], J[1, 1], J[0, 2], J[1, 2],
                       J[2, 2])
    return {"kinds": tuple(kinds), "parents": parents, "axes": axes, "placements": placements,
            "inertias": inertias, "armature": np.array(model.armature, float),
            "gravity": np.array(model.gravity.linear, float)}


def _axis(model: pin.Model, i: int) -> np.ndarray:
    """The axis of joint i of an unaligned kind, in its frame.

    From the joint's motion subspace (angular part for revolute kinds, linear for
    prismatic): Pinocchio 4.1's binding of ``JointModelRevoluteUnboundedUnaligned`` has no
    ``axis`` attribute.
    """
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    S = np.asarray(data.joints[i].S).ravel()
    return S[:3] if model.joints[i].shortname() == "JointModelPrismaticUnaligned" else S[3:]


def bindings_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray,
                      v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(upper triangle of M, C, G) at (q, q̇) from Pinocchio's Python bindings."""
    pin.crba(model, data, q)
    pin.computeCoriolisMatrix(model, data, q, v)
    pin.computeGeneralizedGravity(model, data, q)
    return np.triu(data.M), data.C.copy(), data.g.copy()


def compiled_dynamics(native, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
    """(upper triangle of M, C, G) at (q, q̇) from the extension's model."""
    n = native.nv
    M, C, G = np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    native.dynamics(np.ascontiguousarray(q, float), np.ascontiguousarray(v, float), M, C, G)
    return M, C, G


def native_model(model: pin.Model, name: str = "robot"):
    """The extension's copy of ``model``, checked against the bindings; or ``None``.

    ``None`` when the extension is not available (:func:`enabled`), when a joint kind is
    unknown to it, or — with a :class:`NativeMismatchWarning` — when its M, C or G differ
    from the bindings' by more than :data:`MATCH_TOLERANCE` at the neutral configuration
    or at a fixed seeded state.
    """
    if not enabled():
        return None
    flat = flatten(model)
    if flat is None:
        return None
    native = _native.Model(**flat)
    data = model.createData()
    rng = np.random.default_rng(0)
    states = [(pin.neutral(model), np.zeros(model.nv)),
              (pin.integrate(model, pin.neutral(model), rng.uniform(-1.0, 1.0, model.nv)),
               rng.uniform(-1.0, 1.0, model.nv))]
    for q, v in states:
        for ours, theirs in zip(compiled_dynamics(native, q, v),
                                bindings_dynamics(model, data, q, v), strict=True):
            if np.max(np.abs(ours - theirs)) > MATCH_TOLERANCE * max(1.0, np.max(np.abs(theirs))):
                warnings.warn(f"{name}: absmc's compiled dynamics differ from Pinocchio's "
                              "bindings; using the bindings (slower)", NativeMismatchWarning,
                              stacklevel=2)
                return None
    return native


def step(native, vector_space: bool, state):
    """The ``absmc._native.Step`` of one composed period: ``.run(q, v, q_d, v_d, a_d) -> status``.

    Args:
        native: The extension's model (:func:`native_model`).
        vector_space: Whether z1 = q − q_d (else the extension writes q ⊖ q_d into the
            frame's z1 first).
        state: The step's :class:`~absmc.compiled.compose.ComposedState`; the extension
            receives the frame's buffers and, by stage name, each stage's C address and its
            owner's buffers (:meth:`~absmc.compiled.compose.ComposedState.stages`).

    ``run`` returns the period's status, or −1, computing nothing, when an input is not a
    C-contiguous float64 vector of the model's size.

    Raises:
        ValueError: A buffer does not have the size its layout gives it (a stage would
            write past it), or the state is for another number of joints.
    """
    if state.frame.nv != native.nv:
        raise ValueError(f"absmc.compiled.bridge.step: the state is for nv = {state.frame.nv}, "
                         f"the model has nv = {native.nv}")
    state.check_sizes()
    from absmc.compiled.compose import NONFINITE

    stages = {name: (piece.address, own.args) for name, (piece, own) in state.stages().items()}
    return _native.Step(native, vector_space, state.frame.z1, state.frame.args, stages, NONFINITE,
                        state.regressor_buffers())


def native_plant(native, q_next: np.ndarray, v_next: np.ndarray, velocity_bound: float):
    """The simulator's RK4 step, ``absmc._native.Plant``: ``step(q, v, tau, h, …) -> ok``.

    ``step(q, v, tau, h, d_first, d_time, k)`` takes one RK4 step of h [s]:
    Pinocchio's ABA at the four stages and the stages' arithmetic of the Python plant
    (:mod:`absmc.plants.pinocchio`; q ⊕ dq by ``pin::integrate``); the new q, q̇ land in
    ``q_next`` (nq,) and ``v_next`` (nv,), which may also be the step's q and q̇. The stage
    torques are τ (``k`` None: no disturbance), τ + ``d_first`` at the first stage when
    given, else τ + d_t − k ∘ q̇ with d_t the row of ``d_time`` (3, nv) for the stage time
    (or 0). ``ok``: finite, |q̇_i| ≤ ``velocity_bound``; ``None`` when an input is not a
    C-contiguous float64 array of its size.
    """
    return _native.Plant(native, q_next, v_next, velocity_bound)
