"""scripts/controllers_table.py: the README's comparison from two runs' metrics.json."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
import controllers_table  # noqa: E402


def _run(folder: Path, payload: float, settled: list[bool]) -> Path:
    folder.mkdir()
    entry = {"settling_time_s": [0.4, 0.5], "settled": settled, "rms_error_rad": [1e-4, 3e-4],
             "chatter_amplitude_Nm": [0.001, 0.002], "torque_variation_Nm_per_s": [3.0, 4.0]}
    doc = {"scenario": {"payload_kg": payload}, "controllers": {"ndo_absmc": entry}}
    (folder / "metrics.json").write_text(json.dumps(doc))
    return folder


def test_the_table_has_the_worst_joint_of_each_run(tmp_path):
    text = controllers_table.table([_run(tmp_path / "a", 0.0, [True, True]),
                                    _run(tmp_path / "b", 2.0, [True, False])])
    header, rule, row = text.splitlines()
    assert "settling [s], nominal" in header and "2 kg payload" in header
    assert row == "| `ndo_absmc` | 0.50 | 3.0e-04 | 0.002 | 4 | never | 3.0e-04 | 0.002 | 4 |"
