<!--
  mjx_imitation small humanoid: a Robovie-X-class hobby-servo robot, written for this project.

  About 0.34 m tall and 1.3 kg, 17 hinge joints (head yaw; per arm shoulder pitch, shoulder roll,
  elbow; per leg hip roll, hip pitch, knee pitch, ankle pitch, ankle roll) on a free base. The robot
  faces world +x; its left is world +y.

  Joint sign conventions (so that a motion is mirrored by swapping LEFT and RIGHT values):
    *_pitch, elbow, knee : flexion positive (thigh/arm forward, knee and elbow bent, toes up)
    *_roll               : abduction positive (limb away from the body's midline)
    head_yaw             : look left positive

  Servos: position actuators with the stall torque of a small hobby servo (forcerange 0.9 N m) and
  a velocity term kv = stall torque / no-load speed (0.9 N m / 7.48 rad/s = 0.12 N m s/rad), which
  is how a DC servo's back-EMF behaves. The no-load speed limit (0.14 s per 60 deg) is applied to the
  servo targets by the controller (mjx_imitation.rollout), as a real servo's controller would.
  Armature 5e-4 kg m^2 is the gear train's reflected rotor inertia (rotor ~1e-8 kg m^2, ratio ~250).

  Collisions: only the soles, torso and head touch the floor (contype/conaffinity) - the limbs never
  collide with each other. That keeps MJX's static contact set small (floor-box and floor-sphere
  pairs only), and the torso/head contacts let a fallen robot lie on the floor.

  The 16 sites carry the KINECT v1 joint names; human and robot link postures are computed from
  these same names (mjx_imitation.skeleton).

  Physics time step, solver iterations and control rate are set from config
  (mjx_imitation/robot.py, configs/*.yaml); the values below are the defaults documented there.
-->
<mujoco model="mjx_imitation_humanoid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.005" iterations="4" ls_iterations="8" integrator="implicitfast" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" friction="0.8 0.02 0.01"/>
    <joint type="hinge" damping="0.02" armature="0.0005" frictionloss="0.0"/>
    <position kp="10" kv="0.12" forcerange="-0.9 0.9" inheritrange="1"/>
    <site size="0.006" rgba="1 0.2 0.2 1" group="3"/>
    <default class="sole">
      <geom type="box" contype="1" conaffinity="0" rgba="0.2 0.2 0.25 1" condim="3"/>
    </default>
    <default class="bumper">
      <geom contype="1" conaffinity="0" condim="3"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="5 5 0.05" contype="0" conaffinity="1" rgba="0.6 0.65 0.6 1"
          friction="0.8 0.02 0.01" condim="3"/>

    <!-- torso body origin = the centre between the hip joints (the paper's robot frame origin) -->
    <body name="torso" pos="0 0 0.165">
      <freejoint name="root"/>
      <geom name="pelvis" type="box" size="0.022 0.04 0.012" pos="0 0 0.012" mass="0.08" rgba="0.3 0.3 0.35 1"/>
      <geom name="chest" class="bumper" type="box" size="0.026 0.047 0.042" pos="0 0 0.066" mass="0.40" rgba="0.9 0.5 0.1 1"/>
      <site name="HIP_CENTER" pos="0 0 0.005"/>
      <site name="SPINE" pos="0 0 0.06"/>
      <site name="SHOULDER_CENTER" pos="0 0 0.1"/>
      <site name="imu" pos="0 0 0.06" size="0.004"/>

      <body name="head" pos="0 0 0.11">
        <joint name="head_yaw" axis="0 0 1" range="-90 90"/>
        <geom name="neck" type="capsule" fromto="0 0 0 0 0 0.02" size="0.008" mass="0.01"/>
        <geom name="head" class="bumper" type="sphere" size="0.027" pos="0 0 0.038" mass="0.07" rgba="0.95 0.95 1 1"/>
        <site name="HEAD" pos="0 0 0.038"/>
      </body>

      <!-- arms: shoulder pitch (about the body's lateral axis), shoulder roll, elbow (parallel to roll) -->
      <body name="left_upper_arm" pos="0 0.056 0.095">
        <site name="SHOULDER_LEFT" pos="0 0 0"/>
        <joint name="left_shoulder_pitch" axis="0 -1 0" range="-180 180"/>
        <joint name="left_shoulder_roll" axis="1 0 0" range="-10 180"/>
        <geom name="left_upper_arm" type="capsule" fromto="0 0.008 0 0 0.008 -0.055" size="0.011" mass="0.06"/>
        <body name="left_forearm" pos="0 0.008 -0.058">
          <site name="ELBOW_LEFT" pos="0 0 0"/>
          <joint name="left_elbow" axis="-1 0 0" range="-5 150"/>
          <geom name="left_forearm" type="capsule" fromto="0 0 0 0 0 -0.065" size="0.01" mass="0.05"/>
          <site name="WRIST_LEFT" pos="0 0 -0.065"/>
        </body>
      </body>
      <body name="right_upper_arm" pos="0 -0.056 0.095">
        <site name="SHOULDER_RIGHT" pos="0 0 0"/>
        <joint name="right_shoulder_pitch" axis="0 -1 0" range="-180 180"/>
        <joint name="right_shoulder_roll" axis="-1 0 0" range="-10 180"/>
        <geom name="right_upper_arm" type="capsule" fromto="0 -0.008 0 0 -0.008 -0.055" size="0.011" mass="0.06"/>
        <body name="right_forearm" pos="0 -0.008 -0.058">
          <site name="ELBOW_RIGHT" pos="0 0 0"/>
          <joint name="right_elbow" axis="1 0 0" range="-5 150"/>
          <geom name="right_forearm" type="capsule" fromto="0 0 0 0 0 -0.065" size="0.01" mass="0.05"/>
          <site name="WRIST_RIGHT" pos="0 0 -0.065"/>
        </body>
      </body>

      <!-- legs: hip roll, hip pitch, knee pitch, ankle pitch, ankle roll -->
      <body name="left_hip" pos="0 0.026 0">
        <site name="HIP_LEFT" pos="0 0 0"/>
        <joint name="left_hip_roll" axis="1 0 0" range="-30 45"/>
        <geom name="left_hip" type="box" size="0.015 0.012 0.01" pos="0 0 -0.008" mass="0.04"/>
        <body name="left_thigh" pos="0 0 -0.01">
          <joint name="left_hip_pitch" axis="0 -1 0" range="-60 110"/>
          <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.06" size="0.013" mass="0.08"/>
          <body name="left_shank" pos="0 0 -0.065">
            <site name="KNEE_LEFT" pos="0 0 0"/>
            <joint name="left_knee_pitch" axis="0 1 0" range="-5 140"/>
            <geom name="left_shank" type="capsule" fromto="0 0 0 0 0 -0.06" size="0.012" mass="0.07"/>
            <body name="left_foot" pos="0 0 -0.065">
              <site name="ANKLE_LEFT" pos="0 0 0"/>
              <joint name="left_ankle_pitch" axis="0 -1 0" range="-70 70"/>
              <joint name="left_ankle_roll" axis="1 0 0" range="-40 40"/>
              <geom name="left_ankle" type="box" size="0.012 0.012 0.008" pos="0 0 -0.008" mass="0.02"/>
              <geom name="left_sole" class="sole" size="0.045 0.026 0.0035" pos="0.008 0.002 -0.0215" mass="0.04"/>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="0 -0.026 0">
        <site name="HIP_RIGHT" pos="0 0 0"/>
        <joint name="right_hip_roll" axis="-1 0 0" range="-30 45"/>
        <geom name="right_hip" type="box" size="0.015 0.012 0.01" pos="0 0 -0.008" mass="0.04"/>
        <body name="right_thigh" pos="0 0 -0.01">
          <joint name="right_hip_pitch" axis="0 -1 0" range="-60 110"/>
          <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.06" size="0.013" mass="0.08"/>
          <body name="right_shank" pos="0 0 -0.065">
            <site name="KNEE_RIGHT" pos="0 0 0"/>
            <joint name="right_knee_pitch" axis="0 1 0" range="-5 140"/>
            <geom name="right_shank" type="capsule" fromto="0 0 0 0 0 -0.06" size="0.012" mass="0.07"/>
            <body name="right_foot" pos="0 0 -0.065">
              <site name="ANKLE_RIGHT" pos="0 0 0"/>
              <joint name="right_ankle_pitch" axis="0 -1 0" range="-70 70"/>
              <joint name="right_ankle_roll" axis="-1 0 0" range="-40 40"/>
              <geom name="right_ankle" type="box" size="0.012 0.012 0.008" pos="0 0 -0.008" mass="0.02"/>
              <geom name="right_sole" class="sole" size="0.045 0.026 0.0035" pos="0.008 -0.002 -0.0215" mass="0.04"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="head_yaw" joint="head_yaw"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll"/>
    <position name="left_elbow" joint="left_elbow"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll"/>
    <position name="right_elbow" joint="right_elbow"/>
    <position name="left_hip_roll" joint="left_hip_roll"/>
    <position name="left_hip_pitch" joint="left_hip_pitch"/>
    <position name="left_knee_pitch" joint="left_knee_pitch"/>
    <position name="left_ankle_pitch" joint="left_ankle_pitch"/>
    <position name="left_ankle_roll" joint="left_ankle_roll"/>
    <position name="right_hip_roll" joint="right_hip_roll"/>
    <position name="right_hip_pitch" joint="right_hip_pitch"/>
    <position name="right_knee_pitch" joint="right_knee_pitch"/>
    <position name="right_ankle_pitch" joint="right_ankle_pitch"/>
    <position name="right_ankle_roll" joint="right_ankle_roll"/>
  </actuator>
</mujoco>
