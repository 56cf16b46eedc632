"""The ``absmc`` command line.

``absmc paper`` reproduces the paper's comparison; ``absmc track ROBOT`` runs any URDF
arm; ``absmc info ROBOT`` describes one. Any absmc error ends the command with
a one-line message on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from absmc.errors import AbsmcError, ConfigurationError

DEFAULT_OUT = Path("absmc-out")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        """Print one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Progress:
    """A one-line progress bar per run, on stderr.

    On a terminal the bar is redrawn in place at each percent. Into a file or a pipe (a CI
    log) it writes a line when a run starts, one at most every ``interval_s`` seconds while
    it runs, and one when it ends.
    """

    def __init__(self, stream=sys.stderr, width: int = 30, interval_s: float = 10.0):
        self.stream = stream
        self.width = width
        self.interval_s = interval_s
        self.tty = stream.isatty()
        self._name = None
        self._start = self._last_line = 0.0
        self._shown = -1

    def __call__(self, name: str, fraction: float) -> None:
        """Report ``fraction`` done of run ``name``."""
        now = time.perf_counter()
        if name != self._name:
            self._name, self._start, self._shown = name, now, -1
        pct = int(100 * fraction)
        if pct == self._shown:
            return
        if not self.tty:
            if pct == 0:
                self.stream.write(f"  {name:<13s} running ...\n")
                self._shown, self._last_line = pct, now
                self.stream.flush()
                return
            if pct < 100 and now - self._last_line < self.interval_s:
                return
            self._last_line = now
        self._shown = pct
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        end = "\n" if pct == 100 or not self.tty else ""
        prefix = "\r" if self.tty else ""
        elapsed = now - self._start
        self.stream.write(f"{prefix}  {name:<13s} [{bar}] {pct:3d}%  {elapsed:5.1f} s{end}")
        self.stream.flush()


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number ≥ 0")
    return value


def _cmd_paper(args) -> int:
    from absmc.output import prepare_out_dir
    from absmc.paper import (
        GMO_CONTROLLER,
        PAPER_CONTROLLERS,
        PaperScenario,
        comparison_table,
        run_paper,
        write_paper_outputs,
    )

    out = args.out or DEFAULT_OUT / "paper"
    if args.dt > args.duration:
        raise ConfigurationError(f"--dt {args.dt} s is longer than --duration {args.duration} s")
    scenario = PaperScenario(duration=args.duration, dt=args.dt, seed=args.seed)
    controllers = PAPER_CONTROLLERS + ((GMO_CONTROLLER,) if args.momentum_observer else ())
    prepare_out_dir(out)  # fail before the runs, not after
    print(f"absmc paper: {len(controllers)} controllers on the paper's 2-link arm, "
          f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz, seed {scenario.seed}",
          file=sys.stderr)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = run_paper(scenario, controllers, progress=Progress())
    _print_warnings(caught)
    from absmc.metrics import compute_metrics
    from absmc.robot import Robot

    metrics = {name: compute_metrics(res) for name, res in results.items()}
    paths = write_paper_outputs(out, scenario, results, metrics)
    shown = _replay(args, Robot.paper(), results, Path(out))
    paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(comparison_table(metrics))
    print()
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s; see {Path(out) / 'comparison.md'}", flush=True)
    _serve(shown)
    return 0


def _print_warnings(caught) -> None:
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"absmc: warning: {text}", file=sys.stderr)


def _replay(args, robot, results, out: Path):
    """Write DIR/replay.html (always) and, with --viz, start the live viewer."""
    from absmc import viz

    return viz.replay(robot, list(results.values()), html_path=out / "replay.html",
                      live=args.viz, open_browser=args.open,
                      title=f"absmc {args.command} {robot.name}")


def _serve(shown) -> None:
    """With a live viewer: print its URL and serve until Ctrl-C."""
    try:
        if shown.url:
            print(f"live Meshcat viewer at {shown.url} (Ctrl-C to stop)", flush=True)
            shown.wait()
    finally:
        shown.close()


def _viz_arguments(p) -> None:
    p.add_argument("--viz", action="store_true",
                   help="also replay the run live in Meshcat (server on 127.0.0.1)")
    p.add_argument("--open", action="store_true", help="open the replay in a browser")


