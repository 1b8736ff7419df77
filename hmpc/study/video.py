"""Videos of a dance run: a kinematic replay of its ``log.npz`` (no physics), offscreen to MP4.

`render_video` sets each logged state (base position [m] and quaternion (w, x, y, z) in the
world, joint angles [rad] in hmpc order) in the run's MuJoCo model (`hmpc.loop.sim.Simulation`:
the robot on its floor at z = 0), runs ``mj_forward`` and renders it with ``mujoco.Renderer``
through a camera that follows the measured CoM at a fixed distance, azimuth and elevation.
It draws into the scene:

* the reference footsteps (`hmpc.loop.log_schema.footsteps`): a thin sole rectangle on the
  ground for each stance of the reference feet, left blue and right red; the stances in
  progress bright, the past ones dim, the coming ones faint;
* the measured CoM (magenta sphere) and a rod down to its ground projection (magenta disk);
* the measured ZMP (green disk; none where it is nan: no vertical load);
* the reference CoM (small white sphere) and its ground projection (white disk);
* a 0.5 m grid on the floor around the robot, so that motion reads against the ground.

It also writes a strip of still frames evenly spaced in time side by side (the paper's
Fig. 1), each labelled with its time. `watch` replays the log in MuJoCo's interactive viewer.

Headless rendering. MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is
first imported. Without a display (no ``DISPLAY`` nor ``WAYLAND_DISPLAY``) this module sets
``MUJOCO_GL=egl`` unless it is set already — effective only when this module is imported
before ``mujoco`` is. hmpc.robot.model imports ``mujoco``, so that is rarely the case; therefore,
when there is no display and the backend fixed at import is not a headless one, `render_video`
creates its renderer with a headless context class (EGL, else OSMesa) swapped in for that one
call. An explicit ``MUJOCO_GL`` of ``egl`` or ``osmesa`` is always honoured. When no backend
can create a context, `RenderUnavailable` (an InputError: one line, exit code 2) is raised.
"""

from __future__ import annotations

import os
import sys


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


if not _has_display() and "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")

import importlib  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterator, Mapping  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from hmpc.errors import InputError  # noqa: E402
from hmpc.loop import log_schema  # noqa: E402
from hmpc.loop.log_schema import Footstep  # noqa: E402
from hmpc.loop.sim import Simulation  # noqa: E402
from hmpc.robot.meta import SIDES  # noqa: E402
from hmpc.robot.model import Robot  # noqa: E402
from hmpc.robot.state import RobotState  # noqa: E402

_GROUND_Z = 0.002  # m, height of the footstep rectangles' centre (clear of the floor plane)
_SIDE_RGB = {"left": np.array([0.15, 0.40, 0.95]), "right": np.array([0.95, 0.25, 0.20])}
_FLOOR_RGB = np.array([0.62, 0.64, 0.68])
_GRID_RGBA = (0.42, 0.44, 0.48, 1.0)
_COM_RGBA = (0.9, 0.15, 0.85, 1.0)  # magenta: the feet and hands of humanoid32 are orange
_PUSH_RGBA = (0.9, 0.1, 0.1, 1.0)  # a push's arrow
_SOLE_MARGIN = 0.015  # m, footstep rectangles are this much larger than the sole, to show around the foot
_HEADLESS = ("egl", "osmesa")
_DISABLED = ("disable", "disabled", "off", "false", "0")
_SOFTWARE_GL: bool | None = None  # whether offscreen OpenGL is a software renderer (known after the first context)


class RenderUnavailable(InputError):
    """No OpenGL context can be created for offscreen rendering."""


@dataclass(frozen=True)
class Camera:
    """The tracking camera: it looks at the measured CoM from a fixed direction (MuJoCo's
    free-camera convention: azimuth [deg] about world z, 180 looks along -x at a robot facing +x;
    elevation [deg], negative looks down)."""

    distance: float = 3.0  # m
    azimuth: float = 150.0
    elevation: float = -15.0
    lift: float = -0.15  # m, the camera looks at this height above (below) the CoM, to keep the feet in view


# ---- the log ---------------------------------------------------------------------------
def load_log(run_dir: Path, robot: Robot) -> dict[str, np.ndarray]:
    """The checked log of ``run_dir`` (`log_schema.load`) of `robot`, with at least one control cycle."""
    path = Path(run_dir) / log_schema.LOG_NAME
    log = log_schema.load(path, robot.joint_names)
    log_schema.require_rows(log, path, "replay")
    return log


def state_at(log: dict[str, np.ndarray], i: int) -> RobotState:
    """The logged (measured) state of row `i`, positions only."""
    return RobotState(log["base_pos"][i], log["base_quat"][i], log["theta"][i])


def frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Log rows nearest to the frame times t[0] + k / fps [s] up to the last logged time."""
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    rows = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(rows - 1, 0, len(t) - 1)
    return np.where(np.abs(t[prev] - times) <= np.abs(t[rows] - times), prev, rows)


# ---- the scene --------------------------------------------------------------------------
def _add_geom(scene: mujoco.MjvScene, kind: int, size, pos, rgba, mat: np.ndarray | None = None):
    """Append a geom to `scene` (None when the scene is full)."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.asarray(size, float), np.asarray(pos, float),
                        (np.eye(3) if mat is None else np.asarray(mat, float)).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1
    return geom


def _add_line(scene: mujoco.MjvScene, a, b, rgba, width: float = 1.0) -> None:
    geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float))


def _add_rod(scene: mujoco.MjvScene, a, b, rgba, radius: float = 0.004) -> None:
    """A thin capsule from `a` to `b` [m] (wide GL lines are slow in software renderers)."""
    geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a, float), np.asarray(b, float))


def _disk(scene: mujoco.MjvScene, xy, radius: float, z: float, rgba) -> None:
    _add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, (radius, radius, 0.001), (xy[0], xy[1], z), rgba)


class _Decorations:
    """What `render_video` and `watch` draw over the robot, row by row of the log."""

    def __init__(self, log: dict[str, np.ndarray], robot: Robot):
        self.log = log
        self.steps = log_schema.footsteps(log)
        self.soles = {side: robot.meta.feet[side].sole for side in SIDES}
        self.pushes = log_schema.push_windows(log)

    def draw(self, scene: mujoco.MjvScene, i: int, sim: Simulation | None = None) -> None:
        """Row i's decorations; `sim` (set to the row's state) places a push's arrow on its body (without: on
        the base)."""
        log, t = self.log, float(self.log["t"][i])
        com, ref = log["com"][i], log["ref_com"][i]
        self._grid(scene, com)
        for step in self.steps:
            self._footstep(scene, step, t)
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, (0.02,) * 3, ref, (1.0, 1.0, 1.0, 1.0))
        _disk(scene, ref, 0.018, 0.005, (1.0, 1.0, 1.0, 1.0))
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, (0.035,) * 3, com, _COM_RGBA)
        _add_rod(scene, com, (com[0], com[1], 0.004), _COM_RGBA)
        _disk(scene, com, 0.03, 0.004, _COM_RGBA)
        if np.all(np.isfinite(log["zmp"][i])):
            _disk(scene, log["zmp"][i], 0.022, 0.006, (0.1, 0.8, 0.2, 1.0))
        for push in self.pushes:
            if push["time"] - 1e-9 <= t < push["time"] + push["duration"]:
                self._push(scene, push, log["base_pos"][i] if sim is None else sim.data.xipos[sim.model.body(
                    push["body"]).id])

    @staticmethod
    def _push(scene: mujoco.MjvScene, push: dict, at: np.ndarray, length: float = 0.4) -> None:
        """A red arrow ending at the pushed body's CoM `at` [m], along the push's force."""
        force = np.asarray(push["force"], dtype=float)
        tail = np.asarray(at, dtype=float) - length * force / max(np.linalg.norm(force), 1e-12)
        geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), _PUSH_RGBA)
        if geom is not None:
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, tail, np.asarray(at, dtype=float))

    def _footstep(self, scene: mujoco.MjvScene, step: Footstep, t: float) -> None:
        x0, x1, y0, y1 = self.soles[step.side]
        rot = log_schema.yaw_matrix(step.yaw)
        center = step.center + rot @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
        center[2] = _GROUND_Z
        # opaque colours faded towards the floor's (transparency costs much in software GL)
        weight = 1.0 if step.t0 <= t <= step.t1 else (0.5 if step.t1 < t else 0.25)
        rgb = weight * _SIDE_RGB[step.side] + (1 - weight) * _FLOOR_RGB
        half = ((x1 - x0) / 2 + _SOLE_MARGIN, (y1 - y0) / 2 + _SOLE_MARGIN, 0.001)
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, half, center, (*rgb, 1.0), rot)

    @staticmethod
    def _grid(scene: mujoco.MjvScene, com: np.ndarray, spacing: float = 0.5, half: int = 6) -> None:
        """World-fixed grid lines every `spacing` m, the `half` nearest on each side of the CoM."""
        cx, cy = (np.round(com[:2] / spacing) * spacing)
        reach, z = half * spacing, 0.001
        for k in range(-half, half + 1):
            _add_line(scene, (cx + k * spacing, cy - reach, z), (cx + k * spacing, cy + reach, z), _GRID_RGBA)
            _add_line(scene, (cx - reach, cy + k * spacing, z), (cx + reach, cy + k * spacing, z), _GRID_RGBA)


