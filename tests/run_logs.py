"""Synthetic run logs with every key of hmpc.loop.log_schema, for the schema, report and video tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmpc.loop import log_schema
from hmpc.loop.hybrid import HybridOptions

JOINTS = ["torso_yaw", "torso_pitch", "l_hip_pitch", "l_knee", "r_hip_pitch", "r_knee"] + [f"j{i}" for i in range(26)]
NU, NX = 44, 76  # humanoid32's WB-MPC input and state sizes
RIGHT_YAW = 0.3  # rad


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_z(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def synthetic_log(n: int = 400, cd_starts: tuple[float, ...] = (0.0, 0.2), flight: slice = slice(150, 200),
                  joint_names: list[str] = JOINTS) -> dict:
    """A complete in-memory run log (float64) of n rows at 1 kHz. The left sole steps 0.2 m forward
    between rows n/4 and n/2 (two stance phases: rows [0, n/4] and [n/2, n)); the right sole stands
    still, yawed by RIGHT_YAW; the ZMP of every source is NaN over `flight`."""
    j = len(joint_names)
    t = 0.001 * np.arange(n)
    s = np.clip((np.arange(n) - n / 4) / (n / 4), 0.0, 1.0)
    left = np.stack([0.2 * s, np.full(n, 0.08), 0.05 * np.sin(np.pi * s)], 1)
    right = np.tile([0.0, -0.08, 0.0], (n, 1))
    feet = np.stack([left, right], 1)
    rot = np.tile(np.stack([np.eye(3), rot_z(RIGHT_YAW)]), (n, 1, 1, 1))
    quat = np.tile(np.stack([quat_z(0.0), quat_z(RIGHT_YAW)]), (n, 1, 1))
    stance = np.stack([(s == 0.0) | (s == 1.0), np.ones(n, dtype=bool)], 1)
    com = np.stack([0.1 * s, 0.02 * np.sin(2 * np.pi * t), np.full(n, 0.93)], 1)
    zmp = com[:, :2] + 0.01
    zmp[flight] = np.nan
    wave = np.stack([np.sin(t), np.cos(t), 0.1 * t], 1)
    theta = 0.1 * np.sin(np.outer(t, np.arange(1, j + 1)))
    log = {
        "t": t, "base_pos": com + [0.0, 0.0, -0.07], "base_quat": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "theta": theta, "base_vel": np.zeros((n, 3)), "base_omega": np.zeros((n, 3)), "dtheta": np.zeros((n, j)),
        "tau": np.zeros((n, j)), "saturated": np.zeros(n), "foot_force": np.tile([0.0, 0.0, 300.0], (n, 2, 1)),
        "foot_cop": feet.copy(), "wb_u": np.zeros((n, NU)), "wb_x": np.zeros((n, NX)),
        "wb_r_bar": np.tile(np.eye(3), (n, 1, 1)), "cd_plan": np.zeros(n), "push_force": np.zeros((n, 3)),
        "com": com, "L": wave, "L_hat": 0.5 * wave, "zmp": zmp, "contact": np.ones((n, 2), dtype=bool),
        "foot_pose_pos": feet, "foot_pose_rot": rot,
        "ref_com": com + 0.001, "ref_L": 1.1 * wave, "ref_L_hat": 0.4 * wave, "ref_theta": theta + 0.01,
        "ref_foot_pos": feet, "ref_foot_quat": quat, "ref_stance": stance, "ref_zmp": zmp - 0.002,
        "ref_base_quat": np.tile([np.cos(0.01), 0.0, 0.0, np.sin(0.01)], (n, 1)),  # 0.02 rad of yaw off
        "cd_com": com - 0.001, "cd_L": 0.9 * wave, "cd_zmp": zmp + 0.002, "cd_foot_pos": feet,
        "wb_com": com + 0.0005, "wb_L": 0.95 * wave, "wb_zmp": zmp + 0.001,
    }
    wb_starts = 0.004 * np.arange(n // 4)
    starts = np.concatenate([cd_starts, wb_starts])
    order = np.argsort(starts, kind="stable")
    kinds = np.array(["cd"] * len(cd_starts) + ["wb"] * len(wb_starts), dtype=str)
    log |= {
        "solve_kind": kinds[order], "solve_start": starts[order],
        "solve_ms": np.linspace(5.0, 40.0, len(starts))[order],
        "solve_iterations": np.arange(1, len(starts) + 1, dtype=np.int64)[order],
        "solve_ok": np.ones(len(starts), dtype=bool), "solve_thread": (np.arange(len(starts)) % 5)[order],
        "solve_violation": np.zeros(len(starts)),
    }
    run = {"robot": "humanoid32", "robot_meta": None, "choreography": "synthetic"}
    return log | log_schema.run_columns(np.array([0.0, 0.1, 0.25, 0.4, 1.0]), joint_names, HybridOptions(), run)


def write_run(folder: Path, log: dict, summary: dict | None = None) -> Path:
    """A run folder with log.npz (written through the schema) and, when given, summary.json."""
    folder.mkdir(parents=True, exist_ok=True)
    log_schema.write(folder / "log.npz", log)
    if summary is not None:
        (folder / "summary.json").write_text(json.dumps(summary))
    return folder
