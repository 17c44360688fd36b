<!--
  KnobTurn scene: the Baxter arm (baxter_arm.xml) and a spring-loaded spherical door knob on a vertical panel
  to the robot's left. Thesis defaults (section 5.2.2): rotation range 1.4 rad, torsional spring 10 N m/rad,
  knob axis parallel to world y. The env sets stiffness, damping, range and the knob's pose on the compiled
  model at every reset (tasks/knob.py).
  Frames: body knob_base is the knob's mounting frame at the knob centre; its +z axis is the knob axis and
  points INTO the panel (world +y at the nominal pose), the direction from which the hand approaches.
  Joint knob_hinge turns about that +z axis: its value is the knob angle, 0 at rest, limited to [0, range].
  Body knob_grip (the part of the knob the gripper holds) carries site knob_grasp, the grasp frame: the
  knob's front point on the axis, z axis along the knob axis. Nothing here collides (contype/conaffinity 0):
  the grasp is the idealised weld "grasp" between the hand and knob_grip, engaged by the env (see
  InteractionEnv.grasp_body); the weld's solref is stiff (2 ms) so that the end stop is felt as hard.
  knob_grip hangs on the knob by three slide springs (3000 N/m, gravity-compensated, 20 g): the gripper
  pads' give. A weld rigid in translation makes the impedance law's force feedback unstable (its loop
  factor I - Lambda/M_d per physics step, with the arm's translational operational-space inertia Lambda of
  3-11 kg > 2 M_d); the rotational Lambda is < 0.7 kg m^2, so rotation (hinge, end stop) stays rigid.
  Camera knob_closeup (in knob_base) shows the turn from the side; the knob's marks are visual only (the knob
  body's explicit inertial keeps them out of the dynamics).
-->
<mujoco model="knob_turn">
  <include file="baxter_arm.xml"/>

  <asset>
    <material name="panel" rgba="0.82 0.78 0.70 1" specular="0.1"/>
    <material name="knob_rose" rgba="0.45 0.42 0.38 1" specular="0.3"/>
    <material name="knob" rgba="0.78 0.62 0.22 1" specular="0.7" shininess="0.8"/>
    <material name="knob_mark" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="knob_base" pos="0.60 0.25 0.90" quat="0.70710678118654752 -0.70710678118654752 0 0">
      <!-- panel face 6 cm behind the knob centre, along +z of this frame -->
      <geom name="panel" type="box" size="0.20 0.25 0.01" pos="0 0 0.07" material="panel"
            contype="0" conaffinity="0"/>
      <geom name="knob_rose" type="cylinder" size="0.03 0.003" pos="0 0 0.057" material="knob_rose"
            contype="0" conaffinity="0"/>
      <geom name="knob_neck" type="cylinder" size="0.008 0.02" pos="0 0 0.035" material="knob_rose"
            contype="0" conaffinity="0"/>
      <!-- the turn seen from the side: 0.35 m to the knob's +x (world), 0.10 m in front of it and above it,
           looking at a point 4 cm in front of the knob centre (knob, probe, gripper and wrist in view); it
           moves with the knob when the env places or yaws it -->
      <camera name="knob_closeup" mode="fixed" pos="0.35 -0.10 -0.10" fovy="25"
              xyaxes="0.1690 0 0.9856 -0.2672 -0.9626 0.0458"/>
      <body name="knob" pos="0 0 0">
        <joint name="knob_hinge" type="hinge" axis="0 0 1" range="0 1.4" stiffness="10" damping="0.05"
               springref="0" armature="0.001" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="2.5e-5 2.5e-5 2.5e-5"/>
        <geom name="knob" type="sphere" size="0.025" material="knob" contype="0" conaffinity="0"/>
        <!-- marks on the knob so that its rotation shows: a band round it through the axis (seen from the side,
             tilted 38 deg so that it stays in view over the whole range) and a bar on its front face -->
        <geom name="knob_band" type="cylinder" size="0.0252 0.0015" zaxis="-0.6157 -0.7880 0" material="knob_mark"
              contype="0" conaffinity="0"/>
        <geom name="knob_mark" type="box" size="0.004 0.018 0.002" pos="0 0 -0.0245" material="knob_mark"
              contype="0" conaffinity="0"/>
        <!-- the grasp pads: the gripper holds the knob through a stiff translational spring (see the header) -->
        <body name="knob_grip" pos="0 0 0" gravcomp="1">
          <joint name="grip_x" type="slide" axis="1 0 0" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <joint name="grip_y" type="slide" axis="0 1 0" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <joint name="grip_z" type="slide" axis="0 0 1" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <inertial pos="0 0 -0.025" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
          <site name="knob_grasp" pos="0 0 -0.025" size="0.004" rgba="1 1 0 0.5"/>
        </body>
        <site name="knob_centre" pos="0 0 0" size="0.002"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <weld name="grasp" body1="hand" body2="knob_grip" active="false" solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </equality>
</mujoco>
