"""Controller and observer gains: a frozen, validated value (docs/design.md §2, §3).

Each gain is a positive scalar or a per-joint vector of positive values. The design
condition Q ≻ 0 of docs/design.md §2,

.. math::

    Q = \\begin{bmatrix} c_1 + k_1 & -\\tfrac12 \\\\ -\\tfrac12 & \\gamma \\end{bmatrix}
    \\succ 0 \\iff c_1 + k_1 > 0 \\text{ and } \\gamma (c_1 + k_1) > \\tfrac14,

is checked per joint when the gains are made.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from absmc.errors import GainsError, ShapeError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from absmc.robot import Robot

#: Adaptive-loop rate of the default-gain rule [rad/s] (:meth:`Gains.for_robot`).
OMEGA_ETA = 3.0
#: Observer rate of the default-gain rule [rad/s] (:meth:`Gains.for_robot`).
OMEGA_OBSERVER = 10.0
#: The tuner's span of a gain no :attr:`LawGains.SEARCH` names: its factor on the default
#: rule's value is log-uniform in [1/4, 4] (docs/design.md §13.1).
SEARCH_SPAN = 4.0

_GAIN_DOCS = {
    "c1": "backstepping gain c1 (virtual control α1 = c1 z1) [1/s]",
    "k1": "sliding-surface gain k1 (s = k1 z1 + z2) [1/s]",
    "gamma": "reaching-law gain γ (ṡ = −γ s − δγ sat(s/ρ) + ...) [1/s]",
    "delta": "switching gain factor δ (switching term δγ sat(s/ρ)) [rad/s]",
    "eta": "adaptation gain η (dD̂/dt = η M⁻ᵀ s)",
    "rho": "boundary-layer width ρ of sat(s/ρ) [rad/s]",
    "eps": "observer gain ε (φ(q̇) = ε X q̇, L = ε X M⁻¹) [kg·m²/s]",
}


@dataclass(frozen=True)
class LawGains:
    """A law's gains: a frozen value, validated when made (docs/design.md §10.1).

    Every field is a positive float or a tuple of positive floats, one per joint (a field
    of :attr:`SCALARS` one number). A law's file declares its gains as a subclass with
    its fields, their :attr:`DOCS` (what each is, with units, for the refusals) and its
    default rule :meth:`for_robot`; :meth:`check` adds conditions of the law's own.
    """

    #: What each gain is, with its units (named in every refusal).
    DOCS: ClassVar[dict[str, str]] = {}
    #: Gains that must be one number for every joint.
    SCALARS: ClassVar[tuple[str, ...]] = ()
    #: The tuner's search about the default rule (docs/design.md §13.1): gain name → span
    #: s, its factor on :meth:`for_robot`'s value log-uniform in [1/s, s], one factor for
    #: all its joints; a gain not named takes :data:`SEARCH_SPAN`; a span of 1 keeps the
    #: gain at its rule. A law's file names only the gains its law needs to.
    SEARCH: ClassVar[dict[str, float]] = {}

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            arr = np.asarray(value, dtype=float) if _is_numeric(value) else None
            if arr is None or arr.ndim > 1 or arr.size == 0:
                raise GainsError(f"gain {f.name} must be a number or a list of numbers, "
                                 f"got {value!r}")
            if not np.all(np.isfinite(arr)):
                raise GainsError(f"gain {f.name} = {value!r} is not finite")
            if np.any(arr <= 0):
                raise GainsError(f"gain {f.name} = {value!r} must be > 0 "
                                 f"({self.DOCS.get(f.name, f.name)})")
            object.__setattr__(self, f.name, float(arr) if arr.ndim == 0 else tuple(arr.tolist()))
            if f.name in self.SCALARS and arr.ndim:
                raise GainsError(f"gain {f.name} must be one number "
                                 f"({self.DOCS.get(f.name, f.name)})")
        sizes = {len(v) for v in self._values() if isinstance(v, tuple)}
        if len(sizes) > 1:
            raise GainsError(f"per-joint gains have different lengths {sorted(sizes)}")
        self.check()

    def check(self) -> None:
        """Raise GainsError when the law's own conditions fail; none by default."""

    def _values(self):
        return [getattr(self, f.name) for f in fields(self)]

    def replace(self, **changes) -> LawGains:
        """A copy with some gains changed (validated again)."""
        return replace(self, **changes)

    def for_joints(self, n: int) -> dict[str, np.ndarray]:
        """Every gain as an (n,) array, for a robot with n velocity coordinates.

        Raises:
            ShapeError: A per-joint gain does not have n entries.
        """
        out = {}
        for f in fields(self):
            value = np.asarray(getattr(self, f.name), dtype=float)
            if value.ndim == 1 and value.size != n:
                raise ShapeError(f"gain {f.name} has {value.size} entries but the robot has nv={n}")
            out[f.name] = np.broadcast_to(value, (n,)).copy()
        return out

    @classmethod
    def search_space(cls, robot: Robot | None = None) -> dict[str, tuple[float, float]]:
        """The tuner's search (docs/design.md §13.1): each tuned gain's factor bounds.

        Args:
            robot: The arm; the spans of :attr:`SEARCH` do not depend on it, a law whose
                search does overrides this.

        Returns:
            Gain name → (1/s, s), in field order, for every gain whose span s is > 1.

        Raises:
            GainsError: :attr:`SEARCH` names an unknown gain or a span that is not ≥ 1.
        """
        names = [f.name for f in fields(cls)]
        for name, span in cls.SEARCH.items():
            if name not in names or not (np.isfinite(span) and span >= 1):
                raise GainsError(f"{cls.__qualname__}.SEARCH: {name} = {span!r} must name a "
                                 f"gain ({', '.join(names)}) and a span ≥ 1")
        spans = {n: float(cls.SEARCH.get(n, SEARCH_SPAN)) for n in names}
        return {n: (1.0 / s, s) for n, s in spans.items() if s > 1}

    def scaled(self, factors: dict[str, float]) -> LawGains:
        """A copy with each gain of ``factors`` times its factor, every joint by the same one.

        Raises:
            GainsError: A factor names no gain, or the result breaks a condition of the
                gains (validated again, :meth:`check` included).
        """
        names = {f.name for f in fields(self)}
        unknown = sorted(set(factors) - names)
        if unknown:
            raise GainsError(f"cannot scale unknown gain {unknown[0]!r} of "
                             f"{type(self).__qualname__}")
        changes = {}
        for name, factor in factors.items():
            value = np.asarray(getattr(self, name), dtype=float) * float(factor)
            changes[name] = float(value) if value.ndim == 0 else tuple(value.tolist())
        return self.replace(**changes)

    def to_dict(self) -> dict:
        """Plain dict for JSON output."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> LawGains:
        """The law's default gains for any arm (its rule, in docs/design.md)."""
        raise NotImplementedError(f"{cls.__qualname__} has no default rule")

    @classmethod
    def parse(cls, text: str, base: LawGains) -> LawGains:
        """Gains from ``"c1=4,k1=6,eta=10"`` (a value may be ``a:b:c`` per joint) over ``base``.

        Raises:
            GainsError: Unknown name, a name given twice, or a value that is not a number.
        """
        names = {f.name for f in fields(cls)}
        changes = {}
        for item in filter(None, (p.strip() for p in text.split(","))):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in names:
                raise GainsError(f"cannot read gain {item!r}: use name=value with name one of "
                                 f"{', '.join(sorted(names))}")
            if key in changes:
                raise GainsError(f"gain {key} given twice in {text!r}")
            try:
                parts = [float(x) for x in value.split(":")]
            except ValueError:
                raise GainsError(f"gain {key} = {value!r} is not a number") from None
            changes[key] = parts[0] if len(parts) == 1 else tuple(parts)
        return base.replace(**changes)


