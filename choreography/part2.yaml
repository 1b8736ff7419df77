# hmpc's built-in dance, part2: written by choreography/make_dance.py, do not edit by hand
format: hmpc-choreography
version: 1
name: part2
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
- time: 0.6
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -0.4, l_shoulder_roll: 0.6, l_shoulder_yaw: 0.3, l_elbow_pitch: -1.9, r_shoulder_pitch: -0.4,
    r_shoulder_roll: -0.6, r_shoulder_yaw: -0.3, r_elbow_pitch: -1.9}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 0.9
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.35, l_shoulder_pitch: -1.55, l_shoulder_roll: 0.05, l_shoulder_yaw: 0.0, l_elbow_pitch: 0.0,
    r_shoulder_pitch: -0.4, r_shoulder_roll: -0.6, r_shoulder_yaw: -0.3, r_elbow_pitch: -1.9}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 1.2
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: -0.35, l_shoulder_pitch: -0.4, l_shoulder_roll: 0.6, l_shoulder_yaw: 0.3, l_elbow_pitch: -1.9,
    r_shoulder_pitch: -1.55, r_shoulder_roll: -0.05, r_shoulder_yaw: -0.0, r_elbow_pitch: 0.0}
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
  joints: {torso_yaw: 0.35, l_shoulder_pitch: -1.55, l_shoulder_roll: 0.05, l_shoulder_yaw: 0.0, l_elbow_pitch: 0.0,
    r_shoulder_pitch: -0.4, r_shoulder_roll: -0.6, r_shoulder_yaw: -0.3, r_elbow_pitch: -1.9}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 1.8
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.0, l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1,
    r_shoulder_pitch: -2.9, r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 2.1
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
- time: 2.35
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
- time: 2.6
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
- time: 2.9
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
- time: 3.15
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
- time: 3.4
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
- time: 3.7
  base:
    pos: [0.0, -0.064, 0.865]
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
- time: 3.95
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
- time: 4.2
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
- time: 4.5
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5, r_shoulder_pitch: 0.2,
    r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 4.75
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
- time: 5.0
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
- time: 5.4
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -0.3, l_shoulder_roll: 1.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -1.6, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 5.7
  base:
    pos: [0.0, 0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -0.3,
    r_shoulder_roll: -1.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -1.6}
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
  joints: {l_shoulder_pitch: -0.3, l_shoulder_roll: 1.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -1.6, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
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
- time: 6.6
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 6.85
  base:
    pos: [0.0, 0.064, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.13, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 7.15
  base:
    pos: [0.0, 0.064, 0.857995]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 7.45
  base:
    pos: [0.0, -0.154, 0.860266]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -2.9,
    r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 7.7
  base:
    pos: [0.0, -0.154, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.03, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.0
  base:
    pos: [0.0, -0.154, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.3
  base:
    pos: [0.0, -0.036, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 8.55
  base:
    pos: [0.0, -0.036, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.23, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 8.85
  base:
    pos: [0.0, -0.036, 0.857995]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 9.15
  base:
    pos: [0.0, -0.254, 0.860266]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5, r_shoulder_pitch: 0.2,
    r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 9.4
  base:
    pos: [0.0, -0.254, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.07, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 9.7
  base:
    pos: [0.0, -0.254, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 10.1
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.35, l_shoulder_pitch: 0.8, l_shoulder_roll: 0.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.3,
    r_shoulder_pitch: 0.8, r_shoulder_roll: -0.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.3}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 10.4
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.0, l_shoulder_pitch: -1.5, l_shoulder_roll: 0.1, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2,
    r_shoulder_pitch: -1.5, r_shoulder_roll: -0.1, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 10.7
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1, r_shoulder_pitch: -2.9,
    r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 11.0
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 11.25
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.2]
  left_foot:
    pos: [0.0, -0.12, 0.05]
    rpy: [0.0, 0.0, 0.2]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 11.55
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.4]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 11.85
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.4]
  joints: {l_shoulder_pitch: 0.3, l_shoulder_roll: 0.7, l_shoulder_yaw: 0.8, l_elbow_pitch: -1.8, r_shoulder_pitch: 0.3,
    r_shoulder_roll: -0.7, r_shoulder_yaw: -0.8, r_elbow_pitch: -1.8}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 12.1
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.6]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.05]
    rpy: [0.0, 0.0, 0.2]
    contact: false
- time: 12.4
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.8]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 12.7
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.8]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 12.95
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 1.0]
  left_foot:
    pos: [0.0, -0.12, 0.05]
    rpy: [0.0, 0.0, 0.6]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 13.25
  base:
    pos: [0.0, -0.264, 0.863771]
    rpy: [0.0, 0.0, 1.2]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 13.55
  base:
    pos: [0.0, -0.136, 0.863771]
    rpy: [0.0, 0.0, 1.2]
  joints: {l_shoulder_pitch: 0.3, l_shoulder_roll: 0.7, l_shoulder_yaw: 0.8, l_elbow_pitch: -1.8, r_shoulder_pitch: 0.3,
    r_shoulder_roll: -0.7, r_shoulder_yaw: -0.8, r_elbow_pitch: -1.8}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 13.8
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 1.4]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.05]
    rpy: [0.0, 0.0, 0.6]
    contact: false
- time: 14.1
  base:
    pos: [0.0, -0.136, 0.857341]
    rpy: [0.0, 0.0, 1.6]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
- time: 14.5
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 1.6]
  joints: {torso_yaw: 0.4, l_shoulder_pitch: -1.55, l_shoulder_roll: 0.05, l_shoulder_yaw: 0.0, l_elbow_pitch: 0.0,
    r_shoulder_pitch: -1.2, r_shoulder_roll: -0.3, r_shoulder_yaw: -0.4, r_elbow_pitch: -2.0}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
