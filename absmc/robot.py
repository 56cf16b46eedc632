"""The robot model: one class owns a Pinocchio model and data.

:class:`Robot` owns the model: it answers M(q), C(q, q̇), G(q), M⁻¹(q) and forward
dynamics through Pinocchio's bindings, and hands the compiled paths (the controllers' step,
the plant's RK4) its model or its copy in absmc._native (:meth:`native_model`); each of them
works on its own Pinocchio data.
"""

from __future__ import annotations

import difflib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from absmc.errors import (
    ConfigurationError,
    NonFiniteError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
)
from absmc.joints import default_controlled_joints, lock_joints, mimic_joints
from absmc.urdf import UrdfInfo, pinocchio_ready_xml, read_urdf

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

#: Folder of the URDFs absmc ships.
ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

class MissingMeshWarning(UserWarning):
    """A URDF's meshes could not be found; only the viewer is affected."""


#: Gravity of the paper's simulation in [m/s²] (paper §4: g = 9.8).
PAPER_GRAVITY = 9.8


@dataclass(frozen=True)
class DynamicsTerms:
    """The dynamics at one state (docs/design.md §1), as one controller step needs them.

    Attributes:
        M: Joint-space inertia M(q), symmetric, shape (nv, nv) in [kg·m²].
        Minv: Its inverse M⁻¹(q), shape (nv, nv).
        C: Coriolis matrix C(q, q̇) with Ṁ = C + Cᵀ, shape (nv, nv).
        G: Generalised gravity G(q), shape (nv,) in [N·m].
        nle: C(q, q̇) q̇ + G(q), shape (nv,) in [N·m].
    """

    M: np.ndarray
    Minv: np.ndarray
    C: np.ndarray
    G: np.ndarray
    nle: np.ndarray


