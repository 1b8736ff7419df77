"""Leg inverse kinematics: the six leg joint angles from the base-link pose and the sole pose.

Poses are world poses: ``base_pos`` [m] and ``base_rot`` (3x3) of the base link
(``meta.base_link``), ``foot_pos`` [m] and ``foot_rot`` of the sole frame
(``meta.feet[side].frame``). Angles are rad, in ``meta.legs[side]`` order (hip to ankle).

Closed form where the chain allows it, detected from the pinocchio model (`closed_form`: hip
axes meeting in a point, ankle axes meeting in a point, a knee that changes the hip-ankle
distance): of the up to 8 candidates the one taken is solvable, then least out of the joint
limits, then nearest the reference (``guess``, else the nominal posture). Within STRETCH_SNAP of
full stretch the knee is exactly stretched; up to REACH_TOL beyond it the pose is reachable at full
stretch (residual = the excess); further out it is reported unreachable. Nothing is clipped:
unreachable poses and limit violations are reported; other chains use Newton (Levenberg-Marquardt,
`numeric`) alone.

The closed form is written once, on "components" (`algebra`): plain floats for one pose
(`LegIK.solve`, its answer checked by pinocchio forward kinematics) or numpy arrays over N poses
(`LegIK.solve_batch`, for sampled trajectories: a few microseconds a pose, checked by a numpy
forward kinematics of the 6-joint chain, `chain.Chain`, read once from the reduced pinocchio
model). Both choose by the same branch and bound (`closed_form.closed_form_angles`: the hip step
only for the branches that can win) and polish answers whose residual exceeds TOL by the same
POLISH_STEPS Levenberg-Marquardt steps on the chain (analytic world Jacobian, `leg.Leg.polish`), so
a batch sample equals the single solve with the same guess. No CasADi.

`LegIK.rates_batch` gives the joint rates [rad/s] of moving poses, the exact derivative of the IK
solution (`rates`).

Modules, lowest first: `algebra` (components), `axes` (rotation axes, Paden-Kahan subproblems),
`closed_form` (detecting and solving the closed form), `numeric` (Levenberg-Marquardt), `chain`
(numpy kinematics of a leg), `leg` (one leg: reduced pinocchio model, limits, Newton and polish),
`rates` (joint rates), `solver` (`LegIK`, `LegIKResult`). Names are imported on first use.
"""

from hmpc._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    'LegIK': 'hmpc.robot.leg_ik.solver',
    'LegIKResult': 'hmpc.robot.leg_ik.solver',
})
