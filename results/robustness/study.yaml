# The robustness grid of `hmpc reproduce --robustness` (OUT/robustness/; docs/studies.md): the whole built-in
# dance under pushes on the pelvis (0.1 s each) of 5-25 N s in 8 directions at 10 times across the dance,
# +-10 % and +-20 % mass error (the MPCs keep the nominal model), the sensor noise of issue 15, 10/30/50 ms of
# extra latency, and 5 % and 10 % failed WB-MPC solves; 411 runs, the pushes last. A rerun skips the runs
# already in the table.
choreographies: [dance]
scenarios:
  - {}                                        # unperturbed (0 ms of extra latency)
  - noise: {joint_angle: 0.05, joint_rate: 0.5, base_orientation: 0.03, base_angular_velocity: 0.1}
scenario_grid:                                # in the order they run: a stopped grid resumes where it stopped
  - model_error.mass_scale: [0.8, 0.9, 1.1, 1.2]
  - latency.extra_ms: [10, 30, 50]
  - faults.wb_fail_fraction: [0.05, 0.1]
  - push.impulse: [15, 20, 25, 10, 5]                          # N s; the criterion's 15 and the larger first
    push.time: [3, 6, 9, 12, 15, 18, 21, 24, 27, 30]          # s
    push.direction: [0, 45, 90, 135, 180, 225, 270, 315]       # deg from the world x axis (90: to the left)
