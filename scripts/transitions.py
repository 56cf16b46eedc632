"""Measure what the safety layer costs the flagship: the transitions targets (issue 20).

For each plant, ndo_absmc tracks the ``absmc track`` scenario twice, behind the command
line's default safety layer (effort saturation, 1000 N·m/s torque-rate limit) and without
it (``--no-safety``), and the script prints the worst joint's settling time and steady RMS
of z1 (docs/design.md §6) and their ratios. Then a 3 s run behind the layer: its steady
RMS and the largest sent torque rate, from the first period on (the first against the
torque the arm held at the start, docs/design.md §8.5).

    python scripts/transitions.py            # about a minute
    python scripts/transitions.py --duration 3
    python scripts/transitions.py --no-hedge # the layer without the hedge ξ, to compare

Targets: settling ≤ 1.2 ×, steady RMS ≤ 1.5 × the no-layer run's; the 3 s run's RMS ≤ 1e-3
rad and torque rate ≤ 1000 N·m/s.
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import absmc
from absmc.track import (
    DEFAULT_SAFETY,
    MujocoSpec,
    TrackScenario,
    run_track,
    scenario_plant,
    track_metrics,
    track_setup,
)

SERVO_MJCF = Path(__file__).resolve().parent.parent / "docs" / "examples" / "ur5_servos.xml"
#: (label, the scenario's options besides duration and safety): the command line's flags.
CASES = (
    ("absmc track ur5", {}),
    ("--plant mujoco", {"plant": MujocoSpec()}),
    ("--payload 2", {"payload_kg": 2.0}),
    ("--plant ur5_servos.xml --replace-actuators",
     {"plant": MujocoSpec(mjcf=SERVO_MJCF, replace_actuators=True)}),
)


def worst(robot, scenario: TrackScenario) -> tuple[float, float]:
    """(settling [s], steady RMS z1 [rad]) of ndo_absmc's worst joint in ``scenario``."""
    setup, _, results = run_track(robot, scenario)
    metrics = track_metrics(setup, results)["ndo_absmc"]
    return float(np.max(metrics.settling_time_s)), float(np.max(metrics.rms_error_rad))


def compare(robot, duration: float) -> None:
    """The layer against no layer on each plant of :data:`CASES`."""
    print(f"ndo_absmc on the UR5, {duration:g} s, worst joint: with the default layer / "
          "without (ratio; targets 1.2 and 1.5)")
    print("| run | settling [s] | steady RMS z1 [rad] |\n|---|---|---|")
    for label, options in CASES:
        kept = dict(controllers=("ndo_absmc",), duration=duration, **options)
        on = worst(robot, TrackScenario(safety=DEFAULT_SAFETY, **kept))
        off = worst(robot, TrackScenario(safety=None, **kept))
        print(f"| `{label}` | {on[0]:.3f} / {off[0]:.3f} ({on[0] / off[0]:.2f}) "
              f"| {on[1]:.3g} / {off[1]:.3g} ({on[1] / off[1]:.2f}) |")


def rate_run(robot, duration: float = 3.0) -> None:
    """A run behind the layer: steady RMS and the largest sent |Δτ|/h, the first included."""
    scenario = TrackScenario(controllers=("ndo_absmc",), duration=duration,
                             safety=DEFAULT_SAFETY)
    setup, _, results = run_track(robot, scenario)
    result = results["ndo_absmc"]
    plant = absmc.plants.PinocchioPlant(scenario_plant(robot, scenario, setup) or robot.copy(),
                                        scenario.dt, disturbance=setup.disturbance,
                                        substeps=scenario.substeps)
    plant.reset(result.q[0], result.v[0])
    sent = np.vstack([plant.holding_torque(), result.tau])
    rate = np.abs(np.diff(sent, axis=0)).max(axis=1) / scenario.dt
    rms = float(np.max(track_metrics(setup, results)["ndo_absmc"].rms_error_rad))
    print(f"\nabsmc track ur5 --duration {duration:g} --torque-rate-limit 1000: steady RMS "
          f"{rms:.3g} rad (target 1e-3); sent torque rate: first period {rate[0]:.4g} N·m/s, "
          f"largest {rate.max():.4g} N·m/s (limit 1000)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    parser.add_argument("--no-hedge", action="store_true",
                        help="the adaptive law integrates all of s, as without the hedge ξ "
                             "(docs/design.md §8.5): what the hedge buys")
    args = parser.parse_args()
    if args.no_hedge:
        absmc.AdaptiveBacksteppingSMC.adapts = False  # ξ stays 0 (read at construction)
    warnings.simplefilter("ignore", absmc.track.EffortLimitWarning)
    robot = absmc.load_robot("ur5")
    track_setup(robot)  # loads what the runs share before the first is timed
    compare(robot, args.duration)
    rate_run(robot)


if __name__ == "__main__":
    main()
