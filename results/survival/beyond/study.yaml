# Beyond issue 15's survival criteria (results/survival/README.md): the whole built-in dance under random pushes of
# 20 and 25 N s (0.35 and 0.44 m/s of CoM velocity), a 30 % mass error with the CoM 3 cm backward, 100 ms of extra
# latency and 30 % failed WB-MPC solves. 20 runs, simulation mode.
#   hmpc study results/survival/beyond/study.yaml      (writes this folder: `out` below)
choreographies: [dance]
scenarios:
  - {model_error: {mass_scale: 0.7, com_offset: -0.03}}
  - {model_error: {mass_scale: 1.3, com_offset: -0.03}}
  - latency: {extra_ms: 100}
  - faults: {wb_fail_fraction: 0.3}
scenario_grid:
  push.time: [random]
  push.direction: [random]
  push.impulse: [20, 25]                      # N s
  seed: [0, 1, 2, 3, 4, 5, 6, 7]
out: .