class Robot:
    """A Pinocchio model and data with the dynamics terms of docs/design.md §1.

    Args:
        model: A Pinocchio model. It is copied; the robot owns its copy.
        name: A short name for messages and outputs.
        urdf: What yourdfpy read of the URDF, when the model came from one.
        visual_model: Pinocchio geometry model for viewers, optional.
        q_home: A reference configuration (nq,), e.g. from an SRDF; neutral by default.
        package_dirs: Folders that resolve ``package://`` mesh paths.
        locked_joints: Joints removed from the model and held rigid, with their positions.

    Raises:
        RobotModelError: No movable joint, or M(q_home) is singular (a joint moves no mass).
        ShapeError: ``q_home`` does not have nq entries.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        urdf: UrdfInfo | None = None,
        visual_model: pin.GeometryModel | None = None,
        q_home: np.ndarray | None = None,
        package_dirs: tuple[str, ...] = (),
        locked_joints: dict[str, np.ndarray] | None = None,
    ) -> None:
        if model.nv == 0:
            raise RobotModelError(f"robot {name!r} has no movable joint: nothing to control")
        self.model = model.copy()
        self.data = self.model.createData()
        self.name = name
        self.urdf = urdf
        self.visual_model = visual_model
        self.package_dirs = tuple(package_dirs)
        self.locked_joints = dict(locked_joints or {})
        self.q_home = pin.neutral(self.model) if q_home is None else np.array(q_home, float)
        # Names of the joints with degrees of freedom, one per joint (universe excluded).
        self.joint_names: tuple[str, ...] = tuple(
            self.model.names[i] for i in range(1, self.model.njoints) if self.model.joints[i].nv
        )
        # For each velocity index, the name of the joint it belongs to.
        dof_joint = []
        for i in range(1, self.model.njoints):
            dof_joint += [self.model.names[i]] * self.model.joints[i].nv
        self.dof_joint_names: tuple[str, ...] = tuple(dof_joint)
        _check_inertia(self)
        self._native: tuple = ()  # (the compiled model or None,) once asked for

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: list[str] | None = None,
        *,
        name: str | None = None,
        gravity: float | None = None,
        joints: str | list[str] = "default",
        q_home: np.ndarray | None = None,
    ) -> Robot:
        """Build a fixed-base robot from a URDF file, checked by yourdfpy first.

        The URDF's root link is fixed to the world (a URDF has no floating base of its
        own), so any URDF is controlled mounted fixed.

        Args:
            path: Path to the ``.urdf`` file.
            package_dirs: Folders that resolve ``package://`` paths (meshes only).
            name: Robot name; the URDF's by default.
            gravity: Magnitude of gravity along −z in [m/s²]; Pinocchio's 9.81 by default.
            joints: Joints to control: ``"default"`` (all but gripper fingers and mimic
                joints, docs/design.md §7), ``"all"`` (all but mimic joints) or a list of names; the
                others are locked at ``q_home``.
            q_home: Home configuration of the full model (locked joints keep their value
                from it); neutral by default.

        Raises:
            RobotModelError: The file is missing, over a size limit, malformed, physically
                impossible (a link or joint named with its fault, :mod:`absmc.urdf`) or has
                no movable joint.
        """
        model, visual, info, dirs = _urdf_model(path, package_dirs, gravity)
        return cls._assemble(model, visual, info, name or info.robot_name, q_home, dirs, joints)

    @classmethod
    def _assemble(cls, model, visual, info, name, q_home, package_dirs, joints) -> Robot:
        """Lock the joints not controlled and make the Robot."""
        reduced, reduced_visual, q_home, locked = _reduce(model, visual, info, q_home, joints)
        return cls(reduced, name=name, urdf=info, visual_model=reduced_visual, q_home=q_home,
                   package_dirs=tuple(package_dirs), locked_joints=locked)

    @classmethod
    def from_example_robot_data(cls, name: str, *, joints: str | list[str] = "default",
                                mount_fixed: bool = False) -> Robot:
        """Load a robot that example-robot-data ships, by its name (``"ur5"``, ...).

        Args:
            name: The example-robot-data name.
            joints: Joints to control, as in :meth:`from_urdf`.
            mount_fixed: For a robot with a floating base: fix its base to the world.

        Raises:
            UnknownRobotError: ``name`` is not an example-robot-data robot.
            RobotModelError: The robot has a floating base and ``mount_fixed`` is False,
                or it cannot be built.
        """
        from example_robot_data.robots_loader import ROBOTS

        if name not in ROBOTS:
            raise UnknownRobotError(name, suggest_robot_names(name))
        loader_cls = ROBOTS[name]
        if loader_cls.free_flyer and not mount_fixed:
            raise RobotModelError(
                f"{name!r} has a floating base; absmc controls fixed-base arms. Mount it "
                "fixed with mount_fixed=True (command line: --mount-fixed)."
            )
        if not loader_cls.urdf_filename:
            raise RobotModelError(f"{name!r} comes as an SDF model; absmc reads URDF only")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the loaders' own deprecation chatter
            try:
                loader = loader_cls()
            except Exception as exc:
                raise RobotModelError(f"example-robot-data cannot load {name!r}: {exc}") from None
        wrapper = loader.robot
        # example-robot-data's own URDFs: some have links of impossible inertia (warned)
        info = read_urdf(Path(loader.df_path).resolve(), warn_inertia=True)
        dirs = [str(Path(loader.model_path).parent.parent)]
        if not loader_cls.free_flyer:
            return cls._assemble(wrapper.model, wrapper.visual_model, info, name, wrapper.q0,
                                 dirs, joints)
        # Mounted fixed: the URDF without the free-flyer root joint; the SRDF's posture
        # minus the base coordinates.
        model, visual, _, _ = _urdf_model(loader.df_path, dirs, None, info)
        model, visual, _, _ = _reduce(model, visual, info, None, "all")  # mimic joints out
        q_home = np.asarray(wrapper.q0)[7:] if len(wrapper.q0) == model.nq + 7 else None
        return cls._assemble(model, visual, info, name, q_home, dirs, joints)

    @classmethod
    def paper(cls) -> Robot:
        """The paper's 2-link arm (docs/design.md §5) with g = 9.8 m/s²."""
        return cls.from_urdf(ROBOTS_DIR / "two_link_paper.urdf", name="paper",
                             gravity=PAPER_GRAVITY)

    def copy(self) -> Robot:
        """An independent robot with the same model (its own Pinocchio data)."""
        return Robot(self.model, name=self.name, urdf=self.urdf, visual_model=self.visual_model,
                     q_home=self.q_home, package_dirs=self.package_dirs,
                     locked_joints=self.locked_joints)

    def with_payload(self, mass: float, frame: str | None = None) -> Robot:
        """A copy carrying a point mass at a frame (the tool by default).

        Args:
            mass: Payload in [kg], ≥ 0.
            frame: Frame name; by default the last frame attached to the last joint.

        Raises:
            ConfigurationError: Negative or non-finite mass, or an unknown frame.
        """
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigurationError(f"payload mass = {mass!r} must be a finite number ≥ 0 [kg]")
        model = self.model.copy()
        if frame is None:
            last = model.njoints - 1
            fid = max(i for i, f in enumerate(model.frames) if f.parentJoint == last)
        elif model.existFrame(frame):
            fid = model.getFrameId(frame)
        else:
            raise ConfigurationError(f"no frame named {frame!r} in robot {self.name!r}")
        f = model.frames[fid]
        point = pin.Inertia(float(mass), f.placement.translation, np.zeros((3, 3)))
        model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + point
        return Robot(model, name=f"{self.name}+{mass:g}kg", urdf=self.urdf,
                     visual_model=self.visual_model, q_home=self.q_home,
                     package_dirs=self.package_dirs, locked_joints=self.locked_joints)

    def perturbed(self, fraction: float, seed: int = 0) -> Robot:
        """A copy whose every body has mass and inertia scaled by a seeded factor.

        Each body's spatial inertia (mass, rotational inertia about its centre of mass;
        the centre itself is kept) is multiplied by a factor drawn uniformly from
        [1 − fraction, 1 + fraction]: the "real robot" for a model-error study.

        Args:
            fraction: Relative spread X of the factors, 0 ≤ X < 1.
            seed: Seed of the draw.

        Raises:
            ConfigurationError: ``fraction`` outside [0, 1).
        """
        if not (np.isfinite(fraction) and 0 <= fraction < 1):
            raise ConfigurationError(f"perturbation fraction = {fraction!r} must be in [0, 1)")
        model = self.model.copy()
        factors = np.random.default_rng(seed).uniform(1 - fraction, 1 + fraction,
                                                      model.njoints - 1)
        for i, f in enumerate(factors, start=1):
            body = model.inertias[i]
            model.inertias[i] = pin.Inertia(f * body.mass, body.lever, f * body.inertia)
        return Robot(model, name=f"{self.name}±{100 * fraction:g}%", urdf=self.urdf,
                     visual_model=self.visual_model, q_home=self.q_home,
                     package_dirs=self.package_dirs, locked_joints=self.locked_joints)

    # ------------------------------------------------------------------ sizes & limits
    @property
    def nq(self) -> int:
        """Size of a configuration vector q."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Size of a velocity vector q̇ (and of τ)."""
        return self.model.nv

    @property
    def lower_position_limit(self) -> np.ndarray:
        """Lower position limits (nq,) in [rad] or [m]."""
        return self.model.lowerPositionLimit.copy()

    @property
    def upper_position_limit(self) -> np.ndarray:
        """Upper position limits (nq,) in [rad] or [m]."""
        return self.model.upperPositionLimit.copy()

    @property
    def velocity_limit(self) -> np.ndarray:
        """Velocity limits (nv,) in [rad/s] or [m/s]."""
        return self.model.velocityLimit.copy()

    @property
    def effort_limit(self) -> np.ndarray:
        """Effort limits (nv,) in [N·m] or [N]; ``inf`` where the URDF gives none or 0."""
        lim = self.model.effortLimit.copy()
        lim[~(lim > 0)] = np.inf
        return lim

    @property
    def gravity_magnitude(self) -> float:
        """|g| of the model in [m/s²]."""
        return float(np.linalg.norm(self.model.gravity.linear))

    def neutral(self) -> np.ndarray:
        """The neutral configuration (nq,)."""
        return pin.neutral(self.model)

    # ------------------------------------------------------------------ validation
    def check_q(self, q: ArrayLike, what: str = "q") -> np.ndarray:
        """Return ``q`` as a float array of shape (nq,), or raise ShapeError/NonFiniteError."""
        return _check_vector(q, self.nq, what, "nq", self)

    def check_v(self, v: ArrayLike, what: str = "v") -> np.ndarray:
        """Return ``v`` as a float array of shape (nv,), or raise ShapeError/NonFiniteError."""
        return _check_vector(v, self.nv, what, "nv", self)

    # ------------------------------------------------------------------ kinematics
    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q1 ⊖ q0 (nv,): the tangent vector that takes q0 to q1 (``pin.difference``)."""
        return pin.difference(self.model, q0, q1)

    def integrate(self, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """Q ⊕ dv (nq,) (``pin.integrate``)."""
        return pin.integrate(self.model, q, dv)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (nv, nv) by CRBA, symmetrised (Pinocchio fills the upper triangle)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def inverse_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M⁻¹(q) (nv, nv) as Pinocchio computes it (``computeMinverse``), symmetrised."""
        Minv = pin.computeMinverse(self.model, self.data, q)
        return np.triu(Minv) + np.triu(Minv, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇) (nv, nv), the Coriolis matrix with Ṁ = C + Cᵀ."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) (nv,) in [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ + G(q) (nv,) by RNEA."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M(q) q̈ + C(q, q̇) q̇ + G(q) (nv,) in [N·m] by RNEA (docs/design.md §1)."""
        return pin.rnea(self.model, self.data, q, v, a).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹ (τ − C q̇ − G) (nv,) by ABA."""
        return pin.aba(self.model, self.data, q, v, tau).copy()

    def dynamics(self, q: np.ndarray, v: np.ndarray) -> DynamicsTerms:
        """M, M⁻¹, C, G and C q̇ + G at (q, q̇), as one controller step needs them."""
        M = self.mass_matrix(q)
        Minv = self.inverse_mass_matrix(q)
        C = self.coriolis_matrix(q, v)
        G = self.gravity(q)
        return DynamicsTerms(M=M, Minv=Minv, C=C, G=G, nle=C @ v + G)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, joints={list(self.joint_names)})"

    # ------------------------------------------------------------------ fast path (design.md §8)
    #: Joint types whose ``pin.integrate`` is q + dv and ``pin.difference`` is q1 − q0,
    #: bit for bit (one coordinate per degree of freedom, no wrap-around).
    VECTOR_SPACE_JOINTS = frozenset({
        "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
        "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
    })

    @property
    def is_vector_space(self) -> bool:
        """Whether every joint is in :attr:`VECTOR_SPACE_JOINTS` (then nq = nv).

        On such a model q ⊕ dv = q + dv and q1 ⊖ q0 = q1 − q0 exactly, so the compiled
        controllers and the simulator skip ``pin.integrate``/``pin.difference``.
        Continuous joints (nq = 2 per joint), spherical, planar or mimic joints do not.
        """
        return all(self.model.joints[i].shortname() in self.VECTOR_SPACE_JOINTS
                   for i in range(1, self.model.njoints))

    def update_dynamics(self, q: np.ndarray, v: np.ndarray) -> None:
        """Deprecated: fill M, C and G in the robot's data (the controllers own theirs now)."""
        _deprecated("Robot.update_dynamics", "Robot.dynamics(q, v)")
        pin.crba(self.model, self.data, q)
        pin.computeCoriolisMatrix(self.model, self.data, q, v)
        pin.computeGeneralizedGravity(self.model, self.data, q)

    def dynamics_views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deprecated: views (M, C, G) into the robot's data."""
        _deprecated("Robot.dynamics_views", "Robot.dynamics(q, v)")
        return self.data.M, self.data.C, self.data.g

    def native_model(self) -> Any | None:
        """The compiled extension's copy of the model (:mod:`absmc.compiled.bridge`), or ``None``.

        Built, and checked against Pinocchio's bindings, on the first call, from the model
        as it is then; ``None`` without the extension or for a joint kind it lacks.
        """
        if not self._native:
            from absmc.compiled import bridge

            self._native = (bridge.native_model(self.model, self.name),)
        return self._native[0]

    def acceleration_view(self) -> np.ndarray:
        """Deprecated: view of q̈ in the data ``pin.aba`` fills (plants own their data now)."""
        _deprecated("Robot.acceleration_view", "Robot.forward_dynamics(q, v, tau)")
        return self.data.ddq


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated and will be removed; use {new}", DeprecationWarning,
                  stacklevel=3)


