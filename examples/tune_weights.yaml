# Four WB-MPC and CD-MPC weights tuned on part 1 of the built-in dance, unpushed and pushed sideways, and judged on
# part 2, which the search never sees (docs/studies.md). The best weights go to OUT/best_weights.yaml.
#   hmpc tune examples/tune_weights.yaml --trials 20 --out runs/tune
#   hmpc dance --weights runs/tune/best_weights.yaml
train:
  choreographies: [part1]
  scenarios:
    - {}
    - push: {time: 3.0, impulse: 15, direction: 90}
validation:
  choreographies: [part2]
  scenarios:
    - {}
    - push: {time: 3.0, impulse: 15, direction: 270}
duration: 6.0
ranges:                          # log-uniform in [low, high]; {low: 1, high: 20, log: false} for uniform
  wb.com_position: [300, 3000]
  wb.angular_momentum: [300, 3000]
  wb.base_rotation: [30, 300]
  cd.base_rotation: [1, 20]
trials: 20
seed: 0                          # the TPE sampler's
