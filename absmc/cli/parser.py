"""The ``absmc`` argument parser: one function per subcommand, one per group of flags."""

from __future__ import annotations

import argparse
from pathlib import Path

from absmc.cli.argtypes import (
    _non_negative_float,
    _non_negative_int,
    _positive_float,
    _positive_int,
    _rate_limit,
    _seed,
    cluster_arguments,
)
from absmc.cli.bench import add_parser as _bench_parser
from absmc.cli.check import _cmd_check
from absmc.cli.info import _cmd_info
from absmc.cli.montecarlo import _cmd_montecarlo
from absmc.cli.options import DEFAULT_OUT
from absmc.cli.paper import _cmd_paper
from absmc.cli.track import _cmd_track
from absmc.cli.tune import _cmd_tune
from absmc.controllers import CONTROLLERS

#: Default limits of ``--to`` and ``--waypoints`` moves (velocity: the URDF's limits).
DEFAULT_MAX_ACCELERATION = 2.0  # rad/s² or m/s²
DEFAULT_MAX_JERK = 20.0  # rad/s³ or m/s³


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        """Print one line and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _controllers() -> str:
    """The registered controllers' names (``absmc.controllers.register``), for a help text."""
    return ", ".join(CONTROLLERS)


def _gains_file_argument(p, *, shared: str) -> None:
    """``--gains-file FILE``: per-controller gains from a gains file (docs/design.md §7.1)."""
    p.add_argument("--gains-file", type=Path, default=None, metavar="FILE",
                   help="each controller's gains from a TOML gains file (absmc tune writes "
                        "one; tables by controller name, per-joint gains by joint name); a "
                        "gain the file does not give, and a controller without a table, "
                        f"keep {shared}; a table for a controller not run is warned of")


def _viz_arguments(p) -> None:
    p.add_argument("--viz", action="store_true",
                   help="also replay the run live in Meshcat (server on 127.0.0.1)")
    p.add_argument("--open", action="store_true", help="open the replay in a browser")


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


def _safety_arguments(p, *, track: bool) -> None:
    """The safety-layer flags (docs/design.md §8.5) of ``absmc track`` or ``absmc paper``."""
    if track:
        rate = "default 1000; none: no rate limit"
        intro = ("the safety layer: effort saturation and a 1000 N·m/s rate limit by default; "
                 "a fault ends the run, exit status 3")
    else:
        rate = "default none"
        intro = ("the safety layer: none by default (the paper's case); any of these adds "
                 "one, without effort saturation (the paper's arm has no meaningful effort "
                 "limits); a fault ends the run, exit status 3")
    g = p.add_argument_group("safety layer", intro)
    g.add_argument("--torque-rate-limit", type=_rate_limit, default=None, metavar="NMPS",
                   help=f"largest |dτ/dt| per joint [N·m/s], a number > 0 or none ({rate})")
    g.add_argument("--position-margin", type=_non_negative_float, default=None, metavar="RAD",
                   help="brake a joint moving toward its URDF position limit within RAD of "
                        "it; past the limit: a fault")
    vel = g.add_mutually_exclusive_group()
    vel.add_argument("--velocity-guard", action="store_true",
                     help="a joint faster than its URDF velocity limit is a fault")
    vel.add_argument("--velocity-limit", type=_positive_float, default=None, metavar="RADPS",
                     help="a joint faster than RADPS [rad/s] is a fault")
    g.add_argument("--hold-periods", type=_non_negative_int, default=None, metavar="K",
                   help="a non-finite measurement holds the last torque for up to K periods, "
                        "then faults (default 5)")
    if track:
        g.add_argument("--no-safety", action="store_true",
                       help="no safety layer (the plant still saturates at the effort limits "
                            "unless --no-torque-limit)")


def _plant_arguments(p) -> None:
    """``absmc track``'s plant flags (``--mount-fixed`` also fixes an MJCF's free root)."""
    g = p.add_argument_group("plant", "the simulated arm: Pinocchio's by default")
    g.add_argument("--plant", default=None, metavar="mujoco|FILE.xml",
                   help="mujoco: the same URDF in MuJoCo; FILE.xml: a MuJoCo model (MJCF) "
                        "whose joints match the controller's by name")
    g.add_argument("--joint-map", default=None, metavar="CTRL=MJCF,...",
                   help="MJCF joints named differently, e.g. shoulder=j1,elbow=j2")
    g.add_argument("--replace-actuators", action="store_true",
                   help="remove the MJCF's servos on controlled joints (τ applied as joint "
                        "force, limited by their force range)")


