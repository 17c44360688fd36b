<!--
  Toy scene for tests/toy_plate.py (proof that a task needs no shared file): a large spring-loaded plate
  under the ready hand; joint plate_slide (axis -z) is its travel. Found by the packaged arm include.
-->
<mujoco model="toy_plate">
  <include file="baxter_arm.xml"/>
  <worldbody>
    <body name="plate_base" pos="0.61 0 0.68">
      <body name="plate" pos="0 0 0" gravcomp="1">
        <joint name="plate_slide" type="slide" axis="0 0 -1" range="0 0.01" stiffness="300" damping="1"
               springref="0" armature="0.01" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <geom name="plate" type="box" size="0.04 0.04 0.005" rgba="0.2 0.4 0.8 1" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="probe" geom2="plate" condim="3" solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </contact>
</mujoco>
