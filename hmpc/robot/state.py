"""hmpc's whole-body state: the one convention every layer above the robot model speaks.

Base position p [m] and quaternion (w, x, y, z) of the base link in the world, base linear
velocity v [m/s] of the base origin and base angular velocity omega [rad/s], both in the
**world** frame, joint angles theta [rad] and rates dtheta [rad/s] in hmpc joint order
(pinocchio's order of the actuated joints). `hmpc.robot.model.Robot` converts it to and from
pinocchio's and MuJoCo's free-flyer conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hmpc.rotations import quat_to_matrix


@dataclass
class RobotState:
    """Whole-body state in hmpc's convention (see module docstring). SI units."""

    pos: np.ndarray
    quat: np.ndarray  # (w, x, y, z)
    theta: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dtheta: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.pos = np.asarray(self.pos, dtype=float)
        self.quat = np.asarray(self.quat, dtype=float)
        self.theta = np.asarray(self.theta, dtype=float)
        self.vel = np.asarray(self.vel, dtype=float)
        self.omega = np.asarray(self.omega, dtype=float)
        self.dtheta = np.zeros_like(self.theta) if self.dtheta is None else np.asarray(self.dtheta, dtype=float)

    @property
    def rot(self) -> np.ndarray:
        return quat_to_matrix(self.quat)

    def vector(self) -> np.ndarray:
        """The state as one vector (13 + 2n): p, quaternion (w, x, y, z), θ, v, ω, θ̇ (`state_vector_size`)."""
        return np.concatenate([self.pos, self.quat, self.theta, self.vel, self.omega, self.dtheta])


def state_vector_size(n_dof: int) -> int:
    """Length of `RobotState.vector` (3 + 4 + n + 3 + 3 + n)."""
    return 13 + 2 * n_dof


def state_vector_slices(n_dof: int) -> list[slice]:
    """Where p, quaternion, θ, v, ω, θ̇ lie in `RobotState.vector`, in that order."""
    edges = np.cumsum([0, 3, 4, n_dof, 3, 3, n_dof]).tolist()
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]
