"""absmc tune on a hand-started Dask cluster, a worker killed mid-study: the local gains file.

The scheduler and two ``--no-nanny`` workers are tests/test_distributed.py's (real
processes on 127.0.0.1; a killed worker stays dead); the study must write the bytes of
the gains file a LocalCluster's run writes (docs/design.md §13.3).
"""

from __future__ import annotations

import pytest
from test_distributed import HandStartedCluster, _kill_mid_trial

import absmc

#: Trials of a second or more on one core: long enough to see one in flight on a worker
#: whose compute thread holds the GIL (its replies to call_stack come late), and kill it
#: (the paper arm's trial on the compiled loop, sensor included: about 1.5 s for 120 s).
TUNE = dict(budget=4, trials=2, seed=5, duration=120.0, batch=4)

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("dask")]


def test_a_worker_killed_mid_study_changes_no_byte_of_the_gains_file(tmp_path):
    local = absmc.tune("paper", "ndo_absmc", out=tmp_path / "local", workers=2, **TUNE)
    assert local.times.retried == 0
    cluster = HandStartedCluster()
    try:
        cluster.start(tmp_path)
        killer = _kill_mid_trial(cluster)

        def progress(stage, done, total, best):
            if stage == "trials" and not killer.killed:
                killer("trials", done / total)

        remote = absmc.tune("paper", "ndo_absmc", out=tmp_path / "remote",
                            scheduler=cluster.address, progress=progress, **TUNE)
    finally:
        cluster.close()
    assert len(killer.killed) == 1 and remote.times.retried >= 1
    assert ((tmp_path / "remote" / "gains.toml").read_bytes()
            == (tmp_path / "local" / "gains.toml").read_bytes())
    assert remote.candidates == local.candidates and remote.held_out == local.held_out
