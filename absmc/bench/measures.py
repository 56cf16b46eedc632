"""A bench trial's scalars from its run (docs/design.md §14.2; absmc.bench.rows.ROW_FIELDS).

The steady RMS error, the settling time and the observer error are absmc.metrics' (§6),
taken at the worst joint; the integrals are over the whole run by the trapezoid rule on
the samples; the torque's variation and peak rate are over the whole run's periods h.
"""

from __future__ import annotations

import math

import numpy as np

from absmc.metrics import compute_metrics


def _worst(values) -> float:
    """The largest of per-joint ``values``, as a float."""
    return float(np.max(np.asarray(values, dtype=float)))


def _integral(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """∫ x dt per column by the trapezoid rule [x · s]."""
    return np.trapezoid(x, t, axis=0) if hasattr(np, "trapezoid") else np.trapz(x, t, axis=0)


def trial_measures(result, setup, robot) -> dict:
    """The metric fields of a row, and cost_J, of a run that ended (neither diverged nor faulted).

    Args:
        result: The run (:class:`absmc.SimulationResult`).
        setup: Its :class:`absmc.track.TrackSetup` (the reference's amplitudes).
        robot: The controller's model (its effort limits scale J's chattering term).
    """
    from absmc.tune.objective import torque_scale, trial_cost

    metrics = compute_metrics(result, setup.amplitude, setup.velocity_amplitude)
    t, z1, tau = result.t, np.abs(result.z1), result.tau
    duration = float(t[-1] - t[0])
    step = np.abs(np.diff(tau, axis=0))
    observer = metrics.observer_rms_error_Nm
    cost = trial_cost(0, metrics, setup, torque_scale(robot, setup, robot.effort_limit),
                      result.torque_limit_violations)
    return {
        "rms_error_rad": _worst(metrics.rms_error_rad),
        "iae_rad_s": _worst(_integral(t, z1)),
        "ise_rad2_s": _worst(_integral(t, z1 * z1)),
        "max_abs_error_rad": _worst(z1.max(axis=0)),
        "settling_time_s": (_worst(metrics.settling_time_s) if all(metrics.settled)
                            else math.nan),
        "tau_sq_integral_N2m2s": float(_integral(t, np.sum(tau * tau, axis=1))),
        "torque_variation_Nm_per_s": float(step.sum() / duration),
        "peak_abs_torque_Nm": _worst(np.abs(tau).max(axis=0)),
        "peak_abs_torque_rate_Nm_per_s": float(step.max() / result.dt),
        "observer_error_rms_Nm": math.nan if observer is None else _worst(observer),
        "cost_J": float(cost.cost),
    }
