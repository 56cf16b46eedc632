"""What the MuJoCo loop tests share: choosing the compiled or the Python closed loop."""

from __future__ import annotations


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
