<mujoco model="upes scene, 4 kg tube">
  <!--
    The scene of scene.xml with the paper's load test (Chu et al. 2022, Sec. 5, Figs. 10-13): a foundry worker holding a long
    tube of about 4 kg at the wrist; here 4 kg in each hand, gripped 0.095 m beyond the wrist.
    MJCF cannot add a body's mass inside an attached sub-model, so the load is declared here and
    upes_twin.plant.model.build_model puts it on the <side>_load bodies (see README.md, "Load").
  -->
  <asset>
    <model name="arm" file="arm.xml"/>
  </asset>
  <include file="frame.xml"/>
  <include file="stage.xml"/>

  <custom>
    <!-- Load in each hand: mass [kg], grip distance beyond the wrist Lh [m]. -->
    <numeric name="load_mass_kg" data="4"/>
    <numeric name="load_lh_m" data="0.095"/>
  </custom>
</mujoco>
