<!--
  spalp ball catching: a 5-joint planar arm with a disc net and a thrown ball.
  Written from scratch for spalp, primitive geoms only. Units: m, kg, s, rad.

  Frames: world z up; the arm's pitch joints turn about the x axis, so with both roll joints at 0
  every link lies in the plane x = 0; the net's catching face looks toward +x (the thrower).
  All pitch joints use axis -x, so a positive angle lifts the distal link from -y toward +z.

  Collisions: only the ball has contype 1; every other geom has contype 0 and conaffinity 1, so
  the only contacts MuJoCo ever generates are ball-vs-something (robot self-contacts and
  robot-ground contacts never exist). The environment relies on this for its termination test.

  The robot bodies use gravcomp="1" (the controller of a real arm compensates gravity); the
  ball does not. PD position control with integrated desired velocities is done by MuJoCo's
  intvelocity actuators: act = desired joint position, act' = ctrl (desired velocity, rad/s),
  torque = kp (act - q) - kv qdot, clipped to forcerange (N m).
-->
<mujoco model="spalp_ball_catching">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.70 0.90" rgb2="0.95 0.97 1.0"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.82 0.84 0.86" rgb2="0.70 0.72 0.75"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="link" rgba="0.55 0.58 0.65 1"/>
    <material name="joint" rgba="0.25 0.27 0.32 1"/>
    <material name="net" rgba="0.15 0.55 0.25 1"/>
    <material name="ball" rgba="0.95 0.45 0.10 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="1" condim="3" friction="0.8 0.005 0.0001" material="link"/>
    <joint type="hinge" limited="true" damping="0.05"/>
  </default>

  <worldbody>
    <light name="sun" pos="1.5 -1.0 4.0" dir="-0.3 0.2 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="ground" type="plane" size="6 6 0.1" material="grid"/>
    <geom name="pedestal" type="cylinder" fromto="0 0 0 0 0 0.69" size="0.07" material="joint"/>

    <body name="upper_arm" pos="0 0 0.75" gravcomp="1">
      <joint name="shoulder_pitch" axis="-1 0 0" range="-1.5 2.5" armature="0.1"/>
      <geom name="shoulder" type="sphere" size="0.06" mass="0.5" material="joint"/>
      <geom name="upper_arm" type="capsule" fromto="0 0 0 0 -0.55 0" size="0.04" mass="2.0"/>

      <body name="elbow" pos="0 -0.55 0" gravcomp="1">
        <joint name="elbow_pitch" axis="-1 0 0" range="-2.0 2.0" armature="0.05"/>
        <geom name="elbow" type="sphere" size="0.045" mass="0.3" material="joint"/>

        <body name="forearm" gravcomp="1">
          <joint name="forearm_roll" axis="0 -1 0" range="-3.0 3.0" armature="0.01"/>
          <geom name="forearm" type="capsule" fromto="0 -0.03 0 0 -0.30 0" size="0.03" mass="1.0"/>

          <body name="hand" pos="0 -0.30 0" gravcomp="1">
            <joint name="wrist_pitch" axis="-1 0 0" range="-1.6 1.6" armature="0.01"/>
            <geom name="wrist" type="sphere" size="0.03" mass="0.1" material="joint"/>
            <geom name="hand" type="capsule" fromto="0 0 0 0 -0.06 0" size="0.02" mass="0.2"/>

            <body name="palm" pos="0 -0.06 0" gravcomp="1">
              <joint name="palm_roll" axis="0 -1 0" range="-3.0 3.0" armature="0.005"/>
              <!-- a thin stem (radius below the net's half height) joins the palm to the disc -->
              <geom name="stem" type="capsule" fromto="0 0 0 0 -0.04 0" size="0.008" mass="0.02"
                    material="joint"/>
              <!-- the net: disc of radius 0.06 m, half height 0.01 m, axis along +x at rest,
                   centre 0.09 m beyond the palm joint on the hand's long axis -->
              <geom name="net" type="cylinder" pos="0 -0.09 0" zaxis="1 0 0" size="0.06 0.01"
                    mass="0.1" material="net"/>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- visual marker of the throw's target point p* (moved by the environment at each reset) -->
    <site name="target" type="sphere" size="0.015" rgba="0.15 0.35 0.95 0.7"/>

    <!-- translational ball: three slide joints, so qpos of the ball is its world position -->
    <body name="ball">
      <joint name="ball_x" type="slide" axis="1 0 0" limited="false" damping="0"/>
      <joint name="ball_y" type="slide" axis="0 1 0" limited="false" damping="0"/>
      <joint name="ball_z" type="slide" axis="0 0 1" limited="false" damping="0"/>
      <geom name="ball" type="sphere" size="0.02" mass="0.1" contype="1" conaffinity="1"
            material="ball"/>
    </body>
  </worldbody>

  <actuator>
    <intvelocity name="shoulder_pitch" joint="shoulder_pitch" kp="200" kv="25"
                 inheritrange="1" ctrlrange="-4.0 4.0" forcerange="-125 125"/>
    <intvelocity name="elbow_pitch" joint="elbow_pitch" kp="100" kv="6"
                 inheritrange="1" ctrlrange="-4.0 4.0" forcerange="-60 60"/>
    <intvelocity name="forearm_roll" joint="forearm_roll" kp="20" kv="0.8"
                 inheritrange="1" ctrlrange="-6.0 6.0" forcerange="-5 5"/>
    <intvelocity name="wrist_pitch" joint="wrist_pitch" kp="20" kv="0.9"
                 inheritrange="1" ctrlrange="-3.2 3.2" forcerange="-5 5"/>
    <intvelocity name="palm_roll" joint="palm_roll" kp="5" kv="0.27"
                 inheritrange="1" ctrlrange="-6.0 6.0" forcerange="-2 2"/>
  </actuator>
</mujoco>
