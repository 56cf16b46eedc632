"""``absmc tune``: a controller's gains by Optuna over seeded Monte Carlo trials (§13)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from absmc.cli.options import _default_out, _joints, _plant_spec
from absmc.cli.signals import _stop


class TuneProgress:
    """The study's progress on stderr: candidates done, best so far, time left.

    ``headline`` first, once the output folder and the study are checked (stage
    "resumed"); a line after each batch; every report (each trial too) is also where a
    stop signal is taken (:data:`absmc.cli.signals._stop`).
    """

    def __init__(self, headline: str, stream=sys.stderr):
        self.stream, self.headline = stream, headline
        self._start, self._first = time.perf_counter(), 0

    def __call__(self, stage: str, done: int, total: int, best) -> None:
        """Report ``done`` of ``total`` at ``stage`` (:data:`absmc.tune.run.Progress`)."""
        _stop.check()
        if stage == "resumed":
            self._start, self._first = time.perf_counter(), done
            self.stream.write(self.headline + "\n")
            if done:
                self.stream.write(f"  resuming: {done} candidates in the study, best "
                                  f"{best:.4g}\n")
        elif stage == "candidates":
            self.stream.write(f"  candidates {done}/{total}  best {best:.4g}"
                              f"{self._left(done, total)}\n")
        elif stage == "held-out" and done == total:
            self.stream.write(f"  held-out trials {done}/{total}\n")
        else:
            return
        self.stream.flush()

    def _left(self, done: int, total: int) -> str:
        """``  1 min 20 s left``, from this run's pace; empty before it has one."""
        if done <= self._first or done >= total:
            return ""
        left = (time.perf_counter() - self._start) / (done - self._first) * (total - done)
        minutes, seconds = divmod(int(round(left)), 60)
        return f"  {minutes} min {seconds} s left" if minutes else f"  {seconds} s left"


def _tune_config(args):
    """The :class:`absmc.tune.TuneConfig` of the command's flags (checked there)."""
    from absmc.tune import TuneConfig

    plant = _plant_spec(args)
    mass_error = args.mass_error if args.mass_error is not None else (0.0 if plant else 10.0)
    joints = _joints(args)
    return TuneConfig(robot=str(args.robot), controller=args.controller, budget=args.budget,
                      trials=args.trials, seed=args.seed, duration=args.duration,
                      mass_error=mass_error / 100.0, q_noise_std=args.q_noise,
                      v_noise_std=args.v_noise, payload_kg=args.payload,
                      delay_steps=args.delay, rate_limit_per_s=args.rate_limit,
                      sampler=args.sampler, batch=args.batch,
                      held_out=args.held_out,
                      joints=joints if isinstance(joints, str) else tuple(joints),
                      mount_fixed=args.mount_fixed, plant=plant).absolute()


def _cmd_tune(args) -> int:
    from absmc.tune import run_tune

    config = _tune_config(args)
    out = args.out or _default_out(f"tune-{Path(str(args.robot)).stem}-{config.controller}")
    where = args.scheduler or f"a local Dask cluster of {args.workers} processes"
    headline = (f"absmc tune {args.robot} --controller {config.controller}: {config.budget} "
                f"candidates × {config.trials} trials, {config.duration:g} s each, "
                f"{config.sampler}, on {where}")
    t0 = time.perf_counter()
    result = run_tune(config, out, scheduler=args.scheduler, workers=args.workers,
                      progress=TuneProgress(headline))
    sys.stderr.flush()
    held = result.held_out
    print(f"best candidate {result.best_candidate}: score {result.best_score:.4g} (default "
          f"rule {result.default_score:.4g}); held-out: {held['tuned']['score']:.4g} (default "
          f"rule {held['default']['score']:.4g})")
    print("factors on the default rule: " + ", ".join(
        f"{name} {factor:.3g}" for name, factor in result.best_factors.items()))
    print(f"wrote {len(result.paths)} files to {Path(out)}/ ({', '.join(result.paths)}) "
          f"in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0
