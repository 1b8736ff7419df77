# The survival criteria of issue 15 on the whole built-in dance (results/survival/README.md): 50 pushes of
# 15 N s on the pelvis (0.1 s) at random times and directions (each seed draws its own), a mass error of +-20 %
# with the CoM 3 cm forward or backward, the sensor noise of the issue, 50 ms of extra latency, 10 % failed WB-MPC
# solves, and the unperturbed dance. 58 runs, simulation mode.
#   hmpc study results/survival/study.yaml      (writes this folder: `out` below)
choreographies: [dance]
scenarios:
  - {}                                        # unperturbed
  - {model_error: {mass_scale: 0.8, com_offset: 0.03}}
  - {model_error: {mass_scale: 1.2, com_offset: 0.03}}
  - {model_error: {mass_scale: 0.8, com_offset: -0.03}}
  - {model_error: {mass_scale: 1.2, com_offset: -0.03}}
  - noise: {joint_angle: 0.05, joint_rate: 0.5, base_orientation: 0.03, base_angular_velocity: 0.1}
  - latency: {extra_ms: 50}
  - faults: {wb_fail_fraction: 0.1}
scenario_grid:
  push.time: [random]
  push.direction: [random]
  push.impulse: [15]                          # N s
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49]
out: .
