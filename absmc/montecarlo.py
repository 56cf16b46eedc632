"""Monte Carlo robustness sweeps: N seeded trials of model error, noise and disturbance.

Each trial i draws, from seed ``seed + i``: the plant's body masses and inertias within
±``mass_error`` (:meth:`Robot.perturbed`), the sensor noise (:class:`Sensor`) and the
random part of the disturbance (:func:`absmc.track.track_setup`), then runs every
controller on the same draw. Trials run on a Dask distributed cluster: a
``LocalCluster`` of worker processes on this machine by default, or the scheduler at
``tcp://HOST:PORT`` — the same code path either way. A URDF path is sent to the workers
as an absolute path: they read the file (and its meshes) there, so a remote worker needs
it at the same place, e.g. on a shared filesystem.

A worker pays its warm-up (imports, the robot's URDF, the numba kernels loaded from their
cache) once, at its first trial: the robot is cached in the worker process and numba
keeps what it compiled or loaded there. A worker that dies mid-sweep loses no trial: Dask
reruns its trials elsewhere, and the sweep counts them (:attr:`Sweep.retried`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

# The cluster's code is absmc.cluster's, shared with absmc tune; its names stay here too
# (montecarlo.LOCAL_WORKER_CONFIG, NO_WORKER_TIMEOUT_S, _local_cluster, _rows, ...).
from absmc.cluster import (  # noqa: F401
    CONNECT_TIMEOUT_S,
    LOCAL_WORKER_CONFIG,
    NO_WORKER_TIMEOUT_S,
    POLL_S,
    STARTED_TOPIC,
    ClusterError,
    connected,
    run_tasks,
    scheduler_address,
    worker_robot,
)
from absmc.cluster import _loaded_robot as _loaded_robot  # noqa: F401
from absmc.cluster import client_of as _client  # noqa: F401
from absmc.cluster import is_path as _is_path
from absmc.cluster import local_cluster as _local_cluster  # noqa: F401
from absmc.cluster import quiet_dask as _quiet_dask  # noqa: F401
from absmc.cluster import task_result as _rows  # noqa: F401
from absmc.errors import AbsmcError, ConfigurationError
from absmc.gains import LawGains
from absmc.gains_file import controller_gains_pairs
from absmc.output import RunFolder, write_atomically, write_json, write_text, writing

#: Per-trial numbers (worst joint) kept in the table.
METRICS = ("rms_error_rad", "settling_time_s", "chatter_amplitude_Nm", "max_abs_torque_Nm")
PERCENTILES = (50, 95, 100)


@dataclass(frozen=True)
class MonteCarloConfig:
    """One sweep.

    Attributes:
        robot: ``"paper"``, an example-robot-data name or a URDF path.
        trials: Number of trials N.
        seed: Seed of trial 0; trial i uses ``seed + i``.
        duration: Run length of each trial [s].
        dt: Control period [s].
        mass_error: Spread X of the plant's mass/inertia factors, in [0, 1).
        q_noise_std: Position noise std [rad].
        v_noise_std: Velocity noise std [rad/s].
        controllers: Short names of the controllers each trial runs.
        joints: The joints to control (``load_robot``'s ``joints``: ``"default"``, ``"all"``
            or a tuple of names); the others are locked.
        mount_fixed: Fix a floating-base example-robot-data robot to the world.
        controller_gains: Per-controller gains, ``(name, gains)`` pairs (a mapping is taken
            too, kept as pairs sorted by name), e.g. from :func:`absmc.read_gains_file` on
            the sweep's robot; each trial runs a controller with its entry
            (:attr:`absmc.track.TrackScenario.controller_gains`), one without an entry
            with its default rule.
    """

    robot: str
    trials: int = 20
    seed: int = 0
    duration: float = 5.0
    dt: float = 1e-3
    mass_error: float = 0.1
    q_noise_std: float = 1e-5
    v_noise_std: float = 1e-4
    controllers: tuple[str, ...] = ("ndo_absmc", "absmc")
    joints: str | tuple[str, ...] = "default"
    mount_fixed: bool = False
    controller_gains: tuple[tuple[str, LawGains], ...] = ()

    def __post_init__(self):
        from absmc.sensors import check_seed

        object.__setattr__(self, "controller_gains", controller_gains_pairs(self.controller_gains))

        if int(self.trials) != self.trials or self.trials < 1:
            raise ConfigurationError(f"trials = {self.trials!r} must be a whole number ≥ 1")
        check_seed(self.seed)


def _robot(config: MonteCarloConfig):
    """The sweep's robot for one trial, loaded once per process (cluster.worker_robot)."""
    return worker_robot(config.robot, config.joints, config.mount_fixed)


