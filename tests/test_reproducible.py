"""The same command and seed give bit-identical run.npz and metrics.json."""

import pytest

from absmc.cli import main


@pytest.mark.parametrize("args", [["paper", "--duration", "0.5"],
                                  pytest.param(["track", "ur5", "--duration", "0.3", "--seed", "3"],
                                               marks=pytest.mark.slow)])
def test_same_command_same_bytes(args, tmp_path):
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        assert main([*args, "--out", str(out)]) == 0
        outs.append(out)
    for name in ("run.npz", "metrics.json"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name


def test_another_seed_changes_the_run(tmp_path):
    for seed in ("0", "1"):
        assert main(["paper", "--duration", "0.3", "--seed", seed, "--out",
                     str(tmp_path / seed)]) == 0
    assert (tmp_path / "0" / "run.npz").read_bytes() != (tmp_path / "1" / "run.npz").read_bytes()
