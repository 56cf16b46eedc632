"""The paper's simulation study (paper §4, docs/design.md §5): three controllers on the 2-link arm.

:func:`run_paper` runs the comparison; :func:`write_paper_outputs` writes metrics.json,
comparison.md, the figures and run.npz. A fourth run, :data:`GMO_CONTROLLER` (NDO + ABSMC
with the NDO replaced by the generalised momentum observer, docs/design.md §3), can be added
(``absmc paper --momentum-observer``); the paper has no numbers for it.

The paper's case has no safety layer; :attr:`PaperScenario.safety` adds one (``absmc paper
--torque-rate-limit ...``) in front of every controller. The arm's URDF efforts (200 N·m)
are placeholders the paper does not give, so ``absmc paper`` builds its layer without
effort saturation. A run the layer faults ends at the fault and gets no §6 metrics.

:attr:`PaperScenario.plant` runs the arm in MuJoCo (``absmc paper --plant mujoco``: the
same URDF, :class:`~absmc.track.MujocoSpec`); metrics.json and comparison.md then say so.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from absmc import figures
from absmc.controllers import (
    CONTROLLERS,
    NDOABSMC,
    Controller,
    controller_label,
    make_controller,
)
from absmc.disturbances import paper_disturbance
from absmc.gains import Gains, LawGains
from absmc.gains_file import controller_gains_pairs, gains_for
from absmc.metrics import SETTLING_FRACTION, Metrics, compute_metrics
from absmc.observers.momentum import MomentumObserver
from absmc.observers.ndo import lower_triangular_ones
from absmc.output import (
    RunFolder,
    write_json,
    write_npz,
    write_text,
    writing,
)
from absmc.references import paper_reference
from absmc.robot import Robot
from absmc.safety import Safety
from absmc.simulate import SimulationResult, simulate
from absmc.track import MujocoSpec, safety_markdown

#: The three methods of the paper's comparison, in its order.
PAPER_CONTROLLERS = ("smc", "absmc", "ndo_absmc")

#: The optional fourth run: NDO + ABSMC with the generalised momentum observer instead of
#: the NDO (not in the paper; no entry in :data:`PAPER_REPORTED`).
GMO_CONTROLLER = "ndo_absmc_gmo"

#: What the paper reports (its §4 text; docs/design.md §5), per joint.
PAPER_REPORTED = {
    "smc": {"settling_time_s": [4.8, 4.9], "velocity_settling_time_s": [3.9, 4.0],
            "chatter_amplitude_Nm": [0.15, 0.14]},
    "absmc": {"settling_time_s": [2.9, 2.5], "velocity_settling_time_s": [1.8, 1.7],
              "chatter_amplitude_Nm": [0.09, 0.07]},
    "ndo_absmc": {"settling_time_s": [0.8, 0.9], "velocity_settling_time_s": [0.8, 0.8],
                  "chatter_amplitude_Nm": [0.02, 0.01]},
}

#: The label of :data:`GMO_CONTROLLER`'s runs (the classes' own are their ``label``).
GMO_LABEL = "momentum observer + adaptive backstepping SMC"


def method_label(name: str) -> str:
    """What the tables and notes call a run: its controller's label (or ``name``)."""
    return GMO_LABEL if name == GMO_CONTROLLER else controller_label(name)


def method_labels() -> dict[str, str]:
    """The label of every registered controller and of :data:`GMO_CONTROLLER`, by name."""
    return {name: method_label(name) for name in (*CONTROLLERS, GMO_CONTROLLER)}


