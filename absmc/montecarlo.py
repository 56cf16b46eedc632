"""Monte Carlo robustness sweeps: N seeded trials of model error, noise and disturbance.

Each trial i draws, from seed ``seed + i``: the plant's body masses and inertias within
±``mass_error`` (:meth:`Robot.perturbed`), the sensor noise (:class:`Sensor`) and the
random part of the disturbance (:func:`absmc.track.track_setup`), then runs every
controller on the same draw. Trials run on a Dask distributed cluster: a
``LocalCluster`` of worker processes on this machine by default, or the scheduler at
``tcp://HOST:PORT`` — the same code path either way.
"""

from __future__ import annotations

import csv
import functools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from absmc.errors import AbsmcError, ConfigurationError
from absmc.output import prepare_out_dir, write_atomically, write_json, write_text

#: Per-trial numbers (worst joint) kept in the table.
METRICS = ("rms_error_rad", "settling_time_s", "chatter_amplitude_Nm", "max_abs_torque_Nm")
PERCENTILES = (50, 95, 100)


@dataclass(frozen=True)
class MonteCarloConfig:
    """One sweep.

    Attributes:
        robot: ``"paper"``, an example-robot-data name or a URDF path.
        trials: Number of trials N.
        seed: Seed of trial 0; trial i uses ``seed + i``.
        duration: Run length of each trial [s].
        dt: Control period [s].
        mass_error: Spread X of the plant's mass/inertia factors, in [0, 1).
        q_noise_std: Position noise std [rad].
        v_noise_std: Velocity noise std [rad/s].
        controllers: Short names of the controllers each trial runs.
    """

    robot: str
    trials: int = 20
    seed: int = 0
    duration: float = 5.0
    dt: float = 1e-3
    mass_error: float = 0.1
    q_noise_std: float = 1e-5
    v_noise_std: float = 1e-4
    controllers: tuple[str, ...] = ("ndo_absmc", "absmc")

    def __post_init__(self):
        if int(self.trials) != self.trials or self.trials < 1:
            raise ConfigurationError(f"trials = {self.trials!r} must be a whole number ≥ 1")


@functools.lru_cache(maxsize=4)
def _robot(spec: str):
    from absmc.robot import load_robot

    return load_robot(spec)


def run_trial(config: MonteCarloConfig, trial: int) -> list[dict]:
    """Run every controller on trial ``trial``'s draw; one row per controller.

    A trial that diverges gives a row with ``diverged`` set and NaN metrics, not an
    exception, so one bad draw does not stop the sweep.
    """
    import warnings

    from absmc.sensors import Sensor
    from absmc.track import TrackScenario, run_track, track_metrics

    seed = config.seed + trial
    robot = _robot(config.robot)
    rows = []
    for name in config.controllers:
        scenario = TrackScenario(
            duration=config.duration, dt=config.dt, seed=seed, controllers=(name,),
            mass_error=config.mass_error,
            sensor=Sensor(q_noise_std=config.q_noise_std, v_noise_std=config.v_noise_std,
                          seed=seed))
        row = {"trial": trial, "seed": seed, "controller": name}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                setup, _, results = run_track(robot, scenario)
            m = track_metrics(setup, results)[name]
            row.update(diverged=False, settled=all(m.settled),
                       rms_error_rad=max(m.rms_error_rad),
                       settling_time_s=max(m.settling_time_s),
                       chatter_amplitude_Nm=max(m.chatter_amplitude_Nm),
                       max_abs_torque_Nm=max(m.max_abs_torque_Nm),
                       torque_limit_violations=results[name].torque_limit_violations,
                       error="")
        except AbsmcError as exc:
            row.update(diverged=True, settled=False, torque_limit_violations=-1,
                       error=str(exc), **{k: math.nan for k in METRICS})
        rows.append(row)
    return rows


