"""scripts/benchmark.py runs end to end and writes every number the README quotes.

A smoke test with one timing round: it checks that the numbers exist and are finite, not
what they are (speed is measured by running the script, never in a test).
"""

import importlib.util
import json
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "benchmark.py"


@pytest.mark.slow
def test_benchmark_writes_every_number(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("benchmark", SCRIPT)
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    out = tmp_path / "bench.json"
    benchmark.main(["--rounds", "1", "--json", str(out), "--sweep-trials", "2"])
    doc = json.loads(out.read_text())
    assert [r["robot"] for r in doc["robots"]] == ["paper", "ur5", "xarm7"]
    for r in doc["robots"]:
        assert r["compiled"]
        for key in ("a_pinocchio_us", "b_ndo_absmc_over_a", "b_bindings_ndo_absmc_over_a",
                    "compiled_passes_and_call_over_a", "c_lean_us", "d_lean_real_time_factor",
                    "d_paper_pattern_real_time_factor"):
            assert math.isfinite(r[key]) and r[key] > 0, key
        assert math.isfinite(r["kernel_work_over_a"])  # a difference: one round may be noisy
    assert set(doc["startup"]) == {"import_absmc_s", "first_step_warm_cache_s",
                                   "first_step_cold_cache_s"}
    assert [r["nv"] for r in doc["joints"]] == [2, 6, 7, 14, 32]
    assert all(r["path"] == "native" and r["b_over_a_moving"] > 0 for r in doc["joints"])
    mc = doc["montecarlo_ur5"]
    for key in ("trial_s", "stepping_s", "trial_over_stepping"):
        assert math.isfinite(mc[key]) and mc[key] > 0, key
    assert mc["sweep"]["trials"] == 2 and mc["sweep"]["sweep_over_floor"] > 0
    printed = capsys.readouterr().out
    assert "| ur5 (6 joints) |" in printed and f"wrote {out}" in printed