def __getattr__(name: str):
    if name == "METHOD_NAMES":  # the labels are the controllers' own now
        import warnings

        warnings.warn("absmc.paper.METHOD_NAMES is deprecated: each controller class has "
                      "its label (Controller.label); absmc.paper.method_label(name)",
                      DeprecationWarning, stacklevel=2)
        return method_labels()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class PaperScenario:
    """The paper's scenario (docs/design.md §5); every field can be changed for a variant.

    Attributes:
        duration: Run length [s].
        dt: Control period [s] (1 kHz).
        substeps: RK4 steps per control period (2: the run agrees with 4 substeps to
            ~1e-12 in q and τ, see tests/test_paper.py, at half the cost).
        q0: Initial configuration [rad].
        seed: Seed of the smooth random part w(t) of the disturbance.
        gains: Shared gains of the three methods (and of the momentum-observer run).
        safety: The safety layer every controller runs behind (:class:`~absmc.Safety`);
            ``None`` (the paper's case): none.
        plant: A MuJoCo plant of the arm; ``None`` (the paper's case): Pinocchio's.
        controller_gains: Per-controller gains, ``(name, gains)`` pairs (a mapping is
            taken too, kept as pairs sorted by name), e.g. from a gains file; a controller's
            entry takes precedence over ``gains`` (:meth:`law_gains`).
    """

    duration: float = 10.0
    dt: float = 1e-3
    substeps: int = 2
    q0: tuple[float, float] = (0.1, 0.1)
    seed: int = 0
    gains: Gains = field(default_factory=Gains.paper)
    safety: Safety | None = None
    plant: MujocoSpec | None = None
    controller_gains: tuple[tuple[str, LawGains], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "controller_gains", controller_gains_pairs(self.controller_gains))

    def law_gains(self, name: str, robot: Robot) -> LawGains:
        """The gains controller ``name`` runs with on ``robot``.

        Its entry of :attr:`controller_gains`, else ``gains`` when of its class, else its
        default rule; :data:`GMO_CONTROLLER` runs with ``gains``.
        """
        if name == GMO_CONTROLLER:
            return self.gains
        return gains_for(self.controller_gains, name, robot, self.gains)

    def to_dict(self) -> dict:
        """The scenario as JSON-ready facts (``safety``, ``plant`` only when not the paper's)."""
        facts = {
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
            "observer": "discrete NDO, momentum form K = (I + hL)^-1 hL (docs/design.md §3)",
        }
        if self.safety is not None:
            facts["safety"] = dataclasses.asdict(self.safety)
        if self.plant is not None:
            facts["plant"] = self.plant.describe()
            facts["plant_integration"] = f"MuJoCo's RK4, {self.substeps} substeps per period"
        return facts


def momentum_observer_gain(robot: Robot, eps: float, dt: float, samples: int = 400) -> float:
    """K_O [1/s] of the momentum-observer run: the rate of the NDO's slowest mode.

    The discrete NDO (docs/design.md §3) maps its error by (I + hL)⁻¹ per period, L = ε X M⁻¹(q):
    a mode with eigenvalue λ of L shrinks by 1/|1 + hλ| per period, i.e. at the rate
    ln|1 + hλ|/h ≈ λ. The momentum observer shrinks every joint's error by e^{−h K_O}
    per period. K_O is set to the slowest NDO rate over the paper's reference (``samples``
    poses over one period of q_d, eigenvalues of L at each),

    .. math::  K_O = \\min_{q = q_d(t)} \\min_{λ ∈ \\mathrm{eig}(εXM^{-1}(q))} \\ln|1 + hλ|/h,

    so no joint of the momentum observer converges more slowly than the NDO's slowest
    mode, and the slowest modes of the two observers match. The NDO's other modes are
    faster (on the paper arm, ε = 80: λ ≈ 21.4 and 299 1/s at q2 = 0, 21.6 and 285 1/s at
    |q2| = 0.2 rad), which gives K_O ≈ 21.2 1/s at 1 kHz.

    Args:
        robot: The arm (the paper's 2-link arm in the paper run).
        eps: The NDO's gain ε [kg·m²/s].
        dt: Control period h [s].
        samples: Reference poses sampled over one period.
    """
    ref = paper_reference()
    period = 2 * np.pi / float(np.min(ref.omega))
    X = lower_triangular_ones(robot.nv)
    rates = []
    for t in np.linspace(0.0, period, samples, endpoint=False):
        lam = np.linalg.eigvals(eps * X @ robot.inverse_mass_matrix(ref(t)[0]))
        rates.append(np.min(np.log(np.abs(1.0 + dt * lam))) / dt)
    return float(min(rates))


def scenario_momentum_gain(scenario: PaperScenario) -> float:
    """K_O [1/s] of the momentum-observer run on ``scenario`` (:func:`momentum_observer_gain`)."""
    return momentum_observer_gain(Robot.paper(), scenario.gains.eps, scenario.dt)


