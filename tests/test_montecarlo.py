"""Monte Carlo sweeps through a Dask LocalCluster (the same path a remote cluster takes)."""

import csv
import json
import math

import pytest

from absmc.cli import main
from absmc.errors import DivergenceError
from absmc.montecarlo import MonteCarloConfig, percentiles, run_sweep, run_trial

CONFIG = MonteCarloConfig(robot="paper", trials=3, duration=0.4, seed=7,
                          controllers=("ndo_absmc", "smc"))


@pytest.fixture(scope="module")
def rows():
    return run_sweep(CONFIG, workers=2)


@pytest.mark.slow
@pytest.mark.xdist_group("dask")  # one Dask cluster at a time; `rows` computed once
def test_local_cluster_sweep_matches_the_trials_run_here(rows):
    assert [(r["trial"], r["controller"]) for r in rows] == [
        (t, c) for t in range(3) for c in ("ndo_absmc", "smc")]
    again = run_trial(CONFIG, 1)  # the same seeded draw, in this process
    for here, there in zip(again, rows[2:4], strict=True):
        assert here == there
    assert len({r["rms_error_rad"] for r in rows if r["controller"] == "smc"}) == 3


@pytest.mark.slow
@pytest.mark.xdist_group("dask")
def test_percentiles_are_ordered(rows):
    stats = percentiles(rows, CONFIG.controllers)
    for entry in stats.values():
        assert entry["trials"] == 3 and entry["diverged"] == 0
        for key in ("rms_error_rad", "max_abs_torque_Nm"):
            p = entry[key]
            assert p["p50"] <= p["p95"] <= p["p100"]


def test_a_diverging_trial_is_a_row_not_a_crash(monkeypatch):
    import absmc.track

    def diverge(robot, scenario, progress=None):
        raise DivergenceError(0.25, "joint2", "velocity is not finite")

    monkeypatch.setattr(absmc.track, "run_track", diverge)
    (row,) = run_trial(MonteCarloConfig(robot="paper", trials=1, controllers=("smc",)), 0)
    assert row["diverged"] is True and "t = 0.2500 s on joint 'joint2'" in row["error"]
    assert all(math.isnan(row[k]) for k in ("rms_error_rad", "max_abs_torque_Nm"))


@pytest.mark.slow
@pytest.mark.xdist_group("dask")
def test_montecarlo_command_writes_table_csv_and_boxplot(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "paper", "-n", "2", "--duration", "0.3", "--out", str(out),
                 "--controller", "ndo_absmc"]) == 0
    with open(out / "trials.csv", encoding="utf-8") as f:
        assert len(list(csv.DictReader(f))) == 2
    assert (out / "boxplot.png").stat().st_size > 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["percentiles"]["ndo_absmc"]["trials"] == 2 and doc["retried_trials"] == 0
    assert "0 trials retried after a lost worker" in (out / "summary.md").read_text()
    stdout = capsys.readouterr().out
    assert "| ndo_absmc | rms_error_rad |" in stdout
    assert stdout.splitlines()[-2] == "0 trials retried after a lost worker"


def test_unreachable_scheduler_is_one_line(tmp_path, capsys):
    code = main(["montecarlo", "paper", "-n", "1", "--duration", "0.2", "--out",
                 str(tmp_path), "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err.strip().splitlines()[-1]


def _worker_settings(dask_worker):
    import dask

    import absmc.montecarlo as montecarlo

    return ({key: dask.config.get(key) for key in montecarlo.LOCAL_WORKER_CONFIG},
            sorted(dask_worker.periodic_callbacks))


@pytest.mark.slow
@pytest.mark.xdist_group("dask")
def test_the_local_clusters_workers_run_with_a_quiet_event_loop():
    from distributed import Client

    import absmc.montecarlo as montecarlo

    cluster = montecarlo._local_cluster()
    try:
        with Client(cluster) as client:
            cluster.scale(1)
            client.wait_for_workers(1, timeout=60)
            ((settings, callbacks),) = client.run(_worker_settings).values()
    finally:
        cluster.close()
    assert settings == montecarlo.LOCAL_WORKER_CONFIG
    assert "profile" not in callbacks and "heartbeat" in callbacks


@pytest.mark.xdist_group("dask")
def test_two_local_clusters_listen_on_loopback_ports_of_their_own(recwarn):
    """No dashboard; the scheduler's HTTP server on a free port, not 8787 (a second warned)."""
    from absmc.cluster import local_cluster

    clusters = [local_cluster(), local_cluster()]
    try:
        ports = {(c.scheduler.http_server.address, c.scheduler.http_server.port)
                 for c in clusters}
    finally:
        for c in clusters:
            c.close()
    assert len(ports) == 2 and all(host == "127.0.0.1" and port != 8787 for host, port in ports)
    assert not [w for w in recwarn if "already in use" in str(w.message)]
