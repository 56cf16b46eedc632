"""Hostile command lines and sweeps: each refused in one line, or ended cleanly.

Bad seeds, scheduler addresses, worker counts, repeated gains and over-long delays are
refused with exit status 2 and one line on stderr; a sweep whose scheduler or last
worker goes away fails in bounded time; SIGINT, SIGTERM and SIGHUP end a run with exit
status 128 + n, the viewer server and the Dask workers stopped.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import absmc.montecarlo as montecarlo
from absmc.cli import main
from absmc.errors import ConfigurationError, GainsError, RobotModelError
from absmc.gains import Gains
from absmc.montecarlo import ClusterError, MonteCarloConfig, run_sweep, run_trial
from absmc.robot import ROBOTS_DIR
from absmc.sensors import MAX_DELAY_STEPS, Sensor

PAPER_URDF = ROBOTS_DIR / "two_link_paper.urdf"
ROOT = Path(__file__).resolve().parent.parent


ERROR_LINE = re.compile(r"absmc( \w+)?: error: ")


def one_line(capsys, argv, needle):
    """``absmc ARGV`` returns 2 with one error line on stderr, holding ``needle``.

    Besides it, stderr may hold only the command's banner and progress lines.
    """
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse's own errors
        got = exc.code
    err = capsys.readouterr().err
    assert got == 2, err
    errors = [line for line in err.splitlines() if ERROR_LINE.match(line)]
    assert len(errors) == 1 and needle in errors[0], err
    assert "Traceback" not in err
    assert all(line.startswith(("absmc", "  ")) for line in err.strip().splitlines()), err
    return errors[0]


# ----------------------------------------------------------------------------- seeds
@pytest.mark.parametrize("command", [["paper"], ["track", "paper"], ["montecarlo", "paper"]])
@pytest.mark.parametrize("seed", ["-1", "1.5", "x"])
def test_a_seed_numpy_refuses_is_one_line(capsys, tmp_path, command, seed):
    one_line(capsys, [*command, "--seed", seed, "--out", str(tmp_path / "out")],
             "argument --seed:")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_the_api_refuses_the_same_seeds(seed):
    with pytest.raises(ConfigurationError, match="must be a whole number ≥ 0"):
        Sensor(seed=seed)
    with pytest.raises(ConfigurationError, match="must be a whole number ≥ 0"):
        MonteCarloConfig(robot="paper", seed=seed)


# ----------------------------------------------------------------------------- scheduler
@pytest.mark.parametrize("address", ["garbage", "127.0.0.1:8786", "tcp://127.0.0.1",
                                     "tcp://127.0.0.1:notaport", "tcp://127.0.0.1:0",
                                     "tcp://:8786", "tls://127.0.0.1:8786",
                                     "tcp://127.0.0.1:8786/path"])
def test_a_bad_scheduler_address_is_one_line_naming_the_form(capsys, tmp_path, address):
    line = one_line(capsys, ["montecarlo", "paper", "--scheduler", address,
                             "--out", str(tmp_path / "out")], "expected tcp://HOST:PORT")
    assert repr(address) in line
    with pytest.raises(ConfigurationError, match="expected tcp://HOST:PORT"):
        run_sweep(MonteCarloConfig(robot="paper", trials=1), scheduler=address)


def _server(reply: bytes | None) -> tuple[int, socket.socket]:
    """A TCP server on 127.0.0.1 that sends ``reply`` to each client, or stays silent."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:  # closed by the test
                return
            if reply is None:
                held.append(conn)
            else:
                conn.sendall(reply)
                conn.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv.getsockname()[1], srv


@pytest.mark.parametrize("reply,needle", [
    # accepts and stays silent: distributed alone waits for its greeting forever
    pytest.param(None, "no answer in 5 s", marks=pytest.mark.slow),
    # answers in another protocol: distributed alone tries to allocate exbibytes
    (b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n",
     "does not answer as a Dask scheduler"),
])
def test_a_scheduler_that_is_not_dask_is_one_line_in_bounded_time(capsys, tmp_path, reply,
                                                                   needle):
    port, srv = _server(reply)
    try:
        t0 = time.monotonic()
        one_line(capsys, ["montecarlo", "paper", "-n", "1", "--out", str(tmp_path / "out"),
                          "--scheduler", f"tcp://127.0.0.1:{port}"], needle)
        assert time.monotonic() - t0 < 10
    finally:
        srv.close()


