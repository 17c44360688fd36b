<!--
  DrawerPull scene: the Baxter arm (baxter_arm.xml) and a cabinet in front of it with one drawer on a horizontal
  slide. The drawer is pulled 0.20 m toward the robot against Coulomb friction, a soft-close spring (pulling it
  shut) and viscous damping; the env sets the slide's friction loss, stiffness, damping and range and the
  cabinet's pose on the compiled model at every reset (tasks/drawer.py).
  Frames: body cabinet is the closed drawer's grasp frame: its origin is the handle's grasp point with the drawer
  shut (world (0.74, 0, 0.80) at the nominal pose), its axes are the world's. Joint drawer_slide slides along
  local -x (toward the robot): its value is the opening, 0 shut, limited to [0, travel]; its spring rests at 0.
  Body handle_grip (the part of the handle the gripper holds) carries site handle, the grasp frame: the handle's
  grasp point, z axis = the hand's approach direction: into the drawer and down at 45 degrees, world (0.707, 0,
  -0.707) (a gripper takes the bar from above; approached horizontally, Baxter's wrist w1 sits on its joint limit).
  Nothing here collides (contype/conaffinity 0): the hand moves the drawer only through the idealised grasp, the
  weld "grasp" between the hand and handle_grip, engaged by the env. As in knob_turn.xml, handle_grip hangs on
  the drawer by three slide springs (3000 N/m, gravity-compensated, 20 g), the gripper pads' give: a weld rigid
  in translation makes the impedance law's force feedback unstable (loop factor I - Lambda/M_d per physics
  step, the arm's translational operational-space inertia Lambda 3-11 kg > 2 M_d); rotation stays rigid.
  The slide's friction loss is made nearly rigid (solreffriction / solimpfriction): MuJoCo's soft friction
  lets a stuck joint creep at a speed proportional to the force it holds; with these values the creep of a
  drawer held at 10 N is below 0.1 mm/s, so the static band of Coulomb friction is what the arm feels.
-->
<mujoco model="drawer_pull">
  <include file="baxter_arm.xml"/>

  <asset>
    <material name="cabinet" rgba="0.86 0.84 0.80 1" specular="0.1"/>
    <material name="drawer_front" rgba="0.55 0.42 0.30 1" specular="0.15"/>
    <material name="drawer_box" rgba="0.70 0.60 0.48 1" specular="0.1"/>
    <material name="handle" rgba="0.75 0.75 0.78 1" specular="0.8" shininess="0.8"/>
  </asset>

  <worldbody>
    <body name="cabinet" pos="0.74 0 0.8">
      <!-- carcass: a 0.5 x 0.5 m box from the floor (local z -0.8) to 0.925 m, its front face at local x = 0.035 -->
      <geom name="cabinet_top" type="box" size="0.25 0.25 0.01" pos="0.295 0 0.125" material="cabinet"
            contype="0" conaffinity="0"/>
      <geom name="cabinet_bottom" type="box" size="0.25 0.25 0.01" pos="0.295 0 -0.79" material="cabinet"
            contype="0" conaffinity="0"/>
      <geom name="cabinet_left" type="box" size="0.25 0.01 0.4625" pos="0.295 0.24 -0.3375" material="cabinet"
            contype="0" conaffinity="0"/>
      <geom name="cabinet_right" type="box" size="0.25 0.01 0.4625" pos="0.295 -0.24 -0.3375" material="cabinet"
            contype="0" conaffinity="0"/>
      <geom name="cabinet_back" type="box" size="0.01 0.25 0.4625" pos="0.535 0 -0.3375" material="cabinet"
            contype="0" conaffinity="0"/>
      <geom name="cabinet_lower_front" type="box" size="0.01 0.23 0.36" pos="0.055 0 -0.43" material="cabinet"
            contype="0" conaffinity="0"/>
      <body name="drawer" pos="0 0 0">
        <joint name="drawer_slide" type="slide" axis="-1 0 0" range="0 0.2" stiffness="10" springref="0"
               damping="2" frictionloss="4" armature="0.01" solreffriction="0.002 1"
               solimpfriction="0.99 0.999 0.001" solreflimit="0.004 1" solimplimit="0.95 0.99 0.001"/>
        <!-- 2 kg drawer: front 0.44 x 0.02 x 0.12 m at local x 0.045, box 0.40 m deep behind it -->
        <inertial pos="0.25 0 -0.02" mass="2" diaginertia="0.03 0.03 0.05"/>
        <geom name="drawer_front" type="box" size="0.01 0.22 0.06" pos="0.045 0 0" material="drawer_front"
              contype="0" conaffinity="0"/>
        <geom name="drawer_bottom" type="box" size="0.2 0.2 0.005" pos="0.255 0 -0.055" material="drawer_box"
              contype="0" conaffinity="0"/>
        <geom name="drawer_left" type="box" size="0.2 0.005 0.045" pos="0.255 0.195 -0.01" material="drawer_box"
              contype="0" conaffinity="0"/>
        <geom name="drawer_right" type="box" size="0.2 0.005 0.045" pos="0.255 -0.195 -0.01" material="drawer_box"
              contype="0" conaffinity="0"/>
        <geom name="drawer_back" type="box" size="0.005 0.2 0.045" pos="0.45 0 -0.01" material="drawer_box"
              contype="0" conaffinity="0"/>
        <!-- the handle: a bar 0.12 m wide on two posts, its grasp point (the bar's centre) 4.5 cm in front -->
        <geom name="handle_bar" type="capsule" size="0.008" fromto="0 -0.06 0 0 0.06 0" material="handle"
              contype="0" conaffinity="0"/>
        <geom name="handle_post_left" type="capsule" size="0.006" fromto="0 0.06 0 0.035 0.06 0" material="handle"
              contype="0" conaffinity="0"/>
        <geom name="handle_post_right" type="capsule" size="0.006" fromto="0 -0.06 0 0.035 -0.06 0"
              material="handle" contype="0" conaffinity="0"/>
        <!-- the grasp pads: the gripper holds the handle through a stiff translational spring (see the header) -->
        <body name="handle_grip" pos="0 0 0" gravcomp="1">
          <joint name="grip_x" type="slide" axis="1 0 0" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <joint name="grip_y" type="slide" axis="0 1 0" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <joint name="grip_z" type="slide" axis="0 0 1" stiffness="3000" damping="10" springref="0" armature="0.001"/>
          <inertial pos="0 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
          <site name="handle" pos="0 0 0" quat="0.38268343236508977 0 0.92387953251128674 0" size="0.006"
                rgba="1 1 0 0.5"/>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <weld name="grasp" body1="hand" body2="handle_grip" active="false" solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </equality>
</mujoco>
