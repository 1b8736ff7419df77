# inclined_step: written by tests/data/choreo/make_contacts.py, do not edit by hand
format: hmpc-choreography
version: 2
name: inclined_step
robot: humanoid32
keyframes:
- time: 0.0
  base:
    pos: [0.0, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 0.8
  base:
    pos: [0.0, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 1.3
  base:
    pos: [0.0, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.18, 0.08]
    rpy: [-0.10471975512, 0.0, 0.0]
    contact: free
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 1.8
  base:
    pos: [0.0, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.28, 0.04]
    rpy: [-0.209439510239, 0.0, 0.0]
    contact: flat
    surface:
      point: [0.0, 0.28, 0.04]
      normal: [0.0, 0.207911690818, 0.978147600734]
      friction: 2.0
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 2.6
  base:
    pos: [0.0, 0.1, 0.85]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_roll: 0.6, r_shoulder_roll: -0.6}
  left_foot:
    pos: [0.0, 0.28, 0.04]
    rpy: [-0.209439510239, 0.0, 0.0]
    contact: flat
    surface:
      point: [0.0, 0.28, 0.04]
      normal: [0.0, 0.207911690818, 0.978147600734]
      friction: 2.0
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 3.4
  base:
    pos: [0.0, 0.1, 0.85]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_roll: 0.15, r_shoulder_roll: -0.15}
  left_foot:
    pos: [0.0, 0.28, 0.04]
    rpy: [-0.209439510239, 0.0, 0.0]
    contact: flat
    surface:
      point: [0.0, 0.28, 0.04]
      normal: [0.0, 0.207911690818, 0.978147600734]
      friction: 2.0
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.2
  base:
    pos: [0.0, -0.053, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.28, 0.04]
    rpy: [-0.209439510239, 0.0, 0.0]
    contact: flat
    surface:
      point: [0.0, 0.28, 0.04]
      normal: [0.0, 0.207911690818, 0.978147600734]
      friction: 2.0
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.7
  base:
    pos: [0.0, -0.053, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.18, 0.08]
    rpy: [-0.10471975512, 0.0, 0.0]
    contact: free
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 5.2
  base:
    pos: [0.0, -0.053, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 6.0
  base:
    pos: [0.0, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