def _urdf_model(path, package_dirs, gravity, info: UrdfInfo | None = None):
    """(model, visual model, URDF info, package dirs) of a URDF file, checked by yourdfpy.

    Args:
        path: The URDF file.
        package_dirs: Folders that resolve ``package://`` paths.
        gravity: Magnitude of gravity along −z in [m/s²], or ``None`` for Pinocchio's.
        info: What :func:`~absmc.urdf.read_urdf` already read of ``path``; read (and
            checked: size, tree, physics) when ``None``.

    Raises:
        RobotModelError: The file is missing, over a size limit, malformed, physically
            impossible (:mod:`absmc.urdf`) or has no movable joint.
    """
    info = read_urdf(path) if info is None else info
    xml = pinocchio_ready_xml(info.path)  # the text read_urdf checked, not the raw file
    try:
        model = pin.buildModelFromXML(xml)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise RobotModelError(f"Pinocchio cannot build {path}: {exc}") from None
    if gravity is not None:
        model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
    dirs = list(package_dirs or []) + [str(info.path.parent)]
    visual = _visual_model(model, xml, dirs)
    if visual is None:
        warnings.warn(f"meshes of {info.path.name} could not be loaded: the controller "
                      "runs (meshes matter only for the viewer, which draws simple shapes)",
                      MissingMeshWarning, stacklevel=3)
    return model, visual, info, dirs


