<!--
  SwitchToggle scene: the Baxter arm (baxter_arm.xml) and a rocker light switch on a desk top.
  Frames: body switch_base is the switch's mounting frame (+z out of the desk; the press direction is its -z).
  Body rocker turns about the hinge rocker_hinge (axis +y of switch_base, PIVOT_HEIGHT above the plate);
  a positive angle takes the rocker's +x end down. Off is the -x stop (the +x end raised), on the +x stop.
  The over-centre (bistable) mechanism is MuJoCo's own spatial tendon "toggle_spring" between site
  spring_rocker (on the rocker, SPRING_ARM above the pivot) and site spring_anchor (fixed, SPRING_ANCHOR
  below the pivot): a stretched linear spring whose line of action crosses the pivot at angle 0, so it holds
  the rocker on whichever stop it is nearer and resists a press with a torque that peaks (the detent) before
  the centre. The env writes the tendon's stiffness and spring length and the hinge range at every reset
  (tasks/switch.py derives them from the sampled detent torque and throw). The rocker is gravity-compensated.
  Only the probe and the paddle collide (an explicit pair: rubber-like friction 0.8, solref 5 ms and solimp
  0.9-0.95; the button's stiffer 2 ms / 0.95-0.99 let the contact open for single physics steps after an
  impact or a goal step, which the 50 Hz wrench samples then show as a collapse of the force).
-->
<mujoco model="switch_toggle">
  <include file="baxter_arm.xml"/>
  <!-- elliptic friction cones with impratio 10: the probe must not creep down the tilted paddle (with
       pyramidal cones MuJoCo's soft friction let it slide ~2 mm/s under a 10 N press at 0.15 rad tilt,
       shortening the moment arm until no push could pass the detent). The arm has no other contacts. -->
  <option cone="elliptic" impratio="10"/>

  <asset>
    <material name="desk" rgba="0.55 0.42 0.3 1" specular="0.1"/>
    <material name="switch_plate" rgba="0.92 0.92 0.9 1" specular="0.3"/>
    <material name="switch_rocker" rgba="0.97 0.97 0.95 1" specular="0.5"/>
    <material name="switch_mark" rgba="0.85 0.2 0.1 1"/>
    <mesh name="paddle" vertex="-0.02 -0.012 -0.003  0.02 -0.012 -0.003  0.02 0.012 -0.003  -0.02 0.012 -0.003
                               -0.02 -0.012 0.003  0.02 -0.012 0.003  0.02 0.012 0.003  -0.02 0.012 0.003"/>
  </asset>

  <worldbody>
    <!-- closeup: the switch from the robot's right, level with the desk (camera="closeup") -->
    <camera name="closeup" mode="fixed" pos="0.62 -0.16 0.78" xyaxes="1 0 0 0 0.4008 0.9162" fovy="40"/>
    <body name="desk" pos="0.62 0 0.70">
      <geom name="desk_top" type="box" size="0.25 0.35 0.02" pos="0 0 -0.02" material="desk"
            contype="0" conaffinity="0"/>
    </body>
    <body name="switch_base" pos="0.62 0 0.70">
      <geom name="switch_plate" type="box" size="0.04 0.035 0.002" pos="0 0 0.002" material="switch_plate"
            contype="0" conaffinity="0"/>
      <geom name="switch_frame" type="box" size="0.024 0.016 0.004" pos="0 0 0.006" rgba="0.8 0.8 0.78 1"
            contype="0" conaffinity="0"/>
      <site name="spring_anchor" pos="0 0 -0.010" size="0.001" rgba="0.2 0.2 0.9 1"/>
      <body name="rocker" pos="0 0 0.010" gravcomp="1">
        <joint name="rocker_hinge" type="hinge" axis="0 1 0" range="-0.175 0.175" damping="0.002"
               armature="2e-5" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
        <inertial pos="0 0 0" mass="0.005" diaginertia="3e-7 7e-7 9e-7"/>
        <geom name="rocker_core" type="box" size="0.019 0.011 0.002" pos="0 0 0.002" material="switch_rocker"
              contype="0" conaffinity="0"/>
        <site name="press_point" pos="0.015 0 0.006" size="0.001" rgba="1 1 0 0.5"/>
        <site name="spring_rocker" pos="0 0 0.004" size="0.001" rgba="0.2 0.2 0.9 1"/>
        <!-- the paddle face gives under the probe (5000 N/m, like the knob's 3000 N/m gripper pads): on its
             stop the rocker is rigid, and contact with a part rigid in translation makes the impedance law's
             force feedback unstable (the contact chattered without it) -->
        <body name="paddle" pos="0 0 0" gravcomp="1">
          <joint name="paddle_give" type="slide" axis="0 0 1" stiffness="5000" springref="0" damping="12"
                 armature="0.01"/>
          <inertial pos="0 0 0.003" mass="0.02" diaginertia="1e-6 3e-6 4e-6"/>
          <geom name="paddle" type="mesh" mesh="paddle" pos="0 0 0.003" material="switch_rocker"
                contype="0" conaffinity="0"/>
          <geom name="paddle_mark" type="box" size="0.004 0.006 0.0003" pos="0.012 0 0.0061"
                material="switch_mark" contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="toggle_spring" stiffness="1e6" springlength="0.0139" width="0.0005" rgba="0.2 0.2 0.9 1">
      <site site="spring_rocker"/>
      <site site="spring_anchor"/>
    </spatial>
  </tendon>

  <contact>
    <pair name="probe_paddle" geom1="probe" geom2="paddle" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"
          solref="0.005 1" solimp="0.9 0.95 0.001"/>
  </contact>
</mujoco>
