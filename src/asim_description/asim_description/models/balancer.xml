<!--
  Planar multilink balancer: the one description of the robot, read by MuJoCo (simulation,
  free foot) and by pinocchio (control, foot locked to the ground).

  Sagittal plane x-z, all joints rotate about +y. The foot frame origin O is the sole centre,
  on the ground, under the ankle. Link frames sit at their lower joint; a link's long axis is its
  local +z. The foot and the knob (link1) are light so that the moving bodies (link2..link5,
  1 kg each) dominate the mass, which keeps the LIP close to the robot.
  Inertias are given explicitly so that both readers see the same numbers.
-->
<mujoco model="asim_balancer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>

  <default>
    <joint damping="0.1" armature="0"/>
    <geom contype="2" conaffinity="1" friction="0.2 0.005 0.0001" rgba="0.55 0.6 0.7 1"/>
  </default>

  <worldbody>
    <light pos="0 -4 5" dir="0 1 -1"/>
    <geom name="ground" type="plane" size="10 10 0.1" contype="1" conaffinity="1" rgba="0.85 0.85 0.8 1"/>

    <body name="foot" pos="0 0 0">
      <joint name="foot_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="foot_z" type="slide" axis="0 0 1" damping="0"/>
      <joint name="foot_pitch" type="hinge" axis="0 1 0" damping="0"/>
      <inertial pos="0 0 0.025" mass="0.2" diaginertia="0.00021 0.01671 0.01671"/>
      <geom name="foot_sole" type="box" pos="0 0 0.025" size="0.5 0.1 0.025" rgba="0.3 0.3 0.35 1"/>

      <body name="link1" pos="0 0 0.05">
        <inertial pos="0 0 0.1" mass="0.2" diaginertia="0.00083 0.00083 0.00033"/>
        <geom name="link1_geom" type="box" pos="0 0 0.1" size="0.05 0.05 0.1" rgba="0.3 0.3 0.35 1"/>

        <body name="link2" pos="0 0 0.2">
          <joint name="joint1" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 0.5" mass="1" diaginertia="0.0846 0.0846 0.00167"/>
          <geom name="link2_geom" type="box" pos="0 0 0.5" size="0.05 0.05 0.55"/>

          <body name="link3" pos="0 0 1.0">
            <joint name="joint2" type="hinge" axis="0 1 0"/>
            <inertial pos="0 0 0.5" mass="1" diaginertia="0.0846 0.0846 0.00167"/>
            <geom name="link3_geom" type="box" pos="0 0 0.5" size="0.05 0.05 0.55"/>

            <body name="link4" pos="0 0 1.0">
              <joint name="joint3" type="hinge" axis="0 1 0"/>
              <inertial pos="0 0 0.5" mass="1" diaginertia="0.0846 0.0846 0.00167"/>
              <geom name="link4_geom" type="box" pos="0 0 0.5" size="0.05 0.05 0.55" rgba="0.7 0.5 0.4 1"/>
            </body>

            <body name="link5" pos="0 0 1.0">
              <joint name="joint4" type="hinge" axis="0 1 0"/>
              <inertial pos="0 0 0.5" mass="1" diaginertia="0.0846 0.0846 0.00167"/>
              <geom name="link5_geom" type="box" pos="0 0 0.5" size="0.05 0.05 0.55" rgba="0.4 0.5 0.7 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Torque motors on the four actuated joints; the limit is set from parameters at load. -->
  <actuator>
    <motor name="joint1" joint="joint1" gear="1"/>
    <motor name="joint2" joint="joint2" gear="1"/>
    <motor name="joint3" joint="joint3" gear="1"/>
    <motor name="joint4" joint="joint4" gear="1"/>
  </actuator>
</mujoco>