def run_trial(config: MonteCarloConfig, trial: int) -> list[dict]:
    """Run every controller on trial ``trial``'s draw; one row per controller.

    A trial that diverges gives a row with ``diverged`` set and NaN metrics, not an
    exception, so one bad draw does not stop the sweep.

    Raises:
        ConfigurationError: The run is refused (e.g. too long to record); that is the same
            for every trial, so it stops the sweep.
        RobotModelError: The robot cannot be loaded here.
    """
    import warnings

    from absmc.sensors import Sensor
    from absmc.track import TrackScenario, run_track, track_metrics

    seed = config.seed + trial
    robot = _robot(config)
    rows = []
    for name in config.controllers:
        scenario = TrackScenario(
            duration=config.duration, dt=config.dt, seed=seed, controllers=(name,),
            mass_error=config.mass_error,
            sensor=Sensor(q_noise_std=config.q_noise_std, v_noise_std=config.v_noise_std,
                          seed=seed), controller_gains=config.controller_gains)
        row = {"trial": trial, "seed": seed, "controller": name}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                setup, _, results = run_track(robot, scenario)
            m = track_metrics(setup, results)[name]
            row.update(diverged=False, settled=all(m.settled),
                       rms_error_rad=max(m.rms_error_rad),
                       settling_time_s=max(m.settling_time_s),
                       chatter_amplitude_Nm=max(m.chatter_amplitude_Nm),
                       max_abs_torque_Nm=max(m.max_abs_torque_Nm),
                       torque_limit_violations=results[name].torque_limit_violations,
                       error="")
        except ConfigurationError:
            raise
        except AbsmcError as exc:
            row.update(diverged=True, settled=False, torque_limit_violations=-1,
                       error=str(exc), **{k: math.nan for k in METRICS})
        rows.append(row)
    return rows


class Sweep(list):
    """A finished sweep: its rows (it is their list) and how many trials were retried.

    The rows, one per (trial, controller), are sorted by trial then controller order.

    Attributes:
        retried: Trials that started more than once: Dask reran them elsewhere after the
            worker running them (or holding their result) was lost. 0 normally. A trial
            whose worker died within milliseconds of starting it, before its start event
            left, is not counted.
    """

    def __init__(self, rows: list[dict], retried: int):
        super().__init__(rows)
        self.retried = retried


def retried_line(retried: int) -> str:
    """The summary's line of :attr:`Sweep.retried`: "N trials retried after a lost worker"."""
    return f"{retried} trial{'' if retried == 1 else 's'} retried after a lost worker"


def run_sweep(config: MonteCarloConfig, scheduler: str | None = None, workers: int = 2,
              progress: Callable[[str, float], None] | None = None, *,
              no_worker_timeout: float | None = None) -> Sweep:
    """All trials on a Dask cluster, and how many of them were retried.

    Args:
        config: The sweep. A URDF path in ``config.robot`` is made absolute here.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler; a LocalCluster of
            ``workers`` processes bound to 127.0.0.1 when ``None``.
        workers: Worker processes of the LocalCluster, ≥ 1.
        progress: Called with ("trials", fraction done).
        no_worker_timeout: Give up after the cluster has had no worker this long [s];
            ``NO_WORKER_TIMEOUT_S`` by default.

    Returns:
        The rows, sorted by (trial, controller order), as a list that also holds the
        count of retried trials (:attr:`Sweep.retried`).

    Raises:
        ConfigurationError: A bad ``scheduler`` address or ``workers`` count, or the
            scheduler cannot be reached within ``CONNECT_TIMEOUT_S``.
        ClusterError: The scheduler was lost, the cluster had no worker for
            ``no_worker_timeout`` seconds, or Dask gave up on a trial (it killed its
            worker again and again).
    """
    if _is_path(config.robot):
        config = replace(config, robot=str(Path(config.robot).resolve()))
    timeout = NO_WORKER_TIMEOUT_S if no_worker_timeout is None else no_worker_timeout
    with connected(scheduler, workers) as client:
        rows, retried = _gather(client, config, progress, timeout,
                                scheduler or "of the local cluster")
    order = {c: i for i, c in enumerate(config.controllers)}
    return Sweep(sorted(rows, key=lambda r: (r["trial"], order[r["controller"]])), retried)


