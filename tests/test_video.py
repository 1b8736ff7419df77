"""hmpc.study.video: offscreen replay of a dance log to MP4 and a still strip (synthetic logs, low resolution)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from run_logs import synthetic_log, write_run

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
    n = int(round(duration * 1000))
    log = synthetic_log(n, cd_starts=(), flight=slice(0, 50), joint_names=robot.joint_names)  # no ZMP drawn at first
    s = log["t"] / max(log["t"][-1], 1e-9)
    state = robot.nominal_state()
    base_pos = np.tile(state.pos, (n, 1))
    base_pos[:, 0] += shift * s
    yaw = 0.3 * s * (shift != 0)
    feet = np.tile([[0.0, 0.08, 0.0], [0.0, -0.08, 0.0]], (n, 1, 1))
    feet[:, :, 0] += shift * s[:, None]
    swing = (s > 0.3) & (s < 0.7)
    ref_feet = feet.copy()
    ref_feet[swing, 0, 2] = 0.05
    com = base_pos + [0.0, 0.0, 0.05]
    zmp = np.where(np.isnan(log["zmp"]), np.nan, com[:, :2])
    log |= {"base_pos": base_pos, "base_quat": np.column_stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n),
                                                                np.sin(yaw / 2)]),
            "theta": np.tile(state.theta, (n, 1)), "com": com, "ref_com": com + [0.01, 0.0, 0.0], "zmp": zmp,
            "ref_foot_pos": ref_feet, "foot_pose_pos": feet, "foot_pose_rot": np.tile(np.eye(3), (n, 2, 1, 1)),
            "ref_foot_quat": np.tile([1.0, 0.0, 0.0, 0.0], (n, 2, 1)),
            "ref_stance": np.stack([~swing, np.ones(n, dtype=bool)], 1)}
    return write_run(run_dir, log)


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


def test_the_replay_reads_the_run_log_of_its_robot(robot, tmp_path):
    log = video.load_log(write_log(tmp_path / "run", robot), robot)
    assert log["theta"].shape == (500, robot.n_dof) and log["base_pos"].dtype == np.float64
    other = write_run(tmp_path / "other", synthetic_log(20))  # the joint names of another robot
    with pytest.raises(InputError, match=r"other/log\.npz: joint_names: .* not the robot's 32"):
        video.load_log(other, robot)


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
