<!--
  ButtonPress scene: the Baxter arm (baxter_arm.xml) and a spring-loaded push button on a desk top.
  Thesis defaults (section 5.2.1): 1 cm diameter, 5 mm travel, 200 N/m. The env sets stiffness, damping,
  travel and the button's pose on the compiled model at every reset (tasks/button.py).
  Frames: body button_base is the button's mounting frame; its +z axis points out of the desk, the press
  direction (the button axis omega_b) is its -z. Joint button_slide has axis -z: its value is the travel.
  The cap is gravity-compensated (a real button's spring preload would carry it) so that the spring is
  unloaded at rest. Probe-cap and probe-desk contacts are explicit pairs with a stiff solref (2 ms).
-->
<mujoco model="button_press">
  <include file="baxter_arm.xml"/>

  <asset>
    <material name="desk" rgba="0.55 0.42 0.3 1" specular="0.1"/>
    <material name="button_housing" rgba="0.15 0.15 0.17 1"/>
    <material name="button_cap" rgba="0.1 0.65 0.25 1" specular="0.5"/>
  </asset>

  <worldbody>
    <body name="desk" pos="0.62 0 0.70">
      <geom name="desk_top" type="box" size="0.25 0.35 0.02" pos="0 0 -0.02" material="desk"
            contype="0" conaffinity="0"/>
    </body>
    <body name="button_base" pos="0.62 0 0.70">
      <geom name="button_housing" type="cylinder" size="0.012 0.002" pos="0 0 0.002" material="button_housing"
            contype="0" conaffinity="0"/>
      <site name="button_rest" pos="0 0 0.008" size="0.002" rgba="1 1 0 0.5"/>
      <body name="button" pos="0 0 0.004" gravcomp="1">
        <joint name="button_slide" type="slide" axis="0 0 -1" range="0 0.005" stiffness="200" damping="0.5"
               springref="0" armature="0.01" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
        <inertial pos="0 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="button_cap" type="cylinder" size="0.005 0.004" material="button_cap"
              contype="0" conaffinity="0"/>
        <site name="button_top" pos="0 0 0.004" size="0.001"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="probe_cap" geom1="probe" geom2="button_cap" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"
          solref="0.002 1" solimp="0.95 0.99 0.001"/>
    <pair name="probe_desk" geom1="probe" geom2="desk_top" condim="3" friction="0.5 0.5 0.005 0.0001 0.0001"
          solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </contact>
</mujoco>
