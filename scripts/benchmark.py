"""Benchmark one control step, one closed-loop step and a 10 s run (docs/design.md §8).

For the paper's 2-link arm, the UR5 and the 7-joint xArm7, in one process:

(a) the Pinocchio passes one ndo_absmc step needs (CRBA, Coriolis matrix, gravity), bare,
    from Python;
(b) one full step of ndo_absmc (observer and adaptive law included), smc and absmc, with
    absmc._native when it is built, and ndo_absmc on Pinocchio's bindings (ABSMC_NATIVE=0);
(c) one closed-loop simulation period (controller plus the plant's RK4 substeps);
(d) a 10 s run at 1 kHz end to end, as a real-time factor;
(b') (b)/(a) for nv = 2, 6, 7, 14 and 32 (scripts/bench_joints.py, held and moving);
(e) one trial of ``absmc montecarlo ur5`` against its compiled stepping, and a sweep of
    ``--sweep-trials`` trials on the two local workers against trials × stepping ÷ workers;
(f) the tuner's own overhead (Optuna + Dask bookkeeping) over its trials' cost, from one
    ``absmc tune ur5`` study on two warm local workers (``--tune 0`` skips it);
(g) ``absmc bench`` trials of ndo_absmc on the UR5 against their compiled stepping;

with the ratios (b)/(a) and (c)/(the plant's ABA calls, bare), the plain NumPy step of
tests/reference_impl.py when it is importable, numba's import and compile costs, and the
UR5's M, C and G from roboticstoolbox-python when it is installed. Times are medians over
many rounds after a warm-up; ratios are medians of per-round ratios, taken with both
sides timed in the same round, since the machine is noisy.

Usage::

    python scripts/benchmark.py [--json benchmark.json] [--rounds 31] [--sweep-trials 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import absmc
from absmc.compiled import bridge, pieces
from absmc.controllers.registry import gains_of
from absmc.paper import PaperScenario
from absmc.plants import PinocchioPlant
from absmc.track import TrackScenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_joints  # noqa: E402 (the script next to this one)

ROBOTS = ("paper", "ur5", "xarm7")
REPO = Path(__file__).resolve().parent.parent


def _per_call(f, number: int) -> float:
    return timeit.timeit(f, number=number) / number * 1e6


def timed(f, rounds: int, number: int = 2000) -> float:
    """Median µs per call of ``f`` over ``rounds`` rounds, after a warm-up."""
    for _ in range(number // 2):
        f()
    return float(np.median([_per_call(f, number) for _ in range(rounds)]))


def paired(f_ref, f, rounds: int, number: int = 2000) -> tuple[float, float]:
    """(median µs of ``f``, median per-round ratio f / f_ref), both timed in each round."""
    _, this, ratio = bench_joints.paired(f_ref, f, rounds, number)
    return this, ratio


def _case(name: str):
    """Robot, gains, reference, a state and a reference sample near it."""
    robot = absmc.load_robot(name)
    if name == "paper":
        gains, reference = absmc.Gains.paper(), absmc.paper_reference()
    else:
        center = robot.q_home
        reference = absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi,
                                            center=center)
        gains = absmc.Gains.for_robot(robot)  # docs/design.md §7's default rule
    rng = np.random.default_rng(0)
    q_d, v_d, a_d = reference(0.3)
    q = q_d + rng.uniform(-0.05, 0.05, robot.nq)
    v = v_d + rng.uniform(-0.1, 0.1, robot.nv)
    return robot, gains, reference, (q, v, q_d, v_d, a_d)


def _plain_step(name, robot, gains, sample):
    """The plain NumPy step of tests/reference_impl.py, or ``None`` outside a checkout."""
    sys.path.insert(0, str(REPO / "tests"))
    try:
        import reference_impl

        ctrl = reference_impl.make(name, robot, gains_of(name, robot, gains), 1e-3)
    except ImportError:
        return None
    finally:
        sys.path.pop(0)
    ctrl.reset()
    return lambda: ctrl(*sample)


def _nothing(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
    return 0


def step_parts(robot, gains, sample, reference_calls, rounds: int) -> dict:
    """Where the compiled ndo_absmc step's time goes, as multiples of (a), same rounds.

    The extension's ``Step.run`` with the real stages, and with three stages that do nothing
    (Pinocchio's passes compiled, plus the call); the rest of (b) is Python.
    """
    import numba as nb

    ctrl = absmc.make_controller("ndo_absmc", robot, gains)
    ctrl.reset(sample[0], sample[1])
    model = robot.native_model()
    if model is None:
        return {}
    full = bridge.step(model, robot.is_vector_space, ctrl.state).run
    noop = nb.cfunc(pieces.RAW_SIG)(_nothing).address
    frame = ctrl.state.frame
    passes = bridge._native.Step(model, robot.is_vector_space, frame.z1, frame.args,
                                 {name: (noop, frame.args) for name in ("start", "law", "commit")},
                                 2).run
    _, run = paired(reference_calls, lambda: full(*sample), rounds)
    _, call = paired(reference_calls, lambda: passes(*sample), rounds)
    return {"compiled_run_over_a": run, "compiled_passes_and_call_over_a": call,
            "kernel_work_over_a": run - call}


def safety_cost(robot, gains, sample, rounds: int) -> float:
    """What the safety layer adds to one ndo_absmc step [µs]: median of paired differences.

    The layer with every part on (saturation, a 1000 N·m/s rate limit, a 0.05 rad position
    guard, the URDF's velocity guard); the sample is inside every limit, as in a normal run.
    """
    plain = absmc.make_controller("ndo_absmc", robot, gains)
    safe = absmc.make_controller("ndo_absmc", robot, gains, safety=absmc.Safety(
        torque_rate_limit=1000.0, position_margin=0.05, velocity_limit=True))
    for c in (plain, safe):
        c.reset(sample[0], sample[1])
    number = 2000
    for _ in range(number // 2):
        plain(*sample)
        safe(*sample)
    diffs = [_per_call(lambda: safe(*sample), number) - _per_call(lambda: plain(*sample), number)
             for _ in range(rounds)]
    return float(np.median(diffs))


def _bindings_controller(robot, gains):
    """ndo_absmc on Pinocchio's Python bindings (the path without absmc._native)."""
    previous = os.environ.get("ABSMC_NATIVE")
    os.environ["ABSMC_NATIVE"] = "0"
    try:
        bindings = robot.copy()
        assert bindings.native_model() is None  # decided now, for this robot copy
    finally:  # the caller's setting back (ABSMC_NATIVE=0 benchmarks the bindings throughout)
        if previous is None:
            del os.environ["ABSMC_NATIVE"]
        else:
            os.environ["ABSMC_NATIVE"] = previous
    return absmc.make_controller("ndo_absmc", bindings, gains)


def bench_robot(name: str, rounds: int) -> dict:
    """Every number of the benchmark for one robot.

    ``b_<controller>_over_a``: its step against the Pinocchio calls it needs, (a) (the three
    passes), with the three regressor passes for ``slotine_li``.
    """
    robot, gains, reference, sample = _case(name)
    q, v = sample[0], sample[1]
    m, d = robot.model, robot.data
    tau = np.zeros(robot.nv)

    def pinocchio_calls():
        pin.crba(m, d, q)
        pin.computeCoriolisMatrix(m, d, q, v)
        pin.computeGeneralizedGravity(m, d, q)

    out = {"robot": name, "nq": robot.nq, "nv": robot.nv}
    out["a_pinocchio_us"] = timed(pinocchio_calls, rounds)
    out["aba_us"] = timed(lambda: pin.aba(m, d, q, v, tau), rounds)
    out["compiled"] = robot.native_model() is not None
    zero = np.zeros(robot.nv)

    def with_regressor():  # what slotine_li needs besides: three regressor passes (§12.9)
        pinocchio_calls()
        for w, a in ((zero, v), (2 * v, zero), (zero, zero)):
            pin.computeJointTorqueRegressor(m, d, q, w, a)

    needs = {"slotine_li": with_regressor}
    for ctrl_name in absmc.CONTROLLERS:
        ctrl = absmc.make_controller(ctrl_name, robot, gains)
        ctrl.reset(q, v)
        t, ratio = paired(needs.get(ctrl_name, pinocchio_calls), lambda c=ctrl: c(*sample),
                          rounds)
        out[f"b_{ctrl_name}_us"], out[f"b_{ctrl_name}_over_a"] = t, ratio
    out["safety_added_us"] = safety_cost(robot, gains, sample, rounds)
    bindings = _bindings_controller(robot, gains)
    bindings.reset(q, v)
    out["b_bindings_ndo_absmc_us"], out["b_bindings_ndo_absmc_over_a"] = paired(
        pinocchio_calls, lambda: bindings(*sample), rounds)
    for ctrl_name in absmc.CONTROLLERS:
        plain = _plain_step(ctrl_name, robot, gains, sample)
        if plain is not None:
            out[f"plain_{ctrl_name}_us"] = timed(plain, max(5, rounds // 3), number=500)
    out.update(step_parts(robot, gains, sample, pinocchio_calls, rounds))
    settings = {"lean": (None, 1)}
    # the paper's disturbance; on other arms scaled by M_ii(home) / 3 kg m² as absmc track does
    scale = 1.0 if name == "paper" else np.diag(robot.mass_matrix(robot.q_home)) / 3.0
    substeps = PaperScenario().substeps if name == "paper" else TrackScenario().substeps
    settings["paper pattern"] = (absmc.paper_disturbance(0, robot.nv, scale=scale), substeps)
    q_d, v_d, a_d = sample[2:]
    for label, (disturbance, substeps) in settings.items():
        ctrl = absmc.make_controller("ndo_absmc", robot, gains)
        ctrl.reset(q, v)
        plant = PinocchioPlant(robot.copy(), 1e-3, disturbance=disturbance, substeps=substeps)
        plant.reset(q, v)

        def period(c=ctrl, plant=plant, disturbed=disturbance is not None):
            # what absmc.simulate does in one period: τ from the plant's state, then the
            # plant's RK4 substeps (the reference sample held, so the loop stays near it)
            tau = c(plant.q, plant.v, q_d, v_d, a_d)
            if disturbed:
                plant.disturbance  # noqa: B018 (evaluated once per sample, as simulate does)
            plant.advance(tau)

        plant_aba = 4 * substeps * out["aba_us"]
        key = label.replace(" ", "_")
        out[f"c_{key}_us"] = timed(period, rounds, number=300)
        out[f"c_{key}_over_plant_aba"] = out[f"c_{key}_us"] / plant_aba
        runs = []
        for _ in range(3):
            ctrl = absmc.make_controller("ndo_absmc", robot, gains)
            t0 = time.perf_counter()
            absmc.simulate(ctrl, reference, duration=10.0, disturbance=disturbance,
                           substeps=substeps, q0=sample[0])
            runs.append(time.perf_counter() - t0)
        out[f"d_{key}_s"] = float(np.median(runs))
        out[f"d_{key}_real_time_factor"] = 10.0 / out[f"d_{key}_s"]
        out[f"{key}_substeps"] = substeps
    return out


def _paired_runs(run, bare, rounds: int) -> tuple[float, float, float]:
    """Medians of ``run()`` and ``bare()`` [s] and of their per-round ratio.

    Both are timed in each of ``rounds`` rounds (at most 5).
    """
    runs, bares = [], []
    for _ in range(min(rounds, 5)):
        t0 = time.perf_counter()
        run()
        t1 = time.perf_counter()
        bare()
        t2 = time.perf_counter()
        runs.append(t1 - t0)
        bares.append(t2 - t1)
    return (float(np.median(runs)), float(np.median(bares)),
            float(np.median(np.array(runs) / np.array(bares))))


def mujoco_ur5(rounds: int) -> dict:
    """A 10 s UR5 run of ndo_absmc on the MuJoCo plant against MuJoCo's own stepping [s].

    The run is ``absmc.simulate`` on a plant built once (simulate resets it: the
    disturbance's sampling, the loop, the records and the lumped-disturbance estimate are
    timed; MuJoCo's compilation of the URDF, paid once per plant, is timed apart as
    ``build_s``). The bare side makes the same ``mj_step`` calls (substeps per period, from
    the same model) with nothing else. Both are timed in each of ``rounds`` rounds (at most
    5), and the ratio is the median of the per-round ratios. The track scenario's
    disturbance, 2 substeps, RK4. ``loop`` says whether the compiled loop ran
    (absmc/plants/mujoco_loop.py).
    """
    try:
        import mujoco
    except ImportError:
        return {"skipped": "mujoco is not installed (pip install 'absmc[mujoco]')"}
    from absmc.plants import mujoco_loop
    from absmc.plants.mujoco import MujocoPlant
    from absmc.track import track_setup

    robot = absmc.load_robot("ur5")
    setup = track_setup(robot, 0, 10.0)
    substeps = TrackScenario().substeps

    def plant():
        return MujocoPlant.from_robot(robot, 1e-3, disturbance=setup.disturbance,
                                      substeps=substeps)

    t0 = time.perf_counter()
    run_plant = plant()
    build = time.perf_counter() - t0

    def run():
        absmc.simulate(absmc.NDOABSMC(robot), setup.reference, duration=10.0,
                       q0=setup.q0, plant=run_plant)

    bare_plant = plant()
    model, data = bare_plant.model, bare_plant.data

    def bare():
        mujoco.mj_resetData(model, data)
        for _ in range(10000):
            mujoco.mj_step(model, data, substeps)

    run()
    bare()
    ctrl = absmc.NDOABSMC(robot)
    ctrl.reset(setup.q0, np.zeros(robot.nv))
    run_plant.reset(setup.q0, np.zeros(robot.nv))
    why_not = mujoco_loop.why_not(run_plant, ctrl)
    run_s, bare_s, ratio = _paired_runs(run, bare, rounds)
    return {"run_s": run_s, "bare_mj_step_s": bare_s, "run_over_bare": ratio, "build_s": build,
            "substeps": substeps, "loop": "compiled" if not why_not else f"python ({why_not})"}


def pinocchio_ur5(rounds: int) -> dict:
    """A 10 s UR5 run of ndo_absmc on the Pinocchio plant against its compiled parts, bare [s].

    The run: ``absmc.simulate`` on a :class:`PinocchioPlant` with the track scenario's
    disturbance and substeps (its compiled loop, absmc/plants/pinocchio_loop.py, when it
    applies: ``loop`` says). The bare side makes the calls the run is made of, from a
    Python loop and nothing else: the controller's native step (``native_step.run``) and
    the plant's native RK4 step (``absmc._native.Plant.step``) ``substeps`` times per
    period, on the same reference samples. Both are timed in each of ``rounds`` rounds (at
    most 5); the ratio is the median of the per-round ratios (issue 22: at most 1.3).
    """
    from absmc.plants import pinocchio_loop
    from absmc.track import track_setup

    robot = absmc.load_robot("ur5")
    setup = track_setup(robot, 0, 10.0)
    substeps, n = TrackScenario().substeps, 10000
    q_d, v_d, a_d = setup.reference.sample(1e-3 * np.arange(n + 1), robot.nq, robot.nv)

    def started():
        ctrl = absmc.NDOABSMC(robot)
        plant = PinocchioPlant(robot, 1e-3, disturbance=setup.disturbance, substeps=substeps)
        plant.reset(setup.q0, np.zeros(robot.nv), periods=n)
        ctrl.reset(setup.q0, np.zeros(robot.nv))
        return ctrl, plant

    def run():
        ctrl, plant = started()
        absmc.simulate(ctrl, setup.reference, duration=10.0, q0=setup.q0, plant=plant)

    def bare():
        ctrl, plant = started()
        step, rk4 = ctrl.native_step.run, plant._native.plant.step
        (q, v), tau = plant._native.out, ctrl.state.tau
        k, hs = plant._forcing.viscous, 1e-3 / substeps
        for i in range(n):
            step(q, v, q_d[i], v_d[i], a_d[i])
            for _ in range(substeps):
                rk4(q, v, tau, hs, None, None, k)

    ctrl, plant = started()
    why_not = pinocchio_loop.why_not(plant, ctrl)
    if plant._native is None or ctrl.native_step is None:
        return {"skipped": f"absmc._native is not in use ({why_not})"}
    run()
    bare()
    run_s, bare_s, ratio = _paired_runs(run, bare, rounds)
    return {"run_s": run_s, "bare_steps_s": bare_s, "run_over_bare": ratio, "substeps": substeps,
            "loop": "compiled" if not why_not else f"python ({why_not})"}


def _trial_stepping(config, trial: int) -> float:
    """Trial ``trial``'s compiled stepping [s]: its periods as a loop of the compiled calls.

    Each controller of the trial on the trial's plant (mass error, disturbance, substeps,
    torque limits, safety layer as :func:`absmc.montecarlo.run_trial` has them), the loop
    calling only ``ctrl(q, q̇, q_d, q̇_d, q̈_d)`` and ``plant.advance(τ)``: no sensor noise,
    no recording, no metrics.
    """
    from absmc.montecarlo import _robot
    from absmc.track import plant_robot, track_setup

    robot = _robot(config)
    seed = config.seed + trial
    scenario = TrackScenario(duration=config.duration, dt=config.dt, seed=seed,
                             mass_error=config.mass_error)
    setup = track_setup(robot, seed, config.duration)
    plant_model = plant_robot(robot, scenario)
    n = int(round(config.duration / config.dt))
    q_d, v_d, a_d = setup.reference.sample(config.dt * np.arange(n + 1), robot.nq, robot.nv)
    gains = absmc.Gains.for_robot(robot)
    total = 0.0
    for name in config.controllers:
        ctrl = absmc.make_controller(name, robot, gains, config.dt, safety=scenario.safety)
        plant = PinocchioPlant(plant_model, config.dt, disturbance=setup.disturbance,
                               substeps=scenario.substeps, torque_limit=scenario.torque_limit)
        ctrl.reset(setup.q0, np.zeros(robot.nv))
        plant.reset(setup.q0, np.zeros(robot.nv), periods=n)
        t0 = time.perf_counter()
        for k in range(n):
            plant.advance(ctrl(plant.q, plant.v, q_d[k], v_d[k], a_d[k]))
        total += time.perf_counter() - t0
    return total


def montecarlo_trial(rounds: int) -> dict:
    """One trial of ``absmc montecarlo ur5`` against its compiled stepping, same round [s].

    The trial (:func:`absmc.montecarlo.run_trial`: set-up, sensor noise, the seeded
    disturbance, recording, the lumped disturbance, metrics; two controllers × 5 s) and
    :func:`_trial_stepping` of the same draw are timed one after the other in each of
    ``rounds`` rounds (at least 3, at most 9); the ratio is the median of per-round ratios.
    """
    from absmc.montecarlo import MonteCarloConfig, run_trial

    config = MonteCarloConfig(robot="ur5")
    run_trial(config, 0)  # warm-up: robot, kernels
    _trial_stepping(config, 0)
    trials, steps = [], []
    for i in range(min(max(rounds, 3), 9)):
        t0 = time.perf_counter()
        run_trial(config, i)
        trials.append(time.perf_counter() - t0)
        steps.append(_trial_stepping(config, i))
    return {"trial_s": float(np.median(trials)), "stepping_s": float(np.median(steps)),
            "trial_over_stepping": float(np.median(np.array(trials) / np.array(steps))),
            "periods": 2 * int(round(config.duration / config.dt))}


def _cell_stepping(cell) -> float:
    """An ``absmc bench`` cell's compiled stepping [s]: its periods as a loop of the compiled calls.

    The cell's controller behind its scenario's safety layer, on the cell's plant as the
    bench builds it (:func:`absmc.bench.trial.prepared`: payload, mass error, friction,
    the MuJoCo plant's mismatch), the loop calling only ``ctrl(q, q̇, q_d, q̇_d, q̈_d)`` and
    ``plant.advance(τ)``: no sensor model, no recording, no metrics.
    """
    from absmc.bench.trial import prepared
    from absmc.cluster import worker_robot

    robot = worker_robot(cell.robot)
    scenario, setup, plant = prepared(cell, robot)
    if not isinstance(plant, absmc.plants.Plant):
        plant = PinocchioPlant(plant or robot.copy(), cell.dt, disturbance=setup.disturbance,
                               substeps=scenario.substeps, torque_limit=scenario.torque_limit)
    n = int(round(cell.duration / cell.dt))
    q_d, v_d, a_d = setup.reference.sample(cell.dt * np.arange(n + 1), robot.nq, robot.nv)
    ctrl = absmc.make_controller(cell.controller, robot, cell.gains, cell.dt,
                                 safety=scenario.safety)
    ctrl.reset(setup.q0, np.zeros(robot.nv))
    plant.reset(setup.q0, np.zeros(robot.nv), periods=n)
    t0 = time.perf_counter()
    for k in range(n):
        plant.advance(ctrl(plant.q, plant.v, q_d[k], v_d[k], a_d[k]))
    return time.perf_counter() - t0


def bench_trial(rounds: int, duration: float | None = None) -> dict:
    """``absmc bench`` trials of ndo_absmc on the UR5 against their compiled stepping [s].

    Per case (plant, scenario): the trial (:func:`absmc.bench.trial.run_cell`: set-up, the
    plant, simulate with its recording, the metrics, J) and :func:`_cell_stepping` of the
    same cell timed one after the other in each of ``rounds`` rounds (3 to 9), seeds 0, 1,
    …; the ratio is the median of per-round ratios. noise_delay's trial has a sensor
    model (noise, a period's delay), which the compiled loop measures as simulate's Python
    loop does (absmc.sensors.SensorStream); its stepping has none.
    """
    import warnings

    from absmc.bench.grid import DEFAULT_DURATION, make_grid
    from absmc.bench.run import checked_cells
    from absmc.bench.trial import run_cell

    warnings.simplefilter("ignore")
    out = {}
    for plant, scenario in (("pinocchio", "nominal"), ("mujoco", "nominal"),
                            ("pinocchio", "rate_limited"), ("pinocchio", "noise_delay")):
        n = min(max(rounds, 3), 9)
        grid = make_grid(["ndo_absmc"], ["ur5"], [plant], [scenario], seeds=n + 1,
                         duration=duration or DEFAULT_DURATION)
        cells = [c for c, _ in checked_cells(grid)]
        run_cell(cells[-1])  # warm-up: robot, kernels
        _cell_stepping(cells[-1])
        trials, steps = [], []
        for cell in cells[:n]:
            t0 = time.perf_counter()
            run_cell(cell)
            trials.append(time.perf_counter() - t0)
            steps.append(_cell_stepping(cell))
        out[f"{plant}_{scenario}"] = {
            "trial_s": float(np.median(trials)), "stepping_s": float(np.median(steps)),
            "trial_over_stepping": float(np.median(np.array(trials) / np.array(steps)))}
    out["duration_s"] = grid.duration
    return out


def montecarlo_sweep(trials: int, stepping_s: float, workers: int = 2) -> dict:
    """``absmc montecarlo ur5 -n trials`` on a local cluster of ``workers`` against its floor.

    The floor is trials × one trial's compiled stepping ÷ workers (``stepping_s`` from
    :func:`montecarlo_trial`); the sweep's time runs from the call to the last trial's row,
    cluster start and each worker's warm-up included. Where the CPU went: this process's
    (the client, and the local cluster's scheduler and nannies), the worker processes'
    (reaped when the cluster closes), and the machine's load average over the last minute
    before and after (other work on the machine slows the sweep too).
    """
    import resource

    from absmc.montecarlo import MonteCarloConfig, run_sweep

    config = MonteCarloConfig(robot="ur5", trials=trials)

    def cpu(who):
        usage = resource.getrusage(who)
        return usage.ru_utime + usage.ru_stime

    load_before = os.getloadavg()[0]
    own, children = cpu(resource.RUSAGE_SELF), cpu(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rows = run_sweep(config, workers=workers)
    wall = time.perf_counter() - t0
    own, children = cpu(resource.RUSAGE_SELF) - own, cpu(resource.RUSAGE_CHILDREN) - children
    assert len(rows) == trials * len(config.controllers)
    floor = trials * stepping_s / workers
    return {"trials": trials, "workers": workers, "sweep_s": wall, "floor_s": floor,
            "sweep_over_floor": wall / floor, "trials_per_s_per_core": trials / wall / workers,
            "client_process_cpu_s": own, "worker_processes_cpu_s": children,
            "load_average_before_after": [load_before, os.getloadavg()[0]]}


def tune_overhead(budget: int = 16, trials: int = 4, workers: int = 2) -> dict:
    """The tuner's own cost (Optuna + Dask bookkeeping) against its trials' (docs/design.md §13.3).

    ``absmc tune ur5 --controller ndo_absmc`` of ``budget`` candidates × ``trials`` 3 s
    trials on a local cluster of ``workers`` warmed by a first, tiny tune (worker start and
    warm-up are not the tuner's). From the study's times (:class:`absmc.tune.study.
    StudyTimes`): its wall time against the trials' own run time summed over the workers ÷
    workers (the floor: every worker busy with a trial all along); the overhead is the
    excess, split into the client's time in Optuna (sampler, SQLite record) and the rest
    (Dask: scheduling, transfers, each batch's last trials running alone).
    """
    import tempfile

    from absmc.cluster import local_cluster

    cluster = local_cluster()
    try:
        cluster.scale(workers)
        with tempfile.TemporaryDirectory() as tmp:
            absmc.tune("ur5", "ndo_absmc", budget=1, trials=workers, out=Path(tmp) / "warm",
                       scheduler=cluster.scheduler_address)
            result = absmc.tune("ur5", "ndo_absmc", budget=budget, trials=trials,
                                out=Path(tmp) / "tune", scheduler=cluster.scheduler_address)
    finally:
        cluster.close()
    t = result.times
    floor = t.trials / workers
    return {"budget": budget, "trials": trials, "workers": workers,
            "study_s": t.sampler + t.cluster, "trials_s": t.trials, "floor_s": floor,
            "optuna_over_trials": t.sampler / floor,
            "dask_over_trials": (t.cluster - floor) / floor,
            "overhead_over_trials": (t.sampler + t.cluster - floor) / floor}


def startup_costs() -> dict:
    """``import absmc``, and a first controller's first step, numba's cache warm and cold [s]."""
    code = ("import time; t0 = time.perf_counter(); import absmc; t1 = time.perf_counter(); "
            "c = absmc.NDOABSMC(absmc.load_robot('paper')); c.reset([0.1, 0.1]); "
            "c([0.1, 0.1], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]); "
            "t2 = time.perf_counter(); print(t1 - t0, t2 - t1)")

    def run(env=None):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, check=True)
        return [float(x) for x in res.stdout.split()]

    warm = [run() for _ in range(3)]
    with tempfile.TemporaryDirectory() as cache:
        cold = run({**os.environ, "NUMBA_CACHE_DIR": cache})
    return {"import_absmc_s": float(np.median([w[0] for w in warm])),
            "first_step_warm_cache_s": float(np.median([w[1] for w in warm])),
            "first_step_cold_cache_s": cold[1]}


def rtb_ur5(rounds: int) -> dict:
    """The UR5's M, C, G from roboticstoolbox-python [µs], or a note why not."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return {"skipped": "roboticstoolbox-python is not installed "
                           "(pip install roboticstoolbox-python)"}
    ur5 = rtb.models.DH.UR5()
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    few = max(3, rounds // 6)
    return {"model": "roboticstoolbox models.DH.UR5",
            "inertia_us": timed(lambda: ur5.inertia(q), few, number=20),
            "coriolis_us": timed(lambda: ur5.coriolis(q, v), few, number=5),
            "gravload_us": timed(lambda: ur5.gravload(q), few, number=20)}


def table(results: list[dict]) -> str:
    """The README's Markdown table."""
    rows = ["| robot | (a) Pinocchio [µs] | (b) ndo_absmc [µs] | (b)/(a) | smc, absmc [µs] "
            "| (b)/(a) on the bindings | plain ndo_absmc [µs] | (c) lean / pattern [µs] "
            "| (c)/plant ABA | (d) 10 s run, real-time factor |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        plain = r.get("plain_ndo_absmc_us")
        rows.append(
            f"| {r['robot']} ({r['nv']} joints) | {r['a_pinocchio_us']:.1f} "
            f"| {r['b_ndo_absmc_us']:.1f} | {r['b_ndo_absmc_over_a']:.2f} "
            f"| {r['b_smc_us']:.1f}, {r['b_absmc_us']:.1f} "
            f"| {r['b_bindings_ndo_absmc_over_a']:.2f} "
            f"| {'—' if plain is None else f'{plain:.0f}'} "
            f"| {r['c_lean_us']:.1f} / {r['c_paper_pattern_us']:.0f} "
            f"| {r['c_lean_over_plant_aba']:.2f} / {r['c_paper_pattern_over_plant_aba']:.2f} "
            f"| {r['d_lean_real_time_factor']:.0f}× "
            f"/ {r['d_paper_pattern_real_time_factor']:.1f}× |")
    return "\n".join(rows)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default="benchmark.json", help="where to write the numbers")
    parser.add_argument("--rounds", type=int, default=31, help="timing rounds per number")
    parser.add_argument("--sweep-trials", type=int, default=1000,
                        help="trials of the timed absmc montecarlo ur5 sweep (0: none)")
    parser.add_argument("--tune", type=int, default=1,
                        help="1: time the tuner's overhead (absmc tune ur5); 0: do not")
    args = parser.parse_args(argv)
    results = []
    for name in ROBOTS:
        results.append(bench_robot(name, args.rounds))
        print(json.dumps(results[-1], indent=1), flush=True)
    mj = mujoco_ur5(args.rounds)
    print(f"mujoco: {json.dumps(mj)}", flush=True)
    pl = pinocchio_ur5(args.rounds)
    print(f"pinocchio loop: {json.dumps(pl)}", flush=True)
    print("the ndo_absmc step by number of joints (scripts/bench_joints.py):", flush=True)
    joints = bench_joints.main(["--rounds", str(args.rounds)])
    mc = montecarlo_trial(args.rounds)
    if args.sweep_trials:
        mc["sweep"] = montecarlo_sweep(args.sweep_trials, mc["stepping_s"])
    print(f"montecarlo: {json.dumps(mc)}", flush=True)
    bt = bench_trial(args.rounds)
    print(f"bench: {json.dumps(bt)}", flush=True)
    tune = tune_overhead() if args.tune else None
    startup = startup_costs()
    rtb = rtb_ur5(args.rounds)
    doc = {"pinocchio": pin.__version__, "python": sys.version.split()[0],
           "robots": results, "startup": startup, "roboticstoolbox_ur5": rtb,
           "mujoco_ur5": mj, "pinocchio_ur5": pl, "montecarlo_ur5": mc, "joints": joints,
           "tune_ur5": tune, "bench_trial_ur5": bt}
    Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    print()
    print(table(results))
    print()
    print("lean: no disturbance, RK4 with 1 substep; pattern: the paper's disturbance with "
          f"{PaperScenario().substeps} substeps on the paper arm and {TrackScenario().substeps} "
          "on the others (as absmc paper / absmc track).")
    for r in results:
        if not r["compiled"]:
            print(f"{r['robot']}: absmc._native is not in use; (b) is the bindings path")
            continue
        rest = r["b_ndo_absmc_over_a"] - r["compiled_run_over_a"]
        print(f"{r['robot']}: the safety layer adds {r['safety_added_us']:.2f} µs per step")
        print(f"{r['robot']}: (b) = {r['b_ndo_absmc_over_a']:.2f} (a): Pinocchio's passes "
              f"compiled with the extension's call {r['compiled_passes_and_call_over_a']:.2f}, "
              f"kernel work {r['kernel_work_over_a']:.2f}, Python call and τ's copy {rest:.2f}; "
              f"without the extension (b) = {r['b_bindings_ndo_absmc_over_a']:.2f} (a)")
    if "skipped" in mj:
        print(f"MuJoCo plant: skipped ({mj['skipped']})")
    else:
        print(f"MuJoCo plant, 10 s UR5 run of ndo_absmc: {mj['run_s']:.2f} s, "
              f"{mj['run_over_bare']:.2f} × the same mj_step calls bare "
              f"({mj['bare_mj_step_s']:.2f} s)")
    if "skipped" in pl:
        print(f"Pinocchio plant loop: skipped ({pl['skipped']})")
    else:
        print(f"Pinocchio plant, 10 s UR5 run of ndo_absmc ({pl['loop']} loop): "
              f"{pl['run_s']:.2f} s, {pl['run_over_bare']:.2f} × its native control steps and "
              f"{pl['substeps']} native RK4 steps per period, bare ({pl['bare_steps_s']:.2f} s)")
    print(f"Monte Carlo trial (ur5, 2 controllers × 5 s): {mc['trial_s']:.2f} s, "
          f"{mc['trial_over_stepping']:.2f} × its compiled stepping ({mc['stepping_s']:.2f} s: "
          "the same periods as a loop of ctrl(...) and plant.advance(τ) alone)")
    for case, b in bt.items():
        if isinstance(b, dict):
            print(f"absmc bench trial (ndo_absmc, ur5, {case}, {bt['duration_s']:g} s): "
                  f"{b['trial_s']:.3f} s, {b['trial_over_stepping']:.2f} × its compiled "
                  f"stepping ({b['stepping_s']:.3f} s)")
    if "sweep" in mc:
        sw = mc["sweep"]
        print(f"absmc montecarlo ur5 -n {sw['trials']} on {sw['workers']} local workers: "
              f"{sw['sweep_s']:.0f} s, {sw['sweep_over_floor']:.2f} × the floor "
              f"({sw['floor_s']:.0f} s = trials × stepping ÷ workers), "
              f"{sw['trials_per_s_per_core']:.2f} trials/s per core")
    if tune is not None:
        print(f"absmc tune ur5 ({tune['budget']} candidates × {tune['trials']} trials, "
              f"{tune['workers']} local workers): the tuner's overhead "
              f"{100 * tune['overhead_over_trials']:.1f} % of its trials' cost (Optuna "
              f"{100 * tune['optuna_over_trials']:.1f} %, Dask and batching "
              f"{100 * tune['dask_over_trials']:.1f} %; study {tune['study_s']:.1f} s, "
              f"trials {tune['trials_s']:.1f} s ÷ {tune['workers']} workers)")
    print(f"startup [s]: {json.dumps(startup)}")
    if "skipped" in rtb:
        print(f"roboticstoolbox-python: skipped ({rtb['skipped']})")
    else:
        print(f"roboticstoolbox-python UR5 [µs]: M {rtb['inertia_us']:.0f}, "
              f"C {rtb['coriolis_us']:.0f}, G {rtb['gravload_us']:.0f}")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
