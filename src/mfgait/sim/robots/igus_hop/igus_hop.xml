<!--
  igus Humanoid Open Platform, simplified for mfgait.
  Kinematics and link masses after the igus_op URDF (notes sec. 4): hip width 0.110, thigh and shank
  0.200, sole 0.039 below the ankle axis, foot 0.208 x 0.132. Total mass 6.461 kg. The three hip axes
  intersect. The servos (MX-106 on the legs, MX-64 on arms and head: stiffness, torque limit, damping,
  armature, friction loss) and the mapping of joints, bodies, IMU and soles to the gait's roles are in
  robot.toml next to this file; the loader (mfgait.sim.robot_description) adds one position actuator per
  mapped joint with MjSpec. Only the box soles (and obstacles) collide.
-->
<mujoco model="igus_hop">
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
    <body name="trunk" pos="0 0 0.56">
      <freejoint name="root"/>
      <inertial pos="-0.017 0 0.019" mass="1.805" diaginertia="0.0164 0.0140 0.0065"/>
      <geom class="visual" type="box" pos="-0.01 0 0.0325" size="0.06 0.08 0.1125" rgba="0.95 0.55 0.1 1"/>
      <site name="imu" pos="-0.02 0 0.02" size="0.01"/>
      <body name="neck_link" pos="-0.0285 0 0.1365">
        <joint name="neck_yaw" axis="0 0 1" range="-2 2"/>
        <inertial pos="0 0 0.025" mass="0.156" diaginertia="1e-4 1e-4 1e-4"/>
        <body name="head_link" pos="0 0 0.0505">
          <joint name="head_pitch" axis="0 1 0" range="-1 1"/>
          <inertial pos="0.01 0 0.06" mass="0.408" diaginertia="1.2e-3 1.2e-3 1.0e-3"/>
          <geom class="visual" type="box" pos="0.01 0 0.0865" size="0.06 0.065 0.0865" rgba="0.9 0.9 0.9 1"/>
        </body>
      </body>
      
      <body name="left_shoulder_link" pos="-0.0205 0.0745 0.1075">
        <joint name="left_shoulder_pitch" axis="0 1 0" range="-3.1 3.1"/>
        <inertial pos="0 0.02 0" mass="0.025" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="left_upper_arm_link" pos="0 0.048 -0.01">
          <joint name="left_shoulder_roll" axis="1 0 0" range="-0.4 2.0"/>
          <inertial pos="0 0 -0.08" mass="0.258" diaginertia="6e-4 6e-4 1e-4"/>
          <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.15" size="0.025" rgba="0.95 0.55 0.1 1"/>
          <body name="left_lower_arm_link" pos="0 0 -0.159">
            <joint name="left_elbow_pitch" axis="0 1 0" range="-2.5 0.1"/>
            <inertial pos="0 0 -0.08" mass="0.235" diaginertia="5e-4 5e-4 8e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.15" size="0.022" rgba="0.95 0.55 0.1 1"/>
          </body>
        </body>
      </body>
      
      <body name="right_shoulder_link" pos="-0.0205 -0.0745 0.1075">
        <joint name="right_shoulder_pitch" axis="0 1 0" range="-3.1 3.1"/>
        <inertial pos="0 -0.02 0" mass="0.025" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="right_upper_arm_link" pos="0 -0.048 -0.01">
          <joint name="right_shoulder_roll" axis="1 0 0" range="-2.0 0.4"/>
          <inertial pos="0 0 -0.08" mass="0.258" diaginertia="6e-4 6e-4 1e-4"/>
          <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.15" size="0.025" rgba="0.95 0.55 0.1 1"/>
          <body name="right_lower_arm_link" pos="0 0 -0.159">
            <joint name="right_elbow_pitch" axis="0 1 0" range="-2.5 0.1"/>
            <inertial pos="0 0 -0.08" mass="0.235" diaginertia="5e-4 5e-4 8e-5"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.01 0 0 -0.15" size="0.022" rgba="0.95 0.55 0.1 1"/>
          </body>
        </body>
      </body>
      
      <body name="left_hip_yaw_link" pos="0 0.055 -0.1238">
        <joint name="left_hip_yaw" axis="0 0 1" range="-1.2 1.2"/>
        <inertial pos="0 0 0.03" mass="0.073" diaginertia="4e-5 4e-5 3e-5"/>
        <body name="left_hip_roll_link">
          <joint name="left_hip_roll" axis="1 0 0" range="-0.8 0.8"/>
          <inertial pos="-0.01 0 0" mass="0.359" diaginertia="2.5e-4 3.0e-4 2.5e-4"/>
          <geom class="visual" type="box" size="0.035 0.025 0.03" rgba="0.25 0.25 0.25 1"/>
          <body name="left_thigh_link">
            <joint name="left_hip_pitch" axis="0 1 0" range="-1.8 1.2"/>
            <inertial pos="0 0 -0.15" mass="0.383" diaginertia="2.1e-3 2.0e-3 2.8e-4"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.02 0 0 -0.18" size="0.03" rgba="0.95 0.55 0.1 1"/>
            <body name="left_shank_link" pos="0 0 -0.2">
              <joint name="left_knee_pitch" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.105" mass="0.206" diaginertia="9e-4 9e-4 1.2e-4"/>
              <geom class="visual" type="capsule" fromto="0 0 -0.02 0 0 -0.18" size="0.026" rgba="0.95 0.55 0.1 1"/>
              <body name="left_ankle_link" pos="0 0 -0.2">
                <joint name="left_ankle_pitch" axis="0 1 0" range="-1.4 1.4"/>
                <inertial pos="0 0 0" mass="0.358" diaginertia="2.5e-4 3.0e-4 2.5e-4"/>
                <geom class="visual" type="box" size="0.035 0.025 0.03" rgba="0.25 0.25 0.25 1"/>
                <body name="left_foot_link">
                  <joint name="left_ankle_roll" axis="1 0 0" range="-0.9 0.9"/>
                  <inertial pos="0.0009 0.011 -0.03" mass="0.149" diaginertia="2.2e-4 5.4e-4 7.5e-4"/>
                  <geom name="left_sole" class="sole" pos="0.0009 0.011 -0.034" size="0.104 0.066 0.005"/>
                  <site name="left_sole_site" pos="0.0009 0.011 -0.039" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      
      <body name="right_hip_yaw_link" pos="0 -0.055 -0.1238">
        <joint name="right_hip_yaw" axis="0 0 1" range="-1.2 1.2"/>
        <inertial pos="0 0 0.03" mass="0.073" diaginertia="4e-5 4e-5 3e-5"/>
        <body name="right_hip_roll_link">
          <joint name="right_hip_roll" axis="1 0 0" range="-0.8 0.8"/>
          <inertial pos="-0.01 0 0" mass="0.359" diaginertia="2.5e-4 3.0e-4 2.5e-4"/>
          <geom class="visual" type="box" size="0.035 0.025 0.03" rgba="0.25 0.25 0.25 1"/>
          <body name="right_thigh_link">
            <joint name="right_hip_pitch" axis="0 1 0" range="-1.8 1.2"/>
            <inertial pos="0 0 -0.15" mass="0.383" diaginertia="2.1e-3 2.0e-3 2.8e-4"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.02 0 0 -0.18" size="0.03" rgba="0.95 0.55 0.1 1"/>
            <body name="right_shank_link" pos="0 0 -0.2">
              <joint name="right_knee_pitch" axis="0 1 0" range="-0.05 2.6"/>
              <inertial pos="0 0 -0.105" mass="0.206" diaginertia="9e-4 9e-4 1.2e-4"/>
              <geom class="visual" type="capsule" fromto="0 0 -0.02 0 0 -0.18" size="0.026" rgba="0.95 0.55 0.1 1"/>
              <body name="right_ankle_link" pos="0 0 -0.2">
                <joint name="right_ankle_pitch" axis="0 1 0" range="-1.4 1.4"/>
                <inertial pos="0 0 0" mass="0.358" diaginertia="2.5e-4 3.0e-4 2.5e-4"/>
                <geom class="visual" type="box" size="0.035 0.025 0.03" rgba="0.25 0.25 0.25 1"/>
                <body name="right_foot_link">
                  <joint name="right_ankle_roll" axis="1 0 0" range="-0.9 0.9"/>
                  <inertial pos="0.0009 -0.011 -0.03" mass="0.149" diaginertia="2.2e-4 5.4e-4 7.5e-4"/>
                  <geom name="right_sole" class="sole" pos="0.0009 -0.011 -0.034" size="0.104 0.066 0.005"/>
                  <site name="right_sole_site" pos="0.0009 -0.011 -0.039" size="0.01"/>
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
