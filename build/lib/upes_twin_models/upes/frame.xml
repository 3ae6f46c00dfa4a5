<mujoco model="upes frame">
  <!--
    The back frame of the bilateral UPES worn by the default wearer (1.75 m, 70 kg), fixed to the
    world (with the wearer's torso drawn on it), with arm.xml attached at both shoulders. The shoulder
    hinges sit 0.259 H apart at 0.818 H above the floor (Winter 2009, Fig. 4.1). All hinges are
    sagittal (axis along y), so the right arm is the same description as the left one, unmirrored.
    No <option> here: the scene files hold the one <option> of the compiled model.
    The file that includes this one declares the arm, <model name="arm" file="arm.xml"/> in its
    <asset>: MuJoCo 4.0.1 resolves a <model> asset of an included file relative to the including
    file's folder twice, so a scene opened by a relative path from elsewhere would not load.
  -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="frame_visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
  </default>

  <worldbody>
    <body name="back_frame" pos="0 0 1.4315">
      <geom name="torso" class="frame_visual" type="box" size="0.09 0.167125 0.252"
        pos="0 0 -0.252" rgba="0.87 0.72 0.6 0.45"/>
      <geom name="back_plate" class="frame_visual" type="box" size="0.005 0.226625 0.25"
        pos="-0.1 0 -0.21" rgba="0.7 0.72 0.75 1"/>
      <frame name="left_shoulder_frame" pos="0 0.226625 0">
        <attach model="arm" body="arm_mount" prefix="left_"/>
      </frame>
      <frame name="right_shoulder_frame" pos="0 -0.226625 0">
        <attach model="arm" body="arm_mount" prefix="right_"/>
      </frame>
    </body>
  </worldbody>

  <keyframe>
    <!-- Rest: both arms hanging, PMAs vented, wearer servos holding the rest angle. -->
    <key name="home" qpos="0 0 0 0" ctrl="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