def paper_controller(name: str, robot: Robot, scenario: PaperScenario) -> Controller:
    """A controller of the paper run by its short name, with the scenario's gains and period.

    Args:
        name: One of :data:`PAPER_CONTROLLERS`, or :data:`GMO_CONTROLLER`: NDO + ABSMC
            with a :class:`MomentumObserver` whose K_O is :func:`scenario_momentum_gain`;
            its ``name`` is set to :data:`GMO_CONTROLLER` and its ``label`` to
            :data:`GMO_LABEL`, so that its results are labelled apart from the NDO's.
        robot: The controller's model.
        scenario: The scenario; the controller runs behind its safety layer, if any.

    Raises:
        ConfigurationError: Unknown name.
    """
    if name != GMO_CONTROLLER:
        return make_controller(name, robot, scenario.law_gains(name, robot), scenario.dt,
                               safety=scenario.safety)
    observer = MomentumObserver(scenario_momentum_gain(scenario), scenario.dt)
    ctrl = NDOABSMC(robot, scenario.gains, scenario.dt, observer=observer,
                    safety=scenario.safety)
    ctrl.name, ctrl.label = GMO_CONTROLLER, GMO_LABEL
    return ctrl


def run_paper(scenario: PaperScenario | None = None,
              controllers: tuple[str, ...] = PAPER_CONTROLLERS,
              progress: Callable[[str, float], None] | None = None
              ) -> dict[str, SimulationResult]:
    """Run each controller on the paper's scenario with :meth:`PaperScenario.law_gains`.

    Args:
        scenario: The scenario; the paper's by default.
        controllers: Short names of the controllers to run; :data:`GMO_CONTROLLER` adds
            the momentum-observer variant (:func:`paper_controller`).
        progress: Called with (controller name, fraction done).
    """
    sc = scenario or PaperScenario()
    robot = Robot.paper()
    results = {}
    for name in controllers:
        ctrl = paper_controller(name, robot, sc)
        report = None if progress is None else (lambda f, n=name: progress(n, f))
        disturbance = paper_disturbance(sc.seed, nv=robot.nv)
        plant = None if sc.plant is None else sc.plant.build(
            robot, sc.dt, disturbance=disturbance, substeps=sc.substeps, torque_limit=False,
            payload=0.0)
        results[name] = simulate(
            ctrl, paper_reference(), duration=sc.duration, disturbance=disturbance,
            q0=np.array(sc.q0), plant=plant, substeps=sc.substeps, progress=report,
        )
    return results


def paper_metrics(results: dict[str, SimulationResult]) -> dict[str, Metrics]:
    """docs/design.md §6 metrics of each run that the safety layer did not fault.

    A faulted run ended at the fault; the metrics are defined over the whole run.
    """
    return {name: compute_metrics(res) for name, res in results.items()
            if "safety_fault" not in res.info}


def max_inverse_inertia_disturbance(robot: Robot, result: SimulationResult) -> np.ndarray:
    """sup_k |M⁻¹(q_k) d_k| per joint [rad/s²]: what a switching gain must dominate."""
    return np.max(np.abs([robot.inverse_mass_matrix(q) @ d
                          for q, d in zip(result.q, result.d, strict=True)]), axis=0)


