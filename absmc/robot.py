"""The robot model: one class owns a Pinocchio model and data.

:class:`Robot` is the only place in absmc that calls Pinocchio's dynamics. Controllers
and the simulator ask it for M(q), C(q, q̇), G(q), M⁻¹(q) and forward dynamics.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from absmc.errors import NonFiniteError, RobotModelError, ShapeError, UnknownRobotError
from absmc.urdf import UrdfInfo, read_urdf

#: Folder of the URDFs absmc ships.
ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

#: Gravity of the paper's simulation in [m/s²] (paper §4: g = 9.8).
PAPER_GRAVITY = 9.8


@dataclass(frozen=True)
class DynamicsTerms:
    """The dynamics at one state (SPEC §1), as one controller step needs them.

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
    """A Pinocchio model and data with the dynamics terms of SPEC §1.

    Args:
        model: A Pinocchio model. It is copied; the robot owns its copy.
        name: A short name for messages and outputs.
        urdf: What yourdfpy read of the URDF, when the model came from one.
        visual_model: Pinocchio geometry model for viewers, optional.
        q_home: A reference configuration (nq,), e.g. from an SRDF; neutral by default.
        package_dirs: Folders that resolve ``package://`` mesh paths.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str,
        urdf: UrdfInfo | None = None,
        visual_model=None,
        q_home: np.ndarray | None = None,
        package_dirs: tuple[str, ...] = (),
    ):
        if model.nv == 0:
            raise RobotModelError(f"robot {name!r} has no movable joint: nothing to control")
        self.model = model.copy()
        self.data = self.model.createData()
        self.name = name
        self.urdf = urdf
        self.visual_model = visual_model
        self.package_dirs = tuple(package_dirs)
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

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: list[str] | None = None,
        *,
        name: str | None = None,
        gravity: float | None = None,
    ) -> Robot:
        """Build a fixed-base robot from a URDF file, checked by yourdfpy first.

        Args:
            path: Path to the ``.urdf`` file.
            package_dirs: Folders that resolve ``package://`` paths (meshes only).
            name: Robot name; the URDF's by default.
            gravity: Magnitude of gravity along −z in [m/s²]; Pinocchio's 9.81 by default.

        Raises:
            RobotModelError: The file is missing, malformed or has no movable joint.
        """
        info = read_urdf(path)
        try:
            model = pin.buildModelFromUrdf(str(info.path))
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise RobotModelError(f"Pinocchio cannot build {path}: {exc}") from None
        if gravity is not None:
            model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
        dirs = list(package_dirs or []) + [str(info.path.parent)]
        visual = _visual_model(model, info.path, dirs)
        return cls(model, name=name or info.robot_name, urdf=info, visual_model=visual,
                   package_dirs=tuple(dirs))

    @classmethod
    def from_example_robot_data(cls, name: str) -> Robot:
        """Load an arm that example-robot-data ships, by its name (``"ur5"``, ...).

        Raises:
            UnknownRobotError: ``name`` is not an example-robot-data robot.
            RobotModelError: The robot has a floating base.
        """
        from example_robot_data.robots_loader import ROBOTS

        if name not in ROBOTS:
            raise UnknownRobotError(name, suggest_robot_names(name))
        loader_cls = ROBOTS[name]
        if loader_cls.free_flyer:
            raise RobotModelError(
                f"{name!r} has a floating base; absmc controls fixed-base arms. "
                "Pass its URDF path to control it mounted fixed."
            )
        loader = loader_cls()
        wrapper = loader.robot
        info = read_urdf(loader.df_path)
        return cls(
            wrapper.model,
            name=name,
            urdf=info,
            visual_model=wrapper.visual_model,
            q_home=wrapper.q0,
            package_dirs=(str(Path(loader.model_path).parent.parent),),
        )

    @classmethod
    def paper(cls) -> Robot:
        """The paper's 2-link arm (SPEC §5) with g = 9.8 m/s²."""
        return cls.from_urdf(ROBOTS_DIR / "two_link_paper.urdf", name="paper",
                             gravity=PAPER_GRAVITY)

    def copy(self) -> Robot:
        """An independent robot with the same model (its own Pinocchio data)."""
        return Robot(self.model, name=self.name, urdf=self.urdf, visual_model=self.visual_model,
                     q_home=self.q_home, package_dirs=self.package_dirs)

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
    def check_q(self, q, what: str = "q") -> np.ndarray:
        """Return ``q`` as a float array of shape (nq,), or raise ShapeError/NonFiniteError."""
        return _check_vector(q, self.nq, what, "nq", self)

    def check_v(self, v, what: str = "v") -> np.ndarray:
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


def _visual_model(model: pin.Model, path: Path, package_dirs: list[str]):
    """The URDF's visual geometry, or ``None`` when it cannot be loaded (missing meshes)."""
    try:
        return pin.buildGeomFromUrdf(
            model, str(path), pin.GeometryType.VISUAL, package_dirs=package_dirs
        )
    except Exception:
        return None


def _check_vector(x, n: int, what: str, size_name: str, robot: Robot) -> np.ndarray:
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


def load_robot(spec: str | Path | Robot) -> Robot:
    """A robot from ``"paper"``, an example-robot-data name, or a path to a ``.urdf``.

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
        return Robot.from_urdf(text)
    return Robot.from_example_robot_data(text)