def _gather(client, config: MonteCarloConfig, progress, no_worker_timeout: float,
            scheduler: str) -> tuple[list[dict], int]:
    """Every trial's rows and the count of retried trials (:func:`absmc.cluster.run_tasks`)."""
    report = None if progress is None else (lambda done: progress("trials", done / config.trials))
    results, retried = run_tasks(client, run_trial, [(config, i) for i in range(config.trials)],
                                 progress=report, no_worker_timeout=no_worker_timeout,
                                 scheduler=scheduler)
    return [row for rows in results for row in rows], retried


def percentiles(rows: list[dict], controllers: tuple[str, ...]) -> dict:
    """Median, 95th percentile and worst of each metric per controller (finite trials)."""
    out = {}
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name]
        entry = {"trials": len(mine), "diverged": sum(r["diverged"] for r in mine),
                 "settled": sum(r["settled"] for r in mine)}
        for key in METRICS:
            values = np.array([r[key] for r in mine if not r["diverged"]], dtype=float)
            entry[key] = ({f"p{p}": float(np.percentile(values, p)) for p in PERCENTILES}
                          if values.size else None)
        out[name] = entry
    return out


def summary_table(stats: dict) -> str:
    """Markdown table of the percentiles."""
    rows = ["| controller | metric (worst joint) | median | 95th | worst | diverged | settled |",
            "|---|---|---|---|---|---|---|"]
    for name, entry in stats.items():
        for key in METRICS:
            p = entry[key]
            cells = ("—", "—", "—") if p is None else tuple(
                f"{p[f'p{q}']:.3g}" for q in PERCENTILES)
            rows.append(f"| {name} | {key} | {' | '.join(cells)} | {entry['diverged']}/"
                        f"{entry['trials']} | {entry['settled']}/{entry['trials']} |")
    return "\n".join(rows)


def write_outputs(out: str | Path | RunFolder, config: MonteCarloConfig,
                  rows: list[dict], *, retried: int = 0) -> dict[str, Path]:
    """Write trials.csv, boxplot.png, summary.md and summary.json into ``out``.

    ``retried`` (:attr:`Sweep.retried`) goes into summary.md (:func:`retried_line`) and
    summary.json (``retried_trials``); trials.csv holds only the trials' own numbers, the
    same whichever cluster ran them.

    The files replace an earlier ``absmc montecarlo`` run in ``out`` all at once, or, if
    writing fails, not at all (:func:`~absmc.output.run_folder`); ``out`` may also be an
    open :class:`~absmc.output.RunFolder`, which then gets the files.

    Returns:
        Each file's path in the output folder.

    Raises:
        OutputError: The folder cannot be written, holds files absmc did not write or
            another command's run, or another absmc run is writing it.
    """
    with writing(out, "montecarlo") as run:
        return run.final(_write_files(run.path, config, rows, retried))


def _write_files(out: Path, config: MonteCarloConfig, rows: list[dict],
                 retried: int) -> dict[str, Path]:
    stats = percentiles(rows, config.controllers)
    paths = {}
    fields = list(rows[0])

    def write_csv(p: Path):
        with open(p, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)

    paths["trials.csv"] = write_atomically(out / "trials.csv", write_csv)
    paths["boxplot.png"] = write_atomically(out / "boxplot.png",
                                            lambda p: _boxplot(rows, config.controllers, p))
    paths["summary.md"] = write_text(out / "summary.md", f"# absmc montecarlo {config.robot}"
                                     f"\n\n{summary_table(stats)}\n\n"
                                     f"{retried_line(retried)}\n")
    paths["summary.json"] = write_json(out / "summary.json", {
        "config": {**asdict(config), "controller_gains": {
            name: law.to_dict() for name, law in config.controller_gains}},
        "percentiles": _finite(stats), "retried_trials": retried})
    return paths


def _finite(obj):
    """NaN-free copy for JSON."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _boxplot(rows: list[dict], controllers: tuple[str, ...], path: Path) -> Path:
    from absmc.figures import colour, pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.8))
    for ax, key in zip(axes, METRICS, strict=True):
        data = [[r[key] for r in rows if r["controller"] == c and not r["diverged"]]
                for c in controllers]
        box = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(controllers) + 1), controllers)
        for patch, c in zip(box["boxes"], controllers, strict=True):
            patch.set_facecolor(colour(c))
        ax.set_yscale("log")
        ax.set_title(key, fontsize=9)
    fig.suptitle(f"{len(rows) // len(controllers)} seeded trials (worst joint per trial)")
    return save_figure(fig, path)
