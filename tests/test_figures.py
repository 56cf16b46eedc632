"""absmc.figures: one column per joint up to three joints, a grid of joint blocks beyond."""

from __future__ import annotations

import math

import numpy as np
import pytest

from absmc import figures
from absmc.simulate import SimulationResult

PIL_Image = pytest.importorskip("PIL.Image")
#: One worker draws this file's figures: the six-joint set is drawn once for two tests.
pytestmark = pytest.mark.xdist_group("figures")

DPI = 110  # figures.save_figure's dpi
PANEL_WIDTH = 5  # inches per joint column
CONTROLLERS = ("smc", "ndo_absmc")


def fake_result(controller: str, nv: int, seed: int, n: int = 200) -> SimulationResult:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3

    def series():
        return rng.standard_normal((n, nv))

    return SimulationResult(
        controller=controller, robot="fake", joint_names=tuple(f"j{k}" for k in range(nv)),
        dt=1e-3, t=t, q=series(), v=series(), q_ref=series(), v_ref=series(),
        a_ref=series(), z1=series() * 1e-2, tau=series(), tau_applied=series(), d=series(),
        d_hat=series(), D_hat=series())


def fake_results(nv: int) -> dict[str, SimulationResult]:
    return {name: fake_result(name, nv, seed) for seed, name in enumerate(CONTROLLERS)}


def draw_all(results, out):
    nv = next(iter(results.values())).v.shape[1]
    return {
        "tracking": figures.tracking_figure(results, out / "tracking.png"),
        "errors": figures.error_figure(results, np.full(nv, 1e-3), out / "errors.png"),
        "torques": figures.torque_figure(results, out / "torques.png"),
        "observer": figures.observer_figure(results["ndo_absmc"], out / "observer.png"),
    }


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """``drawn(nv)``: :func:`draw_all` of ``fake_results(nv)``, drawn once per nv."""
    figures_of = {}

    def drawn(nv):
        if nv not in figures_of:
            figures_of[nv] = draw_all(fake_results(nv), tmp_path_factory.mktemp(f"nv{nv}"))
        return figures_of[nv]

    return drawn


def png_size(path) -> tuple[int, int]:
    with PIL_Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


#: Height [in] of one row of joint blocks, per figure (as in absmc.figures).
BLOCK_HEIGHT = {"tracking": 6.5, "errors": 3.5, "torques": 2.4 * len(CONTROLLERS),
                "observer": 5.5}


@pytest.mark.parametrize("nv", [1, pytest.param(2, marks=pytest.mark.slow), 3])
def test_up_to_three_joints_keep_one_column_per_joint(drawn, nv):
    for kind, path in drawn(nv).items():
        assert path.is_file()
        width, height = png_size(path)
        assert width == pytest.approx(PANEL_WIDTH * nv * DPI, abs=1), kind
        assert height == pytest.approx(BLOCK_HEIGHT[kind] * DPI, abs=1), kind


@pytest.mark.parametrize("nv", [4, 6, pytest.param(7, marks=pytest.mark.slow)])
def test_more_joints_wrap_onto_a_grid_of_three_columns(drawn, nv):
    rows = math.ceil(nv / figures.GRID_COLUMNS)
    for kind, path in drawn(nv).items():
        assert path.is_file()
        width, height = png_size(path)
        assert width == pytest.approx(PANEL_WIDTH * figures.GRID_COLUMNS * DPI, abs=1), kind
        assert height == pytest.approx(BLOCK_HEIGHT[kind] * rows * DPI, abs=1), kind
        assert width / height <= 3, kind


def test_six_joint_errors_and_torques_are_not_one_long_row(drawn):
    # The issue: 3300 x 385 px for six joints.
    for path in list(drawn(6).values()):
        width, height = png_size(path)
        assert width <= 3 * PANEL_WIDTH * DPI + 1
        assert width / height <= 3


def test_joint_axes_maps_each_joint_to_its_block_and_hides_the_rest():
    plt = figures.pyplot()
    fig, blocks = figures.joint_axes(plt, 7, 2, 5.0, "seven joints", sharex=True)
    try:
        assert len(blocks) == 7 and all(len(b) == 2 for b in blocks)
        shown = {id(ax) for block in blocks for ax in block}
        assert len(shown) == 14
        assert all(ax.get_visible() == (id(ax) in shown) for ax in fig.axes)
        assert len(fig.axes) == 3 * 3 * 2
        # joint 4 (index 3) starts the second row of blocks, under joint 1
        top, bottom = blocks[3]
        assert top.get_subplotspec().rowspan.start == 2
        assert bottom.get_subplotspec().rowspan.start == 3
        assert top.get_subplotspec().colspan.start == 0
        assert blocks[6][0].get_subplotspec().rowspan.start == 4
        assert tuple(fig.get_size_inches()) == (15, 15)
    finally:
        plt.close(fig)


