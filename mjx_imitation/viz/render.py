"""Video of the simulated robot: MuJoCo's offscreen renderer, an MP4 file and a PNG strip.

What ``mjx-imitation render`` does, as a library:

  motion / via-point file / a training run's learned walk --(source)--> model, via-point set
    --engine_mujoco.play_mujoco(on_frame=...)--> one MjData per control step (MuJoCo C, the same
      playback as ``play --engine mujoco``)
    --every ``stride``-th frame: mujoco.Renderer with a camera that follows the robot--> RGB
      images [H, W, 3] uint8 --> FILE.mp4 (H.264, yuv420p, ``fps`` frames per second: real time)
                                --> FILE.png (``strip_frames`` key frames side by side)

Headless OpenGL: MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first
imported (``glfw`` by default, which needs a display). :func:`select_gl_backend` keeps a user's
``MUJOCO_GL``, takes ``glfw`` where there is a display and otherwise ``egl`` (GPU driver or Mesa)
or ``osmesa`` (Mesa's software renderer), whichever library is installed;
:func:`use_gl_backend` makes MuJoCo use it even when ``mujoco`` was imported before. A missing
system library is one line (:class:`~mjx_imitation.errors.RenderUnavailableError`) that says
what to install.

MP4 encoding uses the ffmpeg binary shipped in the ``imageio-ffmpeg`` wheel (the ``render``
extra), so no system ffmpeg is needed.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from mjx_imitation.errors import ConfigError, RenderUnavailableError
from mjx_imitation.video import Mp4Writer, iter_mp4_frames  # noqa: F401  (render.iter_mp4_frames: checks)

# ----------------------------------------------------------------------------- OpenGL backend

GL_BACKENDS = ("egl", "osmesa", "glfw")

# What to install when a backend cannot make a context (Debian/Ubuntu package names).
INSTALL_HINT = {
    "egl": "install libegl1 and libgl1-mesa-dri (apt-get install -y libegl1 libgl1-mesa-dri) "
    "or an NVIDIA driver, or use MUJOCO_GL=osmesa with libosmesa6",
    "osmesa": "install libosmesa6 (apt-get install -y libosmesa6), or use MUJOCO_GL=egl with "
    "libegl1 and libgl1-mesa-dri",
    "glfw": "glfw needs a display; without one set MUJOCO_GL=egl or MUJOCO_GL=osmesa",
}

NO_GL_MESSAGE = (
    "no OpenGL library for headless rendering (no display, and neither EGL with a vendor "
    "library nor OSMesa was found): install libosmesa6 (apt-get install -y libosmesa6) or libegl1 "
    "and libgl1-mesa-dri, or set MUJOCO_GL"
)


def _find_library(name: str) -> str | None:
    import ctypes.util

    return ctypes.util.find_library(name)


def select_gl_backend(environ=None, find_library: Callable[[str], str | None] | None = None) -> str:
    """The OpenGL backend to render with: "egl", "osmesa" or "glfw".

    ``MUJOCO_GL`` wins when set; else "glfw" where there is a display (DISPLAY / WAYLAND_DISPLAY);
    else "egl" when libEGL and a vendor library (Mesa's or NVIDIA's) are installed; else "osmesa"
    when libOSMesa is. ``environ`` (default os.environ) and ``find_library`` (default
    ctypes.util.find_library) are parameters so that tests can stand in for a bare machine.

    Raises:
      RenderUnavailableError: an unknown MUJOCO_GL, or no display and no headless library.
    """
    environ = os.environ if environ is None else environ
    find_library = _find_library if find_library is None else find_library
    chosen = environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        if chosen not in GL_BACKENDS:
            raise RenderUnavailableError(
                f"MUJOCO_GL={chosen!r}: expected one of {', '.join(GL_BACKENDS)}"
            )
        return chosen
    if environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"):
        return "glfw"
    if find_library("EGL") and (find_library("EGL_mesa") or find_library("EGL_nvidia")):
        return "egl"
    if find_library("OSMesa"):
        return "osmesa"
    raise RenderUnavailableError(NO_GL_MESSAGE)


def use_gl_backend(backend: str) -> None:
    """Make MuJoCo's Renderer use ``backend`` from now on in this process.

    Sets ``MUJOCO_GL`` (MuJoCo's own switch; PyOpenGL's platform follows it) and, if ``mujoco``
    was imported before with another backend, re-runs MuJoCo's backend selection module so it
    reads the new value. PyOpenGL fixes its platform once per process: after one backend has made
    a context, another cannot (that is reported when the context is made).
    """
    from mujoco.rendering.classic import gl_context

    os.environ["MUJOCO_GL"] = backend
    current = getattr(getattr(gl_context, "GLContext", None), "__module__", "")
    if current != f"mujoco.{backend}":
        importlib.reload(gl_context)


def open_renderer(model, width: int, height: int, backend: str, shadow_size: int | None = None):
    """A ``mujoco.Renderer`` of ``width`` x ``height`` pixels on ``backend`` (see use_gl_backend).

    The model's offscreen buffer is enlarged to the frame size if needed, its shadow map set to
    ``shadow_size`` and its headlight brightened (visual settings only: the physics is unchanged).

    Raises:
      RenderUnavailableError: the backend cannot make an OpenGL context (one line: why, and what
        to install).
    """
    import mujoco

    use_gl_backend(backend)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    if shadow_size is not None:
        model.vis.quality.shadowsize = int(shadow_size)
    # The model's one light shines straight down, which leaves the robot's front (what the
    # camera sees) dark; a brighter headlight (MuJoCo's default: ambient 0.1, diffuse 0.4) lights it.
    model.vis.headlight.ambient[:] = 0.3
    model.vis.headlight.diffuse[:] = 0.6
    try:
        return mujoco.Renderer(model, height=height, width=width)
    # The backends fail in many ways (ImportError from MuJoCo's backend module, PyOpenGL's
    # NullFunctionError for a missing library, RuntimeError, mujoco.FatalError from a context
    # without GL): every one means no context, so every one gets the same one-line answer.
    except Exception as err:  # noqa: BLE001
        why = " ".join(str(err).split()).split(". ")[0].rstrip(".") or type(err).__name__
        if len(why) > 160:
            why = why[:157] + "..."
        raise RenderUnavailableError(
            f"cannot render with MUJOCO_GL={backend} ({why}): {INSTALL_HINT[backend]}"
        ) from None


# ----------------------------------------------------------------------------- settings


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """How a video looks.

    Attributes:
      width, height: frame size in pixels (even numbers: H.264 in yuv420p needs them).
      fps: video frames per second; it divides the control rate (50 Hz: 50, 25, 10, ...), so the
        video shows every (control_hz / fps)-th control step and plays in real time.
      strip_frames: key frames in the PNG strip, evenly spaced from the first frame on
        (:func:`key_frame_indices`).
      strip_height: height (pixels) of each key frame in the strip (width keeps the aspect).
      camera_distance: metres from the point the camera looks at (the robot is 0.34 m tall).
      camera_azimuth: degrees; MuJoCo's convention (0: looking along +x). The robot walks along
        +x, so 150 looks back at it from its front right: a front-quarter view.
      camera_elevation: degrees, negative looks down.
      follow_time_constant: seconds; the camera follows the torso's x, y through a first-order
        low-pass of this time constant, so the walk's side-to-side sway does not shake the image.
      floor_tile: edge (m) of the checker squares drawn on the floor, so forward motion shows.
      floor_extent: the squares cover this half-width (m) around the camera's look-at point.
      shadow_size: shadow map size in pixels. MuJoCo's default 4096 about doubles the cost of a
        frame in software OpenGL (docs/perf.md); 2048 still gives sharp shadows at 640 x 480.
    """

    width: int = 640
    height: int = 480
    fps: float = 25.0
    strip_frames: int = 6
    strip_height: int = 240
    camera_distance: float = 0.75
    camera_azimuth: float = 150.0
    camera_elevation: float = -18.0
    follow_time_constant: float = 0.5
    floor_tile: float = 0.1
    floor_extent: float = 1.2
    shadow_size: int = 2048

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 16 or v % 2:
                raise ConfigError(f"render: {name} must be an even number of pixels >= 16, got {v!r}")
        if not (isinstance(self.strip_frames, int) and 1 <= self.strip_frames <= 50):
            raise ConfigError(f"render: strip_frames must be 1..50, got {self.strip_frames!r}")
        if not (isinstance(self.strip_height, int) and self.strip_height >= 16):
            raise ConfigError(f"render: strip_height must be >= 16 pixels, got {self.strip_height!r}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"render: fps must be > 0, got {self.fps!r}")
        if not (math.isfinite(self.camera_distance) and self.camera_distance > 0):
            raise ConfigError(f"render: camera_distance must be > 0 m, got {self.camera_distance!r}")

    def stride(self, control_hz: float) -> int:
        """Control steps per video frame; ConfigError unless fps divides the control rate."""
        stride = control_hz / self.fps
        if stride < 1 - 1e-9 or abs(stride - round(stride)) > 1e-6:
            raise ConfigError(
                f"render: fps {self.fps:g} must divide the control rate {control_hz:g} Hz "
                f"(e.g. {control_hz:g}, {control_hz / 2:g}, {control_hz / 5:g})"
            )
        return int(round(stride))


def frame_steps(num_control_steps: int, stride: int) -> np.ndarray:
    """Control steps shown in the video: 0, stride, 2 stride, ... <= num_control_steps (int [N])."""
    return np.arange(0, num_control_steps + 1, stride)


def key_frame_indices(num_frames: int, count: int) -> np.ndarray:
    """``count`` frame indices spaced by num_frames / count from the first frame (int [<= count]).

    The end is not included on purpose: a whole number of gait cycles would put every key frame
    at the same phase (a 5 s walk of 1 s cycles, six frames 1 s apart); frames T/count apart show
    the walk's progress and different phases of its cycle.
    """
    count = max(1, min(count, num_frames))
    return np.unique(np.floor(np.arange(count) * (num_frames / count)).astype(int))


def follow(previous: np.ndarray, target: np.ndarray, dt: float, time_constant: float) -> np.ndarray:
    """One step of a first-order low-pass: the camera's look-at point moving toward ``target``."""
    if time_constant <= 0:
        return np.asarray(target, np.float64)
    a = 1.0 - math.exp(-dt / time_constant)
    return previous + a * (np.asarray(target, np.float64) - previous)