# ---- offscreen rendering ------------------------------------------------------------------
def _headless_context_class():
    """The GLContext class of the first headless backend (EGL, OSMesa) that imports, or None."""
    for name in _HEADLESS:
        try:
            return importlib.import_module(f"mujoco.{name}").GLContext
        except Exception:  # missing libEGL / libOSMesa, or PyOpenGL set to another platform
            continue
    return None


@contextmanager
def _headless_backend() -> Iterator[None]:
    """Without a display, make mujoco.Renderer use a headless GL context even when ``mujoco``
    was imported before MUJOCO_GL was set (its backend is chosen at import; see module docstring)."""
    module = sys.modules.get(mujoco.Renderer.__module__)
    gl_context = getattr(module, "gl_context", None)
    chosen = str(getattr(gl_context, "_MUJOCO_GL", "")).lower()
    if _has_display() or gl_context is None or chosen in _HEADLESS + _DISABLED:
        yield
        return
    cls = _headless_context_class()
    if cls is None:
        yield
        return
    previous = gl_context.GLContext
    gl_context.GLContext = cls
    try:
        yield
    finally:
        gl_context.GLContext = previous


def make_renderer(model: mujoco.MjModel, width: int, height: int, antialias: bool | None = None) -> mujoco.Renderer:
    """An offscreen renderer of `width` x `height` pixels (the model's offscreen buffer is
    enlarged to fit); RenderUnavailable where no OpenGL context can be made. `antialias`:
    multisampling (the model's offsamples) on or off; None: on with a hardware OpenGL, off with
    a software one (llvmpipe renders about 3 times slower with it)."""
    global _SOFTWARE_GL
    if antialias is False or (antialias is None and _SOFTWARE_GL):
        model.vis.quality.offsamples = 0
    renderer = _make_renderer(model, width, height)
    if antialias is None and _SOFTWARE_GL is None:
        _SOFTWARE_GL = _software_gl()
        if _SOFTWARE_GL and model.vis.quality.offsamples:
            renderer.close()
            model.vis.quality.offsamples = 0
            renderer = _make_renderer(model, width, height)
    return renderer


def _software_gl() -> bool:
    """Whether the current OpenGL context is a software renderer (Mesa llvmpipe, softpipe, swrast)."""
    try:
        from OpenGL import GL

        name = (GL.glGetString(GL.GL_RENDERER) or b"").decode(errors="replace").lower()
    except Exception:  # PyOpenGL missing or unable to query: assume hardware
        return False
    return any(word in name for word in ("llvmpipe", "softpipe", "swrast", "software"))


def _make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    try:
        with _headless_backend():
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # ImportError, mujoco.FatalError, RuntimeError of the GL backends
        backend = os.environ.get("MUJOCO_GL", "default")
        first = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise RenderUnavailable(
            None, f"cannot render offscreen (MUJOCO_GL={backend}): {first}; try MUJOCO_GL=egl or MUJOCO_GL=osmesa"
        ) from None


def replay_sim(robot: Robot, log: Mapping[str, np.ndarray] | None = None) -> Simulation:
    """The run's MuJoCo model and data (`Simulation`: robot, floor and the terrain of the run's contact surfaces
    in `log`), restyled for rendering: a lighter floor and a brighter headlight."""
    sim = Simulation(robot, terrain=[] if log is None else log_schema.surfaces(log))
    m = sim.model
    m.geom_rgba[sim.floor] = (*_FLOOR_RGB, 1.0)
    m.vis.headlight.ambient[:] = 0.35
    m.vis.headlight.diffuse[:] = 0.6
    m.vis.headlight.specular[:] = 0.2
    return sim


def _camera(cam: Camera) -> mujoco.MjvCamera:
    out = mujoco.MjvCamera()
    out.type = mujoco.mjtCamera.mjCAMERA_FREE
    out.distance, out.azimuth, out.elevation = cam.distance, cam.azimuth, cam.elevation
    return out


