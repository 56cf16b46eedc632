"""Meshcat views of absmc robots and runs, live or as one self-contained HTML file.

``show(robot, q)`` draws a robot at a configuration; ``replay(robot, results)``
animates one or several simulation results at real-time speed, each robot with
its reference as a translucent ghost and the end effector's actual and reference
paths. Both return a :class:`ReplayOutput`, which a notebook displays inline.

Meshcat is imported here, not by ``import absmc``.
"""

from absmc.viz.errors import ViewerServerError, VizError
from absmc.viz.output import ReplayOutput
from absmc.viz.replay import DEFAULT_FPS, replay, show
from absmc.viz.server import DEFAULT_PORT

__all__ = ["DEFAULT_FPS", "DEFAULT_PORT", "ReplayOutput", "ViewerServerError", "VizError",
           "replay", "show"]
