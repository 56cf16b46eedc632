"""What the compiled-loop tests share: choosing the loop, a refused sample, a state term."""

from __future__ import annotations

import numpy as np

import absmc


def choose_loop(plant, compiled: bool, taken: list[bool] | None = None) -> list[bool]:
    """Make ``simulate`` on ``plant`` take its compiled loop (when it can) or the Python one.

    Returns ``taken`` (a new list by default), which gets, per run, whether the compiled
    loop was taken.
    """
    taken = [] if taken is None else taken
    if compiled:
        real = plant.compiled_periods

        def spy(*args, **kwargs):
            loop = real(*args, **kwargs)
            taken.append(loop is not None)
            return loop
        plant.compiled_periods = spy
    else:
        plant.compiled_periods = lambda *args, **kwargs: None
    return taken


class GapReference(absmc.Reference):
    """A reference with one bad sample (t = 0.2 s): the compiled step refuses it."""

    def __init__(self, robot):
        self.inner = absmc.SinusoidReference(0.2, 1.0, center=robot.q_home, robot=robot)

    def sample(self, t, nq, nv):
        q, v, a = self.inner.sample(t, nq, nv)
        q = q.copy()
        q[np.searchsorted(t, 0.2)] = np.nan
        return q, v, a

    def __call__(self, t):
        return self.inner(t)


class StateTerm(absmc.Disturbance):
    """A disturbance term of the state other than viscous friction: no compiled loop."""

    def __call__(self, t, q, v):
        return 0.1 * np.sin(q[:len(v)])
