"""Small OCPs with active constraints (tests/test_constraints.py): a double integrator and a point mass pushed by
a contact force in a friction cone around an obstacle."""

from __future__ import annotations

import casadi as ca
import numpy as np

from hmpc.ocp import OCP, Constraint, StageModel, TerminalModel

DT = 0.1  # [s]


def double_integrator(N: int = 30, u_max: float = 1.0, v_max: float = 0.55) -> OCP:
    """x = (position [m], velocity [m/s]), u = acceleration [m/s^2], explicit Euler of DT; track position 1 m.
    Stage: |u| <= u_max, velocity <= v_max (binds on the way); terminal: x_N = (1, 0) exactly (equalities)."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    F = ca.Function("F", [x, u, p], [ca.vertcat(x[0] + DT * x[1], x[1] + DT * u)])
    y = ca.Function("y", [x, u, p], [ca.vertcat(x[0], u)])
    h = ca.Function("h", [x, u, p], [ca.vertcat(u, x[1])])
    stage = StageModel(F, y, np.array([3.0, 0.1]),
                       constraint=Constraint(h, np.array([-u_max, -np.inf]), np.array([u_max, v_max])))
    xN, pN = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    term = TerminalModel(ca.Function("yN", [xN, pN], [xN]), np.array([1.0, 1.0]),
                         constraint=Constraint(ca.Function("hN", [xN, pN], [xN - pN]), np.zeros(2), np.zeros(2)))
    refs = [np.array([1.0, 0.0])] * N + [np.array([1.0, 0.0])]
    params = [np.zeros(0)] * N + [np.array([1.0, 0.0])]
    return OCP([stage] * N, term, np.zeros(2), params=params, refs=refs)


def point_mass(N: int = 25, mu: float = 0.3, obstacle: tuple = (0.8, 0.5, 0.25)) -> OCP:
    """A 1 kg mass in the vertical x-z plane, x = (p_x, p_z [m], v_x, v_z [m/s]), pushed by a contact force
    u = (f_t, f_n) [N] against gravity (semi-implicit Euler of DT). Stage constraints, with the obstacle and mu
    in p = (c_x, c_z, radius, mu): outside the circle ((p - c)^2 - radius^2 >= 0), f_n >= 1 N, and the smooth
    friction cone mu f_n - sqrt(f_t^2 + 1e-4) >= 0; terminal: position = p_N (equalities), v_x >= 0.1 m/s.
    Cost: reach (1.6, 0.6) m, small forces about the weight."""
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 4)
    g = 9.81
    v_next = x[2:] + DT * ca.vertcat(u[0], u[1] - g)
    F = ca.Function("F", [x, u, p], [ca.vertcat(x[:2] + DT * v_next, v_next)])
    y = ca.Function("y", [x, u, p], [ca.vertcat(x[:2], u[0], u[1] - g)])
    d = x[:2] - p[:2]
    cone = p[3] * u[1] - ca.sqrt(u[0] ** 2 + 1e-4)
    h = ca.Function("h", [x, u, p], [ca.vertcat(ca.sumsqr(d) - p[2] ** 2, u[1], cone)])
    stage = StageModel(F, y, np.array([2.0, 2.0, 0.3, 0.3]),
                       constraint=Constraint(h, np.array([0.0, 1.0, 0.0]), np.full(3, np.inf)))
    xN, pN = ca.SX.sym("x", 4), ca.SX.sym("p", 2)
    hN = ca.Function("hN", [xN, pN], [ca.vertcat(xN[:2] - pN, xN[2])])
    term = TerminalModel(ca.Function("yN", [xN, pN], [xN[2:]]), np.array([1.0, 1.0]),
                         constraint=Constraint(hN, np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, np.inf])))
    target = np.array([1.6, 0.6])
    refs = [np.r_[target, 0.0, 0.0]] * N + [np.zeros(2)]
    params = [np.array([*obstacle, mu])] * N + [target]
    return OCP([stage] * N, term, np.zeros(4), params=params, refs=refs)