def _reduce(model, visual, info, q_home, joints):
    """(model, visual model, q_home, locked joints) with the joints not controlled locked.

    Raises:
        RobotModelError: ``joints`` is neither "default", "all" nor a list of names.
    """
    q_home = pin.neutral(model) if q_home is None else np.asarray(q_home, dtype=float)
    if isinstance(joints, str):
        if joints not in ("default", "all"):
            raise RobotModelError(f"joints must be 'default', 'all' or a list of joint "
                                  f"names, got {joints!r}")
        controlled = default_controlled_joints(model, info)
        if joints == "all":
            mimics = mimic_joints(info)
            controlled = [model.names[i] for i in range(1, model.njoints)
                          if model.joints[i].nv > 0 and model.names[i] not in mimics]
    else:
        controlled = list(joints)
    reduced, reduced_visual, locked = lock_joints(model, visual, controlled, q_home, info)
    if locked:
        keep = [i for i in range(1, model.njoints) if model.names[i] not in locked]
        q_home = np.concatenate([q_home[model.joints[i].idx_q:
                                        model.joints[i].idx_q + model.joints[i].nq]
                                 for i in keep])
    return reduced, reduced_visual, q_home, locked


def _visual_model(model: pin.Model, xml: str, package_dirs: list[str]):
    """The URDF's visual geometry, or ``None`` when it cannot be loaded (missing meshes).

    Relative mesh paths resolve against ``package_dirs``, which hold the URDF's folder.
    """
    try:
        return pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL,
                                           package_dirs=package_dirs)
    except Exception:
        return None


