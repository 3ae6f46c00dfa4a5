<mujoco model="upes">
  <!-- The bilateral UPES alone: the back frame (frame.xml) with arm.xml attached at both shoulders. -->
  <asset>
    <model name="arm" file="arm.xml"/>
  </asset>
  <include file="frame.xml"/>
</mujoco>
