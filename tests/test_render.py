"""mjx-imitation render: frames from MuJoCo's offscreen renderer, the MP4 read back, the PNG strip.

One low-resolution render of 1 s of the stock walk (and of 1 s of stand, to show that the frame
differences come from the robot moving) serves most tests; the OpenGL backend is the one the
machine has (EGL or OSMesa, headless; without either they are skipped, except under CI where
`make install` provides one). The messages for a machine without an OpenGL library are tested with
stand-ins for the library look-up and for MuJoCo's Renderer.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from mjx_imitation import engine_mujoco, robot, rollout
from mjx_imitation.cli import render as render_cli
from mjx_imitation.errors import ConfigError, MjxImitationError, RenderUnavailableError
from mjx_imitation.viz import render

SMALL = render.RenderSettings(width=160, height=120, fps=25.0, strip_frames=4, strip_height=60)
SECONDS = 1.0
# 1 s at 50 Hz control is 50 control steps; 25 fps shows every 2nd: steps 0, 2, ..., 50.
EXPECTED_FRAMES = 26
# Each strip tile is 60 px high and 60 * 160 / 120 = 80 px wide, with 2 px between tiles.
EXPECTED_STRIP = (60, 4 * 80 + 3 * 2)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    try:
        render.select_gl_backend()
    except RenderUnavailableError as err:
        if os.environ.get("CI"):  # `make install` puts libosmesa6 on a CI machine: fail, do not hide
            raise
        pytest.skip(f"no OpenGL library on this machine: {err}")
    out = tmp_path_factory.mktemp("render")
    walk = render.render("walk", out / "walk.mp4", seconds=SECONDS, settings=SMALL)
    stand = render.render("stand", out / "stand.mp4", seconds=SECONDS, settings=SMALL, png=False)
    return walk, stand


def _frames(path) -> np.ndarray:
    return np.stack(list(render.iter_mp4_frames(path)))


def _chest_pixels(image: np.ndarray) -> int:
    """Pixels of the chest's orange (0.9, 0.5, 0.1), whatever the shading: red about twice green,
    little blue; the grey floor and limbs and the black sky have r = g = b."""
    r, g, b = (image[..., i].astype(float) for i in range(3))
    return int(np.sum((r > 60) & (r > 1.4 * g) & (r < 3.0 * g + 10) & (b < 0.5 * g + 10)))


# ----------------------------------------------------------------------------- pure parts


def test_frame_steps_and_key_frames():
    np.testing.assert_array_equal(render.frame_steps(50, 2), np.arange(0, 51, 2))
    np.testing.assert_array_equal(render.frame_steps(5, 1), [0, 1, 2, 3, 4, 5])
    # 126 frames (5 s at 25 fps), 6 key frames 21 frames = 0.84 s apart: six phases of a 1 s cycle
    np.testing.assert_array_equal(render.key_frame_indices(126, 6), [0, 21, 42, 63, 84, 105])
    np.testing.assert_array_equal(render.key_frame_indices(3, 6), [0, 1, 2])


def test_fps_must_divide_the_control_rate():
    assert render.RenderSettings(fps=25).stride(50.0) == 2
    assert render.RenderSettings(fps=50).stride(50.0) == 1
    with pytest.raises(ConfigError, match=r"^render: fps 30 must divide the control rate 50 Hz"):
        render.RenderSettings(fps=30).stride(50.0)
    with pytest.raises(ConfigError, match=r"^render: fps 100 must divide"):
        render.RenderSettings(fps=100).stride(50.0)


@pytest.mark.parametrize("field,value", [("width", 161), ("height", 8), ("width", True)])
def test_frame_size_must_be_even(field, value):
    with pytest.raises(ConfigError, match=rf"^render: {field} must be an even number of pixels >= 16"):
        render.RenderSettings(**{field: value})


def test_checker_tiles_are_world_fixed_dark_squares():
    tiles = render.checker_tiles((0.0, 0.0), 0.1, 0.2)
    # squares i, j in -2..1 (16 of them); dark where i + j is even: 8
    assert tiles.shape == (8, 2)
    ij = np.round(tiles / 0.1 - 0.5).astype(int)
    assert np.all((ij.sum(axis=1) % 2) == 0)
    assert {tuple(x) for x in ij} >= {(-2, -2), (0, 0), (1, 1), (-1, 1)}
    # moving the centre by a whole square keeps the squares where they are in the world
    moved = render.checker_tiles((0.1, 0.0), 0.1, 0.2)
    assert {tuple(x) for x in np.round(moved, 6)} & {tuple(x) for x in np.round(tiles, 6)}


def test_follow_is_a_first_order_low_pass():
    p = render.follow(np.zeros(2), np.array([1.0, -2.0]), 0.5, 0.5)
    np.testing.assert_allclose(p, np.array([1.0, -2.0]) * (1 - np.exp(-1.0)))
    np.testing.assert_allclose(render.follow(np.zeros(2), np.ones(2), 0.1, 0.0), np.ones(2))


# ----------------------------------------------------------------------------- OpenGL backend


def _libs(*present):
    return lambda name: f"lib{name}.so" if name in present else None


@pytest.mark.parametrize("environ,libs,want", [
    ({"MUJOCO_GL": "osmesa"}, (), "osmesa"),
    ({"MUJOCO_GL": "EGL ", "DISPLAY": ":0"}, (), "egl"),
    ({"DISPLAY": ":0"}, ("EGL", "EGL_mesa"), "glfw"),
    ({}, ("EGL", "EGL_mesa", "OSMesa"), "egl"),
    ({}, ("EGL", "EGL_nvidia"), "egl"),
    ({}, ("EGL", "OSMesa"), "osmesa"),  # libEGL without a vendor library cannot make a context
    ({}, ("OSMesa",), "osmesa"),
])
def test_select_gl_backend(environ, libs, want):
    assert render.select_gl_backend(environ, _libs(*libs)) == want


def test_no_gl_library_is_one_line_saying_what_to_install():
    with pytest.raises(RenderUnavailableError) as err:
        render.select_gl_backend({}, _libs("EGL"))
    text = str(err.value)
    assert text == render.NO_GL_MESSAGE
    assert "\n" not in text and "apt-get install -y libosmesa6" in text
    with pytest.raises(RenderUnavailableError, match=r"^MUJOCO_GL='wgl': expected one of egl, osmesa, glfw$"):
        render.select_gl_backend({"MUJOCO_GL": "wgl"}, _libs())


def test_a_failing_gl_context_is_one_line_saying_what_to_install(monkeypatch):
    import mujoco

    def no_osmesa(*args, **kwargs):  # what PyOpenGL raises when libOSMesa is not installed
        raise AttributeError(
            "Attempt to call an undefined function OSMesaCreateContextExt: the library it belongs "
            "to was not found on this machine. Check bool(OSMesaCreateContextExt) before calling."
        )

    monkeypatch.setattr(render, "use_gl_backend", lambda backend: None)  # keep this process's GL
    monkeypatch.setattr(mujoco, "Renderer", no_osmesa)
    with pytest.raises(RenderUnavailableError) as err:
        render.open_renderer(robot.load_model(), 64, 48, "osmesa")
    assert str(err.value) == (
        "cannot render with MUJOCO_GL=osmesa (Attempt to call an undefined function "
        "OSMesaCreateContextExt: the library it belongs to was not found on this machine): "
        + render.INSTALL_HINT["osmesa"]
    )


def _cli(argv) -> int:
    """What cli.main does with the subcommand: MjxImitationError -> `error: ...`, exit code 2."""
    parser = argparse.ArgumentParser(prog="mjx-imitation")
    render_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except MjxImitationError as err:
        print(f"error: {err}")
        return 2


def test_cli_on_a_machine_without_gl(monkeypatch, tmp_path, capsys):
    for var in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(render, "_find_library", lambda name: None)
    out = tmp_path / "walk.mp4"
    assert _cli(["render", "walk", "--out", str(out)]) == 2
    assert capsys.readouterr().out == f"error: {render.NO_GL_MESSAGE}\n"
    assert not out.exists()


@pytest.mark.parametrize("argv,message", [
    (["walk", "--out", "x.avi"], "error: render: --out x.avi: expected a .mp4 file"),
    (["walk", "--run", "w_S=0.6", "--out", "x.mp4"],
     "error: render: --run selects a run of a training run directory; walk is a motion or a "
     "via-point file"),
    (["walk", "--seconds", "0", "--out", "x.mp4"], "error: --seconds must be > 0, got 0.0"),
    (["walk", "--fps", "30", "--out", "x.mp4"],
     "error: render: fps 30 must divide the control rate 50 Hz (e.g. 50, 25, 10)"),
    (["walk", "--width", "641", "--out", "x.mp4"],
     "error: render: width must be an even number of pixels >= 16, got 641"),
])
def test_cli_bad_input_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _cli(["render", *argv]) == 2
    assert capsys.readouterr().out == message + "\n"
    assert not list(tmp_path.iterdir())


def test_a_directory_is_a_training_run(tmp_path):
    # a directory goes the export way (run selection); physics options do not apply to it
    with pytest.raises(MjxImitationError, match="not a training run directory"):
        render.load_source(tmp_path)
    with pytest.raises(ConfigError, match=r"^render: physics options apply to a motion or a "
                       r"via-point file; a training run plays on its own config's physics$"):
        render.load_source(tmp_path, physics=robot.PhysicsConfig())


def test_help_text():
    parser = argparse.ArgumentParser(prog="mjx-imitation")
    text = render_cli.add_parser(parser.add_subparsers()).format_help()
    for option in ("MOTION|FILE|DIR", "--run", "--seconds", "--out", "--fps", "--frames",
                   "MUJOCO_GL", "libosmesa6"):
        assert option in text


# ----------------------------------------------------------------------------- a real render


def test_mp4_has_one_frame_per_shown_control_step(rendered):
    walk, _ = rendered
    frames = _frames(walk[1].mp4)
    assert walk[1].frames == EXPECTED_FRAMES
    assert frames.shape == (EXPECTED_FRAMES, SMALL.height, SMALL.width, 3)
    assert not walk[1].mp4.with_name("walk.partial.mp4").exists()


def test_the_robot_moves_in_the_video_and_stands_still_when_standing(rendered):
    walk, stand = (_frames(r.mp4).astype(float) for _, r in rendered)
    moving = np.abs(walk[1:] - walk[:-1]).mean()
    still = np.abs(stand[1:] - stand[:-1]).mean()
    assert moving > 0.5, moving
    assert moving > 5 * still, (moving, still)
    # and the camera sees the robot: its orange chest is in every frame
    assert min(_chest_pixels(f) for f in walk) > 20


def test_png_strip_size_and_key_frames(rendered):
    from PIL import Image

    walk, _ = rendered
    image = np.asarray(Image.open(walk[1].png).convert("RGB"))
    assert image.shape[:2] == EXPECTED_STRIP == render.strip_size(SMALL, 4)
    assert walk[1].key_times == pytest.approx([0.0, 0.24, 0.52, 0.76])  # frames 0, 6, 13, 19
    tiles = [image[:, i * 82: i * 82 + 80] for i in range(4)]
    assert all(_chest_pixels(t) > 5 for t in tiles)


def test_rendering_does_not_change_the_physics(rendered):
    walk, _ = rendered
    src, result = walk
    spec = rollout.RolloutSpec.from_seconds(SECONDS, robot.PhysicsConfig())
    ref = engine_mujoco.play_mujoco(robot.load_model(), src.viaset, spec)
    for key, value in ref.items():
        np.testing.assert_array_equal(result.trajectory[key], value, err_msg=key)
    assert result.summary["distance_m"] == float(ref["distance"][-1])


def test_mp4_writer_leaves_no_partial_file_on_error(tmp_path):
    out = tmp_path / "x.mp4"
    with pytest.raises(ValueError, match="frame of shape"):
        with render.Mp4Writer(out, 32, 16, 25.0) as w:
            w.write(np.zeros((16, 32, 3), np.uint8))
            w.write(np.zeros((16, 30, 3), np.uint8))
    assert not out.exists() and not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- a recording


def test_human_pose_beside_faces_the_robots_way_at_its_size():
    from mjx_imitation import skeleton
    from mjx_imitation.viz.render_recording import human_pose_beside

    # a person facing world +y (so their right is +x), hips 1 m above a floor at z = 0.1 m
    joints = np.zeros((skeleton.NUM_JOINTS, 3))
    joints[:, 2] = 1.1
    joints[skeleton.JOINT_INDEX["HIP_LEFT"]] = (4.9, 3.0, 1.1)
    joints[skeleton.JOINT_INDEX["HIP_RIGHT"]] = (5.1, 3.0, 1.1)
    joints[skeleton.JOINT_INDEX["WRIST_RIGHT"]] = (5.3, 3.0, 1.5)  # 0.3 m right, 0.4 m up of the hips
    joints[skeleton.JOINT_INDEX["HEAD"]] = (5.0, 3.2, 1.8)  # 0.2 m forward, 0.7 m up
    pts = human_pose_beside(joints, 0.1, 0.5, np.array([1.0, -2.0]))
    # forward -> +x, right -> -y (the robot faces +x), scaled by 0.5 about the hips, hips at
    # anchor_xy and 0.5 x 1.0 m above the floor (z = 0)
    np.testing.assert_allclose(pts[skeleton.JOINT_INDEX["HIP_RIGHT"]], (1.0, -2.05, 0.5), atol=1e-12)
    np.testing.assert_allclose(pts[skeleton.JOINT_INDEX["WRIST_RIGHT"]], (1.0, -2.15, 0.7), atol=1e-12)
    np.testing.assert_allclose(pts[skeleton.JOINT_INDEX["HEAD"]], (1.1, -2.0, 0.85), atol=1e-12)


def test_robot_stands_plays_then_holds():
    from types import SimpleNamespace

    from mjx_imitation.viz.render_recording import _robot_qpos_at

    rest = np.array([-1.0])
    track = {"start": 1.0, "end": 1.06, "qpos": np.array([[0.0], [1.0], [2.0]]),
             "segment": SimpleNamespace(module="walk")}
    dt = 0.02
    assert _robot_qpos_at(0.5, [track], rest, dt) == (rest, "stands")
    q, doing = _robot_qpos_at(1.02, [track], rest, dt)
    assert q.tolist() == [1.0] and doing == "plays walk"
    q, doing = _robot_qpos_at(3.0, [track], rest, dt)  # past its last pose: held
    assert q.tolist() == [2.0] and doing == "holds"


def test_a_recording_is_segmented_and_filmed_with_the_person_beside(rendered, tmp_path, rep):
    from PIL import Image

    from mjx_imitation import demonstrator as dm
    from mjx_imitation.viz.render_recording import render_recording

    path = tmp_path / "person.csv"
    dm.write(path, dm.demonstrate([dm.Segment("stand", 1.0), dm.Segment("wave_right", 2.0)], seed=4))
    assert render.is_recording(path) and not render.is_recording("walk")
    kw = dict(settings=SMALL, repertoire=rep)
    both = render_recording(path, tmp_path / "both.mp4", seconds=2.6, **kw)
    alone = render_recording(path, tmp_path / "alone.mp4", seconds=2.6, skeleton_beside=False,
                             png=False, **kw)
    assert both.frames == alone.frames == 66  # 2.6 s at 25 fps from the first frame, both ends
    assert [s["motion"] for s in both.segments] == ["stand", "wave_right"]
    assert Image.open(both.png).size == render.strip_size(SMALL, 4)[::-1]
    a, b = _frames(both.mp4).astype(float), _frames(alone.mp4).astype(float)
    assert a.shape == (66, SMALL.height, SMALL.width, 3)
    # the skeleton's blue left-side links are in the frames with the person and not without (the
    # robot, floor and sky have no blue)
    def blue(f):
        r, g, bl = f[..., 0], f[..., 1], f[..., 2]
        return int(np.sum((bl > 150) & (bl > r + 60) & (bl > g + 40)))
    assert min(blue(f) for f in a) > 3 and max(blue(f) for f in b) == 0, (
        min(blue(f) for f in a), max(blue(f) for f in b))
    # the robot waves: later frames differ from the standing start
    assert np.abs(b[-1] - b[0]).mean() > 0.5


def test_render_cli_options_for_a_recording(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rec = tmp_path / "person.csv"
    rec.write_text("not read: the options are refused first\n")
    assert _cli(["render", str(rec), "--run", "w_S=0.6", "--out", "x.mp4"]) == 2
    assert capsys.readouterr().out == (
        f"error: --run selects a run of a training run directory; {rec} is a recording\n")
    assert _cli(["render", "walk", "--no-skeleton", "--out", "x.mp4"]) == 2
    assert capsys.readouterr().out == (
        "error: --format and --no-skeleton apply to a recording; walk is a motion, a via-point "
        "file or a run directory\n")
    assert _cli(["render", str(rec), "--out", "x.avi"]) == 2
    assert capsys.readouterr().out == "error: --out x.avi: expected a file name ending in .mp4\n"