def _move_limit_arguments(p) -> None:
    p.add_argument("--max-acceleration", type=_positive_float,
                   default=DEFAULT_MAX_ACCELERATION, metavar="RADPS2",
                   help="acceleration limit of --to/--waypoints moves [rad/s²] "
                        f"(default {DEFAULT_MAX_ACCELERATION:g})")
    p.add_argument("--max-jerk", type=_positive_float, default=DEFAULT_MAX_JERK,
                   metavar="RADPS3", help="jerk limit of --to/--waypoints moves [rad/s³] "
                   f"(default {DEFAULT_MAX_JERK:g})")


def _file_arguments(p) -> None:
    """How a trajectory file's spline ends and what follows it (docs/design.md §11)."""
    from absmc.trajectories.files import END_MODES
    from absmc.trajectories.spline import BOUNDARY_CONDITIONS

    p.add_argument("--bc", choices=BOUNDARY_CONDITIONS, default=BOUNDARY_CONDITIONS[0],
                   help="end conditions of a file's spline without velocity columns: "
                        "not-a-knot (default: derivatives from the data), natural (zero "
                        "acceleration at the ends) or clamped (at rest at the ends)")
    p.add_argument("--end", choices=END_MODES, default=END_MODES[0],
                   help="after a file's last point: stop (default: a smooth stop to rest "
                        "within --max-acceleration and --max-jerk) or exact (hold the last "
                        "point; a file that ends moving is then infeasible)")


def _trajectory_arguments(p) -> None:
    """``absmc track``'s trajectory flags, in place of its sinusoids."""
    g = p.add_argument_group("trajectory", "instead of the sinusoids, from rest at home; an "
                             "infeasible one is refused (exit status 2)")
    which = g.add_mutually_exclusive_group()
    which.add_argument("--to", default=None, metavar="Q1,...,QN",
                       help="time-optimal jerk-limited move from home to these joint "
                            "positions [rad or m], at the URDF velocity limits")
    which.add_argument("--waypoints", type=Path, default=None, metavar="FILE",
                       help="such a move from home through a waypoints file (.csv or .npz)")
    which.add_argument("--trajectory", type=Path, default=None, metavar="FILE",
                       help="a timed trajectory file (.csv or .npz), joined from home")
    _move_limit_arguments(g)
    _file_arguments(g)
    g.add_argument("--allow-infeasible", action="store_true",
                   help="run a trajectory over the limits anyway (a warning line)")


def _paper_parser(sub) -> None:
    """Add ``absmc paper`` to ``sub``: the paper's scenario, its safety flags, the viewer."""
    p = sub.add_parser("paper", help="reproduce the paper's 2-link comparison",
                       description="Run conventional SMC, adaptive backstepping SMC and "
                       "NDO + ABSMC on the paper's scenario; write metrics.json, "
                       "comparison.md, figures and run.npz.")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT / 'paper'})")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the random disturbance (a whole number ≥ 0)")
    p.add_argument("--duration", type=_positive_float, default=10.0, help="run length [s]")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--momentum-observer", action="store_true",
                   help="add a fourth run, ndo_absmc_gmo: NDO + ABSMC with the generalised "
                        "momentum observer instead of the NDO (K_O = rate of the NDO's "
                        "slowest mode; not in the paper)")
    p.add_argument("--controllers", default=None, metavar="NAMES",
                   help="more controllers after the paper's three, comma-separated, or all: "
                        f"{_controllers()} (each with its own default gains; the paper's "
                        "table is unchanged, their rows below it)")
    _gains_file_argument(p, shared="the paper's shared gains (their own default rule for "
                         "the other controllers; the ndo_absmc_gmo run keeps the shared "
                         "gains)")
    p.add_argument("--plant", choices=("mujoco",), default=None,
                   help="run the arm in MuJoCo (the same URDF) instead of Pinocchio")
    _safety_arguments(p, track=False)
    _viz_arguments(p)
    p.set_defaults(func=_cmd_paper)


