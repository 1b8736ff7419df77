"""Your own optimal control problem: stated with CasADi, solved by hmpc's four back-ends, turned into a C tree.

A unicycle (state x, y [m] and heading [rad]; input speed [m/s] and turn rate [rad/s]) drives from rest at
the origin to the pose (2 m, 1 m, 0 rad) in 4 s. The OCP is hmpc's (`hmpc.OCP`): RK4 dynamics with the time
step as a stage parameter, a stage output y = (state, input) whose weighted distance to its reference
1/2 |w * (y - ref)|^2 is the cost, and a terminal output (the state) weighted 10 toward the goal. hmpc's DDP
in Python (ddp) and in C (cddp), Ipopt and FATROP solve it; the script prints the cost and iterations of each
and checks that they reach the same optimum (exit 1 if not). Then it writes the C tree of the OCP (the
generated C of its functions, the DDP's functions of them and our DDP in C, `hmpc.write_ocp_tree`) into
OUT/c_tree and runs its `make test`, which checks every function and solves the OCP again in C, no Python.

    python examples/own_ocp.py [--out runs/own_ocp]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import casadi as ca
import numpy as np

import hmpc
from hmpc.errors import output_folder

DT, N = 0.1, 40  # time step [s], stages: 4 s
GOAL = np.array([2.0, 1.0, 0.0])  # x [m], y [m], heading [rad]


def velocity(x: ca.SX, u: ca.SX) -> ca.SX:
    """d/dt (x, y, heading) of the unicycle at speed u[0] [m/s] and turn rate u[1] [rad/s]."""
    return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])


def unicycle_ocp() -> hmpc.OCP:
    """The OCP: N RK4 steps of DT from rest at the origin; effort and distance to GOAL cost, GOAL at the end."""
    x, u, dt = ca.SX.sym("x", 3), ca.SX.sym("u", 2), ca.SX.sym("dt")
    k1 = velocity(x, u)
    k2 = velocity(x + dt / 2 * k1, u)
    k3 = velocity(x + dt / 2 * k2, u)
    k4 = velocity(x + dt * k3, u)
    dynamics = ca.Function("dynamics", [x, u, dt], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    output = ca.Function("output", [x, u, dt], [ca.vertcat(x, u)])
    stage = hmpc.StageModel(dynamics, output, weights=np.array([0.3, 0.3, 0.3, 1.0, 1.0]))
    terminal = hmpc.TerminalModel(ca.Function("terminal", [x, ca.SX.sym("p", 0)], [x]), weights=np.full(3, 10.0))
    return hmpc.OCP([stage] * N, terminal, x0=np.zeros(3), params=[np.array([DT])] * N + [np.zeros(0)],
                    refs=[np.r_[GOAL, 0.0, 0.0]] * N + [GOAL])


def solve_and_deploy(out: Path) -> int:
    """Solve the OCP with every back-end, check they agree, write and check its C tree in out/c_tree."""
    ocp = unicycle_ocp()
    solutions = {name: hmpc.make_solver(ocp, name).solve() for name in hmpc.SOLVERS}
    for name, sol in solutions.items():
        print(f"{name:7s} cost {sol.cost:.12e}  iterations {sol.iterations:3d}  converged {sol.converged}")
    ref = solutions["ddp"]
    cost_gap = max(abs(s.cost - ref.cost) / ref.cost for s in solutions.values())
    state_gap = max(float(np.abs(s.xs - ref.xs).max()) for s in solutions.values())
    print(f"same optimum: cost gap {cost_gap:.1e} (relative), state gap {state_gap:.1e} (max abs)")
    if not all(s.converged for s in solutions.values()) or cost_gap > 1e-9 or state_gap > 1e-6:
        print("own_ocp.py: the back-ends do not reach the same optimum", file=sys.stderr)
        return 1
    tree = hmpc.write_ocp_tree(ocp, out / "c_tree", name="unicycle")  # RuntimeError if `make test` fails
    passed = [ln for ln in tree.log.splitlines() if ln.startswith("passed:")]
    print(f"C tree {tree.out}: {len(tree.functions)} functions; make test "
          f"{passed[0] if passed else 'passed before (the tree is unchanged)'}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/own_ocp", help="folder for the C tree (default: %(default)s)")
    args = parser.parse_args()
    try:
        return solve_and_deploy(output_folder(args.out))
    except hmpc.InputError as exc:
        print(f"own_ocp.py: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
