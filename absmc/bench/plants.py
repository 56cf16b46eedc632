"""The bench's plants: Pinocchio's (the model itself) and a mismatched MuJoCo one (§14.1).

``pinocchio``: :class:`absmc.plants.PinocchioPlant` on the controller's model, with the
scenario's payload and mass error (:func:`absmc.track.plant_robot`). ``mujoco``: the
controller's URDF compiled by MuJoCo (:meth:`absmc.plants.mujoco.MujocoPlant.from_robot`,
as ``absmc track --plant mujoco`` builds it: another simulator of the same model) with a
mismatch the controller does not know: a rotor inertia (MuJoCo's joint armature) of
:data:`ARMATURE_FRACTION` × M_jj at the reference's centre on every controlled joint, as a
geared drive has; in the mass_error scenario every MuJoCo body's mass and inertia are
scaled by a factor drawn in [1 − X, 1 + X] from the trial's seed (the same spread as
:meth:`absmc.Robot.perturbed` on Pinocchio's plant, another draw: MuJoCo's bodies are not
Pinocchio's).
"""

from __future__ import annotations

import numpy as np

from absmc.errors import ConfigurationError

#: The plants a bench knows, in its order.
PLANTS = ("pinocchio", "mujoco")
#: MuJoCo's armature on each controlled joint, as a fraction of M_jj(centre).
ARMATURE_FRACTION = 0.1
#: The stream of a trial's seed the MuJoCo bodies' mass factors are drawn from.
MASS_STREAM = 14


def mujoco_missing() -> str:
    """Why the mujoco plant cannot run here (``""`` when it can)."""
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:
        return f"the mujoco package is not installed ({exc})"
    return ""


def plant_key(kind: str) -> dict:
    """What determines plant ``kind``, for the cache key (design §14.4)."""
    if kind == "mujoco":
        return {"kind": kind, "armature_fraction": ARMATURE_FRACTION,
                "mass_stream": MASS_STREAM, "integrator": "RK4"}
    return {"kind": kind}


def build_plant(kind: str, robot, scenario, setup):
    """The plant of one trial: a Robot for Pinocchio's (``None``: the model) or a MujocoPlant.

    Args:
        kind: ``"pinocchio"`` or ``"mujoco"``.
        robot: The controller's model.
        scenario: The trial's :class:`absmc.track.TrackScenario` (its plant is ``None``).
        setup: The trial's :class:`absmc.track.TrackSetup`, its disturbance the plant's.

    Raises:
        ConfigurationError: An unknown kind, or mujoco missing.
    """
    from absmc.track import plant_robot

    if kind == "pinocchio":
        return plant_robot(robot, scenario)
    if kind != "mujoco":
        raise ConfigurationError(f"unknown plant {kind!r}; choose from {', '.join(PLANTS)}")
    from absmc.plants.mujoco import MujocoPlant

    plant = MujocoPlant.from_robot(robot, scenario.dt, disturbance=setup.disturbance,
                                   substeps=scenario.substeps,
                                   torque_limit=scenario.torque_limit,
                                   payload=scenario.payload_kg)
    _mismatch(plant, robot, setup.center, scenario.mass_error, scenario.seed)
    return plant


def _mismatch(plant, robot, center: np.ndarray, mass_error: float, seed: int) -> None:
    """Add the armature and, with ``mass_error``, scale the bodies; recompute MuJoCo's constants."""
    import mujoco

    model = plant.model
    inertia = np.diag(robot.mass_matrix(center))
    model.dof_armature[plant.dof_index] += ARMATURE_FRACTION * inertia
    if mass_error:
        bodies = np.arange(1, model.nbody)  # not the world
        factors = np.random.default_rng([seed, MASS_STREAM]).uniform(
            1 - mass_error, 1 + mass_error, bodies.size)
        model.body_mass[bodies] *= factors
        model.body_inertia[bodies] *= factors[:, None]
    mujoco.mj_setConst(model, plant.data)
