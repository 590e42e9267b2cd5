<!-- Reacher: a two-link planar arm on vertical hinges, driven with at most 0.05 N·m per
     joint, that must put its fingertip on a target sphere (facts sheet §4.4). Masses come
     from density 1000. The task moves and resizes the target at every reset. -->
<mujoco model="reacher">
  <option timestep="0.02" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.01"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <!-- Camera 0, the videos' view (docs/video.md). -->
    <camera name="top" pos="0 0 0.75"/>
    <geom name="ground" type="plane" material="grid" size="0.3 0.3 0.1"/>
    <!-- Walls are for looks only (contacts are off). Each plane's normal points inwards;
         its local x is world z, so size = (half height, half width). -->
    <geom name="wall_px" type="plane" pos="0.3 0 0.02" zaxis="-1 0 0" size="0.02 0.3 0.02"/>
    <geom name="wall_nx" type="plane" pos="-0.3 0 0.02" zaxis="1 0 0" size="0.02 0.3 0.02"/>
    <geom name="wall_py" type="plane" pos="0 0.3 0.02" zaxis="0 -1 0" size="0.3 0.02 0.02"/>
    <geom name="wall_ny" type="plane" pos="0 -0.3 0.02" zaxis="0 1 0" size="0.3 0.02 0.02"/>
    <geom name="root" type="cylinder" fromto="0 0 0 0 0 0.02" size="0.011"/>
    <!-- Position and radius are overwritten at each reset; the size here is a placeholder. -->
    <geom name="target" type="sphere" pos="0 0 0.01" size="0.05" contype="0" conaffinity="0" rgba="1 0 0 1"/>
    <body name="arm" pos="0 0 0.01">
      <joint name="shoulder"/>
      <geom name="arm" type="capsule" fromto="0 0 0 0.12 0 0" size="0.01"/>
      <body name="hand" pos="0.12 0 0">
        <joint name="wrist" limited="true" range="-160 160"/>
        <geom name="hand" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
        <!-- No joint: welded to the hand, but a body of its own so its mass shows. -->
        <body name="finger" pos="0.12 0 0">
          <geom name="finger" type="sphere" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" gear="0.05" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="wrist" joint="wrist" gear="0.05" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