def _track_parser(sub) -> None:
    """Add ``absmc track`` to ``sub``: robot, run, plant, trajectory, controllers, safety."""
    p = sub.add_parser("track", help="track sinusoids on any URDF arm",
                       description="Track per-joint sinusoids about a home pose inside the "
                       "limits under the paper's disturbance pattern, with torque saturation; "
                       "compare ndo_absmc with absmc by default.")
    _robot_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/track-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="run length [s] (default 10; with a trajectory: its duration + 1)")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="control period [s]")
    p.add_argument("--payload", type=_non_negative_float, default=0.0,
                   help="point mass at the tool in the plant only [kg]")
    _plant_arguments(p)
    _trajectory_arguments(p)
    p.add_argument("--controller", default=None,
                   help=f"controller(s), comma-separated, or all: {_controllers()} "
                        "(default: ndo_absmc,absmc)")
    p.add_argument("--gains", default=None,
                   help="override default gains, e.g. 'eps=50,eta=1:1:1:0.1:0.1:0.1' (the "
                        "shared gains of smc, absmc, ndo_absmc and smc_boundary; with "
                        "--gains-file, applied on top of the file's gains for them)")
    _gains_file_argument(p, shared="the default rule (or --gains)")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of the random disturbance (a whole number ≥ 0)")
    p.add_argument("--no-torque-limit", action="store_true",
                   help="do not saturate at the URDF effort limits (neither the plant nor "
                        "the safety layer)")
    _realism_arguments(p, mass_error=0.0, q_noise=0.0, v_noise=0.0)
    p.add_argument("--encoder-counts", type=int, default=0,
                   help="encoder counts per revolution (0: no quantisation)")
    p.add_argument("--delay", type=_non_negative_int, default=0, metavar="STEPS",
                   help="measurement delay in control periods (shorter than the run)")
    _safety_arguments(p, track=True)
    p.add_argument("--realtime", action="store_true",
                   help="then run the first controller once more through absmc.loop at "
                        "wall-clock rate and print its jitter percentiles (nothing written)")
    _viz_arguments(p)
    p.set_defaults(func=_cmd_track)


def _montecarlo_parser(sub) -> None:
    """Add ``absmc montecarlo`` to ``sub``: robot, trials, realism, controllers, cluster."""
    p = sub.add_parser("montecarlo", help="seeded trials of model error, noise and disturbance",
                       description="N seeded trials (plant mass/inertia error, sensor noise, "
                       "random disturbance) per controller, on a Dask cluster (local by "
                       "default); percentiles table, trials.csv and a box plot.")
    _robot_arguments(p)
    p.add_argument("-n", type=int, default=20, help="number of trials")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/montecarlo-ROBOT)")
    p.add_argument("--duration", type=_positive_float, default=5.0, help="trial length [s]")
    p.add_argument("--seed", type=_seed, default=0,
                   help="seed of trial 0 (trial i: seed + i), a whole number ≥ 0")
    _realism_arguments(p, mass_error=10.0, q_noise=1e-5, v_noise=1e-4)
    p.add_argument("--controller", default="ndo_absmc,absmc",
                   help=f"controllers, comma-separated, or all: {_controllers()}")
    _gains_file_argument(p, shared="the default rule")
    cluster_arguments(p)
    p.set_defaults(func=_cmd_montecarlo)