# ----------------------------------------------------------------------------- workers
@pytest.mark.parametrize("workers", ["0", "-1", "two"])
def test_workers_below_one_are_refused(capsys, tmp_path, workers):
    one_line(capsys, ["montecarlo", "paper", "--workers", workers, "--out",
                      str(tmp_path / "out")], "argument --workers:")


@pytest.mark.parametrize("workers", [0, -1, 1.5, None])
def test_run_sweep_refuses_them_before_starting_a_cluster(workers):
    with pytest.raises(ConfigurationError, match="workers = .* must be a whole number ≥ 1"):
        run_sweep(MonteCarloConfig(robot="paper", trials=1), workers=workers)


# ----------------------------------------------------------------------------- gains
def test_a_gain_given_twice_is_refused(capsys, tmp_path):
    with pytest.raises(GainsError, match="gain c1 given twice"):
        Gains.parse("c1=3, k1=2,c1=100", Gains.paper())
    one_line(capsys, ["track", "paper", "--gains", "c1=3,c1=100", "--out",
                      str(tmp_path / "out")], "gain c1 given twice")


# ----------------------------------------------------------------------------- delay
@pytest.mark.parametrize("argv,needle", [
    (["--delay", "100000"], f"in [0, {MAX_DELAY_STEPS}]"),
    (["--delay", "200", "--duration", "0.2"], "not shorter than the run (200 periods"),
    (["--delay", "-1"], "argument --delay:"),
])
def test_a_delay_the_controller_never_gets_past_is_refused(capsys, tmp_path, argv, needle):
    one_line(capsys, ["track", "paper", *argv, "--out", str(tmp_path / "out")], needle)


def test_sensor_check_run_counts_periods_as_simulate_does():
    Sensor(delay_steps=4).check_run(0.005, 1e-3)  # 5 periods: the 5th sample is fresh
    with pytest.raises(ConfigurationError, match="not shorter than the run"):
        Sensor(delay_steps=5).check_run(0.005, 1e-3)
    Sensor().check_run(0.001, 1e-3)  # no delay: any run
    with pytest.raises(ConfigurationError, match="delay_steps"):
        Sensor(delay_steps=MAX_DELAY_STEPS + 1)


# ----------------------------------------------------------------------------- duration
def test_a_duration_too_long_to_record_is_one_line(capsys, tmp_path):
    one_line(capsys, ["track", "paper", "--duration", "1e9", "--out", str(tmp_path / "out")],
             "GiB")


# ----------------------------------------------------------------------------- URDF paths
def test_a_trial_names_the_host_without_the_urdf(tmp_path):
    config = MonteCarloConfig(robot=str(tmp_path / "elsewhere" / "arm.urdf"), trials=1)
    with pytest.raises(RobotModelError, match=rf"not found on {re.escape(socket.gethostname())}"):
        run_trial(config, 0)


def _scheduler(tmp_path):
    """(address, [scheduler, worker]): a Dask scheduler and a worker without a nanny.

    Both run in ``tmp_path/elsewhere``, as on another machine sharing the filesystem.
    """
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              cwd=elsewhere, env=env, stderr=subprocess.DEVNULL),
             subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--no-nanny", "--nthreads", "1", "--no-dashboard"],
                              cwd=elsewhere, env=env, stderr=subprocess.DEVNULL)]
    from distributed import Client

    deadline = time.monotonic() + 60
    while True:
        try:
            with Client(address, timeout="2s") as client:
                client.wait_for_workers(1, timeout=60)
            return address, procs
        except OSError:
            if time.monotonic() > deadline:
                raise


def _stop(procs):
    for p in procs:
        p.kill()
        p.wait()


