"""The README's controller comparison: runs of ``absmc track ... --controller all``, side by side.

Usage::

    absmc track ur5 --controller all --out out/all
    absmc track ur5 --controller all --payload 2 --out out/all_payload
    python scripts/controllers_table.py out/all out/all_payload

Per controller and run, the worst joint of each metric of docs/design.md §6 in the run's
metrics.json: settling time of q [s] ("never" when a joint does not settle), steady RMS of
z1 [rad], chattering amplitude [N·m] and the torque's total variation per second [N·m/s].
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _cells(entry: dict) -> list[str]:
    settled = all(entry["settled"])
    return [f"{max(entry['settling_time_s']):.2f}" if settled else "never",
            f"{max(entry['rms_error_rad']):.1e}", f"{max(entry['chatter_amplitude_Nm']):.2g}",
            f"{max(entry['torque_variation_Nm_per_s']):.3g}"]


def table(folders: list[Path]) -> str:
    """The markdown table of the runs in ``folders`` (one metrics.json each)."""
    runs = [json.loads((folder / "metrics.json").read_text()) for folder in folders]
    head = ["controller"]
    for run in runs:
        payload = run["scenario"].get("payload_kg", 0.0)
        tag = f"{payload:g} kg payload" if payload else "nominal"
        head += [f"settling [s], {tag}", f"steady RMS z1 [rad], {tag}",
                 f"chattering [N·m], {tag}", f"TV of τ [N·m/s], {tag}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in runs[0]["controllers"]:
        row = [f"`{name}`"]
        for run in runs:
            row += _cells(run["controllers"][name])
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table([Path(p) for p in sys.argv[1:]]))