# ----------------------------------------------------------------------------- scene


def checker_tiles(center_xy, tile: float, half_extent: float) -> np.ndarray:
    """Centres [N, 2] (m) of the dark squares of a world-fixed checkerboard around ``center_xy``.

    Square (i, j) spans [i tile, (i + 1) tile] x [j tile, (j + 1) tile] and is dark where i + j is
    even; only those within ``half_extent`` of the centre are returned.
    """
    cx, cy = (float(c) for c in center_xy)
    i = np.arange(math.floor((cx - half_extent) / tile), math.ceil((cx + half_extent) / tile))
    j = np.arange(math.floor((cy - half_extent) / tile), math.ceil((cy + half_extent) / tile))
    ii, jj = np.meshgrid(i, j, indexing="ij")
    dark = (ii + jj) % 2 == 0
    return (np.stack([ii[dark], jj[dark]], axis=-1) + 0.5) * tile


_TILE_RGBA = np.array([0.42, 0.46, 0.42, 1.0], np.float32)  # darker than the floor's 0.6 0.65 0.6


def _add_floor_tiles(scene, center_xy, tile: float, half_extent: float) -> None:
    """Draw the checkerboard as thin boxes in the scene (render only: the model is unchanged)."""
    import mujoco

    eye = np.eye(3).ravel()
    size = np.array([tile / 2, tile / 2, 1e-4])
    for xy in checker_tiles(center_xy, tile, half_extent):
        if scene.ngeom >= scene.maxgeom:
            break
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, size, np.array([xy[0], xy[1], 1e-4]),
                            eye, _TILE_RGBA)
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1


