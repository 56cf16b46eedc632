"""Tracking and torque metrics, exactly as docs/design.md §6 defines them (per joint).

- settling time: the earliest t after which |z1| stays within 2 % of the reference
  amplitude until the end (velocity settling likewise for |ż1| with 2 % of the reference
  velocity amplitude); a joint that never settles gets the run length and is flagged;
- chattering amplitude: over the steady window (second half of the run),
  r = τ − (τ smoothed by a centred 50 ms moving average), amplitude = (max r − min r)/2;
- torque variation: Σ|τ_{k+1} − τ_k| / duration over the steady window;
- steady RMS error of z1 over the steady window; max |τ| over the whole run;
- observer RMS error of d − d̂ over the steady window, and relative to the RMS of d;
  d is the lumped disturbance the controller's model sees (injected disturbance plus
  model error and saturation, :attr:`SimulationResult.observed_d`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from absmc.errors import ConfigurationError
from absmc.simulate import SimulationResult

#: Settling band as a fraction of the reference amplitude (docs/design.md §6).
SETTLING_FRACTION = 0.02
#: Width of the centred moving average for chattering in [s] (docs/design.md §6).
SMOOTHING_WINDOW_S = 0.05


@dataclass(frozen=True)
class Metrics:
    """Per-joint metrics of one run (lists, one entry per velocity coordinate).

    Attributes:
        settling_time_s: Position settling time [s].
        settled: Whether each joint settled in position (else the run length is reported).
        velocity_settling_time_s: Velocity settling time [s].
        velocity_settled: Whether each joint settled in velocity.
        chatter_amplitude_Nm: Chattering amplitude of τ [N·m].
        torque_variation_Nm_per_s: Σ|Δτ| / duration over the steady window [N·m/s].
        rms_error_rad: Steady RMS of z1 [rad].
        max_abs_torque_Nm: max |τ| over the run [N·m].
        observer_rms_error_Nm: Steady RMS of d − d̂ [N·m], ``None`` without an observer.
        observer_relative_rms_error: That RMS over the RMS of d, ``None`` without observer.
        position_tolerance_rad: The settling band used for z1 [rad].
        velocity_tolerance_rad_s: The settling band used for ż1 [rad/s].
    """

    settling_time_s: list[float]
    settled: list[bool]
    velocity_settling_time_s: list[float]
    velocity_settled: list[bool]
    chatter_amplitude_Nm: list[float]
    torque_variation_Nm_per_s: list[float]
    rms_error_rad: list[float]
    max_abs_torque_Nm: list[float]
    observer_rms_error_Nm: list[float] | None
    observer_relative_rms_error: list[float] | None
    position_tolerance_rad: list[float]
    velocity_tolerance_rad_s: list[float]

    def to_dict(self) -> dict:
        """Plain dict for JSON."""
        return asdict(self)


def settling_time(t: np.ndarray, error: np.ndarray, tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Earliest time after which |error| ≤ tolerance until the end, per column.

    Args:
        t: Sample times (N,) in [s].
        error: Errors (N, n).
        tolerance: Band, scalar or (n,).

    Returns:
        (times (n,), settled (n,)): a column that is outside the band at the last sample
        never settled; its time is the run length t[-1] − t[0] and settled is False. A
        column that enters the band only at the last sample has also not settled.
    """
    error = np.abs(np.atleast_2d(np.asarray(error, dtype=float).T).T)
    outside = error > np.asarray(tolerance, dtype=float)
    times = np.empty(error.shape[1])
    settled = np.ones(error.shape[1], dtype=bool)
    for j in range(error.shape[1]):
        idx = np.flatnonzero(outside[:, j])
        if idx.size == 0:
            times[j] = 0.0
        elif idx[-1] >= len(t) - 2:  # outside at the end, or only inside at the last sample
            times[j], settled[j] = t[-1] - t[0], False
        else:
            times[j] = t[idx[-1] + 1] - t[0]
    return times, settled


def steady_mask(t: np.ndarray) -> np.ndarray:
    """Samples in the steady window: the second half of the run."""
    return t >= t[0] + 0.5 * (t[-1] - t[0])


