"""hmpc.study.video: offscreen replay of a dance log to MP4 and a still strip (synthetic logs, low resolution)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hmpc.errors import InputError

video = pytest.importorskip("hmpc.study.video")
imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("imageio_ffmpeg")

W, H, FPS = 320, 240, 25


@pytest.fixture(scope="module")
def gl(robot):
    """Skip where no OpenGL backend can make an offscreen context."""
    sim = video.replay_sim(robot)
    try:
        video.make_renderer(sim.model, W, H).close()
    except video.RenderUnavailable as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")


def write_log(run_dir: Path, robot, duration: float = 0.5, shift: float = 0.3) -> Path:
    """A log of `duration` s at 1 kHz standing in the nominal posture while the base slides
    `shift` m along x and yaws a little; the left reference foot is lifted mid-way."""
    run_dir.mkdir(parents=True, exist_ok=True)
    n = int(round(duration * 1000))
    t = np.arange(n) * 0.001
    s = t / max(t[-1], 1e-9)
    state = robot.nominal_state()
    base_pos = np.tile(state.pos, (n, 1))
    base_pos[:, 0] += shift * s
    yaw = 0.3 * s * (shift != 0)
    base_quat = np.column_stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)])
    com = base_pos + [0.0, 0.0, 0.05]
    feet = np.tile([[0.0, 0.08, 0.0], [0.0, -0.08, 0.0]], (n, 1, 1))
    feet[:, :, 0] += shift * s[:, None]
    ref_feet = feet.copy()
    swing = (s > 0.3) & (s < 0.7)
    ref_feet[swing, 0, 2] = 0.05
    zmp = com[:, :2].copy()
    zmp[:50] = np.nan  # no vertical load: not drawn
    np.savez_compressed(
        run_dir / "log.npz", t=t, base_pos=base_pos, base_quat=base_quat, theta=np.tile(state.theta, (n, 1)),
        com=com, ref_com=com + [0.01, 0.0, 0.0], zmp=zmp, ref_foot_pos=ref_feet, foot_pose_pos=feet,
        foot_pose_rot=np.tile(np.eye(3), (n, 2, 1, 1)), contact=np.ones((n, 2)),
        key_times=np.array([0.0, duration]), joint_names=np.array(robot.joint_names),
    )
    return run_dir


def read_frames(path: Path) -> np.ndarray:
    with imageio.get_reader(path) as reader:
        return np.array([f for f in reader])


def test_render_video(gl, robot, tmp_path):
    run = write_log(tmp_path / "moving", robot)
    res = video.render_video(run, robot, fps=FPS, width=W, height=H, strip=4)
    assert res["video"] == run / "dance.mp4" and res["strip"] == run / "strip.png"
    expected = 0.5 * FPS
    assert abs(res["frames"] - expected) <= 1 and res["fps"] == FPS
    assert res["seconds"] == pytest.approx(res["frames"] / FPS) and res["render_s"] > 0
    frames = read_frames(res["video"])
    assert abs(len(frames) - expected) <= 1 and frames.shape[1:] == (H, W, 3)
    assert all(f.astype(float).std() > 5.0 for f in frames), "blank frame"
    strip = imageio.imread(res["strip"])
    assert strip.shape[:2] == (H, 4 * W)
    moved = np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean()

    still = write_log(tmp_path / "still", robot, shift=0.0)
    res_still = video.render_video(still, robot, out=tmp_path / "still.mp4", fps=FPS, width=W, height=H, strip=2)
    assert res_still["strip"] == tmp_path / "still_strip.png" and res_still["strip"].is_file()
    frames_still = read_frames(res_still["video"])
    unmoved = np.abs(frames_still[0].astype(float) - frames_still[-1].astype(float)).mean()
    assert moved > 0 and moved > unmoved + 1.0, (moved, unmoved)


def test_footsteps_are_reference_stances(robot, tmp_path):
    run = write_log(tmp_path, robot)
    steps = video.footsteps(video.load_log(run, robot))
    sides = sorted(s.side for s in steps)
    assert sides == ["left", "left", "right"]
    for s in steps:
        assert s.center[2] == pytest.approx(0.0) and s.t1 > s.t0 and s.yaw == pytest.approx(0.0)


def test_frame_rows():
    t = np.arange(500) * 0.001
    rows = video.frame_rows(t, 25)
    assert len(rows) == 13 and rows[0] == 0 and rows[-1] == 480
    assert np.all(np.diff(rows) == 40)


def test_bad_input(robot, tmp_path):
    with pytest.raises(InputError, match="log.npz"):
        video.render_video(tmp_path, robot)
    run = write_log(tmp_path / "run", robot)
    with pytest.raises(InputError, match="even"):
        video.render_video(run, robot, width=321, height=240)


def test_watch_without_display(robot, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InputError, match="no display"):
        video.watch(write_log(tmp_path, robot), robot)
