# The weight search behind results/tune/ (docs/studies.md, results/tune/README.md): six CD-MPC and WB-MPC weights,
# searched with Optuna's TPE on part 1 of the built-in dance (unpushed, pushed 15 N s to the left at 3 s and to
# the right at 6 s, and a 20 % heavier robot with its CoM 3 cm forward), and judged on part 2, which the search
# never sees, under the unperturbed dance, a push, and a 20 % lighter robot with its CoM 3 cm backward.
#   hmpc tune results/tune/tune.yaml        (writes this folder: `out` below; a rerun resumes)
train:
  choreographies: [part1]
  scenarios:
    - {}
    - push: {time: 3.0, impulse: 15, direction: 90}
    - push: {time: 6.0, impulse: 15, direction: 270}
    - model_error: {mass_scale: 1.2, com_offset: 0.03}
validation:
  choreographies: [part2]
  scenarios:
    - {}
    - push: {time: 8.0, impulse: 15, direction: 90}
    - model_error: {mass_scale: 0.8, com_offset: -0.03}
ranges:                          # log-uniform in [low, high], around the hand-tuned values (docs/weights.md)
  wb.com_position: [300, 3000]
  wb.angular_momentum: [300, 3000]
  wb.base_rotation: [30, 300]
  wb.foot_force: [20, 200]
  cd.base_rotation: [1, 20]
  cd.angular_momentum: [3, 30]
trials: 30
seed: 0
out: .
