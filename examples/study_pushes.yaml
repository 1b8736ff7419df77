# Pushes at random times: part 1 of the built-in dance for 5 s, a push of 10 or 15 N s to the left or to the right
# on the pelvis (0.1 s) at a random time of the danced window, four seeds each: 16 runs (docs/studies.md).
#   hmpc study examples/study_pushes.yaml --out runs/pushes
choreographies: [part1]
duration: 5.0
scenario_grid:
  push.time: [random]
  push.impulse: [10, 15]        # N s
  push.direction: [90, 270]     # deg: to the left, to the right
seeds: 4                        # seeds 0..3: each draws its own push time