#: A pivot of M below this times M's largest diagonal entry is a singular M (round-off of
#: an exact zero); the smallest among example-robot-data's fixed-base arms is ~2e-7.
SINGULAR_MASS_RTOL = 1e-12


def _check_inertia(robot: Robot) -> None:
    """Refuse a model whose M(q_home) is singular, naming the first joint at fault.

    CRBA at the home configuration, then Cholesky pivots in joint order: the pivot of
    joint i is what its subtree's inertia about its axis adds to what the joints before
    it already move. A zero diagonal entry M_ii means the links after joint i have no
    mass and no inertia about its axis; a zero pivot with M_ii > 0 means its axis lines
    up with an earlier joint's and nothing massive lies between them.

    Raises:
        RobotModelError: M(q_home) is not finite, or has a pivot ≤ 0 (relative to
            :data:`SINGULAR_MASS_RTOL`).
        ShapeError: ``q_home`` does not have nq entries.
    """
    q = robot.check_q(robot.q_home, "q_home")
    M = robot.mass_matrix(q)
    if not np.all(np.isfinite(M)):
        i = int(np.flatnonzero(~np.isfinite(M).all(axis=1))[0])
        raise RobotModelError(f"robot {robot.name!r}: M(q) is not finite at the home "
                              f"configuration (joint {robot.dof_joint_names[i]!r}): check "
                              "the links' masses and inertias")
    tol = SINGULAR_MASS_RTOL * max(float(np.max(np.diag(M))), np.finfo(float).tiny)
    A = M.copy()
    for i in range(len(A)):
        pivot = A[i, i]
        if pivot <= tol:
            joint = robot.dof_joint_names[i]
            if M[i, i] <= tol:
                raise RobotModelError(
                    f"robot {robot.name!r}: joint {joint!r} moves no mass: the links after "
                    "it have zero mass and zero inertia about its axis, so M(q) is singular; "
                    "give them an <inertial> or lock the joint")
            raise RobotModelError(
                f"robot {robot.name!r}: M(q) is singular at the home configuration: joint "
                f"{joint!r} adds no inertia to what the joints before it move (its axis lines "
                "up with an earlier joint's, with nothing massive between them)")
        A[i + 1:, i + 1:] -= np.outer(A[i + 1:, i], A[i, i + 1:]) / pivot


