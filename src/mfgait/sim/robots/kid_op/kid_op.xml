<!--
  A kid-size humanoid of the Robotis OP3 class, written for mfgait (a second robot, docs/SIM.md): 0.50 m tall, 3.1 kg, 20 joints.
  Not a model of any particular robot: the proportions differ from the igus HOP on purpose. Thigh 0.105 m
  and shank 0.120 m (unequal); the hip yaw axis sits 0.028 m above the hip roll axis and the hip pitch axis
  0.012 m below the roll axis (the hip axes do not intersect); hip width 0.074 m; box soles 0.12 x 0.07 m,
  0.033 m below the ankle axes. Servos, joint roles and the gait's parameters are in robot.toml next to this
  file (the loader adds the actuators). Only the soles (and obstacles) collide.
-->
<mujoco model="kid_op">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal" gravity="0 0 -9.81">
    <flag energy="disable"/>
  </option>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" solref="0.006 1" solimp="0.9 0.95 0.001"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
    <default class="sole">
      <geom type="box" contype="1" conaffinity="1" mass="0" rgba="0.15 0.15 0.15 1" priority="1"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.35 0.4" rgb2="0.2 0.25 0.3" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="1"/>
    <body name="trunk" pos="0 0 0.36">
      <freejoint name="root"/>
      <inertial pos="-0.01 0 0.03" mass="1.08" diaginertia="0.0042 0.0036 0.0019"/>
      <geom class="visual" type="box" pos="-0.005 0 0.025" size="0.045 0.055 0.065" rgba="0.85 0.85 0.85 1"/>
      <site name="imu" pos="-0.01 0 0.0" size="0.008"/>
      <body name="neck_link" pos="0 0 0.09">
        <joint name="neck_yaw" axis="0 0 1" range="-2 2"/>
        <inertial pos="0 0 0.01" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="head_link" pos="0 0 0.02">
          <joint name="head_pitch" axis="0 1 0" range="-1 1"/>
          <inertial pos="0.005 0 0.035" mass="0.16" diaginertia="1.5e-4 1.5e-4 1.2e-4"/>
          <geom class="visual" type="box" pos="0.005 0 0.035" size="0.04 0.045 0.035" rgba="0.9 0.9 0.9 1"/>
        </body>
      </body>
      <body name="left_shoulder_link" pos="0 0.062 0.075">
        <joint name="left_shoulder_pitch" axis="0 1 0" range="-3.1 3.1"/>
        <inertial pos="0 0.01 0" mass="0.03" diaginertia="5e-6 5e-6 5e-6"/>
        <body name="left_upper_arm_link" pos="0 0.022 -0.005">
          <joint name="left_shoulder_roll" axis="1 0 0" range="-0.4 2.0"/>
          <inertial pos="0 0 -0.045" mass="0.11" diaginertia="8e-5 8e-5 1.5e-5"/>
          <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.08" size="0.015" rgba="0.2 0.45 0.8 1"/>
          <body name="left_lower_arm_link" pos="0 0 -0.09">
            <joint name="left_elbow_pitch" axis="0 1 0" range="-2.5 0.1"/>
            <inertial pos="0 0 -0.05" mass="0.11" diaginertia="1e-4 1e-4 1.2e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.1" size="0.014" rgba="0.2 0.45 0.8 1"/>
          </body>
        </body>
      </body>
      <body name="right_shoulder_link" pos="0 -0.062 0.075">
        <joint name="right_shoulder_pitch" axis="0 1 0" range="-3.1 3.1"/>
        <inertial pos="0 -0.01 0" mass="0.03" diaginertia="5e-6 5e-6 5e-6"/>
        <body name="right_upper_arm_link" pos="0 -0.022 -0.005">
          <joint name="right_shoulder_roll" axis="1 0 0" range="-2.0 0.4"/>
          <inertial pos="0 0 -0.045" mass="0.11" diaginertia="8e-5 8e-5 1.5e-5"/>
          <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.08" size="0.015" rgba="0.2 0.45 0.8 1"/>
          <body name="right_lower_arm_link" pos="0 0 -0.09">
            <joint name="right_elbow_pitch" axis="0 1 0" range="-2.5 0.1"/>
            <inertial pos="0 0 -0.05" mass="0.11" diaginertia="1e-4 1e-4 1.2e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.1" size="0.014" rgba="0.2 0.45 0.8 1"/>
          </body>
        </body>
      </body>
      <body name="left_hip_yaw_link" pos="0 0.037 -0.045">
        <joint name="left_hip_yaw" axis="0 0 1" range="-1.2 1.2"/>
        <inertial pos="0 0 -0.014" mass="0.03" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="left_hip_roll_link" pos="0 0 -0.028">
          <joint name="left_hip_roll" axis="1 0 0" range="-0.8 0.8"/>
          <inertial pos="0 0 -0.006" mass="0.17" diaginertia="6e-5 8e-5 6e-5"/>
          <geom class="visual" type="box" pos="0 0 -0.006" size="0.024 0.018 0.02" rgba="0.25 0.25 0.25 1"/>
          <body name="left_thigh_link" pos="0 0 -0.012">
            <joint name="left_hip_pitch" axis="0 1 0" range="-1.8 1.2"/>
            <inertial pos="0 0 -0.06" mass="0.12" diaginertia="1.3e-4 1.2e-4 3e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.012 0 0 -0.093" size="0.018" rgba="0.2 0.45 0.8 1"/>
            <body name="left_shank_link" pos="0 0 -0.105">
              <joint name="left_knee_pitch" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.06" mass="0.08" diaginertia="1.1e-4 1.1e-4 2e-5"/>
              <geom class="visual" type="capsule" fromto="0 0 -0.012 0 0 -0.108" size="0.016" rgba="0.2 0.45 0.8 1"/>
              <body name="left_ankle_link" pos="0 0 -0.12">
                <joint name="left_ankle_pitch" axis="0 1 0" range="-1.4 1.4"/>
                <inertial pos="0 0 0" mass="0.17" diaginertia="6e-5 8e-5 6e-5"/>
                <geom class="visual" type="box" size="0.024 0.018 0.02" rgba="0.25 0.25 0.25 1"/>
                <body name="left_foot_link">
                  <joint name="left_ankle_roll" axis="1 0 0" range="-0.9 0.9"/>
                  <inertial pos="0 0.006 -0.026" mass="0.08" diaginertia="3.5e-5 9.5e-5 1.25e-4"/>
                  <geom name="left_sole" class="sole" pos="0 0.006 -0.029" size="0.06 0.035 0.004"/>
                  <site name="left_sole_site" pos="0 0.006 -0.033" size="0.006"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_yaw_link" pos="0 -0.037 -0.045">
        <joint name="right_hip_yaw" axis="0 0 1" range="-1.2 1.2"/>
        <inertial pos="0 0 -0.014" mass="0.03" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="right_hip_roll_link" pos="0 0 -0.028">
          <joint name="right_hip_roll" axis="1 0 0" range="-0.8 0.8"/>
          <inertial pos="0 0 -0.006" mass="0.17" diaginertia="6e-5 8e-5 6e-5"/>
          <geom class="visual" type="box" pos="0 0 -0.006" size="0.024 0.018 0.02" rgba="0.25 0.25 0.25 1"/>
          <body name="right_thigh_link" pos="0 0 -0.012">
            <joint name="right_hip_pitch" axis="0 1 0" range="-1.8 1.2"/>
            <inertial pos="0 0 -0.06" mass="0.12" diaginertia="1.3e-4 1.2e-4 3e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.012 0 0 -0.093" size="0.018" rgba="0.2 0.45 0.8 1"/>
            <body name="right_shank_link" pos="0 0 -0.105">
              <joint name="right_knee_pitch" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.06" mass="0.08" diaginertia="1.1e-4 1.1e-4 2e-5"/>
              <geom class="visual" type="capsule" fromto="0 0 -0.012 0 0 -0.108" size="0.016" rgba="0.2 0.45 0.8 1"/>
              <body name="right_ankle_link" pos="0 0 -0.12">
                <joint name="right_ankle_pitch" axis="0 1 0" range="-1.4 1.4"/>
                <inertial pos="0 0 0" mass="0.17" diaginertia="6e-5 8e-5 6e-5"/>
                <geom class="visual" type="box" size="0.024 0.018 0.02" rgba="0.25 0.25 0.25 1"/>
                <body name="right_foot_link">
                  <joint name="right_ankle_roll" axis="1 0 0" range="-0.9 0.9"/>
                  <inertial pos="0 -0.006 -0.026" mass="0.08" diaginertia="3.5e-5 9.5e-5 1.25e-4"/>
                  <geom name="right_sole" class="sole" pos="0 -0.006 -0.029" size="0.06 0.035 0.004"/>
                  <site name="right_sole_site" pos="0 -0.006 -0.033" size="0.006"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