def _label(image: np.ndarray, text: str) -> np.ndarray:
    """`image` with `text` in its top-left corner (unchanged where Pillow is missing)."""
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        return image
    pil = Image.fromarray(image)
    try:
        font = ImageFont.load_default(size=max(12, image.shape[0] // 18))
    except TypeError:  # Pillow < 10.1: fixed-size bitmap font
        font = ImageFont.load_default()
    ImageDraw.Draw(pil).text((8, 6), text, fill=(255, 255, 255), font=font, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(pil)


def render_video(run_dir: Path, robot: Robot, out: Path | None = None, fps: int = 30, width: int = 960,
                 height: int = 540, strip: int = 6, camera: Camera | None = None,
                 antialias: bool | None = None) -> dict:
    """Render the run in `run_dir` to an H.264 MP4 at `fps` frames per second of simulated time
    (real-time playback; use 25 or more) and a PNG strip of `strip` stills (0: none), `strip` x
    `width` pixels wide. Defaults: run_dir/dance.mp4
    and run_dir/strip.png (OUT.mp4 and OUT_strip.png for another `out`). Needs imageio and
    imageio-ffmpeg. Returns {"video", "strip", "frames", "fps", "seconds" (video length),
    "render_s" (wall time)}."""
    wall0 = time.perf_counter()
    if fps < 1 or width < 16 or height < 16 or width % 2 or height % 2 or strip < 0:
        raise InputError(None, f"bad video settings: fps {fps}, {width}x{height} (even, >= 16 px), strip {strip}")
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise InputError(None, "video needs imageio and imageio-ffmpeg: pip install imageio imageio-ffmpeg") from None
    run_dir = Path(run_dir)
    log = load_log(run_dir, robot)
    out = run_dir / "dance.mp4" if out is None else Path(out)
    strip_path = out.with_name("strip.png" if out == run_dir / "dance.mp4" else f"{out.stem}_strip.png")
    rows = frame_rows(log["t"], fps)
    stills = np.linspace(0, len(rows) - 1, strip).round().astype(int).tolist()  # frame numbers, may repeat
    view = camera or Camera()
    sim, deco, cam = replay_sim(robot, log), _Decorations(log, robot), _camera(view)
    renderer = make_renderer(sim.model, width, height, antialias)
    kept: dict[int, np.ndarray] = {}
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        writer = imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                                    quality=7, macro_block_size=2, ffmpeg_log_level="error",
                                    output_params=["-preset", "veryfast"])
        with writer:
            for k, i in enumerate(rows):
                frame = _render_row(renderer, sim, deco, cam, log, int(i), view.lift)
                writer.append_data(frame)
                if k in stills:
                    kept[k] = _label(frame, f"t = {log['t'][i]:.2f} s")
    finally:
        renderer.close()
    if stills:
        imageio.imwrite(strip_path, np.concatenate([kept[k] for k in stills], axis=1))
    return {"video": out, "strip": strip_path if stills else None, "frames": len(rows), "fps": fps,
            "seconds": len(rows) / fps, "render_s": time.perf_counter() - wall0}


def _render_row(renderer: mujoco.Renderer, sim: Simulation, deco: _Decorations, cam: mujoco.MjvCamera,
                log: dict[str, np.ndarray], i: int, lift: float = 0.0) -> np.ndarray:
    """The image (height, width, 3) uint8 of log row `i`."""
    sim.reset(state_at(log, i))  # qpos from the logged state, then mj_forward
    cam.lookat[:] = log["com"][i]
    cam.lookat[2] += lift
    renderer.update_scene(sim.data, camera=cam)
    deco.draw(renderer.scene, i, sim)
    return renderer.render()


# ---- interactive --------------------------------------------------------------------------
def _check_glfw() -> None:
    """InputError unless GLFW can open the display. (On Linux, the passive viewer initializes
    GLFW in a thread of its own, where a failure ends the process instead of raising.)"""
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    try:
        import glfw

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ok = bool(glfw.init())
        if ok:
            glfw.terminate()
    except Exception:  # glfw missing or its library unloadable
        ok = False
    if not ok:
        raise InputError(None, f"cannot open the MuJoCo viewer: GLFW cannot open display {display!r}")


def watch(run_dir: Path, robot: Robot, speed: float = 1.0) -> None:
    """Replay the run in `run_dir` in MuJoCo's interactive viewer at `speed` times real time,
    with the camera tracking the robot's base (the mouse still rotates and zooms). The last pose
    stays on screen until the window is closed. InputError without a display."""
    if not _has_display():
        raise InputError(None, "no display to open the viewer on (DISPLAY and WAYLAND_DISPLAY are unset); "
                               "render a video instead")
    if speed <= 0:
        raise InputError(None, f"bad replay speed {speed}: must be > 0")
    log = load_log(Path(run_dir), robot)
    _check_glfw()
    sim, deco, t = replay_sim(robot, log), _Decorations(log, robot), log["t"]
    sim.reset(state_at(log, 0))
    try:
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(sim.model, sim.data)
    except Exception as exc:  # no GLFW display, macOS without mjpython, ...
        raise InputError(None, f"cannot open the MuJoCo viewer: {' '.join(str(exc).split())[:200]}") from None
    with viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        viewer.cam.trackbodyid = sim.base_body
        view = Camera()
        viewer.cam.distance, viewer.cam.azimuth, viewer.cam.elevation = view.distance, view.azimuth, view.elevation
        start = time.perf_counter()
        while viewer.is_running():
            now = t[0] + speed * (time.perf_counter() - start)
            i = min(int(np.searchsorted(t, now)), len(t) - 1)
            with viewer.lock():
                sim.reset(state_at(log, i))
                viewer.user_scn.ngeom = 0
                deco.draw(viewer.user_scn, i)
            viewer.sync()
            time.sleep(1 / 60)