def metrics_document(scenario: PaperScenario, results: dict[str, SimulationResult],
                     metrics: dict[str, Metrics]) -> dict:
    """The content of metrics.json.

    With a safety layer, each controller's entry has ``safety`` (the layer's report) and,
    when it faulted, ``safety_fault`` (and no §6 metrics: ``metrics`` leaves it out).
    """
    controllers = {}
    robot = Robot.paper()
    for name, res in results.items():
        entry = {"gains": scenario.law_gains(name, robot).to_dict()}
        if name in metrics:
            entry.update(metrics[name].to_dict())
        entry["paper_reported"] = PAPER_REPORTED.get(name)
        entry["observer_condition_held"] = res.info.get("observer_condition_held")
        for key in ("safety", "safety_fault"):
            if key in res.info:
                entry[key] = res.info[key]
        if name == GMO_CONTROLLER:
            k_o = scenario_momentum_gain(scenario)
            entry["observer"] = {
                "type": "generalised momentum observer, exact discrete form (docs/design.md §3); "
                        "replaces the NDO, so gains.eps is not used by this run",
                "K_O_per_s": [k_o] * res.v.shape[1],
                "K_O_rule": "rate of the NDO's slowest mode along the reference: min over "
                            "q_d(t) and eig(eps X M^-1) of ln|1 + h lambda| / h",
            }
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
        p = PAPER_REPORTED.get(name)
        obs = ("—" if m.observer_relative_rms_error is None
               else _pair([100 * x for x in m.observer_relative_rms_error], "{:.1f} %"))
        if p is None:  # not in the paper
            paper_q = paper_v = paper_chat = "—"
        else:
            paper_q = _pair(p["settling_time_s"], "{:.1f}")
            paper_v = _pair(p["velocity_settling_time_s"], "{:.1f}")
            paper_chat = f"±{_pair(p['chatter_amplitude_Nm'])}"
        rows.append(
            f"| {method_label(name)} | {paper_q} | "
            f"{_settle_cell(m, False)} | {paper_v} | "
            f"{_settle_cell(m, True)} | {paper_chat} | "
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
    own = dict(scenario.controller_gains)
    notes = []
    for name, m in metrics.items():
        p = PAPER_REPORTED.get(name)
        label = method_label(name)
        if p is None:  # a run the paper does not have
            notes.append(_momentum_observer_note(scenario, metrics, name, label)
                         if name == GMO_CONTROLLER else _baseline_note(name, m, label, own))
            continue
        g = own.get(name, scenario.gains)  # a method of the paper's: a Gains
        lam = np.atleast_1d(g.lam)
        K = np.atleast_1d(np.asarray(g.delta) * np.asarray(g.gamma))
        which = "with this method's gains" if own else "for all three methods"
        pos = _compare(m.settling_time_s, p["settling_time_s"], m.settled)
        vel = _compare(m.velocity_settling_time_s, p["velocity_settling_time_s"],
                       m.velocity_settled)
        chat = _compare(m.chatter_amplitude_Nm, p["chatter_amplitude_Nm"])
        notes.append(
            f"- **{label}, position settling** ({_settle_cell(m, False)} s vs the paper's "
            f"{_pair(p['settling_time_s'], '{:.1f}')} s): {pos}. The paper does not give c1, k1, "
            f"γ or δ; ours put the sliding surface at λ = c1 + k1 = {lam[0]:g} 1/s (a "
            f"{1 / lam[0]:.3g} s error time constant) {which}, so every method settles as "
            "fast as that surface allows once it slides."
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


def _baseline_note(name: str, m: Metrics, label: str, own: dict) -> str:
    """The note on a baseline of absmc's (``--controllers``), which the paper does not have."""
    gains = "the gains file's" if name in own else "its default rule's"
    return (f"- **{label}** (`{name}`, not in the paper, so its paper columns show —): a "
            f"baseline of absmc's (docs/design.md §12) with {gains} gains; position settling "
            f"{_settle_cell(m, False)} s, velocity settling {_settle_cell(m, True)} s, "
            f"chattering ±{_pair(m.chatter_amplitude_Nm, '{:.3g}')} N·m.")


def _momentum_observer_note(scenario: PaperScenario, metrics: dict[str, Metrics], name: str,
                            label: str) -> str:
    """The note on the momentum-observer run, which the paper does not have."""
    m = metrics[name]
    text = (
        f"- **{label}** (not in the paper, so its paper columns show —): NDO + ABSMC with the "
        "NDO replaced by the generalised momentum observer (docs/design.md §3), K_O = "
        f"{scenario_momentum_gain(scenario):.3g} 1/s on both joints, the per-period rate of "
        f"the NDO's slowest mode along the reference at ε = {scenario.gains.eps:g}; position "
        f"settling {_settle_cell(m, False)} s, velocity settling {_settle_cell(m, True)} s, "
        f"chattering ±{_pair(m.chatter_amplitude_Nm, '{:.3g}')} N·m"
    )
    ndo = metrics.get("ndo_absmc")
    if ndo is not None:
        text += (f" (the NDO's: {_settle_cell(ndo, False)} s, {_settle_cell(ndo, True)} s, "
                 f"±{_pair(ndo.chatter_amplitude_Nm, '{:.3g}')} N·m)")
    if m.observer_relative_rms_error is not None:
        text += (f"; observer RMS error / RMS d "
                 f"{_pair([100 * x for x in m.observer_relative_rms_error], '{:.1f} %')}")
        if ndo is not None and ndo.observer_relative_rms_error is not None:
            text += (" (NDO: "
                     f"{_pair([100 * x for x in ndo.observer_relative_rms_error], '{:.1f} %')})")
    return text + "."


def comparison_markdown(scenario: PaperScenario, metrics: dict[str, Metrics],
                        switching_margin: np.ndarray) -> str:
    """The content of comparison.md."""
    if GMO_CONTROLLER in metrics:
        same = ("Same gains for all methods (the momentum-observer run uses K_O instead of "
                "the NDO's ε)")
    else:
        same = "Same gains for all three methods"
    if scenario.controller_gains:
        same = (f"Each method's own gains for {', '.join(dict(scenario.controller_gains))} "
                "(from a gains file; every method's are in metrics.json), for the others "
                "the shared gains")
    lines = [
        "# absmc paper: the paper's reported numbers and ours",
        "",
        "Yang, Li & Tan (SPIE 12506, 2022), §4: 2-link arm, q_d = 0.2 sin(0.35πt), "
        f"q(0) = {tuple(scenario.q0)}, {scenario.duration:g} s at "
        f"{1 / scenario.dt:g} Hz, seed {scenario.seed}. {same}: "
        f"`{scenario.gains.to_dict()}`."
        + ("" if scenario.plant is None else f" Plant: {scenario.plant.describe()}."),
        "",
        comparison_table(metrics),
        "",
        "Settling: earliest time after which |z1| (|ż1|) stays within 2 % of the reference "
        "amplitude (0.004 rad; 0.0044 rad/s); chattering: (max r − min r)/2 of τ minus its "
        "centred 50 ms moving average over the second half of the run (docs/design.md §6).",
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
    "fig4_observer_gmo.png": "disturbance and its momentum-observer estimate (with "
                             "--momentum-observer)",
}


def write_paper_outputs(out_dir: str | Path | RunFolder, scenario: PaperScenario,
                        results: dict[str, SimulationResult],
                        metrics: dict[str, Metrics] | None = None) -> dict[str, Path]:
    """Write metrics.json, comparison.md, the figures and run.npz into ``out_dir``.

    ``metrics`` are the runs' docs/design.md §6 metrics when the caller has them already.

    The files replace an earlier ``absmc paper`` run in ``out_dir`` all at once, or, if
    writing fails, not at all (:func:`~absmc.output.run_folder`); ``out_dir`` may also be
    an open :class:`~absmc.output.RunFolder`, which then gets the files.

    Returns:
        Each file's path in the output folder.

    Raises:
        OutputError: The folder cannot be written, holds files absmc did not write or
            another command's run, or another absmc run is writing it.
    """
    with writing(out_dir, "paper") as run:
        return run.final(_write_paper_files(run.path, scenario, results, metrics))


def _write_paper_files(out: Path, scenario: PaperScenario, results: dict[str, SimulationResult],
                       metrics: dict[str, Metrics] | None) -> dict[str, Path]:
    if metrics is None:
        metrics = paper_metrics(results)
    robot = Robot.paper()
    margin = max_inverse_inertia_disturbance(robot, next(iter(results.values())))
    paths = {}
    arrays = {}
    for name, res in results.items():
        arrays.update(res.arrays(prefix=f"{name}/"))
    paths["run.npz"] = write_npz(out / "run.npz", arrays)
    jobs = {"fig2_tracking.png": lambda p: figures.tracking_figure(results, p),
            "fig3_torques.png": lambda p: figures.torque_figure(results, p)}
    observed = [r for name, r in results.items()
                if name != GMO_CONTROLLER and not np.all(np.isnan(r.d_hat))]
    if observed:
        jobs["fig4_observer.png"] = lambda p: figures.observer_figure(observed[-1], p)
    if GMO_CONTROLLER in results:
        jobs["fig4_observer_gmo.png"] = lambda p: figures.observer_figure(
            results[GMO_CONTROLLER], p)
    # the metrics' settling band; the reference's when every run faulted
    tol = (np.asarray(next(iter(metrics.values())).position_tolerance_rad) if metrics
           else SETTLING_FRACTION * paper_reference().amplitude)
    jobs["errors.png"] = lambda p: figures.error_figure(results, tol, p)
    paths.update(figures.write_figures({name: (out / name, draw)
                                        for name, draw in jobs.items()}))
    comparison = comparison_markdown(scenario, metrics, margin)
    if scenario.safety is not None:
        comparison += "\n".join([*safety_markdown(scenario.safety, results), ""])
    paths["comparison.md"] = write_text(out / "comparison.md", comparison)
    paths["metrics.json"] = write_json(out / "metrics.json",
                                       metrics_document(scenario, results, metrics))
    return paths
