"""Sweeps on a Dask cluster started by hand: a scheduler and two workers, real processes.

The scheduler and the workers (``--no-nanny``: a killed worker stays dead, as a lost
machine does) run as subprocesses on 127.0.0.1; the sweep's trials.csv must be the bytes
a LocalCluster's run writes, also after a worker is killed (SIGKILL) mid-trial.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import absmc.montecarlo as montecarlo
from absmc.montecarlo import MonteCarloConfig, retried_line, run_sweep, write_outputs

ROOT = Path(__file__).resolve().parent.parent
#: Six trials of about 2 s each on one core (the compiled loop, sensor included): long
#: enough to kill a worker mid-trial.
CONFIG = MonteCarloConfig(robot="paper", trials=6, duration=60.0, seed=3,
                          controllers=("ndo_absmc", "smc"))
ARGS = ["paper", "-n", str(CONFIG.trials), "--duration", f"{CONFIG.duration:g}",
        "--seed", str(CONFIG.seed), "--controller", ",".join(CONFIG.controllers)]
#: Longest wait for the scheduler and the workers to start, and for a command [s].
START_TIMEOUT_S = 60.0
#: How long a trial must have run on a worker before the test kills that worker [s].
IN_FLIGHT_S = 0.3

#: One Dask cluster at a time, on one worker with ``local_csv`` (conftest.py).
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("dask")]


def _env(tmp: Path) -> dict[str, str]:
    """The environment of a subprocess: this checkout's absmc, Dask's scratch in ``tmp``."""
    return {**os.environ, "PYTHONPATH": str(ROOT), "DASK_TEMPORARY_DIRECTORY": str(tmp)}


def _absmc(*args: str, tmp: Path) -> str:
    """``absmc montecarlo ARGS`` in a subprocess: its stdout; exit status 0 is checked.

    The command runs in its own session, killed with its local cluster's processes if it
    has not ended within START_TIMEOUT_S.
    """
    proc = subprocess.Popen([sys.executable, "-m", "absmc.cli", "montecarlo", *args],
                            cwd=tmp, env=_env(tmp), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=START_TIMEOUT_S)
    finally:
        _kill_group(proc)
    assert proc.returncode == 0, err
    return out


def _kill_group(proc: subprocess.Popen) -> None:
    """Kill (SIGKILL) the process group ``proc`` leads, then reap ``proc``."""
    with contextlib.suppress(ProcessLookupError):  # the group has ended already
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.fixture(scope="module")
def local_csv(tmp_path_factory) -> bytes:
    """trials.csv of :data:`CONFIG` run by the command on its local cluster of 2 workers."""
    tmp = tmp_path_factory.mktemp("local")
    _absmc(*ARGS, "--workers", "2", "--out", str(tmp / "out"), tmp=tmp)
    return (tmp / "out" / "trials.csv").read_bytes()


class HandStartedCluster:
    """A ``dask scheduler`` and two ``dask worker`` processes, each in its own session.

    Attributes:
        address: The scheduler's ``tcp://127.0.0.1:PORT``.
        client: A client of it, to watch and inspect the workers.
        pids: Each worker's address → its process id.
    """

    def __init__(self):
        self._procs: list[subprocess.Popen] = []
        self.client = None
        self.address = ""
        self.pids: dict[str, int] = {}

    def start(self, tmp: Path) -> None:
        """Start the processes in ``tmp`` and wait (≤ START_TIMEOUT_S) for both workers."""
        from distributed import Client

        file = tmp / "scheduler.json"
        self._spawn(tmp, "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                    "--port", "0", "--no-dashboard", "--scheduler-file", str(file))
        for name in ("w0", "w1"):
            self._spawn(tmp, "distributed.cli.dask_worker", "--scheduler-file", str(file),
                        "--no-nanny", "--nthreads", "1", "--no-dashboard", "--name", name,
                        "--local-directory", str(tmp / name))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not file.exists():  # Client(scheduler_file=...) would wait for it forever
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        self.client = Client(scheduler_file=str(file), timeout=f"{START_TIMEOUT_S:g}s",
                             set_as_default=False)
        self.client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        self.address = self.client.scheduler.address
        self.pids = self.client.run(os.getpid)

    def _spawn(self, cwd: Path, module: str, *args: str) -> None:
        self._procs.append(subprocess.Popen([sys.executable, "-m", module, *args], cwd=cwd,
                                            env=_env(cwd), stderr=subprocess.DEVNULL,
                                            start_new_session=True))

    def close(self) -> None:
        """Close the client, then kill each process's group and reap the process."""
        if self.client is not None:
            self.client.close()
        for proc in self._procs:
            _kill_group(proc)


@pytest.fixture
def cluster(tmp_path):
    started = HandStartedCluster()
    try:
        started.start(tmp_path)
        yield started
    finally:
        started.close()


def test_a_hand_started_cluster_writes_the_local_runs_trials(cluster, tmp_path, local_csv):
    out = _absmc(*ARGS, "--scheduler", cluster.address, "--out", str(tmp_path / "out"),
                 tmp=tmp_path)
    assert (tmp_path / "out" / "trials.csv").read_bytes() == local_csv
    assert out.splitlines()[-2] == "0 trials retried after a lost worker"
    # each worker loaded the robot once, at its first trial, and ran more than one
    loads = cluster.client.run(montecarlo._loaded_robot.cache_info)
    assert sorted(loads) == sorted(cluster.pids)
    assert [info.misses for info in loads.values()] == [1, 1]
    assert sum(info.hits + info.misses for info in loads.values()) == CONFIG.trials


def _kill_mid_trial(cluster: HandStartedCluster) -> Callable[[str, float], None]:
    """A sweep's progress callback that, at the first finished trial, kills a worker.

    It picks a worker running a trial and kills it (SIGKILL) once the same trial has run
    there for :data:`IN_FLIGHT_S`, so that trial is surely in flight and known started.
    """
    killed: list[int] = []

    def progress(name: str, fraction: float) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not killed:
            assert time.monotonic() < deadline, "no worker was seen running a trial"
            running = {w: set(keys) for w, keys in cluster.client.call_stack().items()
                       if keys}
            time.sleep(IN_FLIGHT_S)
            still = {w: set(keys) & running.get(w, set())
                     for w, keys in cluster.client.call_stack().items()}
            for worker, keys in still.items():
                if keys:
                    os.kill(cluster.pids[worker], signal.SIGKILL)
                    killed.append(cluster.pids[worker])
                    break

    progress.killed = killed
    return progress


def test_a_worker_killed_mid_trial_loses_no_trial(cluster, tmp_path, local_csv):
    progress = _kill_mid_trial(cluster)
    rows = run_sweep(CONFIG, scheduler=cluster.address, progress=progress)
    assert len(progress.killed) == 1
    assert list(cluster.client.nthreads()) == [
        w for w, pid in cluster.pids.items() if pid not in progress.killed]
    assert [(r["trial"], r["controller"]) for r in rows] == [
        (t, c) for t in range(CONFIG.trials) for c in CONFIG.controllers]
    # the trial it was running, and at most one whose result it held, not yet fetched
    assert 1 <= rows.retried <= 2
    write_outputs(tmp_path / "out", CONFIG, rows, retried=rows.retried)
    assert (tmp_path / "out" / "trials.csv").read_bytes() == local_csv
    assert retried_line(rows.retried) in (tmp_path / "out" / "summary.md").read_text()
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert doc["retried_trials"] == rows.retried
