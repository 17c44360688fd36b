<!--
  One Baxter arm (the LEFT arm chain left_s0 ... left_hand) on a fixed pedestal, for impedance_gym.

  Source of every number: ../shared/reference/baxter_arm_parameters.md, which copies
  RethinkRobotics/baxter_common baxter_description/urdf/baxter.urdf (commit 6c4b0f37):
    * body pos/quat = URDF joint origins (section D of the reference, "MuJoCo body pos / quat"),
      every hinge at its body origin about the local z axis;
    * joint ranges = URDF lower/upper (B1); damping 0.7 (URDF), armature 0.01, no friction loss;
    * mass, COM and inertia ABOUT THE COM = URDF inertials (B3), fullinertia order ixx iyy izz ixy ixz iyz;
      the thesis Table 5.3 values (about the joint origin) are NOT used;
    * motor limits = thesis Table 5.4 / baxter_base.urdf.xacro peak torques: 50 N m (s0 s1 e0 e1), 15 N m (w0 w1 w2).
  Frames: body arm_mount is the URDF left_arm_mount frame, placed at world (0 0 1) with identity orientation, so
  T_world_hand(q) = Trans(0,0,1) * PoE(q) with the reference's home matrix M and space screw axes.
  Site ft_site = URDF left_hand frame (wrist F/T sensor); site ee = tip of the probe, 0.05 m along hand z.

  Simplifications (documented):
    * the torso, the other arm, the head and the s1 gravity-assist spring of the real robot are not modelled;
    * the massless URDF side links (upper_elbow_visual, upper_forearm_visual, arm_itb, hand camera/range/
      accelerometer, gripper_base, gripper) are not bodies; the two *_visual cylinders are geoms in their
      URDF parent bodies, the others are left out;
    * the electric gripper is replaced by a rigid pushing probe (closed fingers) with no mass of its own:
      the hand inertial is the URDF left_hand inertial (0.19125 kg);
    * all arm geoms are visual only (contype 0, conaffinity 0): the links do not collide with each other or
      with the floor; only the probe on the hand collides with whatever a scene adds;
    * visual cylinders follow the URDF collision primitives (B4); the grey e0/w0/w2 housings get r 0.0615
      instead of 0.06 so that coincident surfaces do not flicker;
    * all inertials are explicit, so geoms add no mass (keep it that way).
  Scene files <include file="baxter_arm.xml"/> at top level and add their own worldbody.
