"""absmc bench on Dask: a LocalCluster, and a hand-started cluster losing a worker mid-run.

The scheduler and two ``--no-nanny`` workers are tests/test_distributed.py's (real
processes on 127.0.0.1; a killed worker stays dead); rows.csv must be the bytes of the
local cluster's run (docs/design.md §14.4).
"""

from __future__ import annotations

import pytest
from test_distributed import HandStartedCluster, _kill_mid_trial

from absmc.bench import bench

#: Six trials of about 2 s each on one core: long enough to see one in flight on a worker
#: whose compute thread holds the GIL (its replies to call_stack come late).
GRID = dict(controllers=["ndo_absmc", "smc"], robots=["paper"], plants=["pinocchio"],
            scenarios=["nominal"], seeds=3, duration=30.0)

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("dask")]


def test_a_worker_killed_mid_bench_changes_no_byte_of_rows_csv(tmp_path):
    local = bench(out=tmp_path / "local", workers=2, **GRID)
    assert local.computed == 6 and local.retried == 0
    cluster = HandStartedCluster()
    try:
        cluster.start(tmp_path)
        killer = _kill_mid_trial(cluster)

        def progress(stage, done, total):
            if stage == "cells" and not killer.killed:
                killer("cells", done / total)

        remote = bench(out=tmp_path / "remote", scheduler=cluster.address, progress=progress,
                       **GRID)
    finally:
        cluster.close()
    assert len(killer.killed) == 1 and remote.retried >= 1 and remote.computed == 6
    assert ((tmp_path / "remote" / "rows.csv").read_bytes()
            == (tmp_path / "local" / "rows.csv").read_bytes())
