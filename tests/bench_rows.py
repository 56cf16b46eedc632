"""Synthetic bench rows for the tests of absmc.bench.stats and absmc.bench.report.

Each paired unit (robot, plant, seed) of a scenario draws a difficulty u in [1, 2]; a
controller's cost is ``level[controller] · u · (1 + noise · N(0, 1))``, its other metrics
fixed multiples of it; ``fail`` lists the (controller, robot, plant, scenario, seed)
trials that diverged (NaN metrics, as the bench writes them).
"""

import math

import numpy as np

#: The bench's row fields, in the order of rows.csv (absmc.bench.rows.ROW_FIELDS).
FIELDS = ("controller", "robot", "plant", "scenario", "seed", "diverged", "faulted", "error",
          "rms_error_rad", "iae_rad_s", "ise_rad2_s", "max_abs_error_rad", "settling_time_s",
          "tau_sq_integral_N2m2s", "torque_variation_Nm_per_s", "peak_abs_torque_Nm",
          "peak_abs_torque_rate_Nm_per_s", "observer_error_rms_Nm", "cost_J",
          "torque_limit_violations", "gains_source")
METRIC_FIELDS = FIELDS[8:19]


def make_rows(level: dict[str, float], robots=("paper", "ur5"), plants=("pinocchio",),
              scenarios=("nominal",), seeds=6, noise=0.05, fail=(), seed=1,
              own_noise=None) -> list[dict]:
    """Rows of every controller of ``level`` on every unit; see the module's docstring.

    ``own_noise`` {controller: std}: that controller's cost gets its own independent
    noise on top (so two controllers of one level differ by noise only).
    """
    rng = np.random.default_rng(seed)
    rows = []
    own_noise = own_noise or {}
    for scenario in scenarios:
        for robot in robots:
            for plant in plants:
                for s in range(seeds):
                    unit = 1.0 + float(rng.random())
                    shared = float(rng.standard_normal())
                    for c, lv in level.items():
                        extra = own_noise.get(c, 0.0) * float(rng.standard_normal())
                        cost = lv * unit * (1.0 + noise * shared + extra)
                        bad = (c, robot, plant, scenario, s) in fail
                        rows.append(row(c, robot, plant, scenario, s, cost, bad))
    return rows


def row(controller, robot, plant, scenario, seed, cost, diverged=False) -> dict:
    """One trial's row, typed as absmc.bench.rows makes them."""
    r = {"controller": controller, "robot": robot, "plant": plant, "scenario": scenario,
         "seed": int(seed), "diverged": bool(diverged), "faulted": False,
         "error": "DivergenceError: |q| grew past the bound" if diverged else ""}
    for i, key in enumerate(METRIC_FIELDS):
        r[key] = math.nan if diverged else float(cost) * (1.0 + 0.1 * i)
    r["cost_J"] = math.nan if diverged else float(cost)
    r["torque_limit_violations"] = -1 if diverged else 0
    r["gains_source"] = "rule"
    return {k: r[k] for k in FIELDS}
