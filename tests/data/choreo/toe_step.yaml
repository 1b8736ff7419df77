# toe_step: written by tests/data/choreo/make_contacts.py, do not edit by hand
format: hmpc-choreography
version: 2
name: toe_step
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
    pos: [0.06, 0.08, 0.05]
    rpy: [0.0, 0.0, 0.0]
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
    pos: [0.124663136743, 0.08, 0.037110593888]
    rpy: [0.0, 0.25, 0.0]
    contact: toe
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 2.4
  base:
    pos: [0.0, -0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 3.1
  base:
    pos: [0.06, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 3.8
  base:
    pos: [0.111, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.5
  base:
    pos: [0.111, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.006699526631, -0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
- time: 5.0
  base:
    pos: [0.111, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.006699526631, -0.08, 0.044328030999]
    rpy: [0.0, 0.3, 0.0]
    contact: toe
- time: 5.6
  base:
    pos: [0.111, 0.068, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 6.2
  base:
    pos: [0.06, 0.0, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.12, 0.08, -0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
