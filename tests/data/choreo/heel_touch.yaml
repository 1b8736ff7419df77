# heel_touch: written by tests/data/choreo/make_contacts.py, do not edit by hand
format: hmpc-choreography
version: 2
name: heel_touch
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
    pos: [0.0, -0.072, 0.85]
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
    pos: [0.0, -0.072, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.08, 0.08, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: free
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 1.8
  base:
    pos: [0.0, -0.072, 0.85]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -0.6, r_shoulder_pitch: 0.5}
  left_foot:
    pos: [0.135533648913, 0.08, 0.029552020666]
    rpy: [0.0, -0.3, 0.0]
    contact: heel
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 2.6
  base:
    pos: [0.0, -0.072, 0.85]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.5, r_shoulder_pitch: -0.6}
  left_foot:
    pos: [0.135533648913, 0.08, 0.029552020666]
    rpy: [0.0, -0.3, 0.0]
    contact: heel
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 3.1
  base:
    pos: [0.0, -0.072, 0.85]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.07, 0.08, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: free
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 3.6
  base:
    pos: [0.0, -0.072, 0.85]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, r_shoulder_pitch: 0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: flat
- time: 4.4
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
