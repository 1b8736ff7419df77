"""The CD-MPC on one window of a choreography: its plan against the reference, in one figure.

The centroidal MPC of the paper (`hmpc.CentroidalMPC`: closed-form centroidal dynamics, one stage per key-frame
interval, 15 intervals ahead) plans the window that starts at key frame KEY of a choreography (the built-in
part1 unless --choreo says otherwise), from the reference, as the dance's first solve does. The figure
OUT/cd_mpc_window_KEY.png shows, plan against reference: the CoM path and the footsteps (soles at the key frames
a foot stands on) in the ground plane; the CoM height over time; the stiffness lambda [1/s] of each foot (its
contact force is m lambda^2 (CoM - (foot + r)), eq. 3 of the paper); and how far the plan moves each key frame
in time (timing adaptation). The script prints the solve and the largest differences from the reference.

    python examples/cd_mpc_window.py [--key 0] [--choreo part1] [--out runs/cd_mpc_window]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

import hmpc
from formulations.centroidal import FEET, U, X
from hmpc.errors import output_folder
from hmpc.loop.support import sole_corners
from hmpc.rotations import rpy_to_matrix

COLORS = {"left": "tab:blue", "right": "tab:red"}
REFERENCE = {"color": "0.45", "ls": "--", "lw": 1.0}  # the reference's line style, the plan's is solid


def plan_window(choreo: str, key: int) -> tuple[hmpc.CentroidalMPC, object]:
    """The CD-MPC of `choreo` on the default robot and its plan of the window starting at key frame `key`;
    InputError for a key frame outside the choreography."""
    robot = hmpc.Robot.load()
    choreography = hmpc.load_choreography(choreo, robot)
    last = choreography.n_keyframes - 1
    if not 0 <= key <= last:
        raise hmpc.InputError(None, f"--key {key}: {choreography.name} has key frames 0 to {last}")
    mpc = hmpc.CentroidalMPC(hmpc.ReferenceMotion(choreography, robot))
    return mpc, mpc.solve(key)


def draw_soles(ax, pos: np.ndarray, rpy: np.ndarray, stance: np.ndarray, soles: dict, planned: bool) -> None:
    """The sole rectangle of each footstep: the foot poses (pos, rpy (n, 2, 3) [m, rad]) at the key frames where
    stance (n, 2) holds, each distinct pose (to 1 mm, 1 mrad) once."""
    for i, side in enumerate(FEET):
        poses = np.unique(np.round(np.hstack([pos[stance[:, i], i], rpy[stance[:, i], i]]), 3), axis=0)
        for pose in poses:
            corners = sole_corners(pose[:3], rpy_to_matrix(pose[3:]), soles[side])
            ax.add_patch(Polygon(corners, closed=True, fc=COLORS[side] if planned else "none", alpha=0.15 if planned
                                 else 0.8, ec=COLORS[side] if planned else REFERENCE["color"],
                                 ls="-" if planned else "--", lw=0.8))


def plot_window(mpc: hmpc.CentroidalMPC, plan, path: Path) -> dict[str, float]:
    """Draw the plan against the reference into the PNG `path`; the largest differences [m, s, 1/s]."""
    ref = mpc.window_reference(plan.k0)
    n = len(plan.us)
    key_ref = mpc.key_times[plan.k0:plan.k0 + n + 1]  # the choreography's key times (padded past its end)
    t_plan, t_ref = np.linspace(plan.times[0], plan.times[-1], 500), np.linspace(key_ref[0], key_ref[-1], 500)
    com_plan = plan.centroidal(t_plan)[0]
    reference = mpc.reference
    com_ref = reference.centroidal(reference.whole_body(t_ref)).com
    choreo = reference.choreo
    stance = choreo.contact[np.minimum(np.arange(plan.k0, plan.k0 + n + 1), choreo.n_keyframes - 1)]
    soles = {side: reference.robot.meta.feet[side].sole for side in FEET}
    foot_pos, foot_rpy = plan.footsteps()
    ref_pos = np.stack([ref.x_ref[:, X[f"{s}_pos"]] for s in FEET], 1)
    ref_rpy = np.stack([ref.x_ref[:, X[f"{s}_rpy"]] for s in FEET], 1)

    fig = Figure(figsize=(12.0, 8.0), layout="constrained")
    (plane, height), (stiffness, timing) = fig.subplots(2, 2)
    draw_soles(plane, ref_pos, ref_rpy, stance, soles, planned=False)
    draw_soles(plane, foot_pos, foot_rpy, stance, soles, planned=True)
    plane.plot(com_ref[:, 0], com_ref[:, 1], **REFERENCE, label="reference CoM")
    plane.plot(com_plan[:, 0], com_plan[:, 1], color="k", label="planned CoM")
    plane.plot(plan.xs[:, X["p"].start], plan.xs[:, X["p"].start + 1], "k.", label="planned CoM at key frames")
    plane.set_aspect("equal", adjustable="datalim")
    plane.set(xlabel="x [m] (world)", ylabel="y [m] (world)", title="CoM and footsteps (filled: planned)")
    height.plot(t_ref, com_ref[:, 2], **REFERENCE, label="reference")
    height.plot(t_plan, com_plan[:, 2], color="k", label="plan")
    height.set(xlabel="t [s]", ylabel="CoM height [m]", title="CoM height")
    for side in FEET:
        lam = U[f"{side}_lambda"].start
        stiffness.step(key_ref, np.r_[ref.u_ref[:, lam], ref.u_ref[-1, lam]], where="post", **{**REFERENCE,
                       "color": COLORS[side]}, label=f"{side}, reference")
        stiffness.step(plan.times, np.r_[plan.us[:, lam], plan.us[-1, lam]], where="post", color=COLORS[side],
                       label=f"{side}, plan")
    stiffness.set(xlabel="t [s]", ylabel="stiffness λ [1/s]", title="Contact stiffness per foot")
    keys = np.arange(plan.k0, plan.k0 + n + 1)
    timing.plot(keys, 1e3 * (plan.times - key_ref), "ko-", ms=3)
    timing.set(xlabel="key frame", ylabel="planned - reference time [ms]", title="Timing adaptation")
    for ax in (plane, height, stiffness):
        ax.legend(fontsize=8)
    for ax in (plane, height, stiffness, timing):
        ax.grid(alpha=0.3)
    fig.suptitle(f"CD-MPC window at key frame {plan.k0} of {choreo.name}: {plan.iterations} iterations, "
                 f"cost {plan.cost:.4g}")
    FigureCanvasAgg(fig).print_png(str(path))
    return {"com_m": float(np.abs(plan.xs[:, X["p"]] - ref.x_ref[:, X["p"]]).max()),
            "footstep_m": float(np.abs(foot_pos - ref_pos).max()),
            "key_time_s": float(np.abs(plan.times - key_ref).max())}


def plan_and_plot(choreo: str, key: int, out: Path) -> int:
    """Plan the window at key frame `key` of `choreo`, draw it into `out`, print what it found."""
    mpc, plan = plan_window(choreo, key)
    path = out / f"cd_mpc_window_{key}.png"
    gaps = plot_window(mpc, plan, path)
    print(f"window: key frames {plan.k0} to {plan.k0 + len(plan.us)}, {plan.iterations} iterations, converged "
          f"{plan.converged}, cost {plan.cost:.6g}, {plan.solve_ms:.1f} ms")
    print(f"plan - reference at the key frames: CoM {gaps['com_m']:.3f} m, footsteps {gaps['footstep_m']:.3f} m, "
          f"key times {gaps['key_time_s']:.3f} s")
    print(f"figure: {path}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--key", type=int, default=0, help="the key frame the window starts at (default: 0)")
    parser.add_argument("--choreo", default="part1", help="CHOREO, as `hmpc dance` takes it (default: part1)")
    parser.add_argument("--out", default="runs/cd_mpc_window", help="folder of the figure (default: %(default)s)")
    args = parser.parse_args()
    try:
        return plan_and_plot(args.choreo, args.key, output_folder(args.out))
    except hmpc.InputError as exc:
        print(f"cd_mpc_window.py: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