@pytest.mark.slow
@pytest.mark.xdist_group("dask")  # one Dask cluster at a time (conftest.py)
def test_a_relative_urdf_reaches_workers_that_run_elsewhere(tmp_path, monkeypatch, capsys):
    address, procs = _scheduler(tmp_path)
    try:
        shutil.copy(PAPER_URDF, tmp_path / "arm.urdf")
        monkeypatch.chdir(tmp_path)  # the workers run in tmp_path/elsewhere
        assert main(["montecarlo", "arm.urdf", "-n", "2", "--duration", "0.2",
                     "--controller", "smc", "--scheduler", address, "--out", "out"]) == 0, \
            capsys.readouterr().err
    finally:
        _stop(procs)


# ----------------------------------------------------------------------------- lost cluster
@pytest.mark.slow
@pytest.mark.xdist_group("dask")
@pytest.mark.parametrize("lost,needle", [("worker", "has had no worker for 2 s"),
                                         ("scheduler", "lost the Dask scheduler")])
def test_a_sweep_that_loses_its_cluster_is_one_line_in_bounded_time(tmp_path, monkeypatch,
                                                                    capsys, lost, needle):
    address, procs = _scheduler(tmp_path)
    monkeypatch.setattr(montecarlo, "NO_WORKER_TIMEOUT_S", 2.0)
    victim = procs[1] if lost == "worker" else procs[0]  # the only worker, or the scheduler
    killed_at = []

    def kill_at_the_first_trial(name, fraction):  # the command line's progress bar
        if not killed_at:
            victim.kill()
            killed_at.append(time.monotonic())

    monkeypatch.setattr("absmc.cli.Progress", lambda: kill_at_the_first_trial)
    try:
        one_line(capsys, ["montecarlo", "paper", "-n", "40", "--duration", "1", "--scheduler",
                          address, "--out", str(tmp_path / "out")], needle)
        assert time.monotonic() - killed_at[0] < 10  # the other 39 trials take longer
    finally:
        _stop(procs)


def test_a_trial_dask_gave_up_on_is_a_cluster_error():
    from distributed import KilledWorker

    class Future:  # what a future of a trial that crashed its workers gives
        def result(self):
            raise KilledWorker("run_trial-0", None, 3)

    with pytest.raises(ClusterError, match="Dask gave up on trial 2: the workers running it"):
        montecarlo._rows(Future(), 2, "tcp://127.0.0.1:8786")


def _descendants(pid: int) -> list[int]:
    """Every live process below ``pid``, from /proc."""
    parents = {}
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            state, ppid = (proc / "stat").read_text().rsplit(")", 1)[1].split()[:2]
        except (OSError, ValueError):
            continue
        if state != "Z":
            parents.setdefault(int(ppid), []).append(int(proc.name))
    found, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def _cmdline(pid: int) -> bytes:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes()
    except OSError:  # it ended meanwhile
        return b""


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.xdist_group("dask")
def test_a_lost_local_worker_is_restarted_and_the_sweep_completes():
    me = os.getpid()
    killed = []

    def kill_the_worker(name, fraction):
        if not killed:  # the LocalCluster's worker processes are this process's children
            killed.extend(p for p in _descendants(me) if b"spawn" in _cmdline(p))
            for pid in killed:
                os.kill(pid, signal.SIGKILL)

    config = MonteCarloConfig(robot="paper", trials=4, duration=0.3, controllers=("smc",))
    rows = run_sweep(config, workers=1, progress=kill_the_worker)
    assert killed and [r["trial"] for r in rows] == [0, 1, 2, 3]


# ----------------------------------------------------------------------------- signals
needs_proc = pytest.mark.skipif(not Path("/proc/net/tcp").exists(),
                                reason="finds child processes and listening ports in /proc")


def _listening(port: int) -> bool:
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        for line in path.read_text().splitlines()[1:] if path.exists() else ():
            fields = line.split()
            if fields[3] == "0A" and int(fields[1].rsplit(":", 1)[1], 16) == port:
                return True
    return False


def _absmc(*args, cwd):
    return subprocess.Popen([sys.executable, "-m", "absmc.cli", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})


