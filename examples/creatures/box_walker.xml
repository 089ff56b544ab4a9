<mujoco model="box_walker">
  <!-- A four-legged box walker for animata: a box trunk (the root) and four legs, each with a
       hip of two driven hinges (swing z, lift x) and a foot sphere. No spine, so animata
       measures its limbs (duty factors, touchdowns) and says why it has no body-wave metrics.
       Convention: docs/creature.md. Root = trunk, +x forward, +z up. -->
  <compiler angle="degree" autolimits="true"/>
  <default>
    <default class="walker">
      <geom density="600" priority="1" friction="0.9 0.005 0.0001" solref="0.02 0.4559" rgba="0.55 0.35 0.7 1"/>
      <joint type="hinge" range="-40 40" damping="0.1" stiffness="0.3" armature="0.002"/>
      <motor ctrlrange="-1 1" gear="1.0"/>
    </default>
  </default>
  <worldbody>
    <body name="trunk" childclass="walker" pos="0 0 0.105">
      <freejoint/>
      <geom name="g_trunk" type="box" size="0.15 0.07 0.03"/>
      <site name="sensor_left" pos="0.15 0.03 0.02" euler="0 0 30" size="0.008"/>
      <site name="sensor_right" pos="0.15 -0.03 0.02" euler="0 0 -30" size="0.008"/>
      <body name="leg_fl" pos="0.12 0.08 0">
        <joint name="hip_fl_z" axis="0 0 1"/>
        <joint name="hip_fl_x" axis="1 0 0"/>
        <geom name="g_leg_fl" type="capsule" fromto="0 0 0 0 0.02 -0.07" size="0.015"/>
        <geom name="foot_fl" type="sphere" pos="0 0.02 -0.085" size="0.02"/>
      </body>
      <body name="leg_fr" pos="0.12 -0.08 0">
        <joint name="hip_fr_z" axis="0 0 1"/>
        <joint name="hip_fr_x" axis="1 0 0"/>
        <geom name="g_leg_fr" type="capsule" fromto="0 0 0 0 -0.02 -0.07" size="0.015"/>
        <geom name="foot_fr" type="sphere" pos="0 -0.02 -0.085" size="0.02"/>
      </body>
      <body name="leg_hl" pos="-0.12 0.08 0">
        <joint name="hip_hl_z" axis="0 0 1"/>
        <joint name="hip_hl_x" axis="1 0 0"/>
        <geom name="g_leg_hl" type="capsule" fromto="0 0 0 0 0.02 -0.07" size="0.015"/>
        <geom name="foot_hl" type="sphere" pos="0 0.02 -0.085" size="0.02"/>
      </body>
      <body name="leg_hr" pos="-0.12 -0.08 0">
        <joint name="hip_hr_z" axis="0 0 1"/>
        <joint name="hip_hr_x" axis="1 0 0"/>
        <geom name="g_leg_hr" type="capsule" fromto="0 0 0 0 -0.02 -0.07" size="0.015"/>
        <geom name="foot_hr" type="sphere" pos="0 -0.02 -0.085" size="0.02"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m_fl_z" class="walker" joint="hip_fl_z"/>
    <motor name="m_fl_x" class="walker" joint="hip_fl_x"/>
    <motor name="m_fr_z" class="walker" joint="hip_fr_z"/>
    <motor name="m_fr_x" class="walker" joint="hip_fr_x"/>
    <motor name="m_hl_z" class="walker" joint="hip_hl_z"/>
    <motor name="m_hl_x" class="walker" joint="hip_hl_x"/>
    <motor name="m_hr_z" class="walker" joint="hip_hr_z"/>
    <motor name="m_hr_x" class="walker" joint="hip_hr_x"/>
  </actuator>
</mujoco>
