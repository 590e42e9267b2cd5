<!-- Pendulum: a 1 kg bob on a 0.5 m massless rod, torque-limited to 1 N·m, so it must
     be swung up (facts sheet §4.1). qpos = 0 is upright. -->
<mujoco model="pendulum">
  <option timestep="0.02" integrator="Euler">
    <flag contact="disable" energy="enable"/>
  </option>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="2 2" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <!-- Camera 0, the videos' view (docs/video.md). -->
    <camera name="side" pos="0 -1.8 0.6" xyaxes="1 0 0 0 0 1"/>
    <geom name="floor" type="plane" material="grid" size="2 2 0.2"/>
    <body name="pole" pos="0 0 0.6">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom name="base" type="cylinder" fromto="0 -0.03 0 0 0.03 0" size="0.021" mass="0"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="0"/>
      <geom name="bob" type="sphere" pos="0 0 0.5" size="0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
