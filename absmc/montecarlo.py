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

import contextlib
import csv
import functools
import logging
import math
import queue
import socket
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

from absmc.errors import AbsmcError, ConfigurationError, RobotModelError
from absmc.output import RunFolder, write_atomically, write_json, write_text, writing

#: Per-trial numbers (worst joint) kept in the table.
METRICS = ("rms_error_rad", "settling_time_s", "chatter_amplitude_Nm", "max_abs_torque_Nm")
PERCENTILES = (50, 95, 100)
#: Longest wait for a remote scheduler to answer [s].
CONNECT_TIMEOUT_S = 5.0
#: Longest a sweep waits while its cluster has no worker [s]; a LocalCluster's nanny
#: restarts a lost worker within a few seconds.
NO_WORKER_TIMEOUT_S = 30.0
#: How often a sweep waiting for trials checks its scheduler and workers [s].
POLL_S = 0.5
#: Scheduler event topic where each trial, as it starts on a worker, logs [sweep id, trial].
STARTED_TOPIC = "absmc-trial-started"
#: Dask settings of the local cluster's worker processes (only theirs: the client's, the
#: scheduler's and a hand-started ``dask worker``'s stay as they are). A worker's event
#: loop shares the process, and the GIL, with the trial it runs, and the trial's compiled
#: kernels release the GIL at every call: each time the loop wakes up it takes the GIL,
#: and the trial waits. Dask's defaults wake it every 10 ms to sample the trial's stack
#: (the profiler, for the dashboard, which a sweep's cluster does not serve), every 20 ms
#: to time the loop itself, every 100 ms to read the process's memory and every 500 ms to
#: read its CPU, memory, network and disk counters. Measured on UR5 trials, two workers
#: running the same trials side by side, one with these settings: that one took 4 % less
#: time per trial, and its process outside the trial a third of the CPU (8 against 24 ms
#: a trial). Workers started by hand can be given the same settings through the
#: environment: ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False
#: DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s
#: DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL=5s
#: DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL=1s dask worker ...``.
LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",  # warns still of a loop blocked > tick.limit (3 s)
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",  # pause/spill checks: trials are small
}


class ClusterError(AbsmcError, RuntimeError):
    """A sweep's Dask cluster failed: scheduler lost, no worker left, or a trial killed."""


def scheduler_address(text: str) -> str:
    """``text``, checked to be a Dask scheduler address ``tcp://HOST:PORT``.

    Raises:
        ConfigurationError: It is not of that form.
    """
    parts = urlsplit(text)
    try:
        port = parts.port
    except ValueError:  # not a number, or out of range
        port = None
    if (parts.scheme != "tcp" or not parts.hostname or not port or parts.path
            or parts.query or parts.fragment):
        raise ConfigurationError(f"scheduler {text!r} is not a Dask scheduler address: "
                                 "expected tcp://HOST:PORT")
    return text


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

    def __post_init__(self):
        from absmc.sensors import check_seed

        if int(self.trials) != self.trials or self.trials < 1:
            raise ConfigurationError(f"trials = {self.trials!r} must be a whole number ≥ 1")
        check_seed(self.seed)


def _is_path(spec: str) -> bool:
    """Whether :func:`absmc.robot.load_robot` reads ``spec`` as a URDF path (its rule)."""
    return bool(Path(spec).suffix) or "/" in spec


_ROBOT_LOCK = threading.Lock()


def _robot(config: MonteCarloConfig):
    """The sweep's robot for one trial: loaded once per process, then copied.

    The copy has its own Pinocchio data, so trials running in threads of one worker share
    no buffers; the lock makes a worker of several threads load the robot once.
    """
    with _ROBOT_LOCK:
        robot = _loaded_robot(config.robot, config.joints, config.mount_fixed)
    return robot.copy()


