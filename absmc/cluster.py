"""The Dask cluster absmc's sweeps run on: local or a scheduler's, and tasks that survive it.

``absmc montecarlo`` (:mod:`absmc.montecarlo`) and ``absmc tune`` (:mod:`absmc.tune`) run
their simulations here: a ``LocalCluster`` of worker processes on 127.0.0.1 by default, or
the scheduler at ``tcp://HOST:PORT`` — the same code path either way. :func:`run_tasks`
maps a function over a list of tasks and returns the results in the tasks' order, whatever
the workers did: a worker that dies mid-task loses no task (Dask reruns it elsewhere, and
the tasks that started more than once are counted); a lost scheduler, a cluster without a
worker for too long or a task Dask gave up on is a :class:`ClusterError` in bounded time.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import queue
import socket
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from urllib.parse import urlsplit

from absmc.errors import AbsmcError, ConfigurationError, RobotModelError

#: Longest wait for a remote scheduler to answer [s].
CONNECT_TIMEOUT_S = 5.0
#: Longest a sweep waits while its cluster has no worker [s]; a LocalCluster's nanny
#: restarts a lost worker within a few seconds.
NO_WORKER_TIMEOUT_S = 30.0
#: How often a sweep waiting for its tasks checks its scheduler and workers [s].
POLL_S = 0.5
#: Scheduler event topic where each task, as it starts on a worker, logs [sweep id, index].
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


@contextlib.contextmanager
def quiet_dask():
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


def local_cluster():
    """A LocalCluster on 127.0.0.1 without workers yet: starting them may be interrupted.

    Its worker processes run with :data:`LOCAL_WORKER_CONFIG`. No dashboard; the HTTP
    server the scheduler keeps all the same (health routes) listens on a free port of
    127.0.0.1, not on 8787 of every interface, which a second cluster would find taken.
    """
    from distributed import LocalCluster

    try:
        return LocalCluster(n_workers=0, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None,
                            scheduler_kwargs={"dashboard": False,
                                              "dashboard_address": "127.0.0.1:0"},
                            silence_logs=logging.CRITICAL, config=dict(LOCAL_WORKER_CONFIG))
    except OSError as exc:
        raise ConfigurationError(f"cannot start a local Dask cluster: {exc}") from None


def client_of(scheduler):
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


def check_workers(workers) -> int:
    """``workers``, checked to be a LocalCluster's worker count: a whole number ≥ 1.

    Raises:
        ConfigurationError: It is not.
    """
    import numpy as np

    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ConfigurationError(f"workers = {workers!r} must be a whole number ≥ 1")
    return int(workers)


@contextlib.contextmanager
def connected(scheduler: str | None, workers: int):
    """A client of ``scheduler``, or of a LocalCluster of ``workers`` processes, closed after.

    The local cluster's workers start in the background, so an interrupt stops them.

    Raises:
        ConfigurationError: A bad address or worker count, or no scheduler there.
    """
    check_workers(workers)
    if scheduler is not None:
        scheduler_address(scheduler)
    with quiet_dask():
        cluster = None if scheduler is not None else local_cluster()
        try:
            client = client_of(scheduler or cluster)
            try:
                if cluster is not None:
                    cluster.scale(int(workers))
                yield client
            finally:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()


def _task_on_worker(function: Callable, args: tuple, sweep: str, index: int):
    """``function(*args)`` on a Dask worker, after telling the scheduler that it starts.

    The event (topic :data:`STARTED_TOPIC`) lets the sweep count the tasks that started
    more than once: those Dask reran after losing the worker running them.
    """
    from distributed import get_worker

    get_worker().log_event(STARTED_TOPIC, [sweep, index])
    return function(*args)


def run_tasks(client, function: Callable, tasks: Sequence[tuple], *,
              progress: Callable[[int], None] | None = None,
              no_worker_timeout: float = NO_WORKER_TIMEOUT_S,
              scheduler: str = "of the local cluster", noun: str = "trial",
              on_result: Callable[[int, object], None] | None = None
              ) -> tuple[list, int]:
    """``function(*task)`` of every task on the cluster: results in order, and the retried.

    A task's future is released once its result is here: a worker lost later then costs
    no rerun of the tasks whose results it still held. Each future reports its end once,
    through a done-callback into a queue, so the work of waiting grows with the number of
    tasks, not with its square (``distributed.wait`` on the pending futures, once per
    finished task, left a waiter per pending future each time, on the event loop the local
    scheduler shares).

    Args:
        client: A Dask client (:func:`connected`).
        function: An importable function (the workers unpickle it by name).
        tasks: Its arguments, one tuple per task.
        progress: Called with the number of tasks done after each one.
        no_worker_timeout: Give up after the cluster has had no worker this long [s].
        scheduler: How errors name the scheduler.
        noun: How errors name a task ("trial").
        on_result: Called with (task index, result) as each result arrives, before
            ``progress`` (absmc bench caches each trial's row there).

    Returns:
        (results in the order of ``tasks``, tasks that started more than once).

    Raises:
        ClusterError: The scheduler was lost, the cluster had no worker for
            ``no_worker_timeout`` seconds, or Dask gave up on a task.
    """
    sweep, starts = uuid.uuid4().hex, Counter()

    def started(event):  # on the client's event loop, before the task's result arrives
        sweep_id, index = event[1]
        if sweep_id == sweep:
            starts[index] += 1

    client.subscribe_topic(STARTED_TOPIC, started)
    n = len(tasks)
    futures = client.map(_task_on_worker, [function] * n, list(tasks), [sweep] * n, range(n),
                         pure=False)
    index_of = {f.key: i for i, f in enumerate(futures)}
    finished = queue.SimpleQueue()  # each future once, as it ends (done, erred, cancelled)
    for future in futures:
        future.add_done_callback(finished.put)
    results, done = [None] * n, 0
    watch = _Watch(client, no_worker_timeout, scheduler, noun, n)
    while done < n:
        try:
            future = finished.get(timeout=POLL_S)
        except queue.Empty:
            watch.idle(done)
            continue
        if future.cancelled():  # the client lost the scheduler and cancelled every future
            raise ClusterError(watch.lost(done))
        index = index_of[future.key]
        results[index] = task_result(future, index, scheduler, noun)
        future.release()
        if on_result is not None:
            on_result(index, results[index])
        done += 1
        watch.reset()
        if progress is not None:
            progress(done)
    client.unsubscribe_topic(STARTED_TOPIC)
    return results, sum(k > 1 for k in starts.values())


class _Watch:
    """What :func:`run_tasks` checks while no task ends: the scheduler and the workers."""

    def __init__(self, client, no_worker_timeout: float, scheduler: str, noun: str, n: int):
        self.client, self.timeout, self.scheduler = client, no_worker_timeout, scheduler
        self.noun, self.n = noun, n
        self.since = None

    def reset(self) -> None:
        """A task ended: the cluster works."""
        self.since = None

    def lost(self, done: int) -> str:
        """The message of a lost scheduler."""
        return (f"lost the Dask scheduler {self.scheduler} ({done} of {self.n} "
                f"{self.noun}s done)")

    def idle(self, done: int) -> None:
        """Raise ClusterError if the scheduler is gone or no worker was there too long."""
        if self.client.status != "running":
            raise ClusterError(self.lost(done))
        try:
            workers = self.client.nthreads(callback_timeout=CONNECT_TIMEOUT_S)
        except OSError:  # also TimeoutError
            raise ClusterError(self.lost(done)) from None
        if workers:
            self.since = None
        elif self.since is None:
            self.since = time.monotonic()
        elif time.monotonic() - self.since >= self.timeout:
            raise ClusterError(f"the Dask cluster has had no worker for {self.timeout:g} s "
                               f"({done} of {self.n} {self.noun}s done): its last worker "
                               "died or none joined")


def task_result(future, index: int, scheduler: str, noun: str = "trial"):
    """A finished task's result; Dask's own failures as :class:`ClusterError`."""
    from distributed import CancelledError, KilledWorker

    try:
        return future.result()
    except KilledWorker:
        raise ClusterError(f"Dask gave up on {noun} {index}: the workers running it died "
                           "again and again (out of memory, or a crash in native code?)"
                           ) from None
    except CancelledError:
        raise ClusterError(f"lost the Dask scheduler {scheduler} while {noun} {index} "
                           "ran") from None


def is_path(spec: str) -> bool:
    """Whether :func:`absmc.robot.load_robot` reads ``spec`` as a URDF path (its rule)."""
    return bool(Path(spec).suffix) or "/" in spec


_ROBOT_LOCK = threading.Lock()


def worker_robot(spec: str, joints: str | tuple[str, ...] = "default",
                 mount_fixed: bool = False):
    """Robot ``spec`` for one task: loaded once per process, then copied.

    A worker pays its warm-up (the URDF, the numba kernels loaded from their cache) at its
    first task. The copy has its own Pinocchio data, so tasks running in threads of one
    worker share no buffers; the lock makes a worker of several threads load it once.

    Raises:
        RobotModelError: The robot cannot be loaded here (a URDF path missing on this host).
    """
    with _ROBOT_LOCK:
        robot = _loaded_robot(spec, joints, mount_fixed)
    return robot.copy()


@functools.lru_cache(maxsize=4)
def _loaded_robot(spec: str, joints: str | tuple[str, ...] = "default",
                  mount_fixed: bool = False):
    """Robot ``spec`` loaded here (once per process, see :func:`worker_robot`)."""
    from absmc.robot import load_robot

    if is_path(spec) and not Path(spec).exists():
        raise RobotModelError(
            f"URDF file not found on {socket.gethostname()}, where this trial runs: {spec} "
            "(Dask workers read the URDF at the path the client gave, made absolute)")
    return load_robot(spec, joints=joints if isinstance(joints, str) else list(joints),
                      mount_fixed=mount_fixed)
