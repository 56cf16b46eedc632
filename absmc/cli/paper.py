"""``absmc paper``: the paper's comparison on its 2-link arm."""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from pathlib import Path

from absmc.cli.console import _end, _print_warnings, _safety_lines
from absmc.cli.options import _controller_names, _default_out, _file_gains, _plant_spec
from absmc.cli.safety import _paper_safety
from absmc.cli.viewer import _replay, _serve
from absmc.errors import ConfigurationError


def _cmd_paper(args) -> int:
    from absmc.compiled import bridge, pieces

    if bridge.enabled():  # smc's stages are compiled here, absmc's and the NDO's alongside
        from absmc.controllers.adaptive_backstepping import COMPILED
        from absmc.observers.ndo import STAGES

        pieces.compile_in_background([*COMPILED.stages.values(), *STAGES.values()])
    from absmc import figures

    figures.import_in_background()  # while the runs go on (and wait for that compile)
    from absmc.cli import Progress  # absmc.cli's, looked up now: callers may replace it
    from absmc.controllers import CONTROLLERS
    from absmc.output import run_folder
    from absmc.paper import (
        GMO_CONTROLLER,
        PAPER_CONTROLLERS,
        PaperScenario,
        comparison_table,
        paper_metrics,
        run_paper,
        write_paper_outputs,
    )
    from absmc.robot import Robot

    out = args.out or _default_out("paper")
    if args.dt > args.duration:
        raise ConfigurationError(f"--dt {args.dt} s is longer than --duration {args.duration} s")
    scenario = PaperScenario(duration=args.duration, dt=args.dt, seed=args.seed,
                             safety=_paper_safety(args), plant=_plant_spec(args))
    controllers = PAPER_CONTROLLERS + ((GMO_CONTROLLER,) if args.momentum_observer else ())
    controllers += tuple(name for name in _controller_names(args.controllers, ())
                         if name not in controllers)
    unknown = [name for name in controllers
               if name not in CONTROLLERS and name != GMO_CONTROLLER]
    if unknown:
        raise ConfigurationError(f"unknown controller {unknown[0]!r}; choose from "
                                 f"{', '.join(CONTROLLERS)} or all")
    if args.gains_file is not None:  # read before the folder is touched
        with warnings.catch_warnings(record=True) as noted:  # a table of a controller not run
            warnings.simplefilter("always")
            own = _file_gains(args, Robot.paper(), controllers, base=scenario.gains)
        _print_warnings(noted)
        scenario = dataclasses.replace(scenario, controller_gains=own)
    with run_folder(out, "paper") as run:  # checked and locked before the runs, to the end
        print(f"absmc paper: {len(controllers)} controllers on the paper's 2-link arm, "
              f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz, seed {scenario.seed}"
              + ("" if scenario.plant is None else f", plant {scenario.plant.describe()}"),
              file=sys.stderr)
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = run_paper(scenario, controllers, progress=Progress())
        _print_warnings(caught)
        metrics = paper_metrics(results)
        paths = write_paper_outputs(run, scenario, results, metrics)
        shown = _replay(args, Robot.paper(), results, run)
        paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(comparison_table(metrics))
    print()
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s; see {Path(out) / 'comparison.md'}", flush=True)
    status = _end(_safety_lines(results))
    _serve(args, shown)
    return status
