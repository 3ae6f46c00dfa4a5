<mujoco model="upes scene">
  <!-- The UPES on the default wearer, no load in the hands. -->
  <asset>
    <model name="arm" file="arm.xml"/>
  </asset>
  <include file="frame.xml"/>
  <include file="stage.xml"/>
</mujoco>
