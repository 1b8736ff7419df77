# hmpc robot metadata (see hmpc/robot_meta.py). Angles rad, lengths m.
name: humanoid32
mjcf: humanoid32.xml
base_link: pelvis
feet:
  left:
    frame: l_sole
    link: l_ankle_pitch_link
    sole: [-0.1, 0.15, -0.05, 0.05]
  right:
    frame: r_sole
    link: r_ankle_pitch_link
    sole: [-0.1, 0.15, -0.05, 0.05]
groups:
  torso: [torso_yaw, torso_pitch]
  head: [neck_yaw, neck_pitch]
  arms:
    left: [l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow_pitch, l_elbow_yaw,
      l_wrist_roll, l_wrist_yaw, l_hand]
    right: [r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow_pitch, r_elbow_yaw,
      r_wrist_roll, r_wrist_yaw, r_hand]
  legs:
    left: [l_hip_yaw, l_hip_roll, l_hip_pitch, l_knee, l_ankle_roll, l_ankle_pitch]
    right: [r_hip_yaw, r_hip_roll, r_hip_pitch, r_knee, r_ankle_roll, r_ankle_pitch]
choreonoid_ids: {torso_yaw: 6, torso_pitch: 7, l_hip_yaw: 0, l_hip_roll: 1, l_hip_pitch: 2,
  l_knee: 3, l_ankle_roll: 4, l_ankle_pitch: 5, r_hip_yaw: 8, r_hip_roll: 9, r_hip_pitch: 10,
  r_knee: 11, r_ankle_roll: 12, r_ankle_pitch: 13, neck_yaw: 14, neck_pitch: 15, l_shoulder_pitch: 16,
  l_shoulder_roll: 17, l_shoulder_yaw: 18, l_elbow_pitch: 19, l_elbow_yaw: 20, l_wrist_roll: 21,
  l_wrist_yaw: 22, l_hand: 23, r_shoulder_pitch: 24, r_shoulder_roll: 25, r_shoulder_yaw: 26,
  r_elbow_pitch: 27, r_elbow_yaw: 28, r_wrist_roll: 29, r_wrist_yaw: 30, r_hand: 31}
nominal:
  base_height: 0.8566169436316642
  joints: {l_hip_pitch: -0.25, l_knee: 0.5, l_ankle_pitch: -0.25, l_shoulder_pitch: 0.2,
    l_shoulder_roll: 0.15, l_elbow_pitch: -0.5, r_hip_pitch: -0.25, r_knee: 0.5, r_ankle_pitch: -0.25,
    r_shoulder_pitch: 0.2, r_shoulder_roll: -0.15, r_elbow_pitch: -0.5}
scales: {cd_length: 0.9}