def _load(args):
    from absmc.robot import load_robot

    joints = "default"
    if args.joints:
        joints = "all" if args.joints == "all" else [j.strip() for j in args.joints.split(",")]
    return load_robot(args.robot, joints=joints, mount_fixed=args.mount_fixed)


def _cmd_track(args) -> int:
    from absmc.gains import Gains
    from absmc.output import prepare_out_dir
    from absmc.sensors import Sensor
    from absmc.track import (
        TrackScenario,
        observer_gain_summary,
        run_track,
        summary_table,
        track_metrics,
        write_track_outputs,
    )

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        controllers = (("ndo_absmc", "absmc") if args.controller is None
                       else tuple(c.strip() for c in args.controller.split(",")))
        gains = Gains.for_robot(robot)
        if args.gains:
            gains = Gains.parse(args.gains, gains)
        sensor = Sensor(q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                        encoder_counts=args.encoder_counts, delay_steps=args.delay,
                        seed=args.seed + 1)
        scenario = TrackScenario(duration=args.duration, dt=args.dt, payload_kg=args.payload,
                                 seed=args.seed, controllers=controllers, gains=gains,
                                 torque_limit=not args.no_torque_limit,
                                 mass_error=args.mass_error / 100.0, sensor=sensor)
        out = args.out or DEFAULT_OUT / f"track-{robot.name}"
        prepare_out_dir(out)
        print(f"absmc track {robot.name}: {robot.nv} controlled joints "
              f"({len(robot.locked_joints)} locked), {', '.join(controllers)}, "
              f"{scenario.duration:g} s at {1 / scenario.dt:g} Hz"
              + (f", payload {scenario.payload_kg:g} kg in the plant" if scenario.payload_kg
                 else ""), file=sys.stderr)
        t0 = time.perf_counter()
        setup, gains, results = run_track(robot, scenario, progress=Progress())
    _print_warnings(caught)
    metrics = track_metrics(setup, results)
    paths = write_track_outputs(out, robot, scenario, setup, gains, results, metrics)
    shown = _replay(args, robot, results, Path(out))
    paths["replay.html"] = shown.html_path
    sys.stderr.flush()
    print()
    print(summary_table(robot, metrics, results))
    note = observer_gain_summary(metrics)
    if note:
        print(note)
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    _serve(shown)
    return 0


