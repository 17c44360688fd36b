<!--
  DoorOpen scene: the Baxter arm (baxter_arm.xml) and a door on a vertical hinge with a torsional spring (a door
  closer). Thesis defaults (section 5.2.3): knob 0.70 m from the hinge, 10 N m/rad, success at 30 degrees.
  The env sets stiffness, damping, friction loss, joint range and the door's pose on the compiled model at every
  reset (tasks/door.py).
  Frames: body door is the hinge frame, placed on the hinge axis at knob height. Its local +x points from the
  hinge to the knob, local +z is up, local +y (= z cross x) points into the door, away from the robot. At the
  nominal pose the door faces the robot diagonally (local +y = world (0.707, 0.707, 0)), hinge at world
  (0.155, 0.445, 0.9), knob at world (0.65, -0.05, 0.9). Joint door_hinge has axis local -z so that a positive
  angle swings the knob TOWARD the robot (the door is pulled open). Body door_knob / site knob is the grasp frame: at the knob's
  front, its z axis = local +y (into the door, the approach direction of the hand).
  Every door geom is visual only (contype 0): the probe never touches the door; the hand interacts with it
  only through the idealised grasp, the weld equality "grasp" (hand - door_knob), off until the env engages it.
  The weld's solimp is low (0.3) on purpose, see there; its static slip stays below 1 mm and about 1 mrad.
-->
<mujoco model="door_open">
  <include file="baxter_arm.xml"/>

  <asset>
    <material name="door_wood" rgba="0.72 0.58 0.42 1" specular="0.1"/>
    <material name="door_frame" rgba="0.9 0.9 0.88 1" specular="0.1"/>
    <material name="door_knob" rgba="0.8 0.7 0.3 1" specular="0.8" shininess="0.8"/>
  </asset>

  <worldbody>
    <body name="door_frame" pos="0.155 0.445 0.9" quat="0.9238795325112867 0 0 -0.3826834323650898">
      <geom name="door_post" type="box" size="0.02 0.05 1.0" pos="-0.03 0.07 0.1" material="door_frame"
            contype="0" conaffinity="0"/>
    </body>
    <body name="door" pos="0.155 0.445 0.9" quat="0.9238795325112867 0 0 -0.3826834323650898">
      <joint name="door_hinge" type="hinge" axis="0 0 -1" range="0 1.2" stiffness="10" springref="0"
             damping="0.5" frictionloss="0" armature="0"/>
      <!-- 8 kg panel 0.80 x 0.04 x 2.0 m: inertia about the hinge 1.75 kg m^2 (3.6 kg seen at the knob) -->
      <inertial pos="0.4 0.07 0.1" mass="8" diaginertia="2.6678 3.0933 0.4278"/>
      <geom name="door_panel" type="box" size="0.4 0.02 1.0" pos="0.4 0.07 0.1" material="door_wood"
            contype="0" conaffinity="0"/>
      <!-- the knob: a massless body fixed to the door, its origin at the grasp site, so that the grasp weld (whose
           anchor is body2's origin) holds the hand at the knob -->
      <body name="door_knob" pos="0.7 0 0">
        <geom name="knob_stem" type="cylinder" size="0.008 0.0175" pos="0 0.0325 0" quat="0.7071068 0.7071068 0 0"
              material="door_knob" contype="0" conaffinity="0" mass="0"/>
        <geom name="knob_ball" type="sphere" size="0.025" pos="0 0.02 0" material="door_knob"
              contype="0" conaffinity="0" mass="0"/>
        <site name="knob" pos="0 0 0" quat="0.7071068 -0.7071068 0 0" size="0.006" rgba="1 0.2 0.2 0.6"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- body2 = the knob, so the position rows act at the knob: with body2 = door (origin on the hinge axis) the hand
         could slide along the arc resisted only by the rotation rows.
         soft impedance (solimp 0.3): the arm's controller feeds the measured wrench back (J^T h_e with M_d = 1, lighter
         than the arm's own task-space inertia); through a rigid weld that loop chatters at the torque limits.
         torquescale 5 stiffens the rotation rows: the hand's yaw then slips about 1 mrad from the door's at 3 N m -->
    <weld name="grasp" body1="hand" body2="door_knob" active="false" solref="0.01 1" solimp="0.3 0.3 0.001"
          torquescale="5"/>
  </equality>
</mujoco>