# ----------------------------------------------------------------------------- video and strip


def _label(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    box = draw.textbbox((6, 4), text)
    draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(255, 255, 255))
    draw.text((6, 4), text, fill=(0, 0, 0))
    return np.asarray(img)


def strip_image(frames: Sequence[np.ndarray], labels: Sequence[str], height: int) -> np.ndarray:
    """Key frames side by side, each scaled to ``height`` pixels and labelled: [height, W, 3] uint8.

    Each tile is ``round(height * w / h)`` pixels wide for frames of w x h, with a 2 px white gap
    between tiles.
    """
    from PIL import Image

    tiles = []
    for frame, text in zip(frames, labels):
        h, w = frame.shape[:2]
        tw = int(round(height * w / h))
        tile = np.asarray(Image.fromarray(np.asarray(frame, np.uint8)).resize((tw, height), Image.LANCZOS))
        tiles.append(_label(tile, text))
    gap = np.full((height, 2, 3), 255, np.uint8)
    parts = []
    for i, t in enumerate(tiles):
        parts += [gap, t] if i else [t]
    return np.concatenate(parts, axis=1)


def strip_size(settings: RenderSettings, count: int) -> tuple[int, int]:
    """(height, width) of the PNG strip of ``count`` key frames."""
    tw = int(round(settings.strip_height * settings.width / settings.height))
    return settings.strip_height, count * tw + 2 * (count - 1)