def _cmd_montecarlo(args) -> int:
    from absmc.montecarlo import (
        MonteCarloConfig,
        percentiles,
        run_sweep,
        summary_table,
        write_outputs,
    )
    from absmc.output import prepare_out_dir

    controllers = tuple(c.strip() for c in args.controller.split(","))
    config = MonteCarloConfig(robot=str(args.robot), trials=args.n, seed=args.seed,
                              duration=args.duration, mass_error=args.mass_error / 100.0,
                              q_noise_std=args.q_noise, v_noise_std=args.v_noise,
                              controllers=controllers)
    from absmc.track import TrackScenario

    TrackScenario(duration=config.duration, controllers=controllers,
                  mass_error=config.mass_error)  # validate before starting a cluster
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _load(args)  # a bad robot fails here, in one line, not in every worker
    _print_warnings(caught)
    out = args.out or DEFAULT_OUT / f"montecarlo-{Path(str(args.robot)).stem}"
    prepare_out_dir(out)
    where = args.scheduler or f"a local Dask cluster of {args.workers} processes"
    print(f"absmc montecarlo {args.robot}: {config.trials} trials × {len(controllers)} "
          f"controllers, {config.duration:g} s each, on {where}", file=sys.stderr)
    t0 = time.perf_counter()
    rows = run_sweep(config, scheduler=args.scheduler, workers=args.workers,
                     progress=Progress())
    paths = write_outputs(Path(out), config, rows)
    sys.stderr.flush()
    print()
    print(summary_table(percentiles(rows, controllers)))
    print(f"wrote {len(paths)} files to {Path(out)}/ ({', '.join(paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def _cmd_info(args) -> int:
    from absmc.info import robot_info

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = _load(args)
        text = robot_info(robot)
    _print_warnings(caught)
    print(text)
    return 0


def _robot_arguments(p) -> None:
    p.add_argument("robot", help="example-robot-data name (ur5, panda, ...) or a .urdf path")
    p.add_argument("--joints", default=None,
                   help="joints to control: 'all', or names separated by commas "
                        "(default: all but gripper fingers, wheels and mimic joints)")
    p.add_argument("--mount-fixed", action="store_true",
                   help="fix a floating-base robot's base to the world")


def _realism_arguments(p, *, mass_error: float, q_noise: float, v_noise: float) -> None:
    p.add_argument("--mass-error", type=_non_negative_float, default=mass_error,
                   metavar="PCT", help="plant bodies' mass and inertia scaled by seeded "
                   f"factors within ±PCT %% of the model's (default {mass_error:g})")
    p.add_argument("--q-noise", type=_non_negative_float, default=q_noise, metavar="RAD",
                   help=f"std of the position measurement noise [rad] (default {q_noise:g})")
    p.add_argument("--v-noise", type=_non_negative_float, default=v_noise, metavar="RAD_S",
                   help=f"std of the velocity measurement noise [rad/s] (default {v_noise:g})")


def build_parser() -> argparse.ArgumentParser:
    """The ``absmc`` argument parser."""
    parser = _Parser(prog="absmc", description="Adaptive backstepping sliding mode control "
                     "with a nonlinear disturbance observer, for URDF arms.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("paper", help="reproduce the paper's 2-link comparison",
                       description="Run conventional SMC, adaptive backstepping SMC and "
                       "NDO + ABSMC on the paper's scenario; write metrics.json, "
                       "comparison.md, figures and run.npz.")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT / 'paper'})")
    p.add_argument("--seed", type=int, default=0, help="seed of the random disturbance")
    p.add_argument("--duration", type=_positive_float, default=10.0, help="run length [s]")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--momentum-observer", action="store_true",
                   help="add a fourth run, ndo_absmc_gmo: NDO + ABSMC with the generalised "
                        "momentum observer instead of the NDO (K_O = rate of the NDO's "
                        "slowest mode; not in the paper)")
    _viz_arguments(p)
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("track", help="track sinusoids on any URDF arm",
                       description="Track per-joint sinusoids about a home pose inside the "
                       "limits under the paper's disturbance pattern, with torque saturation; "
                       "compare ndo_absmc with absmc by default.")
    _robot_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/track-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=10.0, help="run length [s]")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--payload", type=_non_negative_float, default=0.0,
                   help="point mass at the tool in the plant only [kg]")
    p.add_argument("--controller", default=None,
                   help="controller(s), comma-separated: smc, absmc, ndo_absmc "
                        "(default: ndo_absmc,absmc)")
    p.add_argument("--gains", default=None,
                   help="override default gains, e.g. 'eps=50,eta=1:1:1:0.1:0.1:0.1'")
    p.add_argument("--seed", type=int, default=0, help="seed of the random disturbance")
    p.add_argument("--no-torque-limit", action="store_true",
                   help="do not saturate at the URDF effort limits")
    _realism_arguments(p, mass_error=0.0, q_noise=0.0, v_noise=0.0)
    p.add_argument("--encoder-counts", type=int, default=0,
                   help="encoder counts per revolution (0: no quantisation)")
    p.add_argument("--delay", type=int, default=0, metavar="STEPS",
                   help="measurement delay in control periods")
    _viz_arguments(p)
    p.set_defaults(func=_cmd_track)

    p = sub.add_parser("montecarlo", help="seeded trials of model error, noise and disturbance",
                       description="N seeded trials (plant mass/inertia error, sensor noise, "
                       "random disturbance) per controller, on a Dask cluster (local by "
                       "default); percentiles table, trials.csv and a box plot.")
    _robot_arguments(p)
    p.add_argument("-n", type=int, default=20, help="number of trials")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/montecarlo-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=5.0, help="trial length [s]")
    p.add_argument("--seed", type=int, default=0, help="seed of trial 0 (trial i: seed + i)")
    _realism_arguments(p, mass_error=10.0, q_noise=1e-5, v_noise=1e-4)
    p.add_argument("--controller", default="ndo_absmc,absmc", help="controllers, comma-separated")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: a LocalCluster here)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    p.set_defaults(func=_cmd_montecarlo)

    p = sub.add_parser("info", help="joints, limits, masses and default gains of a robot")
    _robot_arguments(p)
    p.set_defaults(func=_cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``absmc`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except AbsmcError as exc:
        print(f"absmc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("absmc: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """Console-script entry point: exit with :func:`main`'s status."""
    sys.exit(main())


if __name__ == "__main__":
    run()