def _tune_parser(sub) -> None:
    """Add ``absmc tune`` to ``sub``: robot, controller, budget, trials, realism, cluster."""
    p = sub.add_parser("tune", help="tune a controller's gains over seeded Monte Carlo trials",
                       description="Optuna searches the controller's gains (factors on its "
                       "default rule, docs/design.md §13) on the same seeded trials (mass and "
                       "inertia error, payload, noise, delay, the disturbance) for every "
                       "candidate, on a Dask cluster; the study lives in the output folder "
                       "and resumes there. Writes gains.toml (for --gains-file), study.png, "
                       "summary.md (tuned against the default rule on held-out seeds), "
                       "tune.json and study.db.")
    _robot_arguments(p)
    p.add_argument("--controller", required=True, metavar="NAME",
                   help=f"the controller to tune: {_controllers()}")
    p.add_argument("--budget", type=_positive_int, default=40,
                   help="candidates of the study in all, the same for every controller "
                        "(default 40; a resumed study counts its earlier ones)")
    p.add_argument("--trials", type=_positive_int, default=8,
                   help="Monte Carlo trials per candidate, seeds SEED + i (default 8)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the trials and the sampler")
    p.add_argument("--sampler", choices=("tpe", "cmaes"), default="tpe",
                   help="Optuna's seeded TPE (default) or CMA-ES")
    p.add_argument("--batch", type=_positive_int, default=4,
                   help="candidates asked at once and run together (default 4)")
    p.add_argument("--held-out", type=_positive_int, default=None, metavar="N",
                   help="held-out trials of the comparison, seeds SEED + 10000 + i "
                        "(default: --trials)")
    p.add_argument("--duration", type=_positive_float, default=3.0, help="trial length [s]")
    p.add_argument("--mass-error", type=_non_negative_float, default=None, metavar="PCT",
                   help="plant bodies' mass and inertia scaled by seeded factors within "
                        "±PCT %% (default 10; 0 with --plant)")
    p.add_argument("--q-noise", type=_non_negative_float, default=1e-5, metavar="RAD",
                   help="std of the position measurement noise [rad] (default 1e-05)")
    p.add_argument("--v-noise", type=_non_negative_float, default=1e-4, metavar="RAD_S",
                   help="std of the velocity measurement noise [rad/s] (default 0.0001)")
    p.add_argument("--payload", type=_non_negative_float, default=0.5, metavar="KG",
                   help="each trial's payload drawn in [0, KG] [kg] (default 0.5)")
    p.add_argument("--delay", type=_non_negative_int, default=1, metavar="STEPS",
                   help="measurement delay in control periods (default 1)")
    p.add_argument("--rate-limit", type=_non_negative_float, default=0.0, metavar="PER_S",
                   help="tune for a rate-limited drive: a safety layer saturating τ and "
                        "limiting |dτ/dt| to PER_S × each effort limit per second (absmc "
                        "bench's rate_limited: 5); default 0: none")
    _plant_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/tune-ROBOT-CONTROLLER)")
    cluster_arguments(p)
    p.set_defaults(func=_cmd_tune)


def _check_parser(sub) -> None:
    """Add ``absmc check`` to ``sub``: robot, trajectory file, move limits, torque rate."""
    p = sub.add_parser("check", help="is a trajectory feasible on a robot? (no controller)",
                       description="Print the feasibility report (position and velocity "
                       "limits, the end at rest, the RNEA torque against the effort limits "
                       "and its rate against --torque-rate-limit) of what absmc track would "
                       "run: the trajectory joined from rest at home, stopped after its end, "
                       "and write feasibility.png. Exit status 0: feasible; 1: infeasible; "
                       "2: bad input.")
    _robot_arguments(p)
    p.add_argument("file", type=Path, help="a trajectory file (.csv or .npz)")
    p.add_argument("--waypoints", action="store_true",
                   help="FILE holds waypoints: check the move from home through them")
    p.add_argument("--payload", type=_non_negative_float, default=0.0,
                   help="point mass at the tool [kg] in the torque needed")
    p.add_argument("--dt", type=_positive_float, default=1e-3,
                   help="sampling period [s] (and the moves' period)")
    _move_limit_arguments(p)
    _file_arguments(p)
    p.add_argument("--torque-rate-limit", type=_rate_limit, default=1000.0, metavar="NMPS",
                   help="largest |dτ/dt| per joint [N·m/s], a number > 0 or none (default "
                        "1000, absmc track's safety layer)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {DEFAULT_OUT}/check-ROBOT)")
    p.set_defaults(func=_cmd_check)


def _info_parser(sub) -> None:
    """Add ``absmc info`` to ``sub``: the robot."""
    p = sub.add_parser("info", help="joints, limits, masses and default gains of a robot")
    _robot_arguments(p)
    p.set_defaults(func=_cmd_info)


def build_parser() -> argparse.ArgumentParser:
    """The ``absmc`` argument parser."""
    parser = _Parser(prog="absmc", description="Adaptive backstepping sliding mode control "
                     "with a nonlinear disturbance observer, for URDF arms.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _paper_parser(sub)
    _track_parser(sub)
    _montecarlo_parser(sub)
    _tune_parser(sub)
    _bench_parser(sub)
    _check_parser(sub)
    _info_parser(sub)
    return parser