def run_sweep(config: MonteCarloConfig, scheduler: str | None = None, workers: int = 2,
              progress: Callable[[str, float], None] | None = None) -> list[dict]:
    """All trials on a Dask cluster, rows sorted by (trial, controller order).

    Args:
        config: The sweep.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler; a LocalCluster of
            ``workers`` processes bound to 127.0.0.1 when ``None``.
        workers: Worker processes of the LocalCluster.
        progress: Called with ("trials", fraction done).

    Raises:
        ConfigurationError: The scheduler cannot be reached.
    """
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout="5s")
    except OSError as exc:
        raise ConfigurationError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    try:
        futures = client.map(run_trial, [config] * config.trials, range(config.trials),
                             pure=False)
        rows = []
        for done, future in enumerate(as_completed(futures), start=1):
            rows.extend(future.result())
            if progress is not None:
                progress("trials", done / config.trials)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    order = {c: i for i, c in enumerate(config.controllers)}
    return sorted(rows, key=lambda r: (r["trial"], order[r["controller"]]))


def percentiles(rows: list[dict], controllers: tuple[str, ...]) -> dict:
    """Median, 95th percentile and worst of each metric per controller (finite trials)."""
    out = {}
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name]
        entry = {"trials": len(mine), "diverged": sum(r["diverged"] for r in mine),
                 "settled": sum(r["settled"] for r in mine)}
        for key in METRICS:
            values = np.array([r[key] for r in mine if not r["diverged"]], dtype=float)
            entry[key] = ({f"p{p}": float(np.percentile(values, p)) for p in PERCENTILES}
                          if values.size else None)
        out[name] = entry
    return out


def summary_table(stats: dict) -> str:
    """Markdown table of the percentiles."""
    rows = ["| controller | metric (worst joint) | median | 95th | worst | diverged | settled |",
            "|---|---|---|---|---|---|---|"]
    for name, entry in stats.items():
        for key in METRICS:
            p = entry[key]
            cells = ("—", "—", "—") if p is None else tuple(
                f"{p[f'p{q}']:.3g}" for q in PERCENTILES)
            rows.append(f"| {name} | {key} | {' | '.join(cells)} | {entry['diverged']}/"
                        f"{entry['trials']} | {entry['settled']}/{entry['trials']} |")
    return "\n".join(rows)


def write_outputs(out: Path, config: MonteCarloConfig, rows: list[dict]) -> dict[str, Path]:
    """trials.csv, boxplot.png, summary.md and summary.json (last)."""
    out = prepare_out_dir(out, clear=True)
    stats = percentiles(rows, config.controllers)
    paths = {}
    fields = list(rows[0])

    def write_csv(p: Path):
        with open(p, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)

    paths["trials.csv"] = write_atomically(out / "trials.csv", write_csv)
    paths["boxplot.png"] = write_atomically(out / "boxplot.png",
                                            lambda p: _boxplot(rows, config.controllers, p))
    paths["summary.md"] = write_text(out / "summary.md", f"# absmc montecarlo {config.robot}"
                                     f"\n\n{summary_table(stats)}\n")
    paths["summary.json"] = write_json(out / "summary.json", {
        "config": asdict(config), "percentiles": _finite(stats)})
    return paths


def _finite(obj):
    """NaN-free copy for JSON."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _boxplot(rows: list[dict], controllers: tuple[str, ...], path: Path) -> Path:
    from absmc.figures import COLOURS, pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.8))
    for ax, key in zip(axes, METRICS, strict=True):
        data = [[r[key] for r in rows if r["controller"] == c and not r["diverged"]]
                for c in controllers]
        box = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(controllers) + 1), controllers)
        for patch, c in zip(box["boxes"], controllers, strict=True):
            patch.set_facecolor(COLOURS.get(c, "tab:gray"))
        ax.set_yscale("log")
        ax.set_title(key, fontsize=9)
    fig.suptitle(f"{len(rows) // len(controllers)} seeded trials (worst joint per trial)")
    return save_figure(fig, path)
