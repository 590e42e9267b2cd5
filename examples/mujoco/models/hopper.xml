<!-- Hopper: a planar one-legged hopper, torso, pelvis, thigh, calf and foot, 12.4392 kg
     in all from density 1000, with touch sensors at the toe and heel (facts sheet §4.9). -->
<mujoco model="hopper">
  <option timestep="0.005" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 1 0" limited="true" damping="0.05" armature="0.2"/>
    <!-- Default contact settings: non-adjacent parts may collide with each other. -->
    <geom type="capsule"/>
    <site type="sphere" size="0.05"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" material="grid" pos="48 0 0" size="50 1 0.1"/>
    <body name="torso" pos="0 0 1">
      <!-- The light follows the runner too (4 m above the floor at the start): a light fixed
           in the world leaves the floor dark a few metres down the track. -->
      <light pos="0 0 3" dir="0 0 -1" mode="trackcom"/>
      <!-- Camera 0, the videos' view: from the side, following the centre of mass. -->
      <camera name="side" pos="0 -2.8 0.3" xyaxes="1 0 0 0 0.27 1" mode="trackcom"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" fromto="0 0 -0.05 0 0 0.2" size="0.0653"/>
      <geom name="nose" fromto="0.08 0 0.13 0.15 0 0.14" size="0.03"/>
      <body name="pelvis" pos="0 0 -0.05">
        <joint name="waist" range="-30 30"/>
        <geom name="pelvis" fromto="0 0 0 0 0 -0.15" size="0.065"/>
        <body name="thigh" pos="0 0 -0.2">
          <joint name="hip" range="-170 10"/>
          <geom name="thigh" fromto="0 0 0 0 0 -0.33" size="0.04"/>
          <body name="calf" pos="0 0 -0.33">
            <!-- The range leaves out 0; every reset draws the knee inside it. -->
            <joint name="knee" range="5 150"/>
            <geom name="calf" fromto="0 0 0 0 0 -0.32" size="0.03"/>
            <body name="foot" pos="0 0 -0.32">
              <joint name="ankle" range="-45 45"/>
              <geom name="foot" fromto="-0.08 0 0 0.17 0 0" size="0.04"/>
              <site name="touch_toe" pos="0.17 0 0"/>
              <site name="touch_heel" pos="-0.08 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="waist" joint="waist" gear="30" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="hip" joint="hip" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="knee" joint="knee" gear="30" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="ankle" joint="ankle" gear="10" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
    <touch name="touch_toe" site="touch_toe"/>
    <touch name="touch_heel" site="touch_heel"/>
  </sensor>
</mujoco>
