<mujoco model="snake">
  <!-- A 6-segment snake-like swimmer for animata: 5 two-DOF joints (yaw z, pitch y) =
       10 motor hinges, 2 optical sensors on the head, a passive tail fin. No feet.
       Convention: docs/creature.md. Root = seg0 (the head), +x forward, +z up. -->
  <compiler angle="degree" autolimits="true"/>
  <default>
    <default class="snake">
      <geom type="capsule" density="1000" priority="1" friction="0.2 0.005 0.0001" solref="0.02 0.4559" rgba="0.2 0.45 0.3 1"/>
      <joint type="hinge" range="-40 40" damping="0.05" stiffness="0.2" armature="0.002"/>
      <motor ctrlrange="-1 1"/>
    </default>
  </default>
  <worldbody>
    <body name="seg0" childclass="snake" pos="0 0 0.031">
      <freejoint/>
      <geom name="g_seg0" fromto="0.05 0 0 -0.110 0 0" size="0.03"/>
      <site name="sensor_left" pos="0.06 0.015 0.01" euler="0 0 30" size="0.008"/>
      <site name="sensor_right" pos="0.06 -0.015 0.01" euler="0 0 -30" size="0.008"/>
      <body name="seg1" pos="-0.110 0 0">
        <joint name="j1_z" axis="0 0 1"/>
        <joint name="j1_y" axis="0 1 0" range="-20 20"/>
        <geom name="g_seg1" fromto="0 0 0 -0.120 0 0" size="0.0276"/>
        <body name="seg2" pos="-0.120 0 0">
          <joint name="j2_z" axis="0 0 1"/>
          <joint name="j2_y" axis="0 1 0" range="-20 20"/>
          <geom name="g_seg2" fromto="0 0 0 -0.120 0 0" size="0.0252"/>
          <body name="seg3" pos="-0.120 0 0">
            <joint name="j3_z" axis="0 0 1"/>
            <joint name="j3_y" axis="0 1 0" range="-20 20"/>
            <geom name="g_seg3" fromto="0 0 0 -0.120 0 0" size="0.0228"/>
            <body name="seg4" pos="-0.120 0 0">
              <joint name="j4_z" axis="0 0 1"/>
              <joint name="j4_y" axis="0 1 0" range="-20 20"/>
              <geom name="g_seg4" fromto="0 0 0 -0.120 0 0" size="0.0204"/>
              <body name="seg5" pos="-0.120 0 0">
                <joint name="j5_z" axis="0 0 1"/>
                <joint name="j5_y" axis="0 1 0" range="-20 20"/>
                <geom name="g_seg5" fromto="0 0 0 -0.120 0 0" size="0.0180"/>
                <body name="fin" pos="-0.120 0 0">
                  <joint name="fin_passive" axis="0 0 1" range="-30 30" stiffness="0.05" damping="0.01"/>
                  <geom name="g_fin" type="box" pos="-0.04 0 0" size="0.04 0.004 0.025"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1_z" class="snake" joint="j1_z" gear="1.5"/>
    <motor name="m1_y" class="snake" joint="j1_y" gear="1.5"/>
    <motor name="m2_z" class="snake" joint="j2_z" gear="1.2"/>
    <motor name="m2_y" class="snake" joint="j2_y" gear="1.2"/>
    <motor name="m3_z" class="snake" joint="j3_z" gear="0.9"/>
    <motor name="m3_y" class="snake" joint="j3_y" gear="0.9"/>
    <motor name="m4_z" class="snake" joint="j4_z" gear="0.6"/>
    <motor name="m4_y" class="snake" joint="j4_y" gear="0.6"/>
    <motor name="m5_z" class="snake" joint="j5_z" gear="0.3"/>
    <motor name="m5_y" class="snake" joint="j5_y" gear="0.3"/>
  </actuator>
</mujoco>
