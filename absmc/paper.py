"""The paper's simulation study (paper §4, SPEC §5): three controllers on the 2-link arm.

:func:`run_paper` runs the comparison; :func:`write_paper_outputs` writes metrics.json,
comparison.md, the figures and run.npz.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from absmc import figures
from absmc.controllers import make_controller
from absmc.disturbances import paper_disturbance
from absmc.gains import Gains
from absmc.metrics import Metrics, compute_metrics
from absmc.output import prepare_out_dir, write_atomically, write_json, write_npz, write_text
from absmc.references import paper_reference
from absmc.robot import Robot
from absmc.simulate import SimulationResult, simulate

#: The three methods of the paper's comparison, in its order.
PAPER_CONTROLLERS = ("smc", "absmc", "ndo_absmc")

#: What the paper reports (its §4 text; SPEC §5), per joint.
PAPER_REPORTED = {
    "smc": {"settling_time_s": [4.8, 4.9], "velocity_settling_time_s": [3.9, 4.0],
            "chatter_amplitude_Nm": [0.15, 0.14]},
    "absmc": {"settling_time_s": [2.9, 2.5], "velocity_settling_time_s": [1.8, 1.7],
              "chatter_amplitude_Nm": [0.09, 0.07]},
    "ndo_absmc": {"settling_time_s": [0.8, 0.9], "velocity_settling_time_s": [0.8, 0.8],
                  "chatter_amplitude_Nm": [0.02, 0.01]},
}

METHOD_NAMES = {"smc": "conventional SMC", "absmc": "adaptive backstepping SMC",
                "ndo_absmc": "NDO + adaptive backstepping SMC"}


@dataclass(frozen=True)
class PaperScenario:
    """The paper's scenario (SPEC §5); every field can be changed for a variant.

    Attributes:
        duration: Run length [s].
        dt: Control period [s] (1 kHz).
        substeps: RK4 steps per control period.
        q0: Initial configuration [rad].
        seed: Seed of the smooth random part w(t) of the disturbance.
        gains: Shared gains of the three methods.
    """

    duration: float = 10.0
    dt: float = 1e-3
    substeps: int = 4
    q0: tuple[float, float] = (0.1, 0.1)
    seed: int = 0
    gains: Gains = field(default_factory=Gains.paper)

    def to_dict(self) -> dict:
        """The scenario as JSON-ready facts."""
        return {
            "robot": "robots/two_link_paper.urdf (m1 = m2 = 1 kg, l1 = l2 = 1 m, g = 9.8)",
            "reference": "q_d1 = q_d2 = 0.2 sin(0.35 pi t) rad",
            "disturbance": "d = -1.5 dq + 2 sin(t) + w(t) per joint; w: 5 seeded sinusoids, "
                           "amplitudes U[0, 0.2] N m, frequencies U[0.5, 5] rad/s",
            "seed": self.seed,
            "q0_rad": list(self.q0),
            "dq0_rad_s": [0.0, 0.0],
            "duration_s": self.duration,
            "control_period_s": self.dt,
            "plant_integration": f"RK4 with Pinocchio ABA, {self.substeps} substeps per period",
            "observer": "discrete NDO, momentum form K = (I + hL)^-1 hL (SPEC §3)",
        }


def run_paper(scenario: PaperScenario | None = None,
              controllers: tuple[str, ...] = PAPER_CONTROLLERS,
              progress: Callable[[str, float], None] | None = None
              ) -> dict[str, SimulationResult]:
    """Run each controller on the paper's scenario with the same gains.

    Args:
        scenario: The scenario; the paper's by default.
        controllers: Short names of the controllers to run.
        progress: Called with (controller name, fraction done).
    """
    sc = scenario or PaperScenario()
    robot = Robot.paper()
    results = {}
    for name in controllers:
        ctrl = make_controller(name, robot, sc.gains, sc.dt)
        report = None if progress is None else (lambda f, n=name: progress(n, f))
        results[name] = simulate(
            ctrl, paper_reference(), duration=sc.duration,
            disturbance=paper_disturbance(sc.seed, nv=robot.nv), q0=np.array(sc.q0),
            substeps=sc.substeps, progress=report,
        )
    return results


def max_inverse_inertia_disturbance(robot: Robot, result: SimulationResult) -> np.ndarray:
    """sup_k |M⁻¹(q_k) d_k| per joint [rad/s²]: what a switching gain must dominate."""
    return np.max(np.abs([robot.inverse_mass_matrix(q) @ d
                          for q, d in zip(result.q, result.d, strict=True)]), axis=0)


def metrics_document(scenario: PaperScenario, results: dict[str, SimulationResult],
                     metrics: dict[str, Metrics]) -> dict:
    """The content of metrics.json."""
    controllers = {}
    for name, m in metrics.items():
        entry = {"gains": scenario.gains.to_dict()}
        entry.update(m.to_dict())
        entry["paper_reported"] = PAPER_REPORTED.get(name)
        entry["observer_condition_held"] = results[name].info.get("observer_condition_held")
        controllers[name] = entry
    return {"scenario": scenario.to_dict(), "controllers": controllers}


def _pair(values, fmt="{:.2f}") -> str:
    return " / ".join(fmt.format(v) for v in values)


def _settle_cell(m: Metrics, velocity: bool) -> str:
    times = m.velocity_settling_time_s if velocity else m.settling_time_s
    ok = m.velocity_settled if velocity else m.settled
    return " / ".join(f"{t:.2f}" if s else "never" for t, s in zip(times, ok, strict=True))


def comparison_table(metrics: dict[str, Metrics]) -> str:
    """Markdown table: the paper's reported numbers and ours, side by side."""
    rows = [
        "| method | settling q [s] paper | ours | settling q̇ [s] paper | ours "
        "| chattering [N·m] paper | ours | steady RMS z1 [rad] | max abs τ [N·m] "
        "| observer RMS err / RMS d |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, m in metrics.items():
        p = PAPER_REPORTED[name]
        obs = ("—" if m.observer_relative_rms_error is None
               else _pair([100 * x for x in m.observer_relative_rms_error], "{:.1f} %"))
        rows.append(
            f"| {METHOD_NAMES[name]} | {_pair(p['settling_time_s'], '{:.1f}')} | "
            f"{_settle_cell(m, False)} | {_pair(p['velocity_settling_time_s'], '{:.1f}')} | "
            f"{_settle_cell(m, True)} | ±{_pair(p['chatter_amplitude_Nm'])} | "
            f"±{_pair(m.chatter_amplitude_Nm, '{:.3g}')} | {_pair(m.rms_error_rad, '{:.1e}')} | "
            f"{_pair(m.max_abs_torque_Nm, '{:.1f}')} | {obs} |"
        )
    return "\n".join(rows)


def _compare(ours: list[float], theirs: list[float], ok: list[bool] | None = None) -> str:
    if ok is not None and not all(ok):
        return "never settles on some joint here"
    ratio = max(o / t for o, t in zip(ours, theirs, strict=True))
    low = min(o / t for o, t in zip(ours, theirs, strict=True))
    if ratio <= 0.9:
        return "lower here"
    if low >= 1.1:
        return "higher here"
    return "about the same"


def comparison_notes(scenario: PaperScenario, metrics: dict[str, Metrics],
                     switching_margin: np.ndarray) -> list[str]:
    """One sentence per difference between the paper's numbers and ours."""
    g = scenario.gains
    lam = np.atleast_1d(g.lam)
    K = np.atleast_1d(np.asarray(g.delta) * np.asarray(g.gamma))
    notes = []
    for name, m in metrics.items():
        p = PAPER_REPORTED[name]
        label = METHOD_NAMES[name]
        pos = _compare(m.settling_time_s, p["settling_time_s"], m.settled)
        vel = _compare(m.velocity_settling_time_s, p["velocity_settling_time_s"],
                       m.velocity_settled)
        chat = _compare(m.chatter_amplitude_Nm, p["chatter_amplitude_Nm"])
        notes.append(
            f"- **{label}, position settling** ({_settle_cell(m, False)} s vs the paper's "
            f"{_pair(p['settling_time_s'], '{:.1f}')} s): {pos}. The paper does not give c1, k1, "
            f"γ or δ; ours put the sliding surface at λ = c1 + k1 = {lam[0]:g} 1/s (a 0.1 s "
            "error time constant) for all three methods, so every method settles as fast as "
            "that surface allows once it slides."
        )
        if not all(m.velocity_settled):
            why = (f"with sgn(s) at 1 kHz the velocity error chatters by about δγ·h = "
                   f"{K[0] * scenario.dt:.3g} rad/s per period, above the "
                   f"{m.velocity_tolerance_rad_s[0]:.2g} rad/s band, so q̇ never settles in "
                   "the paper's 2 % sense")
        else:
            why = "it follows from the same surface slope"
        notes.append(
            f"- **{label}, velocity settling** ({_settle_cell(m, True)} s vs "
            f"{_pair(p['velocity_settling_time_s'], '{:.1f}')} s): {vel}; {why}."
        )
        if name == "ndo_absmc":
            why = ("inside the boundary layer sat(s/ρ) is linear, so τ is smooth and what "
                   "remains is the 50 ms smoothing residual of a smooth torque")
        else:
            why = (f"τ switches by ±M·δγ every period with δγ = {K[0]:g} rad/s², which we chose "
                   f"above sup|M⁻¹d| = {_pair(switching_margin, '{:.2g}')} rad/s² so that the "
                   "conventional SMC actually slides; a ±0.1 N·m switching amplitude, as the "
                   "paper reports, would need a switching gain far below what this "
                   "disturbance requires (the paper does not give its δ or its disturbance "
                   "beyond the friction)")
        notes.append(
            f"- **{label}, chattering** (±{_pair(m.chatter_amplitude_Nm, '{:.3g}')} N·m vs "
            f"±{_pair(p['chatter_amplitude_Nm'])}): {chat}; {why}."
        )
    return notes


def comparison_markdown(scenario: PaperScenario, metrics: dict[str, Metrics],
                        switching_margin: np.ndarray) -> str:
    """The content of comparison.md."""
    lines = [
        "# absmc paper: the paper's reported numbers and ours",
        "",
        "Yang, Li & Tan (SPIE 12506, 2022), §4: 2-link arm, q_d = 0.2 sin(0.35πt), "
        f"q(0) = {tuple(scenario.q0)}, {scenario.duration:g} s at "
        f"{1 / scenario.dt:g} Hz, seed {scenario.seed}. Same gains for all three methods: "
        f"`{scenario.gains.to_dict()}`.",
        "",
        comparison_table(metrics),
        "",
        "Settling: earliest time after which |z1| (|ż1|) stays within 2 % of the reference "
        "amplitude (0.004 rad; 0.0044 rad/s); chattering: (max r − min r)/2 of τ minus its "
        "centred 50 ms moving average over the second half of the run (SPEC §6).",
        "",
        "## Differences, one by one",
        "",
        *comparison_notes(scenario, metrics, switching_margin),
        "",
        "We do not reproduce the paper's baseline numbers: its baselines are slower and "
        "chatter far less than what the same shared gains give here. The targets for the "
        "proposed method (settling ≤ 0.8 / 0.9 s, chattering ≤ 0.02 / 0.01 N·m) are the bar "
        "we report against.",
        "",
    ]
    return "\n".join(lines)


FIGURES = {
    "fig2_tracking.png": "joint angles and velocities vs the reference (paper Fig. 2)",
    "fig3_torques.png": "control torques (paper Fig. 3)",
    "fig4_observer.png": "disturbance and its NDO estimate (paper Fig. 4)",
    "errors.png": "|z1| on a log scale with the settling band",
}


def write_paper_outputs(out_dir: str | Path, scenario: PaperScenario,
                        results: dict[str, SimulationResult]) -> dict[str, Path]:
    """Write metrics.json, comparison.md, the figures and run.npz into ``out_dir``.

    metrics.json is written last, so its presence means the run's outputs are complete.

    Raises:
        OutputError: The folder cannot be written.
    """
    out = prepare_out_dir(out_dir)
    (out / "metrics.json").unlink(missing_ok=True)
    metrics = {name: compute_metrics(res) for name, res in results.items()}
    robot = Robot.paper()
    margin = max_inverse_inertia_disturbance(robot, next(iter(results.values())))
    paths = {}
    arrays = {}
    for name, res in results.items():
        arrays.update(res.arrays(prefix=f"{name}/"))
    paths["run.npz"] = write_npz(out / "run.npz", arrays)
    paths["fig2_tracking.png"] = write_atomically(out / "fig2_tracking.png",
                                         lambda p: figures.tracking_figure(results, p))
    paths["fig3_torques.png"] = write_atomically(out / "fig3_torques.png",
                                        lambda p: figures.torque_figure(results, p))
    observed = [r for r in results.values() if not np.all(np.isnan(r.d_hat))]
    if observed:
        paths["fig4_observer.png"] = write_atomically(out / "fig4_observer.png",
                                             lambda p: figures.observer_figure(observed[-1], p))
    tol = np.asarray(next(iter(metrics.values())).position_tolerance_rad)
    paths["errors.png"] = write_atomically(out / "errors.png",
                                  lambda p: figures.error_figure(results, tol, p))
    paths["comparison.md"] = write_text(out / "comparison.md",
                                        comparison_markdown(scenario, metrics, margin))
    paths["metrics.json"] = write_json(out / "metrics.json",
                                       metrics_document(scenario, results, metrics))
    return paths