@dataclass(frozen=True)
class Gains(LawGains):
    """The gains of the paper's three controllers and the observer; shared across them.

    Every field is a positive float or a tuple of positive floats, one per joint.
    Construction validates them and raises :class:`~absmc.errors.GainsError` naming the
    failed condition.

    Attributes:
        c1: Backstepping gain c1 in [1/s] (paper eq. 12).
        k1: Sliding-surface gain k1 in [1/s]: s = k1 z1 + z2 (paper §3.2).
        gamma: Reaching gain γ in [1/s] (paper eq. 15).
        delta: Switching factor δ; the switching term is δ γ sat(s/ρ) in [rad/s²].
        eta: Adaptation gain η of dD̂/dt = η M⁻ᵀ s (paper §3.3).
        rho: Boundary-layer width ρ in [rad/s] (paper eq. 16).
        eps: Observer gain ε of the NDO in [kg·m²/s] (paper eq. 5, 7); one number.
    """

    DOCS: ClassVar[dict[str, str]] = _GAIN_DOCS

    c1: float | tuple[float, ...] = 4.0
    k1: float | tuple[float, ...] = 6.0
    gamma: float | tuple[float, ...] = 8.0
    delta: float | tuple[float, ...] = 1.0
    eta: float | tuple[float, ...] = 20.0
    rho: float | tuple[float, ...] = 0.8
    eps: float = 80.0

    def check(self) -> None:
        """ε is one number, and Q ≻ 0 per joint (module docstring)."""
        if isinstance(self.eps, tuple):
            raise GainsError("gain eps must be one number: the NDO's convergence proof needs "
                             "L = ε X M⁻¹ with a scalar ε (docs/design.md §3)")
        lam = np.asarray(self.c1) + np.asarray(self.k1)
        qdet = np.asarray(self.gamma) * lam
        if np.any(qdet <= 0.25):
            i = int(np.flatnonzero(np.atleast_1d(qdet <= 0.25))[0])
            raise GainsError(
                "gains break Q ≻ 0 (docs/design.md §2): need γ (c1 + k1) > 1/4, got "
                f"{float(np.atleast_1d(qdet)[i]):.4g} (joint index {i})"
            )

    @property
    def lam(self) -> float | tuple[float, ...]:
        """The sliding-surface slope λ = c1 + k1 [1/s] (s = ż1 + λ z1)."""
        lam = np.asarray(self.c1) + np.asarray(self.k1)
        return float(lam) if lam.ndim == 0 else tuple(lam.tolist())

    @classmethod
    def for_robot(cls, robot: Robot, q: ArrayLike | None = None,
                  **overrides) -> Gains:
        """Default gains for any arm, by the rule of docs/design.md §7 (README: "Default gains").

        The control law multiplies its acceleration command by M, so c1, k1, γ, δ and ρ
        set closed-loop rates independent of inertia and keep their paper values. The two
        gains that meet M⁻¹ are scaled with the arm's inertia at ``q`` (home by default):

        - η: the adaptive loop ṡ = … − M⁻¹ D̂, dD̂/dt = η M⁻ᵀ s has the rates
          √eig(M⁻¹ diag(η) M⁻¹). absmc takes η_i = c M_ii² (each joint in proportion to
          its inertia) with c set so the fastest of these rates is ω_η = 3 rad/s; per-joint
          (ω_η M_ii)² alone would let the off-diagonal inertia of a light wrist make one
          mode hundreds of times faster, which the 1 kHz update cannot follow;
        - ε = 2 ω_o λmax(M) with ω_o = 10 rad/s, so the NDO's guaranteed rate
          ε/(2 λmax M) is about 10 rad/s (docs/design.md §3).

        Args:
            robot: The controller's model.
            q: Configuration at which to read M; ``robot.q_home`` by default.
            **overrides: Gains to set explicitly instead (validated).
        """
        M = robot.mass_matrix(robot.q_home if q is None else q)
        base = cls.paper()
        h0 = np.diag(M) ** 2
        Minv = np.linalg.inv(M)
        fastest = np.linalg.eigvalsh(Minv @ np.diag(h0) @ Minv)[-1]  # rate² per unit c
        eta = tuple(float(x) for x in h0 * OMEGA_ETA**2 / fastest)
        eps = float(2.0 * OMEGA_OBSERVER * np.linalg.eigvalsh(M)[-1])
        values = dict(c1=base.c1, k1=base.k1, gamma=base.gamma, delta=base.delta, eta=eta,
                      rho=base.rho, eps=eps)
        values.update(overrides)
        return cls(**values)

    @classmethod
    def paper(cls) -> Gains:
        """The gains absmc uses on the paper's scenario (README: "How the gains were chosen").

        The paper fixes ε = 80 (its "gain matrix Λ") and ρ = 0.8; the others are ours.
        """
        return cls()


def _is_numeric(value) -> bool:
    items = np.ravel(np.asarray(value, dtype=object))
    if any(isinstance(x, (str, bytes, bool, np.bool_)) for x in items):
        return False
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True
