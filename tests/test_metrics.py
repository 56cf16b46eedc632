"""docs/design.md §6 metrics on signals whose answer is known."""

import numpy as np
import pytest

from absmc.metrics import (
    chatter_amplitude,
    compute_metrics,
    settling_time,
    torque_variation,
)
from absmc.simulate import SimulationResult

DT = 1e-3
T = np.arange(0, 10 + DT / 2, DT)


def test_settling_time_is_the_last_exit_from_the_band():
    e = np.exp(-T)[:, None] * np.array([[1.0, 0.0]])
    e[:, 1] = 0.0
    e[3000, 1] = 1.0  # a late spike on joint 2
    times, ok = settling_time(T, e, 0.01)
    assert times[0] == pytest.approx(np.log(100), abs=2 * DT)
    assert times[1] == pytest.approx(3.001, abs=1e-9)
    assert ok.all()


def test_never_settled_reports_run_length_and_flag():
    e = np.ones((len(T), 2))
    e[-1, 1] = 0.0  # inside only at the very last sample: not settled either
    times, ok = settling_time(T, e, 0.5)
    assert list(times) == [10.0, 10.0]
    assert not ok.any()


def test_chatter_of_a_square_wave_on_a_smooth_torque():
    smooth = 5 * np.sin(0.5 * T)
    square = 0.3 * np.where((np.arange(len(T)) % 2) == 0, 1.0, -1.0)
    tau = np.column_stack([smooth + square, smooth])
    amp = chatter_amplitude(T, tau)
    assert amp[0] == pytest.approx(0.3, rel=0.02)
    assert amp[1] < 1e-3


def test_torque_variation_of_a_ramp_and_a_toggle():
    tau = np.column_stack([2.0 * T, np.where(np.arange(len(T)) % 2 == 0, 1.0, -1.0)])
    var = torque_variation(T, tau)
    assert var[0] == pytest.approx(2.0, rel=1e-6)
    assert var[1] == pytest.approx(2.0 / DT, rel=1e-3)


def _result(z1, d=None, d_hat=None):
    n = len(T)
    q_ref = 0.2 * np.sin(T)[:, None] * np.ones((1, 2))
    v_ref = 0.2 * np.cos(T)[:, None] * np.ones((1, 2))
    zeros = np.zeros((n, 2))
    return SimulationResult(
        controller="x", robot="r", joint_names=("a", "b"), dt=DT, t=T, q=q_ref + z1,
        v=v_ref + np.gradient(z1, DT, axis=0), q_ref=q_ref, v_ref=v_ref, a_ref=zeros, z1=z1,
        tau=zeros + 1.0, tau_applied=zeros + 1.0, d=zeros if d is None else d,
        d_hat=np.full((n, 2), np.nan) if d_hat is None else d_hat, D_hat=zeros)


def test_compute_metrics_uses_two_percent_of_the_reference_amplitude():
    z1 = 0.1 * np.exp(-5 * T)[:, None] * np.ones((1, 2))
    m = compute_metrics(_result(z1))
    assert m.position_tolerance_rad == pytest.approx([0.004, 0.004], rel=1e-3)
    assert m.settling_time_s[0] == pytest.approx(np.log(0.1 / 0.004) / 5, abs=2 * DT)
    assert m.observer_rms_error_Nm is None
    assert m.max_abs_torque_Nm == [1.0, 1.0]


def test_observer_errors_relative_to_disturbance():
    d = np.column_stack([np.sin(T), 2 * np.sin(T)])
    d_hat = d + 0.1
    m = compute_metrics(_result(np.zeros((len(T), 2)), d, d_hat))
    assert m.observer_rms_error_Nm == pytest.approx([0.1, 0.1], rel=1e-6)
    rms_d = np.sqrt(np.mean(d[T >= 5] ** 2, axis=0))
    assert m.observer_relative_rms_error == pytest.approx(list(0.1 / rms_d), rel=1e-6)


def test_a_run_too_short_for_the_chattering_window_is_refused_in_one_line(tmp_path, capsys):
    from absmc.cli import main
    from absmc.errors import ConfigurationError
    from absmc.metrics import chatter_amplitude

    t = np.arange(41) * 1e-3
    with pytest.raises(ConfigurationError, match="too short"):
        chatter_amplitude(t, np.zeros((41, 2)))
    assert chatter_amplitude(np.arange(101) * 1e-3, np.zeros((101, 2))).shape == (2,)
    assert main(["track", "paper", "--duration", "0.04", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "too short" in err[-1] and "Traceback" not in "\n".join(err)
    assert not (tmp_path / "o" / "metrics.json").exists()  # no output that looks complete
