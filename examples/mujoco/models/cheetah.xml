<!-- Cheetah: a planar two-legged runner, a 1 m torso with a back and a front leg of
     three capsules each, rescaled to 14 kg in all (facts sheet §4.7). Each leg capsule's
     axis is local z turned about y by the listed angle. -->
<mujoco model="cheetah">
  <compiler settotalmass="14"/>
  <option timestep="0.01" integrator="Euler"/>
  <default>
    <!-- Leg joints; every one overrides damping and stiffness, the roots undo the rest. -->
    <joint type="hinge" axis="0 1 0" limited="true" damping="0.01" armature="0.1" stiffness="8"/>
    <geom type="capsule" contype="1" conaffinity="1" condim="3" friction="0.4 0.1 0.1"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <!-- The ground keeps MuJoCo's friction 1, so foot contacts slide with friction 1. -->
    <geom name="ground" type="plane" material="grid" pos="98 0 0" size="100 0.8 0.5" friction="1 0.005 0.0001"/>
    <body name="torso" pos="0 0 0.7">
      <!-- The light follows the runner too (4 m above the floor at the start): a light fixed
           in the world leaves the floor dark a few metres down the track. -->
      <light pos="0 0 3.3" dir="0 0 -1" mode="trackcom"/>
      <!-- Camera 0, the videos' view: from the side, following the centre of mass. -->
      <camera name="side" pos="0 -3 0.3" xyaxes="1 0 0 0 0.18 1" mode="trackcom"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0" stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0" stiffness="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0" stiffness="0"/>
      <geom name="torso" fromto="-0.5 0 0 0.5 0 0" size="0.046"/>
      <geom name="head" pos="0.6 0 0.1" euler="0 50 0" size="0.046 0.15"/>
      <body name="bthigh" pos="-0.5 0 0">
        <joint name="bthigh" range="-30 60" stiffness="240" damping="6"/>
        <geom name="bthigh" pos="0.1 0 -0.13" euler="0 -218 0" size="0.046 0.145"/>
        <body name="bshin" pos="0.16 0 -0.25">
          <joint name="bshin" range="-50 50" stiffness="180" damping="4.5"/>
          <geom name="bshin" pos="-0.14 0 -0.07" euler="0 -116 0" size="0.046 0.15"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <joint name="bfoot" range="-230 50" stiffness="120" damping="3"/>
            <geom name="bfoot" pos="0.03 0 -0.097" euler="0 -15 0" size="0.046 0.094"/>
          </body>
        </body>
      </body>
      <body name="fthigh" pos="0.5 0 0">
        <!-- The upper limit really is 0.4 degrees. -->
        <joint name="fthigh" range="-57 0.4" stiffness="180" damping="4.5"/>
        <geom name="fthigh" pos="-0.07 0 -0.12" euler="0 30 0" size="0.046 0.133"/>
        <body name="fshin" pos="-0.14 0 -0.24">
          <joint name="fshin" range="-70 50" stiffness="120" damping="3"/>
          <geom name="fshin" pos="0.065 0 -0.09" euler="0 -34 0" size="0.046 0.106"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <joint name="ffoot" range="-28 28" stiffness="60" damping="1.5"/>
            <geom name="ffoot" pos="0.045 0 -0.07" euler="0 -34 0" size="0.046 0.07"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="bshin" joint="bshin" gear="90" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="bfoot" joint="bfoot" gear="60" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="fthigh" joint="fthigh" gear="90" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="fshin" joint="fshin" gear="60" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="ffoot" joint="ffoot" gear="30" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
  </sensor>
</mujoco>