def test_shown_joints_are_capped(tmp_path):
    nv = figures.MAX_JOINTS_SHOWN + 2
    shown = figures.first_joints(fake_results(nv), figures.MAX_JOINTS_SHOWN)
    assert all(r.v.shape[1] == figures.MAX_JOINTS_SHOWN for r in shown.values())
    rows = math.ceil(figures.MAX_JOINTS_SHOWN / figures.GRID_COLUMNS)
    path = figures.torque_figure(shown, tmp_path / "torques.png")
    assert png_size(path)[1] == pytest.approx(BLOCK_HEIGHT["torques"] * rows * DPI, abs=1)


@pytest.mark.parametrize("nv", [2, 6, 7])
def test_title_clears_the_top_panels(nv):
    plt = figures.pyplot()
    fig, blocks = figures.joint_axes(plt, nv, 4, 9.6, "Control torques", sharex=True)
    try:
        for j, block in enumerate(blocks):
            block[0].set_title(f"joint {j + 1}", fontsize=9)
        fig.tight_layout()
        renderer = fig.canvas.get_renderer()
        (title,) = fig.texts
        title_bottom = title.get_window_extent(renderer).y0
        tops = [b[0].get_tightbbox(renderer).y1 for b in blocks]
        assert title_bottom >= max(tops)
    finally:
        plt.close(fig)


def _jobs(results, folder, fail_in_child_of=None):
    """The paper's four figures as write_figures jobs; each notes the pid that drew it.

    With ``fail_in_child_of`` (a pid), drawing fails in any other process.
    """
    import os

    def guarded(name, draw):
        def write(path):
            if fail_in_child_of is not None and os.getpid() != fail_in_child_of:
                raise RuntimeError("the forked process fails")
            draw(path)
            (folder / f"{name}.pid").write_text(str(os.getpid()))
        return write
    draws = {"tracking.png": lambda p: figures.tracking_figure(results, p),
             "torques.png": lambda p: figures.torque_figure(results, p),
             "observer.png": lambda p: figures.observer_figure(results["ndo_absmc"], p),
             "errors.png": lambda p: figures.error_figure(results, np.full(2, 0.01), p)}
    return {name: (folder / name, guarded(name, draw)) for name, draw in draws.items()}


def test_figures_drawn_two_at_a_time_are_the_ones_drawn_in_a_row(tmp_path):
    import os
    import threading

    results = {c: fake_result(c, 2, seed) for seed, c in enumerate(CONTROLLERS)}
    (tmp_path / "row").mkdir()
    for path, draw in _jobs(results, tmp_path / "row").values():
        draw(path)
    alone = threading.active_count() == 1  # else it must not fork
    for case, fail in (("forked", None), ("child_fails", os.getpid())):
        folder = tmp_path / case
        folder.mkdir()
        paths = figures.write_figures(_jobs(results, folder, fail))
        assert list(paths) == ["tracking.png", "torques.png", "observer.png", "errors.png"]
        for name, path in paths.items():  # a failed child's half drawn again here
            assert path.read_bytes() == (tmp_path / "row" / name).read_bytes(), (case, name)
        drawn_by = [int((folder / f"{name}.pid").read_text()) for name in paths]
        here = [pid == os.getpid() for pid in drawn_by]
        expected = [True, True, not alone, not alone] if case == "forked" else [True] * 4
        assert here == expected, (case, drawn_by)
        assert sorted(p.name for p in folder.iterdir() if p.suffix == ".png") == sorted(paths)
        assert not [p for p in folder.iterdir() if p.name.startswith(".")]  # no temp files


def test_a_process_with_threads_draws_its_figures_itself(tmp_path):
    import os
    import threading

    results = {c: fake_result(c, 2, seed) for seed, c in enumerate(CONTROLLERS)}
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        figures.write_figures(_jobs(results, tmp_path))
    finally:
        stop.set()
        other.join()
    assert {int(p.read_text()) for p in tmp_path.glob("*.pid")} == {os.getpid()}
