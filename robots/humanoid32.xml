<mujoco model="humanoid32">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <!-- robot geoms collide with the world (floor) only, never with each other -->
    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.02 0.001"/>
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="4.2" fullinertia="0.0287 0.014 0.03262 0 0 0"/>
      <geom type="box" size="0.08 0.13 0.06" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
      <body name="torso_yaw_link" pos="0 0 0.145">
        <joint name="torso_yaw" type="hinge" axis="0 0 1" range="-0.523598775598 0.523598775598" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
        <inertial pos="0 0 0" mass="0.6" fullinertia="0.00072 0.00072 0.00108 0 0 0"/>
        <body name="torso_pitch_link" pos="0 0 0">
          <joint name="torso_pitch" type="hinge" axis="0 1 0" range="-0.523598775598 1.2217304764" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
          <inertial pos="-0.05 0 0.2" mass="18.8" fullinertia="0.436786666667 0.352186666667 0.236253333333 0 0 0"/>
          <geom type="box" size="0.11 0.16 0.2" pos="-0.05 0 0.2" rgba="0.82 0.83 0.86 1"/>
          <body name="neck_yaw_link" pos="0 0 0.45">
            <joint name="neck_yaw" type="hinge" axis="0 0 1" range="-3.14159265359 3.14159265359" armature="0.005" damping="0.02" actuatorfrcrange="-30 30"/>
            <inertial pos="0 0 0" mass="0.1" fullinertia="3.58333333333e-05 3.58333333333e-05 4.5e-05 0 0 0"/>
            <body name="neck_pitch_link" pos="0 0 0">
              <joint name="neck_pitch" type="hinge" axis="0 1 0" range="-0.523598775598 0.523598775598" armature="0.005" damping="0.02" actuatorfrcrange="-30 30"/>
              <inertial pos="0 0 0.08" mass="1.4" fullinertia="0.004536 0.004536 0.004536 0 0 0"/>
              <geom type="sphere" size="0.09" pos="0 0 0.08" rgba="0.82 0.83 0.86 1"/>
            </body>
          </body>
          <body name="l_shoulder_pitch_link" pos="0 0.18 0.33">
            <joint name="l_shoulder_pitch" type="hinge" axis="0 1 0" range="-3.14159265359 3.14159265359" armature="0.03" damping="0.1" actuatorfrcrange="-150 150"/>
            <inertial pos="0 0 0" mass="1.9" fullinertia="0.00329333333333 0.00329333333333 0.00342 0 0 0"/>
            <geom type="sphere" size="0.065" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
            <body name="l_shoulder_roll_link" pos="0 0 -0.04">
              <joint name="l_shoulder_roll" type="hinge" axis="1 0 0" range="-0.698131700798 1.83259571459" armature="0.03" damping="0.1" actuatorfrcrange="-150 150"/>
              <inertial pos="0 0 0" mass="0.3" fullinertia="0.00018 0.00018 0.00018 0 0 0"/>
              <body name="l_shoulder_yaw_link" pos="0 0 0">
                <joint name="l_shoulder_yaw" type="hinge" axis="0 0 1" range="-3.14159265359 3.14159265359" armature="0.03" damping="0.1" actuatorfrcrange="-100 100"/>
                <inertial pos="0 0 -0.12" mass="2.4" fullinertia="0.01302 0.01302 0.003 0 0 0"/>
                <geom type="capsule" size="0.045 0.1" pos="0 0 -0.12" rgba="0.82 0.83 0.86 1"/>
                <body name="l_elbow_pitch_link" pos="0 0 -0.26">
                  <joint name="l_elbow_pitch" type="hinge" axis="0 1 0" range="-2.35619449019 0" armature="0.03" damping="0.1" actuatorfrcrange="-100 100"/>
                  <inertial pos="0 0 0" mass="0.2" fullinertia="0.00012 0.00012 0.00012 0 0 0"/>
                  <geom type="sphere" size="0.045" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
                  <body name="l_elbow_yaw_link" pos="0 0 0">
                    <joint name="l_elbow_yaw" type="hinge" axis="0 0 1" range="-3.14159265359 3.14159265359" armature="0.01" damping="0.05" actuatorfrcrange="-60 60"/>
                    <inertial pos="0 0 -0.11" mass="1.4" fullinertia="0.00522666666667 0.00522666666667 0.00112 0 0 0"/>
                    <geom type="capsule" size="0.04 0.085" pos="0 0 -0.115" rgba="0.82 0.83 0.86 1"/>
                    <body name="l_wrist_roll_link" pos="0 0 -0.23">
                      <joint name="l_wrist_roll" type="hinge" axis="1 0 0" range="-0.872664625997 1.57079632679" armature="0.01" damping="0.05" actuatorfrcrange="-40 40"/>
                      <inertial pos="0 0 0" mass="0.06" fullinertia="1.6e-05 1.6e-05 1.6e-05 0 0 0"/>
                      <body name="l_wrist_yaw_link" pos="0 0 0">
                        <joint name="l_wrist_yaw" type="hinge" axis="0 0 1" range="-1.57079632679 1.57079632679" armature="0.01" damping="0.05" actuatorfrcrange="-40 40"/>
                        <inertial pos="0 0 -0.09" mass="1.6" fullinertia="0.00213333333333 0.00267 0.000963333333333 0 0 0"/>
                        <geom type="box" size="0.0375 0.02 0.06" pos="0 0 -0.09" rgba="0.35 0.37 0.42 1"/>
                        <body name="l_hand_link" pos="0 -0.02 -0.08" quat="6.12323399574e-17 0 0 1">
                          <joint name="l_hand" type="hinge" axis="1 0 0" range="-1.0471975512 2.09439510239" armature="0.005" damping="0.02" actuatorfrcrange="-20 20"/>
                          <inertial pos="0 0 -0.03" mass="0.04" fullinertia="1.5e-05 1.33333333333e-05 4.33333333333e-06 0 0 0"/>
                          <geom type="box" size="0.01 0.015 0.03" pos="0 0 -0.03" rgba="0.95 0.55 0.15 1"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
          <body name="r_shoulder_pitch_link" pos="0 -0.18 0.33">
            <joint name="r_shoulder_pitch" type="hinge" axis="0 1 0" range="-3.14159265359 3.14159265359" armature="0.03" damping="0.1" actuatorfrcrange="-150 150"/>
            <inertial pos="0 0 0" mass="1.9" fullinertia="0.00329333333333 0.00329333333333 0.00342 0 0 0"/>
            <geom type="sphere" size="0.065" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
            <body name="r_shoulder_roll_link" pos="0 0 -0.04">
              <joint name="r_shoulder_roll" type="hinge" axis="1 0 0" range="-1.83259571459 0.698131700798" armature="0.03" damping="0.1" actuatorfrcrange="-150 150"/>
              <inertial pos="0 0 0" mass="0.3" fullinertia="0.00018 0.00018 0.00018 0 0 0"/>
              <body name="r_shoulder_yaw_link" pos="0 0 0">
                <joint name="r_shoulder_yaw" type="hinge" axis="0 0 1" range="-3.14159265359 3.14159265359" armature="0.03" damping="0.1" actuatorfrcrange="-100 100"/>
                <inertial pos="0 0 -0.12" mass="2.4" fullinertia="0.01302 0.01302 0.003 0 0 0"/>
                <geom type="capsule" size="0.045 0.1" pos="0 0 -0.12" rgba="0.82 0.83 0.86 1"/>
                <body name="r_elbow_pitch_link" pos="0 0 -0.26">
                  <joint name="r_elbow_pitch" type="hinge" axis="0 1 0" range="-2.35619449019 0" armature="0.03" damping="0.1" actuatorfrcrange="-100 100"/>
                  <inertial pos="0 0 0" mass="0.2" fullinertia="0.00012 0.00012 0.00012 0 0 0"/>
                  <geom type="sphere" size="0.045" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
                  <body name="r_elbow_yaw_link" pos="0 0 0">
                    <joint name="r_elbow_yaw" type="hinge" axis="0 0 1" range="-3.14159265359 3.14159265359" armature="0.01" damping="0.05" actuatorfrcrange="-60 60"/>
                    <inertial pos="0 0 -0.11" mass="1.4" fullinertia="0.00522666666667 0.00522666666667 0.00112 0 0 0"/>
                    <geom type="capsule" size="0.04 0.085" pos="0 0 -0.115" rgba="0.82 0.83 0.86 1"/>
                    <body name="r_wrist_roll_link" pos="0 0 -0.23">
                      <joint name="r_wrist_roll" type="hinge" axis="1 0 0" range="-1.57079632679 0.872664625997" armature="0.01" damping="0.05" actuatorfrcrange="-40 40"/>
                      <inertial pos="0 0 0" mass="0.06" fullinertia="1.6e-05 1.6e-05 1.6e-05 0 0 0"/>
                      <body name="r_wrist_yaw_link" pos="0 0 0">
                        <joint name="r_wrist_yaw" type="hinge" axis="0 0 1" range="-1.57079632679 1.57079632679" armature="0.01" damping="0.05" actuatorfrcrange="-40 40"/>
                        <inertial pos="0 0 -0.09" mass="1.6" fullinertia="0.00213333333333 0.00267 0.000963333333333 0 0 0"/>
                        <geom type="box" size="0.0375 0.02 0.06" pos="0 0 -0.09" rgba="0.35 0.37 0.42 1"/>
                        <body name="r_hand_link" pos="0 0.02 -0.08">
                          <joint name="r_hand" type="hinge" axis="1 0 0" range="-1.0471975512 2.09439510239" armature="0.005" damping="0.02" actuatorfrcrange="-20 20"/>
                          <inertial pos="0 0 -0.03" mass="0.04" fullinertia="1.5e-05 1.33333333333e-05 4.33333333333e-06 0 0 0"/>
                          <geom type="box" size="0.01 0.015 0.03" pos="0 0 -0.03" rgba="0.95 0.55 0.15 1"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="l_hip_yaw_link" pos="0 0.08 0">
        <joint name="l_hip_yaw" type="hinge" axis="0 0 1" range="-1.57079632679 1.57079632679" armature="0.05" damping="0.2" actuatorfrcrange="-200 200"/>
        <inertial pos="0 0 0" mass="0.7" fullinertia="0.0006475 0.0006475 0.000875 0 0 0"/>
        <geom type="sphere" size="0.05" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
        <body name="l_hip_roll_link" pos="0 0 -0.055">
          <joint name="l_hip_roll" type="hinge" axis="1 0 0" range="-0.785398163397 0.785398163397" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
          <inertial pos="0 0 0" mass="0.05" fullinertia="3e-05 3e-05 3e-05 0 0 0"/>
          <body name="l_hip_pitch_link" pos="0 0 0">
            <joint name="l_hip_pitch" type="hinge" axis="0 1 0" range="-1.91986217719 0.610865238198" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
            <inertial pos="0 0 -0.17" mass="3" fullinertia="0.0316 0.0316 0.0054 0 0 0"/>
            <geom type="capsule" size="0.06 0.14" pos="0 0 -0.17" rgba="0.82 0.83 0.86 1"/>
            <body name="l_knee_link" pos="0 0 -0.36">
              <joint name="l_knee" type="hinge" axis="0 1 0" range="0 2.44346095279" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
              <inertial pos="0 0 -0.15" mass="3.1" fullinertia="0.0287977083333 0.0287977083333 0.00468875 0 0 0"/>
              <geom type="capsule" size="0.055 0.14" pos="0 0 -0.17" rgba="0.82 0.83 0.86 1"/>
              <body name="l_ankle_roll_link" pos="0 0 -0.36">
                <joint name="l_ankle_roll" type="hinge" axis="1 0 0" range="-0.698131700798 0.698131700798" armature="0.03" damping="0.1" actuatorfrcrange="-200 200"/>
                <inertial pos="0 0 0" mass="0.06" fullinertia="2.5e-05 2.5e-05 2.5e-05 0 0 0"/>
                <body name="l_ankle_pitch_link" pos="0 0 0">
                  <joint name="l_ankle_pitch" type="hinge" axis="0 1 0" range="-1.57079632679 0.698131700798" armature="0.03" damping="0.1" actuatorfrcrange="-200 200"/>
                  <inertial pos="0.025 0 -0.07" mass="1.3" fullinertia="0.00147333333333 0.00716083333333 0.00785416666667 0 0 0"/>
                  <geom name="l_sole_box" type="box" size="0.125 0.05 0.015" pos="0.025 0 -0.089" rgba="0.95 0.55 0.15 1"/>
                  <site name="l_sole" pos="0 0 -0.104" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="0 -0.08 0">
        <joint name="r_hip_yaw" type="hinge" axis="0 0 1" range="-1.57079632679 1.57079632679" armature="0.05" damping="0.2" actuatorfrcrange="-200 200"/>
        <inertial pos="0 0 0" mass="0.7" fullinertia="0.0006475 0.0006475 0.000875 0 0 0"/>
        <geom type="sphere" size="0.05" pos="0 0 0" rgba="0.35 0.37 0.42 1"/>
        <body name="r_hip_roll_link" pos="0 0 -0.055">
          <joint name="r_hip_roll" type="hinge" axis="1 0 0" range="-0.785398163397 0.785398163397" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
          <inertial pos="0 0 0" mass="0.05" fullinertia="3e-05 3e-05 3e-05 0 0 0"/>
          <body name="r_hip_pitch_link" pos="0 0 0">
            <joint name="r_hip_pitch" type="hinge" axis="0 1 0" range="-1.91986217719 0.610865238198" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
            <inertial pos="0 0 -0.17" mass="3" fullinertia="0.0316 0.0316 0.0054 0 0 0"/>
            <geom type="capsule" size="0.06 0.14" pos="0 0 -0.17" rgba="0.82 0.83 0.86 1"/>
            <body name="r_knee_link" pos="0 0 -0.36">
              <joint name="r_knee" type="hinge" axis="0 1 0" range="0 2.44346095279" armature="0.05" damping="0.2" actuatorfrcrange="-300 300"/>
              <inertial pos="0 0 -0.15" mass="3.1" fullinertia="0.0287977083333 0.0287977083333 0.00468875 0 0 0"/>
              <geom type="capsule" size="0.055 0.14" pos="0 0 -0.17" rgba="0.82 0.83 0.86 1"/>
              <body name="r_ankle_roll_link" pos="0 0 -0.36">
                <joint name="r_ankle_roll" type="hinge" axis="1 0 0" range="-0.698131700798 0.698131700798" armature="0.03" damping="0.1" actuatorfrcrange="-200 200"/>
                <inertial pos="0 0 0" mass="0.06" fullinertia="2.5e-05 2.5e-05 2.5e-05 0 0 0"/>
                <body name="r_ankle_pitch_link" pos="0 0 0">
                  <joint name="r_ankle_pitch" type="hinge" axis="0 1 0" range="-1.57079632679 0.698131700798" armature="0.03" damping="0.1" actuatorfrcrange="-200 200"/>
                  <inertial pos="0.025 0 -0.07" mass="1.3" fullinertia="0.00147333333333 0.00716083333333 0.00785416666667 0 0 0"/>
                  <geom name="r_sole_box" type="box" size="0.125 0.05 0.015" pos="0.025 0 -0.089" rgba="0.95 0.55 0.15 1"/>
                  <site name="r_sole" pos="0 0 -0.104" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="torso_yaw" joint="torso_yaw" gear="1" ctrlrange="-300 300"/>
    <motor name="torso_pitch" joint="torso_pitch" gear="1" ctrlrange="-300 300"/>
    <motor name="l_hip_yaw" joint="l_hip_yaw" gear="1" ctrlrange="-200 200"/>
    <motor name="l_hip_roll" joint="l_hip_roll" gear="1" ctrlrange="-300 300"/>
    <motor name="l_hip_pitch" joint="l_hip_pitch" gear="1" ctrlrange="-300 300"/>
    <motor name="l_knee" joint="l_knee" gear="1" ctrlrange="-300 300"/>
    <motor name="l_ankle_roll" joint="l_ankle_roll" gear="1" ctrlrange="-200 200"/>
    <motor name="l_ankle_pitch" joint="l_ankle_pitch" gear="1" ctrlrange="-200 200"/>
    <motor name="r_hip_yaw" joint="r_hip_yaw" gear="1" ctrlrange="-200 200"/>
    <motor name="r_hip_roll" joint="r_hip_roll" gear="1" ctrlrange="-300 300"/>
    <motor name="r_hip_pitch" joint="r_hip_pitch" gear="1" ctrlrange="-300 300"/>
    <motor name="r_knee" joint="r_knee" gear="1" ctrlrange="-300 300"/>
    <motor name="r_ankle_roll" joint="r_ankle_roll" gear="1" ctrlrange="-200 200"/>
    <motor name="r_ankle_pitch" joint="r_ankle_pitch" gear="1" ctrlrange="-200 200"/>
    <motor name="neck_yaw" joint="neck_yaw" gear="1" ctrlrange="-30 30"/>
    <motor name="neck_pitch" joint="neck_pitch" gear="1" ctrlrange="-30 30"/>
    <motor name="l_shoulder_pitch" joint="l_shoulder_pitch" gear="1" ctrlrange="-150 150"/>
    <motor name="l_shoulder_roll" joint="l_shoulder_roll" gear="1" ctrlrange="-150 150"/>
    <motor name="l_shoulder_yaw" joint="l_shoulder_yaw" gear="1" ctrlrange="-100 100"/>
    <motor name="l_elbow_pitch" joint="l_elbow_pitch" gear="1" ctrlrange="-100 100"/>
    <motor name="l_elbow_yaw" joint="l_elbow_yaw" gear="1" ctrlrange="-60 60"/>
    <motor name="l_wrist_roll" joint="l_wrist_roll" gear="1" ctrlrange="-40 40"/>
    <motor name="l_wrist_yaw" joint="l_wrist_yaw" gear="1" ctrlrange="-40 40"/>
    <motor name="l_hand" joint="l_hand" gear="1" ctrlrange="-20 20"/>
    <motor name="r_shoulder_pitch" joint="r_shoulder_pitch" gear="1" ctrlrange="-150 150"/>
    <motor name="r_shoulder_roll" joint="r_shoulder_roll" gear="1" ctrlrange="-150 150"/>
    <motor name="r_shoulder_yaw" joint="r_shoulder_yaw" gear="1" ctrlrange="-100 100"/>
    <motor name="r_elbow_pitch" joint="r_elbow_pitch" gear="1" ctrlrange="-100 100"/>
    <motor name="r_elbow_yaw" joint="r_elbow_yaw" gear="1" ctrlrange="-60 60"/>
    <motor name="r_wrist_roll" joint="r_wrist_roll" gear="1" ctrlrange="-40 40"/>
    <motor name="r_wrist_yaw" joint="r_wrist_yaw" gear="1" ctrlrange="-40 40"/>
    <motor name="r_hand" joint="r_hand" gear="1" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
