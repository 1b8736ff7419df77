# The robustness study behind results/part1_pushes/ (docs/studies.md): part 1 of the built-in dance, 6 s, under
# pushes on the pelvis (0.1 s each) across impulse, direction and time, mass errors with and without a CoM
# offset, the issue's sensor noise, 50 ms of extra latency and 10 % failed WB-MPC solves. 42 runs.
#   hmpc study results/part1_pushes/study.yaml      (writes this folder: `out` below)
choreographies: [part1]
duration: 6.0
scenarios:
  - {}                                        # unperturbed
  - noise: {joint_angle: 0.05, joint_rate: 0.5, base_orientation: 0.03, base_angular_velocity: 0.1}
  - latency: {extra_ms: 50}
  - faults: {wb_fail_fraction: 0.1}
scenario_grid:
  - push.time: [1.5, 3.0, 4.5]                # s
    push.impulse: [5, 10, 15, 20]             # N s
    push.direction: [0, 90]                   # deg: forward, to the left
  - push.time: [3.0]
    push.impulse: [5, 10, 15, 20]
    push.direction: [180, 270]                # backward, to the right
  - model_error.mass_scale: [0.8, 0.9, 1.1, 1.2]
  - model_error.mass_scale: [0.8, 1.2]
    model_error.com_offset: [0.03]            # m, forward
out: .
