"""How the ndo_absmc step scales with the number of joints (docs/design.md §8).

For nv = 2 (the paper's arm), 6 (UR5), 7 (xArm7), 14 (Baxter's two arms, a tree of two
branches) and 32 (Talos, base fixed, every joint: a tree of five branches), in one process:

(a) the Pinocchio calls one step needs (CRBA, Coriolis matrix, gravity), bare, from Python;
(b) one full ``ctrl(q, v, q_d, v_d, a_d)`` call of ``make_controller("ndo_absmc", ...)`` on
    its path (``ctrl.path``: native when absmc._native is built).

Both are timed in each round; the ratio is the median of the per-round ratios, since the
machine is noisy. "held" repeats one sample, as scripts/benchmark.py does; "moving" cycles
through the samples of 1 s of the reference at 1 kHz, so that the observer's ‖Ṁ‖₂ and
λmax(M) checks (docs/design.md §3.4) meet new matrices as in a run.

Usage::

    python scripts/bench_joints.py [--rounds 31]
"""

from __future__ import annotations

import argparse
import itertools
import timeit
import warnings

import numpy as np
import pinocchio as pin

import absmc

BAXTER_ARMS = [f"{side}_{joint}" for side in ("left", "right")
               for joint in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
#: (label, load_robot's spec, its keyword arguments).
CASES = (("paper", "paper", {}), ("ur5", "ur5", {}), ("xarm7", "xarm7", {}),
         ("baxter arms", "baxter", {"joints": BAXTER_ARMS}),
         ("talos fixed, all", "talos", {"mount_fixed": True, "joints": "all"}))
SAMPLES = 1000  # of the moving case: 1 s at 1 kHz


def _per_call(f, number: int) -> float:
    return timeit.timeit(f, number=number) / number * 1e6


def paired(f_ref, f, rounds: int, number: int = 2000) -> tuple[float, float, float]:
    """(median µs of ``f_ref``, of ``f``, median per-round ratio f / f_ref), after a warm-up."""
    for _ in range(number // 2):
        f_ref()
        f()
    ref, this = [], []
    for _ in range(rounds):
        ref.append(_per_call(f_ref, number))
        this.append(_per_call(f, number))
    return (float(np.median(ref)), float(np.median(this)),
            float(np.median(np.array(this) / np.array(ref))))


def case(spec: str, kwargs: dict):
    """Robot, gains and ``SAMPLES`` samples (q, v, q_d, v_d, a_d) near the reference."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # example-robot-data's URDF inertia warnings
        robot = absmc.load_robot(spec, **kwargs)
    if spec == "paper":
        gains, reference = absmc.Gains.paper(), absmc.paper_reference()
    else:
        reference = absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi,
                                            center=robot.q_home)
        gains = absmc.Gains.for_robot(robot)  # docs/design.md §7's default rule
    rng = np.random.default_rng(0)
    dq, dv = rng.uniform(-0.05, 0.05, robot.nq), rng.uniform(-0.1, 0.1, robot.nv)
    samples = []
    for k in range(SAMPLES):
        q_d, v_d, a_d = reference(0.3 + 1e-3 * k)
        samples.append((q_d + dq, v_d + dv, q_d, v_d, a_d))
    return robot, gains, samples


def _pair(robot, gains, samples, rounds: int) -> tuple[float, float, float, str]:
    """:func:`paired` of (a) and (b) cycling through ``samples``; and (b)'s path.

    One sample is used as scripts/benchmark.py does; more are taken in turn by both sides.
    """
    m, d = robot.model, robot.data
    ctrl = absmc.make_controller("ndo_absmc", robot, gains)
    ctrl.reset(samples[0][0], samples[0][1])
    if len(samples) == 1:
        sample = samples[0]
        q, v = sample[:2]

        def pinocchio_calls():
            pin.crba(m, d, q)
            pin.computeCoriolisMatrix(m, d, q, v)
            pin.computeGeneralizedGravity(m, d, q)

        def step():
            ctrl(*sample)
    else:
        for_a, for_b = itertools.cycle(samples), itertools.cycle(samples)

        def pinocchio_calls():
            q, v = next(for_a)[:2]
            pin.crba(m, d, q)
            pin.computeCoriolisMatrix(m, d, q, v)
            pin.computeGeneralizedGravity(m, d, q)

        def step():
            ctrl(*next(for_b))
    return (*paired(pinocchio_calls, step, rounds), ctrl.path.name)


def bench_case(label: str, spec: str, kwargs: dict, rounds: int) -> dict:
    """(a), (b) [µs] and (b)/(a), held and moving, for one robot."""
    robot, gains, samples = case(spec, kwargs)
    out = {"robot": label, "nv": robot.nv}
    for mode, used in (("held", samples[:1]), ("moving", samples)):
        a, b, ratio, out["path"] = _pair(robot, gains, used, rounds)
        out[f"a_{mode}_us"], out[f"b_{mode}_us"], out[f"b_over_a_{mode}"] = a, b, ratio
    return out


def main(argv=None) -> list[dict]:
    """Print nv, (a), (b) and (b)/(a) for each case; return the rows."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=31, help="timing rounds per number")
    args = parser.parse_args(argv)
    rows = []
    print(f"{'robot':18} {'nv':>3} {'path':8} {'a_us':>7} {'b_us':>7} {'(b)/(a)':>8}   "
          f"{'a_us':>7} {'b_us':>7} {'(b)/(a)':>8}")
    print(f"{'':31} {'held':^24}   {'moving':^24}")
    for label, spec, kwargs in CASES:
        r = bench_case(label, spec, kwargs, args.rounds)
        rows.append(r)
        print(f"{label:18} {r['nv']:3d} {r['path']:8} {r['a_held_us']:7.2f} "
              f"{r['b_held_us']:7.2f} {r['b_over_a_held']:8.2f}   {r['a_moving_us']:7.2f} "
              f"{r['b_moving_us']:7.2f} {r['b_over_a_moving']:8.2f}", flush=True)
    return rows


if __name__ == "__main__":
    main()