def chatter_amplitude(t: np.ndarray, tau: np.ndarray, window_s: float = SMOOTHING_WINDOW_S
                      ) -> np.ndarray:
    """(max r − min r)/2 over the steady window, r = τ − centred moving average of τ.

    The moving average spans ``window_s`` (rounded to an odd number of samples); only
    samples whose whole window lies inside the run are used.

    Raises:
        ConfigurationError: The run is too short for one window inside its steady half.
    """
    dt = float(t[1] - t[0])
    w = max(1, int(round(window_s / dt)))
    w += 1 - w % 2  # odd, so the average is centred
    half = w // 2
    too_short = ConfigurationError(
        f"a run of {t[-1] - t[0]:g} s is too short for the chattering metric's "
        f"{window_s * 1e3:g} ms window in its steady second half: run at least "
        f"{2 * w * dt:g} s")
    if len(tau) < w:
        raise too_short
    kernel = np.ones(w) / w
    smooth = np.column_stack([np.convolve(tau[:, j], kernel, mode="valid")
                              for j in range(tau.shape[1])])
    r = tau[half:len(tau) - half] - smooth
    mask = steady_mask(t)[half:len(tau) - half]
    r = r[mask]
    if len(r) == 0:
        raise too_short
    return 0.5 * (r.max(axis=0) - r.min(axis=0))


def torque_variation(t: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Σ|τ_{k+1} − τ_k| / duration over the steady window [N·m/s]."""
    mask = steady_mask(t)
    ts, taus = t[mask], tau[mask]
    return np.abs(np.diff(taus, axis=0)).sum(axis=0) / (ts[-1] - ts[0])


def rms(x: np.ndarray) -> np.ndarray:
    """Root mean square per column."""
    return np.sqrt(np.mean(np.square(x), axis=0))


def reference_amplitudes(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """Half the peak-to-peak range of the reference per joint, in position and velocity.

    Raises:
        ConfigurationError: The robot has nq ≠ nv; pass the amplitudes explicitly.
    """
    if result.q_ref.shape[1] != result.v_ref.shape[1]:
        raise ConfigurationError("reference amplitudes cannot be read off a configuration with "
                                 "nq != nv; pass position_amplitude and velocity_amplitude")
    pos = 0.5 * (result.q_ref.max(axis=0) - result.q_ref.min(axis=0))
    vel = 0.5 * (result.v_ref.max(axis=0) - result.v_ref.min(axis=0))
    return pos, vel


def compute_metrics(result: SimulationResult, position_amplitude=None,
                    velocity_amplitude=None) -> Metrics:
    """All docs/design.md §6 metrics of one run.

    Args:
        result: The run.
        position_amplitude: Reference amplitude per joint [rad]; half the reference's
            peak-to-peak range by default (0.2 rad in the paper case).
        velocity_amplitude: Reference velocity amplitude [rad/s]; likewise (0.22 rad/s).
    """
    t = result.t
    if position_amplitude is None or velocity_amplitude is None:
        pos, vel = reference_amplitudes(result)
        position_amplitude = pos if position_amplitude is None else position_amplitude
        velocity_amplitude = vel if velocity_amplitude is None else velocity_amplitude
    nv = result.v.shape[1]
    pos_tol = SETTLING_FRACTION * np.broadcast_to(np.asarray(position_amplitude, float), (nv,))
    vel_tol = SETTLING_FRACTION * np.broadcast_to(np.asarray(velocity_amplitude, float), (nv,))
    ts, ok = settling_time(t, result.z1, pos_tol)
    tv, okv = settling_time(t, result.dz1, vel_tol)
    mask = steady_mask(t)
    has_observer = not np.all(np.isnan(result.d_hat))
    d = result.observed_d
    obs_rms = rms((d - result.d_hat)[mask]) if has_observer else None
    d_rms = rms(d[mask])
    obs_rel = None
    if obs_rms is not None:
        obs_rel = [float(a / b) if b > 0 else None for a, b in zip(obs_rms, d_rms, strict=True)]
    return Metrics(
        settling_time_s=ts.tolist(),
        settled=ok.tolist(),
        velocity_settling_time_s=tv.tolist(),
        velocity_settled=okv.tolist(),
        chatter_amplitude_Nm=chatter_amplitude(t, result.tau).tolist(),
        torque_variation_Nm_per_s=torque_variation(t, result.tau).tolist(),
        rms_error_rad=rms(result.z1[mask]).tolist(),
        max_abs_torque_Nm=np.abs(result.tau).max(axis=0).tolist(),
        observer_rms_error_Nm=None if obs_rms is None else obs_rms.tolist(),
        observer_relative_rms_error=obs_rel,
        position_tolerance_rad=pos_tol.tolist(),
        velocity_tolerance_rad_s=vel_tol.tolist(),
    )
