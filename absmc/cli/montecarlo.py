"""``absmc montecarlo``: seeded trials of model error, noise and disturbance on Dask."""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

from absmc.cli.console import _print_warnings
from absmc.cli.options import _controller_names, _default_out, _file_gains, _joints, _load


def _cmd_montecarlo(args) -> int:
    from absmc.cli import Progress  # absmc.cli's, looked up now: callers may replace it
    from absmc.montecarlo import (
        MonteCarloConfig,
        percentiles,
        retried_line,
        run_sweep,
        summary_table,
        write_outputs,
    )
    from absmc.output import run_folder

    controllers = _controller_names(args.controller, ())
    joints = _joints(args)
    config = MonteCarloConfig(robot=str(args.robot), trials=args.n, seed=args.seed,
                              duration=args.duration, mass_error=args.mass_error / 100.0,
                              q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                              controllers=controllers,
                              joints=joints if isinstance(joints, str) else tuple(joints),
                              mount_fixed=args.mount_fixed)
    from absmc.track import TrackScenario

    TrackScenario(duration=config.duration, controllers=controllers,
                  mass_error=config.mass_error)  # validate before starting a cluster
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)  # a bad robot fails here, in one line, not in every worker
        own = _file_gains(args, robot, controllers)  # read for the robot the workers load
    _print_warnings(caught)
    config = replace(config, controller_gains=own)
    out = args.out or _default_out(f"montecarlo-{Path(str(args.robot)).stem}")
    with run_folder(out, "montecarlo") as run:  # checked and locked before the runs
        where = args.scheduler or f"a local Dask cluster of {args.workers} processes"
        print(f"absmc montecarlo {args.robot}: {config.trials} trials × {len(controllers)} "
              f"controllers, {config.duration:g} s each, on {where}", file=sys.stderr)
        t0 = time.perf_counter()
        rows = run_sweep(config, scheduler=args.scheduler, workers=args.workers,
                         progress=Progress())
        paths = write_outputs(run, config, rows, retried=rows.retried)
    sys.stderr.flush()
    print()
    print(summary_table(percentiles(rows, controllers)))
    print(retried_line(rows.retried))
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0