def _ended(proc, signum, children):
    """Wait for ``proc``; check the status, the one error line and that no child is left."""
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err, err
    name = "" if signum == signal.SIGINT else f" ({signal.Signals(signum).name})"
    assert err.strip().splitlines()[-1] == f"absmc: interrupted{name}", err
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c in children if _alive(c)], "a child process was left running"
    return out, err


@needs_proc
@pytest.mark.slow
@pytest.mark.xdist_group("viewer")  # one live viewer at a time: it takes port 7000 or next
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT],
                         ids=lambda n: n.name)
def test_a_signal_stops_the_live_viewer_and_its_server(tmp_path, signum):
    proc = _absmc("track", "paper", "--duration", "0.2", "--viz", "--out", "out", cwd=tmp_path)
    try:
        for line in proc.stdout:
            if "live Meshcat viewer at" in line:
                break
        port = int(re.search(r"127\.0\.0\.1:(\d+)", line).group(1))
        children = _descendants(proc.pid)
        assert _listening(port) and children
        proc.send_signal(signum)
        _ended(proc, signum, children)
        assert not _listening(port)
        assert (tmp_path / "out" / "metrics.json").exists()  # the run's outputs stay
    finally:
        proc.kill()


@needs_proc
@pytest.mark.slow
@pytest.mark.xdist_group("viewer")
def test_the_viewer_server_stops_by_itself_when_absmc_is_killed(tmp_path):
    proc = _absmc("track", "paper", "--duration", "0.2", "--viz", "--out", "out", cwd=tmp_path)
    try:
        for line in proc.stdout:
            if "live Meshcat viewer at" in line:
                break
        children = _descendants(proc.pid)
        assert children
    finally:
        proc.kill()  # SIGKILL: no clean-up runs
        proc.communicate()
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c in children if _alive(c)], "the orphaned server kept running"


@needs_proc
@pytest.mark.slow
@pytest.mark.xdist_group("dask")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=lambda n: n.name)
def test_a_signal_mid_sweep_stops_the_local_cluster(tmp_path, signum):
    # 400 trials: some 20 s on the compiled loop, so the signal comes mid-sweep
    proc = _absmc("montecarlo", "paper", "-n", "400", "--duration", "1", "--workers", "1",
                  "--out", "out", cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not _descendants(proc.pid):  # the cluster's worker process
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        time.sleep(2.0)  # into the trials
        children = _descendants(proc.pid)
        proc.send_signal(signum)
        _ended(proc, signum, children)
        assert not (tmp_path / "out" / "trials.csv").exists()
    finally:
        proc.kill()


INTERRUPT_IN_TRIMESH = """
import importlib.abc, os, signal, sys

class Interrupt(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "trimesh.voxel":  # imported inside trimesh's `except BaseException`
            os.kill(os.getpid(), signal.SIGINT)

sys.meta_path.insert(0, Interrupt())
from absmc.cli import run
sys.argv = ["absmc", "info", "paper"]
run()
"""


def test_sigint_that_trimesh_swallows_still_interrupts(tmp_path):
    res = subprocess.run([sys.executable, "-c", INTERRUPT_IN_TRIMESH], cwd=tmp_path, text=True,
                         capture_output=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 130, res.stderr
    assert res.stderr.strip().splitlines() == ["absmc: interrupted"]
    assert res.stdout == ""  # info printed nothing: the command stopped


def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path):
    """`absmc check … | head`: stdout's pipe closes early; no traceback, SIGPIPE's status."""
    csv = Path(__file__).resolve().parent.parent / "docs" / "examples" / "ur5_moving_ends.csv"
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line
    with os.fdopen(write, "wb") as stdout:
        run = subprocess.run([sys.executable, "-m", "absmc.cli", "check", "ur5", str(csv),
                              "--out", str(tmp_path / "check")], stdout=stdout,
                             stderr=subprocess.PIPE, text=True, timeout=300)
    assert run.returncode == 128 + signal.SIGPIPE and run.stderr == "", run.stderr