-->
<mujoco model="baxter_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <quality shadowsize="2048"/>
  </visual>

  <default>
    <default class="baxter_joint">
      <joint type="hinge" axis="0 0 1" damping="0.7" armature="0.01" frictionloss="0"/>
    </default>
    <default class="baxter_visual">
      <geom type="cylinder" contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
    <default class="baxter_motor">
      <motor gear="1"/>
    </default>
  </default>

  <asset>
    <texture name="baxter_grid_tex" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.78 0.80 0.82" rgb2="0.66 0.68 0.71" mark="edge" markrgb="0.5 0.52 0.55"/>
    <material name="baxter_grid" texture="baxter_grid_tex" texrepeat="8 8" texuniform="true" reflectance="0.05"/>
    <material name="baxter_red" rgba="0.72 0.07 0.09 1" specular="0.4" shininess="0.5"/>
    <material name="baxter_black" rgba="0.12 0.12 0.13 1" specular="0.3" shininess="0.4"/>
    <material name="baxter_grey" rgba="0.55 0.56 0.58 1" specular="0.3" shininess="0.4"/>
    <material name="baxter_dark_grey" rgba="0.3 0.31 0.33 1" specular="0.2" shininess="0.3"/>
    <material name="baxter_probe" rgba="0.85 0.85 0.88 1" specular="0.6" shininess="0.7"/>
  </asset>

  <worldbody>
    <light name="baxter_sun" directional="true" pos="0.5 -0.5 3" dir="-0.2 0.3 -1" diffuse="0.6 0.6 0.6"
           specular="0.2 0.2 0.2" castshadow="true"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="baxter_grid" contype="0" conaffinity="0"/>

    <!-- overview frames the arm and the work region x 0.4-0.9, |y| < 0.3, z 0.9-1.4 (world) -->
    <camera name="overview" mode="fixed" pos="1.75 -1.25 1.7" xyaxes="0.7071 0.7071 0 -0.2273 0.2273 0.9469"
            fovy="45"/>
    <camera name="side" mode="fixed" pos="0.6 -2.3 1.2" xyaxes="1 0 0 0 0.0434 0.9991" fovy="45"/>

    <!-- static, massless: the URDF left_arm_mount frame -->
    <body name="arm_mount" pos="0 0 1">
      <geom name="pedestal_column" class="baxter_visual" fromto="0 0 -1 0 0 -0.04" size="0.075"
            material="baxter_dark_grey"/>
      <geom name="pedestal_foot" class="baxter_visual" type="box" pos="0 0 -0.985" size="0.3 0.3 0.015"
            material="baxter_dark_grey"/>
      <geom name="arm_mount_plate" class="baxter_visual" type="box" pos="0.03 0 -0.02" size="0.1 0.085 0.02"
            material="baxter_black"/>

      <body name="upper_shoulder" pos="0.055695 0 0.011038" quat="1 0 0 0">
        <inertial pos="0.01783 0.00086 0.19127" mass="5.70044"
                  fullinertia="0.04709102262 0.03766976455 0.03595988478 0.00012787556 0.00614870039 0.00078086899"/>
        <joint name="s0" class="baxter_joint" range="-1.70167993878 1.70167993878"/>
        <geom name="upper_shoulder_vis" class="baxter_visual" pos="0 0 0.1361" size="0.06 0.1361"
              material="baxter_red"/>

        <body name="lower_shoulder" pos="0.069 0 0.27035" quat="0.70710678118654752 -0.70710678118654752 0 0">
          <inertial pos="0.06845 0.00269 -0.00529" mass="3.22698"
                    fullinertia="0.01175209419 0.0278859752 0.02078749298 -0.00030096398 0.00207675762 -0.00018821993"/>
          <joint name="s1" class="baxter_joint" range="-2.147 1.047"/>
          <geom name="lower_shoulder_vis" class="baxter_visual" pos="0 0 0" size="0.06 0.06" material="baxter_black"/>
          <!-- URDF left_upper_elbow_visual: fixed joint left_e0_fixed (0.107 0 0, rpy 1.5708 0 1.5708), cylinder at
               0 0 0.1365 in that frame -->
          <geom name="upper_elbow_visual_vis" class="baxter_visual" pos="0.2435 0 0" quat="0.5 0.5 0.5 0.5"
                size="0.06 0.1365" material="baxter_red"/>

          <body name="upper_elbow" pos="0.102 0 0" quat="0.5 0.5 0.5 0.5">
            <inertial pos="-0.00276 0.00132 0.18086" mass="4.31272"
                      fullinertia="0.02661733557 0.02844355207 0.01248008322 0.00029270634 0.00392189887 0.0010838933"/>
            <joint name="e0" class="baxter_joint" range="-3.05417993878 3.05417993878"/>
            <geom name="upper_elbow_vis" class="baxter_visual" pos="0 0 -0.0535" size="0.0615 0.0535"
                  material="baxter_grey"/>

            <body name="lower_elbow" pos="0.069 0 0.26242" quat="0.5 -0.5 -0.5 -0.5">
              <inertial pos="0.02611 0.00159 -0.01117" mass="2.07206"
                        fullinertia="0.00711582686 0.01318227876 0.00926852064 0.00036036173 0.0007459496 -0.00019663418"/>
              <joint name="e1" class="baxter_joint" range="-0.05 2.618"/>
              <geom name="lower_elbow_vis" class="baxter_visual" pos="0 0 0" size="0.06 0.05" material="baxter_black"/>
              <!-- URDF left_upper_forearm_visual: fixed joint left_w0_fixed (0.088 0 0, rpy 1.5708 0 1.5708), cylinder
                   at 0 0 0.136 in that frame -->
              <geom name="upper_forearm_visual_vis" class="baxter_visual" pos="0.224 0 0" quat="0.5 0.5 0.5 0.5"
                    size="0.06 0.136" material="baxter_red"/>

              <body name="upper_forearm" pos="0.10359 0 0" quat="0.5 0.5 0.5 0.5">
                <inertial pos="-0.00168 0.0046 0.13952" mass="2.24665"
                          fullinertia="0.01667742825 0.01675457264 0.0037463115 0.00018403705 0.00018657629 -0.00064732352"/>
                <joint name="w0" class="baxter_joint" range="-3.059 3.059"/>
                <geom name="upper_forearm_vis" class="baxter_visual" pos="0 0 -0.044" size="0.0615 0.044"
                      material="baxter_grey"/>

                <body name="lower_forearm" pos="0.01 0 0.2707" quat="0.5 -0.5 -0.5 -0.5">
                  <inertial pos="0.06041 0.00697 0.006" mass="1.60979"
                            fullinertia="0.00387607152 0.00700537914 0.0055275524 -0.00044384784 -0.00021115038 0.00015348067"/>
                  <joint name="w1" class="baxter_joint" range="-1.57079632679 2.094"/>
                  <geom name="lower_forearm_vis" class="baxter_visual" pos="0 0 0" size="0.06 0.05"
                        material="baxter_black"/>

                  <body name="wrist" pos="0.115975 0 0" quat="0.5 0.5 0.5 0.5">
                    <inertial pos="0.00198 0.00125 0.01855" mass="0.35093"
                              fullinertia="0.00025289155 0.0002688601 0.0003074118 0.00000575311 -0.00000159345 -0.00000519818"/>
                    <joint name="w2" class="baxter_joint" range="-3.059 3.059"/>
                    <geom name="wrist_vis" class="baxter_visual" pos="0 0 0" size="0.0615 0.0825" material="baxter_grey"/>

                    <!-- URDF left_hand: fixed to the wrist, no joint -->
                    <body name="hand" pos="0 0 0.11355" quat="1 0 0 0">
                      <inertial pos="0.01093 0.00042 -0.01532" mass="0.19125"
                                fullinertia="0.00017588 0.00021166377 0.00023745397 0.00000147073 0.0000243633 0.00000172689"/>
                      <geom name="hand_vis" class="baxter_visual" pos="0 0 -0.0232" size="0.04 0.0232"
                            material="baxter_black"/>
                      <geom name="gripper_base_vis" class="baxter_visual" type="box" pos="0 0 0.0125"
                            size="0.025 0.045 0.0125" material="baxter_dark_grey"/>
                      <!-- closed gripper fingers as a pushing probe: the only colliding geom of the arm -->
                      <geom name="probe" type="capsule" fromto="0 0 0 0 0 0.045" size="0.005" contype="1"
                            conaffinity="1" condim="3" friction="0.8 0.005 0.0001" mass="0" material="baxter_probe"/>
                      <site name="ft_site" pos="0 0 0" quat="1 0 0 0" size="0.01" rgba="0.1 0.8 0.1 0.5"/>
                      <site name="ee" pos="0 0 0.05" quat="1 0 0 0" size="0.006" rgba="0.1 0.3 0.9 0.6"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <!-- interaction between hand and its parent wrist, in the ft_site frame -->
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>

  <actuator>
    <motor name="s0" class="baxter_motor" joint="s0" ctrlrange="-50 50"/>
    <motor name="s1" class="baxter_motor" joint="s1" ctrlrange="-50 50"/>
    <motor name="e0" class="baxter_motor" joint="e0" ctrlrange="-50 50"/>
    <motor name="e1" class="baxter_motor" joint="e1" ctrlrange="-50 50"/>
    <motor name="w0" class="baxter_motor" joint="w0" ctrlrange="-15 15"/>
    <motor name="w1" class="baxter_motor" joint="w1" ctrlrange="-15 15"/>
    <motor name="w2" class="baxter_motor" joint="w2" ctrlrange="-15 15"/>
  </actuator>
</mujoco>