@functools.lru_cache(maxsize=4)
def _loaded_robot(spec: str, joints: str | tuple[str, ...] = "default",
                  mount_fixed: bool = False):
    """Robot ``spec`` loaded here (once per process, see :func:`_robot`)."""
    from absmc.robot import load_robot

    if _is_path(spec) and not Path(spec).exists():
        raise RobotModelError(
            f"URDF file not found on {socket.gethostname()}, where this trial runs: {spec} "
            "(Dask workers read the URDF at the path the client gave, made absolute)")
    return load_robot(spec, joints=joints if isinstance(joints, str) else list(joints),
                      mount_fixed=mount_fixed)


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
                          seed=seed))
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


def _trial_on_worker(config: MonteCarloConfig, trial: int, sweep: str) -> list[dict]:
    """:func:`run_trial` on a Dask worker, after telling the scheduler that it starts.

    The event (topic :data:`STARTED_TOPIC`) lets the sweep count the trials that started
    more than once: those Dask reran after losing the worker running them.
    """
    from distributed import get_worker

    get_worker().log_event(STARTED_TOPIC, [sweep, trial])
    return run_trial(config, trial)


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
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ConfigurationError(f"workers = {workers!r} must be a whole number ≥ 1")
    if scheduler is not None:
        scheduler_address(scheduler)
    if _is_path(config.robot):
        config = replace(config, robot=str(Path(config.robot).resolve()))
    with _quiet_dask():
        cluster = None if scheduler is not None else _local_cluster()
        try:
            client = _client(scheduler or cluster)
            try:
                if cluster is not None:
                    cluster.scale(int(workers))  # in the background: an interrupt stops them
                rows, retried = _gather(client, config, progress,
                                        NO_WORKER_TIMEOUT_S if no_worker_timeout is None
                                        else no_worker_timeout,
                                        scheduler or "of the local cluster")
            finally:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()
    order = {c: i for i, c in enumerate(config.controllers)}
    return Sweep(sorted(rows, key=lambda r: (r["trial"], order[r["controller"]])), retried)


@contextlib.contextmanager
def _quiet_dask():
    """Keep Dask's log lines off stderr while a sweep runs: its failures raise here instead."""
    import distributed  # noqa: F401  (sets up its loggers and their handlers)

    handlers = {h for name in list(logging.root.manager.loggerDict)
                if name.partition(".")[0] in ("distributed", "tornado")
                for h in logging.getLogger(name).handlers}
    levels = {h: h.level for h in handlers}
    for h in handlers:
        h.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for h, level in levels.items():
            h.setLevel(level)


def _local_cluster():
    """A LocalCluster on 127.0.0.1 without workers yet: starting them may be interrupted.

    Its worker processes run with :data:`LOCAL_WORKER_CONFIG`.
    """
    from distributed import LocalCluster

    try:
        return LocalCluster(n_workers=0, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None,
                            silence_logs=logging.CRITICAL, config=dict(LOCAL_WORKER_CONFIG))
    except OSError as exc:
        raise ConfigurationError(f"cannot start a local Dask cluster: {exc}") from None


def _client(scheduler):
    """A Dask client of ``scheduler``: a LocalCluster or a ``tcp://HOST:PORT`` address."""
    from distributed import Client

    if not isinstance(scheduler, str):
        return Client(scheduler)
    _probe(scheduler)
    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s")
    except OSError as exc:  # refused, unresolvable host, timed out
        raise ConfigurationError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    except Exception as exc:  # e.g. an HTTP server's reply read as a Dask frame length
        raise ConfigurationError(f"{scheduler} does not answer as a Dask scheduler (reading "
                                 f"its reply: {type(exc).__name__})") from None