def write_png(path, image: np.ndarray) -> None:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.stem + ".partial.png")
    Image.fromarray(np.asarray(image, np.uint8)).save(partial, format="PNG")
    os.replace(partial, path)


# ----------------------------------------------------------------------------- rendering


@dataclasses.dataclass
class RenderResult:
    """What :func:`render_viaset` did.

    trajectory: play_mujoco's arrays (base_pos, heading, distance, fell, link_postures).
    summary: what ``play --engine mujoco`` reports for the same playback (playback.summarize).
    frames: video frames written; key_times: times (s) of the strip's key frames.
    render_seconds: wall time spent in rendering and encoding (not in physics), for fps figures.
    """

    mp4: Path
    png: Path | None
    frames: int
    fps: float
    key_times: list
    trajectory: dict
    summary: dict
    render_seconds: float


class _FrameRecorder:
    """play_mujoco's ``on_frame`` callback: renders every stride-th frame, keeps key frames."""

    def __init__(self, renderer, writer: Mp4Writer, settings: RenderSettings, stride: int,
                 dt: float, key_steps, torso_body: int):
        import mujoco

        self.renderer, self.writer, self.settings = renderer, writer, settings
        self.stride, self.dt, self.torso = stride, dt, torso_body
        self.key_steps = set(int(s) for s in key_steps)
        self.keys: list[tuple[float, np.ndarray]] = []
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = settings.camera_distance
        self.camera.azimuth = settings.camera_azimuth
        self.camera.elevation = settings.camera_elevation
        self.lookat = None
        self.seconds = 0.0

    def __call__(self, frame) -> None:
        if frame.step % self.stride:
            return
        t0 = time.perf_counter()
        xy = np.array(frame.data.xpos[self.torso][:2], np.float64)
        self.lookat = xy if self.lookat is None else follow(
            self.lookat, xy, self.stride * self.dt, self.settings.follow_time_constant)
        self.camera.lookat[:] = (self.lookat[0], self.lookat[1], 0.14)
        self.renderer.update_scene(frame.data, self.camera)
        _add_floor_tiles(self.renderer.scene, self.lookat, self.settings.floor_tile,
                         self.settings.floor_extent)
        pixels = self.renderer.render()
        self.writer.write(pixels)
        if frame.step in self.key_steps:
            self.keys.append((frame.time, pixels.copy()))
        self.seconds += time.perf_counter() - t0


def render_viaset(
    model,
    viaset,
    spec,
    out,
    *,
    settings: RenderSettings | None = None,
    png: str | Path | None | bool = True,
    backend: str | None = None,
) -> RenderResult:
    """Play ``viaset`` in MuJoCo C (engine_mujoco.play_mujoco) and write what the camera sees.

    Args:
      model: the robot's MjModel (robot.load_model(physics)); :func:`open_renderer` changes
        some of its visual settings (the physics is unchanged).
      viaset: the via-point set to play; spec: the rollout's length and control rate.
      out: the MP4 path. png: True for ``out`` with suffix .png, a path, or None/False for no strip.
      backend: OpenGL backend (None: :func:`select_gl_backend`).
    Returns a :class:`RenderResult`; the video has len(frame_steps(T, stride)) frames.
    """
    from mjx_imitation import engine_mujoco, playback

    settings = settings or RenderSettings()
    stride = settings.stride(1.0 / spec.control_dt)
    steps = frame_steps(spec.num_control_steps, stride)
    key_steps = steps[key_frame_indices(len(steps), settings.strip_frames)]
    out = Path(out)
    png_path = out.with_suffix(".png") if png is True else (Path(png) if png else None)
    backend = backend or select_gl_backend()
    renderer = open_renderer(model, settings.width, settings.height, backend, settings.shadow_size)
    try:
        with Mp4Writer(out, settings.width, settings.height, settings.fps) as writer:
            recorder = _FrameRecorder(renderer, writer, settings, stride, spec.control_dt,
                                      key_steps, model.body("torso").id)
            traj = engine_mujoco.play_mujoco(model, viaset, spec, on_frame=recorder)
            frames = writer.frames
    finally:
        renderer.close()
    key_times = [t for t, _ in recorder.keys]
    if png_path is not None:
        image = strip_image([f for _, f in recorder.keys], [f"t = {t:.2f} s" for t in key_times],
                            settings.strip_height)
        write_png(png_path, image)
    return RenderResult(
        mp4=out, png=png_path, frames=frames, fps=settings.fps, key_times=key_times,
        trajectory=traj, summary=playback.summarize(viaset, traj, spec, "mujoco"),
        render_seconds=recorder.seconds,
    )


