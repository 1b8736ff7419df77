# hmpc's built-in dance, part1: written by choreography/make_dance.py, do not edit by hand
format: hmpc-choreography
version: 1
name: part1
robot: humanoid32
keyframes:
- time: 0.0
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 1.5
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 2.0
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1, r_shoulder_pitch: -2.9,
    r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 2.5
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.4, l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2,
    r_shoulder_pitch: 0.0, r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 3.0
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: -0.4, l_shoulder_pitch: -0.3, l_shoulder_roll: 1.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -1.6,
    r_shoulder_pitch: 0.2, r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 3.5
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.0, l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5,
    r_shoulder_pitch: -0.3, r_shoulder_roll: -1.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -1.6}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 3.8
  base:
    pos: [0.0, -0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -1.5, l_shoulder_roll: 0.1, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -1.5,
    r_shoulder_roll: -0.1, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 4.05
  base:
    pos: [0.0, -0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 4.35
  base:
    pos: [0.0, -0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 4.65
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 4.9
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 5.2
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 5.6
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.3, l_shoulder_pitch: 0.8, l_shoulder_roll: 0.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.3,
    r_shoulder_pitch: 0.8, r_shoulder_roll: -0.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.3}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 6.0
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.0, l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1,
    r_shoulder_pitch: -2.9, r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 6.3
  base:
    pos: [0.0, -0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 6.55
  base:
    pos: [0.0, -0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.13, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 6.85
  base:
    pos: [0.0, -0.064, 0.857995]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 7.15
  base:
    pos: [0.0, 0.154, 0.860266]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.3, l_shoulder_roll: 0.7, l_shoulder_yaw: 0.8, l_elbow_pitch: -1.8, r_shoulder_pitch: 0.3,
    r_shoulder_roll: -0.7, r_shoulder_yaw: -0.8, r_elbow_pitch: -1.8}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 7.4
  base:
    pos: [0.0, 0.154, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.03, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 7.7
  base:
    pos: [0.0, 0.154, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.1
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.45, l_shoulder_pitch: -1.55, l_shoulder_roll: 0.05, l_shoulder_yaw: 0.0, l_elbow_pitch: 0.0,
    r_shoulder_pitch: -1.2, r_shoulder_roll: -0.3, r_shoulder_yaw: -0.4, r_elbow_pitch: -2.0}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.4
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: -0.45, l_shoulder_pitch: -1.2, l_shoulder_roll: 0.3, l_shoulder_yaw: 0.4, l_elbow_pitch: -2.0,
    r_shoulder_pitch: -1.55, r_shoulder_roll: -0.05, r_shoulder_yaw: -0.0, r_elbow_pitch: 0.0}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.8
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.0, l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5,
    r_shoulder_pitch: 0.2, r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 9.4
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 10.0
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -0.3, l_shoulder_roll: 1.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -1.6, r_shoulder_pitch: -0.3,
    r_shoulder_roll: -1.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -1.6}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 10.6
  base:
    pos: [0.0, 0.1, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5, r_shoulder_pitch: 0.2,
    r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, 0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
