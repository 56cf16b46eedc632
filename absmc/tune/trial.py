"""One candidate on one Monte Carlo trial, run where Dask puts it (docs/design.md §13.2).

Trial i of a tune is absmc montecarlo's trial of seed ``seed + i`` (the plant's masses and
inertias within ±``mass_error``, the sensor noise and the disturbance's random part, all
drawn from that seed), with the tune's measurement delay and a payload drawn from the
same seed in [0, ``payload_kg``]: every candidate runs the same trials.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from absmc.errors import AbsmcError, ConfigurationError, GainsError
from absmc.tune.config import TuneConfig
from absmc.tune.objective import TrialCost, torque_scale, trial_cost

#: The stream of a trial's seed its payload is drawn from (apart from the others' streams).
PAYLOAD_STREAM = 24


def payload(config: TuneConfig, seed: int) -> float:
    """The payload of the trial of ``seed`` [kg], uniform in [0, ``config.payload_kg``]."""
    if not config.payload_kg:
        return 0.0
    return float(np.random.default_rng([seed, PAYLOAD_STREAM]).uniform(0.0, config.payload_kg))


def scenario(config: TuneConfig, gains, seed: int, robot):
    """The :class:`absmc.track.TrackScenario` of the trial of ``seed`` with ``gains``."""
    from absmc.safety import Safety
    from absmc.sensors import Sensor
    from absmc.track import TrackScenario

    rate = config.rate_limit_per_s
    return TrackScenario(
        safety=Safety.rate_limited_drive(robot, rate) if rate else None,
        duration=config.duration, dt=config.dt, seed=seed, controllers=(config.controller,),
        payload_kg=payload(config, seed), mass_error=config.mass_error,
        sensor=Sensor(q_noise_std=config.q_noise_std, v_noise_std=config.v_noise_std,
                      delay_steps=config.delay_steps, seed=seed),
        plant=config.plant, controller_gains=((config.controller, gains),))


def run_candidate_trial(config: TuneConfig, gains, seed: int) -> TrialCost:
    """Run ``gains`` on the trial of ``seed``: its cost, or why it is infeasible.

    A run that diverges, that the safety layer faults, whose torque exceeds an effort
    limit, or whose gains the controller refuses is an infeasible :class:`TrialCost`, not
    an exception: one bad candidate does not stop the study.

    Raises:
        ConfigurationError: The run is refused for every candidate alike (it stops the
            study).
        RobotModelError: The robot cannot be loaded where this runs.
    """
    from absmc.cluster import worker_robot

    tic = time.perf_counter()
    cost = _run(config, gains, seed, worker_robot(config.robot, config.joints,
                                                  config.mount_fixed))
    return dataclasses.replace(cost, elapsed_s=time.perf_counter() - tic)


def _run(config: TuneConfig, gains, seed: int, robot) -> TrialCost:
    """:func:`run_candidate_trial` on ``robot``, untimed."""
    from absmc.track import run_track, track_metrics

    name = config.controller
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            setup, _, results = run_track(robot, scenario(config, gains, seed, robot))
    except GainsError as exc:
        return TrialCost.infeasible(seed, f"gains refused: {exc}")
    except ConfigurationError:
        raise
    except AbsmcError as exc:
        return TrialCost.infeasible(seed, f"diverged: {exc}")
    result = results[name]
    if "safety_fault" in result.info:
        return TrialCost.infeasible(seed, f"safety fault: {result.info['safety_fault']}")
    metrics = track_metrics(setup, results)[name]
    scale = torque_scale(robot, setup, robot.effort_limit)
    return trial_cost(seed, metrics, setup, scale, result.torque_limit_violations)
