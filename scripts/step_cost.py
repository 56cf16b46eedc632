"""Each controller's compiled step against the Pinocchio calls it needs, paired (README "Speed").

Usage::

    python scripts/step_cost.py            # every registered controller
    python scripts/step_cost.py smc,absmc,ndo_absmc

Prints JSON {robot/controller: (b)/(a)}: the median over 21 rounds of the ratio of one
step's time (b) to (a), timed in the same round, 2000 calls each. (a) is the three passes of
Pinocchio's bindings (CRBA, Coriolis matrix, gravity), as in scripts/benchmark.py, and for
``slotine_li`` also its three joint-torque regressor passes (docs/design.md §12.9). Run in
two checkouts one after the other for a paired comparison of two versions.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import pinocchio as pin

import absmc

ROUNDS, CALLS = 21, 2000


def _per_call(f, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def _needs(name: str, robot, q, v):
    """The bindings calls that controller ``name``'s step replaces: (a)."""
    m, d, zero = robot.model, robot.data, np.zeros(robot.nv)

    def passes():
        pin.crba(m, d, q)
        pin.computeCoriolisMatrix(m, d, q, v)
        pin.computeGeneralizedGravity(m, d, q)

    def with_regressor():
        passes()
        for w, a in ((zero, v), (2 * v, zero), (zero, zero)):
            pin.computeJointTorqueRegressor(m, d, q, w, a)
    return with_regressor if name == "slotine_li" else passes


def main(names: list[str]) -> dict[str, float]:
    out = {}
    for robot_name in ("paper", "ur5", "xarm7"):
        robot = absmc.load_robot(robot_name)
        rng = np.random.default_rng(0)
        q = robot.q_home + rng.uniform(-0.2, 0.2, robot.nq)
        v = rng.uniform(-0.5, 0.5, robot.nv)
        sample = (q, v, robot.q_home.copy(), np.zeros(robot.nv), np.zeros(robot.nv))
        gains = absmc.Gains.paper() if robot_name == "paper" else absmc.Gains.for_robot(robot)
        for name in names:
            a = _needs(name, robot, q, v)
            ctrl = absmc.make_controller(name, robot, gains)
            ctrl.reset(q, v)
            for _ in range(CALLS):
                ctrl(*sample)
            ratios = [_per_call(lambda c=ctrl, x=sample: c(*x), CALLS) / _per_call(a, CALLS)
                      for _ in range(ROUNDS)]
            out[f"{robot_name}/{name}"] = round(float(np.median(ratios)), 3)
    return out


if __name__ == "__main__":
    chosen = sys.argv[1].split(",") if len(sys.argv) > 1 else list(absmc.CONTROLLERS)
    print(json.dumps(main(chosen), indent=1))
