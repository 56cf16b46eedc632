"""The controllers known by short name: one decorator line registers a class (docs/design.md §10.1).

Everything that offers a choice of controllers reads :data:`CONTROLLERS`:
:func:`make_controller`, ``absmc track --controller`` and ``absmc montecarlo
--controller``, the scenarios' checks, ``absmc info``, and the labels of the figures and
summaries (:func:`controller_label`). A controller of one's own joins them with::

    @register
    class PDGravity(Controller):
        name = "pd_gravity"
        label = "PD + gravity compensation"
        ...
"""

from __future__ import annotations

from absmc.controllers.base import Controller
from absmc.errors import ConfigurationError
from absmc.gains import LawGains
from absmc.robot import Robot
from absmc.safety import Safety

#: Controller classes by their short name, in the order they were registered.
CONTROLLERS: dict[str, type[Controller]] = {}


def register(cls: type[Controller]) -> type[Controller]:
    """Class decorator: make a controller class known by its :attr:`Controller.name`.

    Args:
        cls: A concrete :class:`Controller` subclass with a non-empty ``name``; its
            ``label`` is what figures and tables call it (the name when empty). It must
            take ``(robot, gains, dt)`` and, when it supports a safety layer, ``safety=``.

    Returns:
        ``cls``, unchanged.

    Raises:
        ConfigurationError: ``cls`` is no such class, or another class has its name (the
            same class defined again, as on a module reload, replaces it).
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)) or not cls.name:
        raise ConfigurationError(f"register({cls!r}): give a Controller subclass whose "
                                 "class attribute name is its short name (e.g. 'smc')")
    known = CONTROLLERS.get(cls.name)
    if known is not None and _where(known) != _where(cls):
        raise ConfigurationError(f"controller name {cls.name!r} is taken by "
                                 f"{known.__module__}.{known.__qualname__}")
    CONTROLLERS[cls.name] = cls
    return cls


def _where(cls: type) -> tuple[str, str]:
    """Where a class is defined: (module, qualified name)."""
    return cls.__module__, cls.__qualname__


def controller_label(name: str) -> str:
    """The human name of a registered controller (figures, tables), or ``name`` itself."""
    cls = CONTROLLERS.get(name)
    return name if cls is None or not cls.label else cls.label


def make_controller(name: str, robot: Robot, gains: LawGains | None = None,
                    dt: float = 1e-3, safety: Safety | None = None) -> Controller:
    """A registered controller by its short name: ``"smc"``, ``"absmc"``, ``"ndo_absmc"``, ….

    Args:
        name: A key of :data:`CONTROLLERS`.
        robot: The controller's model of the arm.
        gains: Its gains (of the class's :attr:`~absmc.Controller.gains_class`), or
            ``None`` for the class's default rule. Gains of another class (the shared
            :class:`absmc.Gains` of the paper's three, given to a controller whose gains are
            its own) are not its: it takes its default rule (its ``gains`` say which).
        dt: Control period h in [s].
        safety: The safety layer (:class:`absmc.Safety`) between the law and the actuators,
            or ``None``; given to the class only when it is not ``None``.

    Raises:
        ConfigurationError: Unknown name, or a class that runs no safety layer was given one.
    """
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}"
        ) from None
    gains = gains_of(name, robot, gains)
    return cls(robot, gains, dt) if safety is None else cls(robot, gains, dt, safety=safety)


def gains_of(name: str, robot: Robot, gains: LawGains | None = None) -> LawGains:
    """The gains :func:`make_controller` gives controller ``name`` on ``robot``.

    ``gains`` when they are of its class's gains class, else its default rule.
    """
    cls = CONTROLLERS[name]
    if gains is not None and isinstance(gains, cls.gains_class):
        return gains
    return cls.gains_class.for_robot(robot)