- time: 14.8
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 1.6]
  joints: {torso_yaw: -0.4, l_shoulder_pitch: -1.2, l_shoulder_roll: 0.3, l_shoulder_yaw: 0.4, l_elbow_pitch: -2.0,
    r_shoulder_pitch: -1.55, r_shoulder_roll: -0.05, r_shoulder_yaw: -0.0, r_elbow_pitch: 0.0}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
- time: 15.1
  base:
    pos: [0.0, -0.136, 0.857341]
    rpy: [0.0, 0.0, 1.6]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
- time: 15.35
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 1.4]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.05]
    rpy: [0.0, 0.0, 0.6]
    contact: false
- time: 15.65
  base:
    pos: [0.0, -0.136, 0.863771]
    rpy: [0.0, 0.0, 1.2]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 15.95
  base:
    pos: [0.0, -0.264, 0.863771]
    rpy: [0.0, 0.0, 1.2]
  joints: {l_shoulder_pitch: -1.5, l_shoulder_roll: 0.1, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -1.5,
    r_shoulder_roll: -0.1, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.8]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 16.2
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 1.0]
  left_foot:
    pos: [0.0, -0.12, 0.05]
    rpy: [0.0, 0.0, 0.6]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 16.5
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.8]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 16.8
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.8]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
- time: 17.05
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.6]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.05]
    rpy: [0.0, 0.0, 0.2]
    contact: false
- time: 17.35
  base:
    pos: [0.0, -0.136, 0.865]
    rpy: [0.0, 0.0, 0.4]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 17.65
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.4]
  joints: {l_shoulder_pitch: -1.5, l_shoulder_roll: 0.1, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -1.5,
    r_shoulder_roll: -0.1, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.4]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 17.9
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.2]
  left_foot:
    pos: [0.0, -0.12, 0.05]
    rpy: [0.0, 0.0, 0.2]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 18.2
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 18.6
  base:
    pos: [0.0, -0.2, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.0, l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1,
    r_shoulder_pitch: -2.9, r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 18.9
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.12, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 19.15
  base:
    pos: [0.0, -0.264, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.07, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 19.45
  base:
    pos: [0.0, -0.264, 0.857995]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 19.75
  base:
    pos: [0.0, -0.046, 0.860266]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: -0.3, l_shoulder_roll: 1.2, l_shoulder_yaw: 0.0, l_elbow_pitch: -1.6, r_shoulder_pitch: 0.0,
    r_shoulder_roll: -1.45, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.2}
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.28, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 20.0
  base:
    pos: [0.0, -0.046, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.23, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 20.3
  base:
    pos: [0.0, -0.046, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 20.6
  base:
    pos: [0.0, -0.164, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.0, l_shoulder_roll: 1.45, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.2, r_shoulder_pitch: -0.3,
    r_shoulder_roll: -1.2, r_shoulder_yaw: -0.0, r_elbow_pitch: -1.6}
  left_foot:
    pos: [0.0, -0.02, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 20.85
  base:
    pos: [0.0, -0.164, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.03, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 21.15
  base:
    pos: [0.0, -0.164, 0.857995]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 21.45
  base:
    pos: [0.0, 0.054, 0.860266]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5, r_shoulder_pitch: 0.2,
    r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.18, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 21.7
  base:
    pos: [0.0, 0.054, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.13, 0.05]
    rpy: [0.0, 0.0, 0.0]
    contact: false
- time: 22.0
  base:
    pos: [0.0, 0.054, 0.865]
    rpy: [0.0, 0.0, 0.0]
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 22.4
  base:
    pos: [0.0, -0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.3, l_shoulder_pitch: -0.4, l_shoulder_roll: 0.6, l_shoulder_yaw: 0.3, l_elbow_pitch: -1.9,
    r_shoulder_pitch: -0.4, r_shoulder_roll: -0.6, r_shoulder_yaw: -0.3, r_elbow_pitch: -1.9}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 22.7
  base:
    pos: [0.0, -0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_pitch: 0.0, torso_yaw: 0.4, l_shoulder_pitch: -1.55, l_shoulder_roll: 0.05, l_shoulder_yaw: 0.0,
    l_elbow_pitch: 0.0, r_shoulder_pitch: -0.4, r_shoulder_roll: -0.6, r_shoulder_yaw: -0.3, r_elbow_pitch: -1.9}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 23.0
  base:
    pos: [0.0, -0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: -0.4, l_shoulder_pitch: -0.4, l_shoulder_roll: 0.6, l_shoulder_yaw: 0.3, l_elbow_pitch: -1.9,
    r_shoulder_pitch: -1.55, r_shoulder_roll: -0.05, r_shoulder_yaw: -0.0, r_elbow_pitch: 0.0}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 23.3
  base:
    pos: [0.0, -0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {torso_yaw: 0.0, l_shoulder_pitch: -2.9, l_shoulder_roll: 0.25, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.1,
    r_shoulder_pitch: -2.9, r_shoulder_roll: -0.25, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.1}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
- time: 23.9
  base:
    pos: [0.0, -0.0, 0.865]
    rpy: [0.0, 0.0, 0.0]
  joints: {l_shoulder_pitch: 0.2, l_shoulder_roll: 0.15, l_shoulder_yaw: 0.0, l_elbow_pitch: -0.5, r_shoulder_pitch: 0.2,
    r_shoulder_roll: -0.15, r_shoulder_yaw: -0.0, r_elbow_pitch: -0.5}
  left_foot:
    pos: [0.0, 0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
  right_foot:
    pos: [0.0, -0.08, 0.0]
    rpy: [0.0, 0.0, 0.0]
    contact: true
