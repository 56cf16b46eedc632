"""A seeded Monte Carlo sweep from Python: model error, sensor noise and disturbance.

Each trial i draws, from seed ``seed + i``, the plant's body masses and inertias within
±10 %, the sensor noise and the random part of the disturbance, then runs every
controller on that same draw (``absmc montecarlo``'s sweep, docs/design.md §6 for the
metrics). The trials run on a Dask cluster: a local one of ``--workers`` processes here, or
a running scheduler's (``--scheduler tcp://HOST:8786``), the same code either way. The same
seed gives the same trials.csv on any cluster.

Run: ``python examples/monte_carlo.py [--trials 8] [--duration 3] [--out DIR]``
"""

import argparse

from absmc.montecarlo import MonteCarloConfig, percentiles, run_sweep, summary_table, write_outputs


def main(trials: int, duration: float, workers: int, scheduler: str | None, out: str) -> None:
    """Run the example (the module docstring says what it shows)."""
    config = MonteCarloConfig(robot="ur5", trials=trials, seed=0, duration=duration,
                              mass_error=0.1,          # ±10 % on every body's mass, inertia
                              q_noise_std=1e-5,        # rad
                              v_noise_std=1e-4,        # rad/s
                              controllers=("ndo_absmc", "computed_torque"))
    rows = run_sweep(config, scheduler=scheduler, workers=workers)  # one row per trial × law
    print(summary_table(percentiles(rows, config.controllers)))       # worst joint per trial
    files = write_outputs(out, config, rows, retried=rows.retried)    # trials.csv, summary.md,
    print(f"wrote {', '.join(sorted(p.name for p in files.values()))} into {out}")  # boxplot


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--duration", type=float, default=3.0, help="each trial's length [s]")
    parser.add_argument("--workers", type=int, default=2, help="local Dask worker processes")
    parser.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a running one")
    parser.add_argument("--out", default="absmc-out/monte-carlo-example")
    args = parser.parse_args()
    main(args.trials, args.duration, args.workers, args.scheduler, args.out)
