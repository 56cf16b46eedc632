"""absmc.viz: the Meshcat replay, its static HTML, the live server and its faults."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import absmc

viz = pytest.importorskip("absmc.viz")
from absmc.viz import server as viz_server  # noqa: E402
from absmc.viz.animation import frame_samples  # noqa: E402
from absmc.viz.headless import find_chromium, screenshot  # noqa: E402

CHROMIUM = find_chromium()


@pytest.fixture(scope="module")
def paper():
    return absmc.load_robot("paper")


@pytest.fixture(scope="module")
def paper_runs(paper):
    return [absmc.simulate(C(paper), absmc.paper_reference(), duration=2.0,
                           disturbance=absmc.paper_disturbance(0), q0=[0.1, 0.1])
            for C in (absmc.NDOABSMC, absmc.ABSMC, absmc.SMC)]


@pytest.fixture(scope="module")
def ur5(robot_copy):
    return robot_copy("ur5")


@pytest.fixture(scope="module")
def ur5_run(ur5):
    centre = ur5.q_home + np.array([0.0, -1.2, 1.4, -1.5, -1.57, 0.0])
    reference = absmc.SinusoidReference(amplitude=0.2, omega=1.1, center=centre, robot=ur5)
    return absmc.simulate(absmc.NDOABSMC(ur5), reference, duration=2.0)


def _messages(out, kind):
    return [m for m in out.scene.messages if m["type"] == kind]


# ---------------------------------------------------------------- static export
def test_replay_writes_self_contained_html(paper, paper_runs, tmp_path, capsys):
    out = viz.replay(paper, paper_runs, html_path=tmp_path / "replay.html")
    text = (tmp_path / "replay.html").read_text(encoding="utf-8")
    assert out.html_path == tmp_path / "replay.html"
    assert "replay written to" in capsys.readouterr().out
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<link[^>]*\bhref\s*=", text, re.I)
    assert not re.search(r"(src|href)\s*=\s*[\"']?https?:", text, re.I)
    assert "MeshCat.Viewer" in text and "ndo_absmc" in text
    assert out.slots == ("absmc/ndo_absmc", "absmc/absmc", "absmc/smc")


def test_animation_is_real_time_with_expected_frames(paper, paper_runs):
    out = viz.replay(paper, paper_runs, fps=30)
    assert (out.n_frames, out.fps, out.duration) == (61, 30.0, pytest.approx(2.0))
    (anim,) = _messages(out, "set_animation")
    # 3 runs x (robot + ghost) x 2 moving joints, each with position and quaternion
    assert len(anim["animations"]) == 12
    for clip in anim["animations"]:
        assert clip["clip"]["fps"] == 30.0
        for track in clip["clip"]["tracks"]:
            assert [k["time"] for k in track["keys"]] == list(range(61))


def test_frame_samples_follow_time():
    t = 0.001 * np.arange(1001)
    idx, fps = frame_samples(t, 30.0)
    assert fps == 30.0 and len(idx) == 31
    np.testing.assert_allclose(t[idx], np.arange(31) / 30.0, atol=0.0005)
    idx, fps = frame_samples(0.1 * np.arange(11), 60.0)  # coarser than 60 fps
    assert fps == pytest.approx(10.0) and list(idx) == list(range(11))


def test_each_mesh_is_sent_once(ur5, ur5_run):
    out = viz.replay(ur5, ur5_run)
    paths = [m["path"] for m in _messages(out, "set_object")]
    assert len(paths) == len(set(paths))
    n_visuals = len(ur5.visual_model.geometryObjects)
    assert sum("/robot/" in p for p in paths) == n_visuals
    assert sum("/ghost/" in p for p in paths) == n_visuals
    assert not any("set_object" in str(m) for m in _messages(out, "set_animation"))


def test_robot_without_meshes_is_drawn_as_joints_and_links(ur5, ur5_run, tmp_path):
    bare = absmc.Robot(ur5.model, name="bare_ur5")
    assert bare.visual_model is None
    out = viz.replay(bare, ur5_run, html_path=tmp_path / "replay.html")
    assert out.skeleton
    names = [m["path"].rsplit("/", 1)[-1] for m in _messages(out, "set_object")
             if "/robot/" in m["path"]]
    assert sum(n.startswith("joint_") for n in names) == ur5.nv
    assert sum(n.startswith("link_") for n in names) >= ur5.nv - 1
    assert "no meshes" in (tmp_path / "replay.html").read_text(encoding="utf-8")


def test_show_in_a_notebook(paper):
    out = viz.show(paper, [0.3, -0.2])
    assert out.n_frames == 0 and out.url is None
    assert "<iframe srcdoc=" in out._repr_html_()


def test_bad_input(paper, paper_runs, ur5):
    with pytest.raises(absmc.ConfigurationError):
        viz.replay(paper, [])
    with pytest.raises(absmc.ConfigurationError):
        viz.replay(paper, paper_runs, labels=["one"])
    with pytest.raises(absmc.ConfigurationError):
        viz.replay(paper, paper_runs, fps=0)
    with pytest.raises(viz.VizError, match="did you mean tool"):
        viz.replay(paper, paper_runs, frame="tol")
    with pytest.raises(absmc.ShapeError):
        viz.replay(ur5, paper_runs[0])
    with pytest.raises(absmc.ShapeError):
        viz.show(paper, [0.0, 0.0, 0.0])


def test_import_absmc_does_not_import_meshcat():
    code = "import sys, absmc; print('meshcat' in sys.modules, 'absmc.viz' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------- live server and faults
def _listening(port: int) -> list[str]:
    """Local addresses listening on ``port`` (IPv4 and IPv6), from /proc/net."""
    found = []
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:
                found.append(address)
    return found


@pytest.mark.xdist_group("viewer")  # one live viewer at a time (conftest.py)
def test_live_server_binds_loopback_and_skips_a_busy_port(paper, paper_runs, capsys):
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs /proc/net/tcp to see which address the server binds")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with viz.replay(paper, paper_runs, live=True, port=port) as out:
            said = capsys.readouterr().out
            assert f"port {port} is in use" in said
            assert out.url is not None and out.url.startswith("http://127.0.0.1:")
            assert out.url in said
            web_port = out.server.port
            assert web_port != port
            assert _listening(web_port) == ["0100007F"]  # 127.0.0.1 only
            zmq_port = int(out.server.zmq_url.rsplit(":", 1)[1])
            assert _listening(zmq_port) == ["0100007F"]
            process = out.server.process
        assert process.poll() is not None  # stopped on leaving the block


def test_server_that_cannot_start_falls_back_to_the_static_file(paper, paper_runs, monkeypatch,
                                                                 capsys):
    monkeypatch.setattr(viz_server, "server_command",
                        lambda port: [sys.executable, "-c", "import sys; sys.exit(3)"])
    out = viz.replay(paper, paper_runs, live=True)
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and "exited with code 3" in lines[0]
    assert out.url is None and out.html_path is not None and out.html_path.exists()
    assert str(out.html_path) in lines[0]
    out.html_path.unlink()


def test_no_display_prints_where_to_look(paper, paper_runs, monkeypatch, capsys, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    viz.replay(paper, paper_runs, html_path=tmp_path / "replay.html", open_browser=True)
    said = capsys.readouterr().out
    assert "no display or browser" in said and str(tmp_path / "replay.html") in said


# ---------------------------------------------------------------- real browser
def _screenshot(html: Path, png: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    assert screenshot(html, png, profile=profile), \
        f"chromium wrote no screenshot of {html}"
    return np.asarray(Image.open(png).convert("RGB"), dtype=int)


@pytest.mark.slow
@pytest.mark.xdist_group("viewer")  # one Chromium at a time
@pytest.mark.parametrize("which", ["paper", "ur5"])
def test_browser_draws_the_robot(which, request, tmp_path):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    if which == "paper":
        robot, runs = request.getfixturevalue("paper"), request.getfixturevalue("paper_runs")
    else:
        robot, runs = request.getfixturevalue("ur5"), [request.getfixturevalue("ur5_run")]
    out = viz.replay(robot, runs, html_path=tmp_path / "replay.html")
    shown = _screenshot(out.html_path, tmp_path / f"{which}.png", tmp_path / "profile")
    for slot in out.slots:  # the same scene, robots and ghosts hidden
        out.scene.visualizer[f"{slot}/robot"].set_property("visible", False)
        out.scene.visualizer[f"{slot}/ghost"].set_property("visible", False)
    hidden = _screenshot(out.write_html(tmp_path / "hidden.html"), tmp_path / f"{which}_hidden.png",
                         tmp_path / "profile")
    assert shown.std() > 5 and hidden.std() > 5, "blank page: WebGL did not render"
    changed = (np.abs(shown - hidden).max(axis=2) > 40).mean()
    assert changed > 0.003, f"only {changed:.2%} of the pixels show the robot"


def test_a_hung_browser_is_killed_and_reported(tmp_path, monkeypatch):
    import absmc.viz.headless as headless

    hung = tmp_path / "chromium"
    hung.write_text("#!/bin/sh\nsleep 613\n")  # the shell and its child must both go
    hung.chmod(0o755)
    monkeypatch.setattr(headless, "find_chromium", lambda: str(hung))
    png = tmp_path / "shot.png"
    assert not screenshot(tmp_path / "page.html", png, timeout_s=0.5, attempts=2)
    assert not png.exists()
    left = [p for p in Path("/proc").glob("[0-9]*")
            if str(hung).encode() in _cmdline(p) or _cmdline(p) == b"sleep\x00613\x00"]
    assert not left, "the hung process was left running"


def _cmdline(proc: Path) -> bytes:
    try:
        return (proc / "cmdline").read_bytes()
    except OSError:  # the process ended meanwhile
        return b""
