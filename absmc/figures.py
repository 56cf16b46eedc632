"""Figures of a comparison run.

The paper's Fig. 2 (tracking), Fig. 3 (torques) and Fig. 4 (disturbance and its
estimate), plus the tracking errors on a log scale.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from absmc.controllers import CONTROLLERS, controller_label
from absmc.simulate import SimulationResult

#: Line colour per controller, so every figure uses the same one.
COLOURS = {"smc": "tab:orange", "absmc": "tab:green", "ndo_absmc": "tab:blue",
           "ndo_absmc_gmo": "tab:purple"}
#: Colours of the other controllers, in the order they registered (then repeating).
_OTHER_COLOURS = ("tab:red", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan",
                  "black", "gold", "navy", "lime")


def colour(name: str) -> str:
    """A controller's colour in every figure: the paper's fixed ones, else one of its own."""
    if name in COLOURS:
        return COLOURS[name]
    others = [n for n in CONTROLLERS if n not in COLOURS]
    index = others.index(name) if name in others else len(others)
    return _OTHER_COLOURS[index % len(_OTHER_COLOURS)]


def __getattr__(name: str):
    if name == "LABELS":  # the labels are the controllers' own now
        import warnings

        warnings.warn("absmc.figures.LABELS is deprecated: each controller class has its "
                      "label (Controller.label; absmc.controllers.controller_label(name)), a "
                      "run its result's label (absmc.paper.method_labels() for the paper's)",
                      DeprecationWarning, stacklevel=2)
        return {name: controller_label(name) for name in CONTROLLERS}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Figures show at most this many joints (the rest are in run.npz).
MAX_JOINTS_SHOWN = 8

#: At most this many joints side by side; more wrap onto further rows.
GRID_COLUMNS = 3


def first_joints(results: dict[str, SimulationResult], n: int) -> dict[str, SimulationResult]:
    """The results restricted to their first n velocity coordinates, for plotting."""
    import dataclasses

    out = {}
    for name, r in results.items():
        if r.v.shape[1] <= n:
            out[name] = r
            continue
        cut = {k: getattr(r, k)[:, :n] for k in ("v", "v_ref", "a_ref", "z1", "tau",
                                                   "tau_applied", "d", "d_hat", "D_hat")}
        if r.d_lumped is not None:
            cut["d_lumped"] = r.d_lumped[:, :n]
        out[name] = dataclasses.replace(r, joint_names=r.joint_names[:n], **cut)
    return out


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def import_in_background() -> threading.Thread:
    """Start importing matplotlib (:func:`pyplot`) in a thread, for figures drawn later.

    The import takes about a second; a command that first waits on something else (absmc
    paper's first run waits for numba compiling in another process) gets it for free.
    """
    global _importing
    thread = threading.Thread(target=pyplot, name="absmc-import-matplotlib", daemon=True)
    thread.start()
    _importing = thread
    return thread


#: The thread of :func:`import_in_background`, if one was started.
_importing: threading.Thread | None = None


def _label(name: str, result: SimulationResult) -> str:
    """What a figure calls a run: its controller's label, else the registered one's."""
    return result.label or controller_label(name)


def joint_axes(plt, nv: int, panels: int, height: float, title: str, **subplots_kw):
    """A titled figure with one block of stacked axes per joint, the blocks in a grid.

    Up to :data:`GRID_COLUMNS` joints sit side by side in one row of blocks (the layout
    of the paper's figures); more wrap onto rows = ceil(nv / GRID_COLUMNS) rows of
    blocks, the unused places hidden. Every axes is 5 in wide.

    Args:
        plt: matplotlib.pyplot.
        nv: Number of joints.
        panels: Axes per joint, stacked top to bottom.
        height: Height of one row of blocks [in].
        title: The figure's title.
        **subplots_kw: Passed on to ``plt.subplots`` (e.g. ``sharex``).

    Returns:
        The figure and, per joint j, the list of its ``panels`` axes: ``blocks[j][i]``
        is joint j's panel i.
    """
    cols = min(nv, GRID_COLUMNS)
    rows = -(-nv // cols)
    fig, axes = plt.subplots(rows * panels, cols, figsize=(5 * cols, height * rows),
                             squeeze=False, **subplots_kw)
    blocks = [[axes[j // cols * panels + i, j % cols] for i in range(panels)]
              for j in range(rows * cols)]
    for block in blocks[nv:]:
        for ax in block:
            ax.set_visible(False)
    if rows == 1:
        fig.suptitle(title)
    else:  # the default y (0.98 of the height) would sink into the top panels
        fig.suptitle(title, y=1 - 0.1 / (height * rows))
        for block in blocks[:nv]:  # shared x leaves tick labels on the bottom row only
            block[-1].xaxis.set_tick_params(labelbottom=True)
    return fig, blocks[:nv]


def tracking_figure(results: dict[str, SimulationResult], path: Path) -> Path:
    """Fig. 2: joint angles and velocities against the reference, every method."""
    plt = pyplot()
    first = next(iter(results.values()))
    nv = first.v.shape[1]
    fig, blocks = joint_axes(plt, nv, 2, 6.5, "Tracking of the reference (cf. paper Fig. 2)",
                             sharex=True)
    for j, (ax_q, ax_v) in enumerate(blocks):
        ax_q.plot(first.t, first.q_ref[:, j], "k--", lw=1.2, label="reference")
        ax_v.plot(first.t, first.v_ref[:, j], "k--", lw=1.2, label="reference")
        for name, res in results.items():
            ax_q.plot(res.t, res.q[:, j], color=colour(name), lw=1, label=_label(name, res))
            ax_v.plot(res.t, res.v[:, j], color=colour(name), lw=0.8, label=_label(name, res))
        ax_q.set_ylabel(f"q{j + 1} [rad]")
        ax_v.set_ylabel(f"dq{j + 1}/dt [rad/s]")
        ax_v.set_xlabel("t [s]")
        ax_q.set_title(f"joint {j + 1} ({first.joint_names[j]})")
    blocks[0][0].legend(fontsize=8, loc="upper right")
    return save_figure(fig, path)


def error_figure(results: dict[str, SimulationResult], tolerances: np.ndarray, path: Path
                 ) -> Path:
    """|z1| on a log scale with the 2 % settling band: where settling times come from."""
    plt = pyplot()
    first = next(iter(results.values()))
    nv = first.v.shape[1]
    fig, blocks = joint_axes(plt, nv, 1, 3.5, "Position error")
    for j, (ax,) in enumerate(blocks):
        for name, res in results.items():
            ax.semilogy(res.t, np.abs(res.z1[:, j]) + 1e-12, color=colour(name), lw=0.8,
                        label=_label(name, res))
        ax.axhline(tolerances[j], color="k", ls=":", lw=1, label="2 % settling band")
        ax.set_ylim(1e-7, 1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"|z1| joint {j + 1} [rad]")
    blocks[0][0].legend(fontsize=8)
    return save_figure(fig, path)


def torque_figure(results: dict[str, SimulationResult], path: Path) -> Path:
    """Fig. 3: control torques, one row per method (each with its own scale)."""
    plt = pyplot()
    names = list(results)
    nv = results[names[0]].v.shape[1]
    fig, blocks = joint_axes(plt, nv, len(names), 2.4 * len(names),
                             "Control torques (cf. paper Fig. 3)", sharex=True)
    for i, name in enumerate(names):
        res = results[name]
        for j in range(nv):
            ax = blocks[j][i]
            ax.plot(res.t, res.tau[:, j], color=colour(name), lw=0.5)
            ax.set_ylabel(f"τ{j + 1} [N·m]")
            ax.set_title(f"{_label(name, res)}, joint {j + 1}", fontsize=9)
    for block in blocks:
        block[-1].set_xlabel("t [s]")
    return save_figure(fig, path)


def observer_figure(result: SimulationResult, path: Path) -> Path:
    """Fig. 4: the true disturbance d and the observer's estimate d̂, per joint."""
    plt = pyplot()
    nv = result.v.shape[1]
    fig, blocks = joint_axes(
        plt, nv, 2, 5.5,
        f"Disturbance and its estimate, {result.controller} (cf. paper Fig. 4)", sharex=True)
    for j, (ax, ax_e) in enumerate(blocks):
        ax.plot(result.t, result.observed_d[:, j], "k", lw=1.2, label="true d")
        ax.plot(result.t, result.d_hat[:, j], color=colour(result.controller),
                lw=1, ls="--", label="estimate d̂")
        ax.set_ylabel(f"d{j + 1} [N·m]")
        ax.set_title(f"joint {j + 1}")
        ax_e.plot(result.t, result.observed_d[:, j] - result.d_hat[:, j], color="tab:red",
                  lw=0.8)
        ax_e.set_ylabel(f"d{j + 1} − d̂{j + 1} [N·m]")
        ax_e.set_xlabel("t [s]")
    blocks[0][0].legend(fontsize=8)
    return save_figure(fig, path)


def write_figures(jobs: dict[str, tuple[Path, Callable[[Path], object]]]) -> dict[str, Path]:
    """Write each figure of ``jobs`` ({name: (path, draw)}) atomically, two at a time.

    matplotlib draws on one core, and a command's figures are independent: on Linux the
    later half of them is drawn in a forked process while this one draws the first half
    (the paper's four took about 2.5 s one after the other). Only a process with no other
    thread forks (a thread holding a lock at the fork would leave it held in the child);
    elsewhere, with one figure, or when the forked process fails in any way or takes longer
    than :data:`FORKED_TIMEOUT_S`, this process draws them all; each file appears whole or
    not at all (:func:`absmc.output.write_atomically`).

    Returns:
        {name: path}, in the order of ``jobs``.

    Raises:
        OutputError: A file cannot be written.
    """
    from absmc.output import write_atomically

    names = list(jobs)
    here, there = names[:(len(names) + 1) // 2], names[(len(names) + 1) // 2:]
    child = None
    try:
        # a stop signal while the process forks is held and raised once ``child`` is set
        # (else the child, never killed, would write into a folder the run removes)
        with _stop_signals_held():
            child = _draw_forked([jobs[name] for name in there]) if there else None
        if child is None:
            here, there = names, []
        for name in here:
            write_atomically(*jobs[name])
        if child is not None:  # a stop signal while waiting kills it too (below): it must
            child.join(FORKED_TIMEOUT_S)  # not write into a folder the run is removing
    except BaseException:
        if child is not None:
            child.kill()
            child.join()
        raise
    if child is not None:
        if child.exitcode is None:  # stuck: it is not waited for any longer
            child.kill()
            child.join()
        if child.exitcode != 0:  # draw them here: a real error then says what it is
            for name in there:
                write_atomically(*jobs[name])
    return {name: jobs[name][0] for name in names}


#: Longest wait [s] for the forked half of :func:`write_figures` before drawing it here.
FORKED_TIMEOUT_S = 120.0


#: The signals that stop an absmc command (absmc.cli): held while a process forks.
_STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                      if hasattr(signal, name))


@contextmanager
def _stop_signals_held():
    """Record the stop signals in the block and raise the first one after it.

    Blocking them in this thread is not enough: the kernel may deliver a signal to another
    thread of the process (a BLAS thread, say), and Python then runs the handler in this
    thread at any point of the block. Only the main thread can swap handlers; elsewhere
    nothing is held.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {number: signal.signal(number, lambda n, _frame: held.append(n))
                for number in _STOP_SIGNALS
                if signal.getsignal(number) is not None}  # None: not Python's to restore
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if held:
            signal.raise_signal(held[0])


def _draw_forked(jobs):
    """A forked process writing ``jobs`` (exit status 0 when all were written), or ``None``."""
    import multiprocessing
    import sys

    if _importing is not None:  # matplotlib's import in the background ends first
        _importing.join()
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return None
    from absmc.output import write_atomically

    def draw():
        try:
            for path, write in jobs:
                write_atomically(path, write)
        except BaseException:  # quietly: the parent draws them again and says why
            os._exit(1)

    try:
        process = multiprocessing.get_context("fork").Process(target=draw, daemon=True)
        process.start()
    except (OSError, ValueError):
        return None
    return process


def save_figure(fig, path: Path) -> Path:
    """Lay out, write as PNG (whatever the file's suffix) and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path
