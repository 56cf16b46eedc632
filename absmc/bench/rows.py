"""The bench's rows: one per trial, the interface of its statistics and report (design §14.2).

A trial is one (controller, robot, plant, scenario, seed) cell of the grid
(:mod:`absmc.bench.grid`); its row holds the per-trial scalars below, floats in SI units,
"worst joint" the largest over the controlled joints. A trial that diverged or that the
safety layer faulted has ``diverged``/``faulted`` set, ``error`` saying why, and NaN in
every metric. rows.csv holds the rows in the grid's order, floats written with
``repr`` (so they read back bit for bit, NaN as ``nan``), booleans ``True``/``False``.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from absmc.errors import ConfigurationError

#: Every field of a row, in the order of rows.csv, with what it holds (docs/design.md §14.2).
ROW_FIELDS: dict[str, str] = {
    "controller": "registered controller name (absmc.CONTROLLERS)",
    "robot": "robot spec: paper, an example-robot-data name or a URDF path",
    "plant": "pinocchio (the controller's model itself) or mujoco (the same URDF in MuJoCo, "
             "mismatched, design §14.1)",
    "scenario": "scenario name (absmc.bench.scenarios.SCENARIOS)",
    "seed": "the trial's seed (disturbance, noise, mass draw), a whole number >= 0",
    "diverged": "the run diverged or the plant's simulator stopped (bool); metrics are NaN",
    "faulted": "the safety layer faulted and ended the run (bool); metrics are NaN",
    "error": "why the run diverged or faulted; empty when fine",
    "rms_error_rad": "RMS of z1 over the steady window (second half), worst joint [rad] "
                     "(absmc.metrics, design §6)",
    "iae_rad_s": "integral of |z1| dt over the whole run, worst joint [rad s]",
    "ise_rad2_s": "integral of z1^2 dt over the whole run, worst joint [rad^2 s]",
    "max_abs_error_rad": "max |z1| over the whole run, worst joint [rad]",
    "settling_time_s": "position settling time (2 % band, design §6), worst joint [s]; NaN "
                       "if some joint never settles",
    "tau_sq_integral_N2m2s": "integral of sum_j tau_j^2 dt over the whole run [N^2 m^2 s]",
    "torque_variation_Nm_per_s": "sum_j sum_k |tau_j[k+1] - tau_j[k]| / T over the whole "
                                 "run [N m / s]",
    "peak_abs_torque_Nm": "max |tau| over joints and the whole run [N m]",
    "peak_abs_torque_rate_Nm_per_s": "max |tau[k+1] - tau[k]| / h over joints and the run "
                                     "[N m / s]",
    "observer_error_rms_Nm": "RMS of d_hat - d_lumped over the steady window, worst joint "
                             "[N m]; NaN without an observer",
    "cost_J": "the tuner's per-trial cost J = e + 0.1 c (absmc.tune.objective.trial_cost, "
              "design §13.2), dimensionless; NaN when diverged or faulted",
    "torque_limit_violations": "samples with some |tau| above its effort limit (int); -1 "
                               "when the run diverged",
    "gains_source": "rule (the controller's default rule) or file (--gains-file)",
}

#: The fields of each type (the others are floats).
STR_FIELDS = ("controller", "robot", "plant", "scenario", "error", "gains_source")
BOOL_FIELDS = ("diverged", "faulted")
INT_FIELDS = ("seed", "torque_limit_violations")
FLOAT_FIELDS = tuple(k for k in ROW_FIELDS
                     if k not in STR_FIELDS + BOOL_FIELDS + INT_FIELDS)
#: The metric fields: NaN in a row that diverged or faulted.
METRIC_FIELDS = FLOAT_FIELDS


def check_row(row: dict) -> dict:
    """``row`` with exactly :data:`ROW_FIELDS`' keys, each of its type (ConfigurationError)."""
    if list(row) != list(ROW_FIELDS):
        raise ConfigurationError(f"a bench row has keys {sorted(set(row) ^ set(ROW_FIELDS))} "
                                 "wrong: it must have ROW_FIELDS' keys in their order")
    for key in ROW_FIELDS:
        value = row[key]
        kind = (str if key in STR_FIELDS else bool if key in BOOL_FIELDS
                else int if key in INT_FIELDS else float)
        if type(value) is not kind:
            raise ConfigurationError(f"bench row field {key} = {value!r} is not a {kind.__name__}")
    return row


def _text(value) -> str:
    """One CSV cell: ``repr`` of a float (exact, ``nan``), ``str`` of the others."""
    return repr(value) if isinstance(value, float) else str(value)


def rows_csv(rows: list[dict]) -> str:
    """rows.csv's text: a header of :data:`ROW_FIELDS`, one line per row, in ``rows``' order."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(ROW_FIELDS)
    for row in rows:
        writer.writerow([_text(row[k]) for k in ROW_FIELDS])
    return buffer.getvalue()


def parse_value(key: str, text: str):
    """A CSV cell of field ``key`` back as its type."""
    if key in STR_FIELDS:
        return text
    if key in BOOL_FIELDS:
        if text not in ("True", "False"):
            raise ConfigurationError(f"rows.csv: {key} = {text!r} is not True or False")
        return text == "True"
    try:
        return int(text) if key in INT_FIELDS else float(text)
    except ValueError:
        raise ConfigurationError(f"rows.csv: {key} = {text!r} is not a number") from None


def read_rows(path: str | Path) -> list[dict]:
    """The rows of a rows.csv, typed as the bench made them.

    Raises:
        ConfigurationError: The file's header is not :data:`ROW_FIELDS`, or a cell is not
            of its field's type.
    """
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != list(ROW_FIELDS):
            raise ConfigurationError(f"{path}: not a bench rows.csv (its header is not "
                                     "absmc.bench.rows.ROW_FIELDS)")
        return [{k: parse_value(k, v) for k, v in zip(header, line, strict=True)}
                for line in reader]


def failed_row(cell_fields: dict, *, diverged: bool, faulted: bool, error: str,
               violations: int) -> dict:
    """The row of a trial that diverged or faulted: NaN metrics."""
    row = dict.fromkeys(ROW_FIELDS)
    row.update({k: cell_fields[k] for k in ("controller", "robot", "plant", "scenario", "seed",
                                             "gains_source")})
    row.update(diverged=diverged, faulted=faulted, error=error,
               torque_limit_violations=int(violations))
    for key in METRIC_FIELDS:
        row[key] = math.nan
    return row
