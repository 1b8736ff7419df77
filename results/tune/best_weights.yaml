# hmpc tune results/tune/tune.yaml: trial 20 of 30, training score 3.6942, validation score 4.2732 (the starting weights: 4.6503)
# hmpc dance --weights best_weights.yaml
cd:
  angular_momentum: 24.05543375476563
  base_rotation: 1.0278388643535716
wb:
  angular_momentum: 2745.8164038960463
  base_rotation: 47.39249776287477
  com_position: 960.0159527811725
  foot_force: 36.080254227030956
