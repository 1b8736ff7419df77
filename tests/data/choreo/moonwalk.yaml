# moonwalk: written by tests/data/choreo/make_contacts.py, do not edit by hand
format: hmpc-choreography
version: 2
name: moonwalk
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
    pos: [0.006699526631, 0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 1.9
  base:
    pos: [0.0, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.113300473369, 0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 2.4
  base:
    pos: [-0.110497535503, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.12, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.006699526631, -0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
- time: 3.0
  base:
    pos: [-0.110497535503, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.12, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [-0.233300473369, -0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
- time: 3.5
  base:
    pos: [-0.230497535503, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.113300473369, 0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
  right_foot:
    pos: [-0.24, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.1
  base:
    pos: [-0.230497535503, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.353300473369, 0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
  right_foot:
    pos: [-0.24, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.6
  base:
    pos: [-0.350497535503, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.36, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [-0.233300473369, -0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
- time: 5.2
  base:
    pos: [-0.3, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.36, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [-0.24, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 5.7
  base:
    pos: [-0.3, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [-0.36, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [-0.24, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