# ----------------------------------------------------------------------------- what to render


@dataclasses.dataclass(frozen=True)
class Source:
    """A thing to render: the model to play it on, its via-point set and how it was chosen.

    label: a short name for messages (the motion's name, or the run's ``w_S=...,seed=...``).
    how: for a training run, how the run was chosen (rundir.select_run's words); else None.
    """

    model: object
    viaset: object
    physics: object
    label: str
    how: str | None = None
    trial_seconds: float | None = None  # the trial a run (or an exported walk) learned on


def learned_walk(source, run: str | None = None):
    """(physics, via-point set, run label, how chosen) of one run of a training run directory.

    The run is chosen exactly as ``mjx-imitation export`` chooses it (``--run`` selector, default
    the best E_M over the robustness set, or the best final E_M), and the via-points are the ones
    export writes.
    """
    from mjx_imitation import export, rundir

    ckpt = rundir.load_checkpoint(source)
    index, how = rundir.select_run(ckpt, run)
    viaset, _, _, _ = export.export_viaset(ckpt, index)
    return ckpt.cfg.physics, viaset, rundir.run_label(ckpt.runs, index), how, rundir.trial_seconds(ckpt)


VIAPOINT_SUFFIXES = (".json", ".yaml", ".yml")  # viapoint_files' formats


def is_recording(source) -> bool:
    """Whether ``source`` names a recording of a person (a file that is not a via-point file),
    which :func:`mjx_imitation.viz.render_recording.render_recording` films, rather than a motion,
    a via-point file or a run directory."""
    path = Path(source)
    return path.is_file() and path.suffix.lower() not in VIAPOINT_SUFFIXES


def load_source(source, *, run: str | None = None, physics=None) -> Source:
    """A repertoire motion name, a via-point file, or a training run directory (or checkpoint).

    ``run`` (a ``--run`` selector) applies to a run directory only; ``physics`` to a motion or a
    file only (a run plays on its own config's physics).
    """
    from mjx_imitation import playback, robot

    path = Path(source)
    if path.is_dir():
        if physics is not None:
            raise ConfigError("render: physics options apply to a motion or a via-point file; "
                              "a training run plays on its own config's physics")
        phys, viaset, label, how, trial = learned_walk(path, run)
        return Source(robot.load_model(phys), viaset, phys, label, how, trial)
    if run is not None:
        raise ConfigError(f"render: --run selects a run of a training run directory; {source} is "
                          "a motion or a via-point file")
    physics = physics or robot.PhysicsConfig()
    model = robot.load_model(physics)
    viaset = playback.load_motion(source, model)
    return Source(model, viaset, physics, viaset.name, trial_seconds=playback.file_trial_seconds(source))


def render(
    source,
    out,
    *,
    run: str | None = None,
    seconds: float | None = None,
    physics=None,
    settings: RenderSettings | None = None,
    png: str | Path | None | bool = True,
) -> tuple[Source, RenderResult]:
    """Render a motion, a via-point file or a training run's walk (what the CLI does).

    ``seconds`` defaults to the trial a run learned on (a run directory, or an exported walk's
    ``metadata.trial``), else playback.default_seconds (a walk: 10 steps).
    """
    from mjx_imitation import playback, rollout

    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise ConfigError(f"render: --out {out}: expected a .mp4 file")
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"render: --seconds must be > 0, got {seconds!r}")
    settings = settings or RenderSettings()
    backend = select_gl_backend()  # before the (slow) source, so a bare machine fails at once
    src = load_source(source, run=run, physics=physics)
    if seconds is None:
        seconds = src.trial_seconds if src.trial_seconds is not None else playback.default_seconds(src.viaset)
    sim_seconds = seconds
    spec = rollout.RolloutSpec.from_seconds(sim_seconds, src.physics)
    result = render_viaset(src.model, src.viaset, spec, out, settings=settings, png=png,
                           backend=backend)
    return src, result