def _probe(scheduler: str) -> None:
    """Check that ``scheduler`` accepts a connection and speaks first, as Dask's do.

    distributed's own connect waits without limit for the greeting of a server that
    accepts and stays silent; this waits at most ``CONNECT_TIMEOUT_S`` for each step.

    Raises:
        ConfigurationError: No connection, or no greeting, in time.
    """
    parts = urlsplit(scheduler)
    try:
        with socket.create_connection((parts.hostname, parts.port),
                                      timeout=CONNECT_TIMEOUT_S) as conn:
            greeting = conn.recv(1)
    except TimeoutError:
        raise ConfigurationError(f"cannot reach the Dask scheduler {scheduler}: no answer in "
                                 f"{CONNECT_TIMEOUT_S:g} s") from None
    except OSError as exc:  # refused, unresolvable host, unreachable network
        raise ConfigurationError(f"cannot reach the Dask scheduler {scheduler}: "
                                 f"{exc.strerror or exc}") from None
    if not greeting:
        raise ConfigurationError(f"{scheduler} closed the connection: it is not a Dask "
                                 "scheduler")


def _gather(client, config: MonteCarloConfig, progress, no_worker_timeout: float,
            scheduler: str) -> tuple[list[dict], int]:
    """Every trial's rows and the count of retried trials; fails in bounded time.

    Fails (:class:`ClusterError`) when the cluster does. A trial's future is released
    once its rows are here: a worker lost later then costs no rerun of the trials whose
    results it still held.

    Each future reports its end once, through a done-callback into a queue: the work of
    waiting grows with the number of trials, not with its square. (``distributed.wait`` on
    the pending futures, called once per finished trial, made a waiter per pending future
    each time and left it behind: in a LocalCluster that work ran on the event loop the
    scheduler shares, a fifth of a core of a 2-core machine over a 1000-trial sweep, and
    stalled the scheduler's handing out of trials.)
    """
    sweep = uuid.uuid4().hex
    starts = Counter()

    def started(event):  # on the client's event loop, before the trial's result arrives
        sweep_id, trial = event[1]
        if sweep_id == sweep:
            starts[trial] += 1

    client.subscribe_topic(STARTED_TOPIC, started)
    futures = client.map(_trial_on_worker, [config] * config.trials, range(config.trials),
                         [sweep] * config.trials, pure=False)
    trial_of = {f.key: i for i, f in enumerate(futures)}
    finished = queue.SimpleQueue()  # each future once, as it ends (done, erred, cancelled)
    for future in futures:
        future.add_done_callback(finished.put)
    rows, done_count = [], 0
    idle_since = None
    while done_count < config.trials:
        lost = f"lost the Dask scheduler {scheduler} ({done_count} of {config.trials} trials done)"
        try:
            future = finished.get(timeout=POLL_S)
        except queue.Empty:
            future = None
        if future is not None:
            if future.cancelled():  # the client lost the scheduler and cancelled every future
                raise ClusterError(lost)
            rows.extend(_rows(future, trial_of[future.key], scheduler))
            future.release()
            done_count += 1
            if progress is not None:
                progress("trials", done_count / config.trials)
            idle_since = None
            continue
        if client.status != "running":
            raise ClusterError(lost)
        try:
            workers = client.nthreads(callback_timeout=CONNECT_TIMEOUT_S)
        except OSError:  # also TimeoutError
            raise ClusterError(lost) from None
        if workers:
            idle_since = None
        elif idle_since is None:
            idle_since = time.monotonic()
        elif time.monotonic() - idle_since >= no_worker_timeout:
            raise ClusterError(f"the Dask cluster has had no worker for {no_worker_timeout:g} s "
                               f"({done_count} of {config.trials} trials done): its last "
                               "worker died or none joined")
    client.unsubscribe_topic(STARTED_TOPIC)
    return rows, sum(n > 1 for n in starts.values())


def _rows(future, trial: int, scheduler: str) -> list[dict]:
    """A finished trial's rows; Dask's own failures as :class:`ClusterError`."""
    from distributed import CancelledError, KilledWorker

    try:
        return future.result()
    except KilledWorker:
        raise ClusterError(f"Dask gave up on trial {trial}: the workers running it died again "
                           "and again (out of memory, or a crash in native code?)") from None
    except CancelledError:
        raise ClusterError(f"lost the Dask scheduler {scheduler} while trial {trial} "
                           "ran") from None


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
        "config": asdict(config), "percentiles": _finite(stats), "retried_trials": retried})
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