def _check_vector(x, n: int, what: str, size_name: str, robot: Robot) -> np.ndarray:
    """``x`` as a float vector of n real numbers (not booleans, not complex), or an error."""
    kind = np.asarray(x).dtype.kind if isinstance(x, (np.ndarray, list, tuple)) else "f"
    if kind not in "fiu":  # complex would lose its imaginary part, booleans mean nothing here
        raise ShapeError(f"{what} must be a vector of {n} real numbers, got "
                         f"{np.asarray(x).dtype} values")
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(
            f"{what} must be a vector of {n} numbers, got {type(x).__name__}"
        ) from None
    if arr.shape != (n,):
        raise ShapeError(f"{what}.shape={arr.shape} but robot {robot.name!r} has {size_name}={n}")
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise NonFiniteError(f"{what}[{i}] is {arr[i]}: states and references must be finite")
    return arr


def example_robot_data_names() -> list[str]:
    """Every robot name example-robot-data knows."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def suggest_robot_names(name: str) -> list[str]:
    """The valid robot names nearest to ``name``."""
    return difflib.get_close_matches(name, ["paper", *example_robot_data_names()], n=3, cutoff=0.5)


def load_robot(spec: str | Path | Robot, *, joints: str | list[str] = "default",
               mount_fixed: bool = False) -> Robot:
    """A robot from ``"paper"``, an example-robot-data name, or a path to a ``.urdf``.

    Args:
        spec: What to load.
        joints: Joints to control (:meth:`Robot.from_urdf`); the others are locked.
        mount_fixed: Fix a floating-base example-robot-data robot to the world.

    Raises:
        UnknownRobotError: ``spec`` is none of these.
        RobotModelError: The model cannot be built.
    """
    if isinstance(spec, Robot):
        return spec
    text = str(spec)
    if text == "paper":
        return Robot.paper()
    if text.endswith(".urdf") or Path(text).suffix or "/" in text:
        return Robot.from_urdf(text, joints=joints)
    return Robot.from_example_robot_data(text, joints=joints, mount_fixed=mount_fixed)
