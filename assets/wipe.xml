<!--
  Wipe scene: the Baxter arm (baxter_arm.xml) and a table whose top is a compliant surface. The hand's
  existing probe tip is the wiping pad; the task strokes it along world y across the surface.
  Frames: body table is the table's frame at the centre of its (unloaded) top face, +z up. The env moves it
  up or down by the hidden height offset at every reset (tasks/wipe.py).
  The surface: body wipe_surface is a 1 cm plate on joint surface_slide (axis -z, its value is the surface
  deflection, positive when pressed down) with a spring of stiffness k_s (N/m, the hidden contact stiffness,
  set per reset) unloaded at the top face; the plate is gravity-compensated so that the spring is unloaded at
  rest, and the joint range (10 cm) is the rigid table underneath. Two stiff shear springs (3000 N/m, x and
  y) give the plate the give of a mat under the pad: with static friction a laterally rigid contact would
  close the impedance law's force feedback through a rigid constraint (see assets/knob_turn.xml), and the
  pad chattered. The probe-surface contact is an explicit pair with a 10 ms solref (a 2 ms one made the 50 g
  plate bounce off the tip; the 10 ms contact's own compliance still moves the static force by < 0.1 %,
  tests/test_wipe.py), so that the normal force is the spring's k_s times the deflection: a
  MuJoCo contact solref with negative values (-stiffness, -damping) is NOT a stiffness in N/m (it is an
  acceleration gain per unit of the contact's effective mass, scaled by solimp's d^2/(1-d), so its N/m value
  would change with the arm's posture along the stroke); a spring joint is exact.
  Nothing else collides: the table frame is visual only.
-->
<mujoco model="wipe">
  <include file="baxter_arm.xml"/>

  <asset>
    <material name="table" rgba="0.55 0.42 0.3 1" specular="0.1"/>
    <material name="wipe_surface" rgba="0.30 0.55 0.75 1" specular="0.3"/>
    <material name="stroke_mark" rgba="0.95 0.85 0.2 1"/>
  </asset>

  <worldbody>
    <body name="table" pos="0.62 0 0.70">
      <geom name="table_top" type="box" size="0.25 0.35 0.02" pos="0 0 -0.13" material="table"
            contype="0" conaffinity="0"/>
      <geom name="table_rim" type="box" size="0.14 0.20 0.05" pos="0 0 -0.065" material="table"
            contype="0" conaffinity="0" rgba="0.45 0.34 0.24 1"/>
      <!-- the nominal stroke, drawn just below the unloaded top face -->
      <site name="stroke_start" pos="0 -0.10 0" size="0.004" rgba="0.1 0.8 0.1 0.8"/>
      <site name="stroke_end" pos="0 0.10 0" size="0.004" rgba="0.8 0.1 0.1 0.8"/>
      <body name="wipe_surface" pos="0 0 0" gravcomp="1">
        <joint name="surface_slide" type="slide" axis="0 0 -1" range="0 0.1" stiffness="1000" damping="20"
               springref="0" armature="0.01" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
        <joint name="surface_shear_x" type="slide" axis="1 0 0" stiffness="3000" damping="10" springref="0"
               armature="0.001"/>
        <joint name="surface_shear_y" type="slide" axis="0 1 0" stiffness="3000" damping="10" springref="0"
               armature="0.001"/>
        <inertial pos="0 0 -0.005" mass="0.05" diaginertia="1e-4 1e-4 1e-4"/>
        <geom name="wipe_surface" type="box" size="0.12 0.18 0.005" pos="0 0 -0.005" material="wipe_surface"
              contype="0" conaffinity="0"/>
        <geom name="stroke_line" type="box" size="0.002 0.10 0.0002" pos="0 0 0.0001" material="stroke_mark"
              contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="probe_surface" geom1="probe" geom2="wipe_surface" condim="3"
          friction="0.3 0.3 0.005 0.0001 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
  </contact>
</mujoco>
