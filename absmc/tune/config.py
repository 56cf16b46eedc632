"""One tune: the controller, the budget and the trials every candidate runs (docs/design.md §13)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from absmc.errors import ConfigurationError

#: The samplers of ``--sampler``: Optuna's seeded TPE (the default) and CMA-ES.
SAMPLERS = ("tpe", "cmaes")
#: Candidates asked of the sampler at once, evaluated together, told in order (§13.3).
BATCH = 4
#: Offset of the held-out seeds: held-out trial i uses ``seed + HELD_OUT_OFFSET + i``.
HELD_OUT_OFFSET = 10_000


def _whole(value, least: int, name: str) -> int:
    """``value`` if it is a whole number ≥ ``least``, else ConfigurationError."""
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigurationError(f"{name} = {value!r} must be a whole number ≥ {least}")
    return value


@dataclass(frozen=True)
class TuneConfig:
    """A tune of one controller's gains on one robot (docs/design.md §13).

    Attributes:
        robot: ``"paper"``, an example-robot-data name or a URDF path.
        controller: The registered controller to tune.
        budget: Candidates of the study in all (a resumed study counts the earlier ones).
        trials: Monte Carlo trials per candidate: trial i uses seed ``seed + i``.
        seed: Seed of trial 0 and of the sampler.
        duration: Run length of each trial [s].
        dt: Control period [s].
        mass_error: Spread X of the plant's mass/inertia factors, in [0, 1).
        q_noise_std: Position noise std [rad].
        v_noise_std: Velocity noise std [rad/s].
        payload_kg: Largest payload [kg]: each trial draws its own from [0, payload_kg].
        delay_steps: Measurement delay [control periods].
        rate_limit_per_s: A rate-limited drive behind the controller: the safety layer of
            :meth:`absmc.Safety.rate_limited_drive` with this torque rate per second as a
            multiple of each effort limit [1/s]; 0: none (the plant saturates τ).
        sampler: ``"tpe"`` or ``"cmaes"`` (:data:`SAMPLERS`).
        batch: Candidates per batch (:data:`BATCH`); part of the study's identity.
        held_out: Held-out trials of the comparison (seeds ``seed + HELD_OUT_OFFSET + i``);
            ``None``: as many as ``trials``.
        joints: The joints to control (``load_robot``'s ``joints``).
        mount_fixed: Fix a floating-base example-robot-data robot to the world.
        plant: A MuJoCo plant (:class:`absmc.track.MujocoSpec`); ``None``: Pinocchio's.
    """

    robot: str
    controller: str = "ndo_absmc"
    budget: int = 40
    trials: int = 8
    seed: int = 0
    duration: float = 3.0
    dt: float = 1e-3
    mass_error: float = 0.1
    q_noise_std: float = 1e-5
    v_noise_std: float = 1e-4
    payload_kg: float = 0.5
    delay_steps: int = 1
    rate_limit_per_s: float = 0.0
    sampler: str = "tpe"
    batch: int = BATCH
    held_out: int | None = None
    joints: str | tuple[str, ...] = "default"
    mount_fixed: bool = False
    plant: object | None = None

    def __post_init__(self):
        from absmc.controllers import CONTROLLERS
        from absmc.sensors import Sensor, check_seed
        from absmc.track import TrackScenario

        if self.controller not in CONTROLLERS:
            raise ConfigurationError(f"unknown controller {self.controller!r}; choose from "
                                     f"{', '.join(CONTROLLERS)}")
        _whole(self.budget, 1, "budget")
        _whole(self.trials, 1, "trials")
        _whole(self.batch, 1, "batch")
        if self.held_out is not None:
            _whole(self.held_out, 1, "held-out trials")
        check_seed(self.seed)
        rate = self.rate_limit_per_s
        if isinstance(rate, bool) or not (np.isfinite(rate) and rate >= 0):
            raise ConfigurationError(f"rate limit = {rate!r} must be a finite number ≥ 0 "
                                     "[1/s] (0: none)")
        if self.sampler not in SAMPLERS:
            raise ConfigurationError(f"sampler {self.sampler!r}: choose from "
                                     f"{', '.join(SAMPLERS)}")
        TrackScenario(duration=self.duration, dt=self.dt, controllers=(self.controller,),
                      payload_kg=self.payload_kg, mass_error=self.mass_error,
                      plant=self.plant)  # its checks, with its messages
        Sensor(q_noise_std=self.q_noise_std, v_noise_std=self.v_noise_std,
               delay_steps=self.delay_steps).check_run(self.duration, self.dt)

    @property
    def held_out_trials(self) -> int:
        """How many held-out trials the comparison runs."""
        return self.trials if self.held_out is None else self.held_out

    def absolute(self) -> TuneConfig:
        """This tune with a URDF path made absolute (the workers read it there)."""
        from absmc.cluster import is_path

        if not is_path(self.robot):
            return self
        return dataclasses.replace(self, robot=str(Path(self.robot).resolve()))

    def identity(self) -> dict:
        """What makes a study (all but the budget and the held-out trials), for JSON.

        A study resumed in the same folder must have the same identity: a different one
        would continue another study's history.
        """
        doc = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name not in ("budget", "held_out")}
        if not doc["rate_limit_per_s"]:  # added later: studies without it resume as they were
            del doc["rate_limit_per_s"]
        doc["joints"] = doc["joints"] if isinstance(doc["joints"], str) else list(doc["joints"])
        doc["plant"] = None if self.plant is None else repr(self.plant)
        return doc
