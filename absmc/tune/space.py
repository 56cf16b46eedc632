"""A controller's search space: factors on its default rule, declared beside its gains (§13.1).

The space is read, not written here: each gain's span comes from its gains class
(:attr:`absmc.gains.LawGains.SEARCH`, :meth:`~absmc.gains.LawGains.search_space`), which
gains the controller uses from the class (:attr:`absmc.Controller.tuned_gains`). A candidate
is one factor per tuned gain, log-uniform in [1/span, span]; its gains are the default rule
``gains_class.for_robot(robot)`` times the factors, every joint of a per-joint gain by the
same one, so the dimensions stay few (the number of gains, not gains × joints).
"""

from __future__ import annotations

from dataclasses import dataclass

from absmc.errors import ConfigurationError
from absmc.gains import LawGains


@dataclass(frozen=True)
class SearchSpace:
    """The factors a study searches for one controller on one robot.

    Attributes:
        controller: The controller's registered name.
        base: Its default rule's gains on the robot (every factor 1).
        bounds: Tuned gain → (lowest, highest) factor, in the gains' field order.
    """

    controller: str
    base: LawGains
    bounds: dict[str, tuple[float, float]]

    @property
    def names(self) -> tuple[str, ...]:
        """The tuned gains, in order."""
        return tuple(self.bounds)

    def distributions(self) -> dict:
        """Optuna's distribution of each factor: log-uniform over its bounds."""
        from optuna.distributions import FloatDistribution

        return {n: FloatDistribution(lo, hi, log=True) for n, (lo, hi) in self.bounds.items()}

    def default_factors(self) -> dict[str, float]:
        """The default rule as a candidate: every factor 1."""
        return {n: 1.0 for n in self.bounds}

    def gains(self, factors: dict[str, float]) -> LawGains:
        """The candidate's gains: the default rule times ``factors``.

        Raises:
            GainsError: They break a condition of the gains class (:meth:`LawGains.check`):
                the candidate is infeasible.
        """
        return self.base.scaled({n: factors[n] for n in self.bounds})


def search_space(controller: str, robot) -> SearchSpace:
    """The space of ``controller`` on ``robot`` (module docstring).

    Raises:
        ConfigurationError: Unknown controller, a ``tuned_gains`` entry its gains class
            does not search, or no gain to tune.
    """
    from absmc.controllers import CONTROLLERS

    try:
        cls = CONTROLLERS[controller]
    except KeyError:
        raise ConfigurationError(f"unknown controller {controller!r}; choose from "
                                 f"{', '.join(CONTROLLERS)}") from None
    bounds = cls.gains_class.search_space(robot)
    if cls.tuned_gains is not None:
        missing = [n for n in cls.tuned_gains if n not in bounds]
        if missing:
            raise ConfigurationError(f"{cls.__qualname__}.tuned_gains names {missing[0]!r}, "
                                     f"which {cls.gains_class.__qualname__} does not search "
                                     f"({', '.join(bounds)})")
        bounds = {n: b for n, b in bounds.items() if n in cls.tuned_gains}
    if not bounds:
        raise ConfigurationError(f"controller {controller} has no gain to tune (its "
                                 f"{cls.gains_class.__qualname__}.SEARCH keeps every gain)")
    return SearchSpace(controller, cls.gains_class.for_robot(robot), bounds)
