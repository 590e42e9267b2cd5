<!-- Walker: a planar biped, a torso on two legs of thigh, leg and foot, 28.5403 kg in all
     from density 1000 (facts sheet §4.8). At qpos 0 it stands with the feet on the floor. -->
<mujoco model="walker">
  <option timestep="0.0025" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 -1 0" limited="true" damping="0.1" armature="0.01" solimplimit="0 0.99 0.01"/>
    <!-- conaffinity 0: the parts touch only the floor, never each other. -->
    <geom type="capsule" contype="1" conaffinity="0" friction="0.7 0.1 0.1"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" material="grid" pos="248 0 0" size="250 0.8 0.2" conaffinity="1"/>
    <body name="torso" pos="0 0 1.3">
      <!-- The light follows the runner too (4 m above the floor at the start): a light fixed
           in the world leaves the floor dark a few metres down the track. -->
      <light pos="0 0 2.7" dir="0 0 -1" mode="trackcom"/>
      <!-- Camera 0, the videos' view: from the side, following the centre of mass. -->
      <camera name="side" pos="0 -3.5 0.4" xyaxes="1 0 0 0 0.27 1" mode="trackcom"/>
      <!-- Root order rootz, rootx, rooty, unlike cheetah and hopper. -->
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" size="0.07 0.3"/>
      <body name="right_thigh" pos="0 -0.05 -0.3">
        <joint name="right_hip" range="-20 100"/>
        <geom name="right_thigh" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="right_leg" pos="0 0 -0.7">
          <joint name="right_knee" pos="0 0 0.25" range="-150 0"/>
          <geom name="right_leg" size="0.04 0.25"/>
          <body name="right_foot" pos="0.06 0 -0.25">
            <joint name="right_ankle" pos="-0.06 0 0" range="-45 45"/>
            <geom name="right_foot" zaxis="1 0 0" size="0.05 0.1"/>
          </body>
        </body>
      </body>
      <body name="left_thigh" pos="0 0.05 -0.3">
        <joint name="left_hip" range="-20 100"/>
        <geom name="left_thigh" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="left_leg" pos="0 0 -0.7">
          <joint name="left_knee" pos="0 0 0.25" range="-150 0"/>
          <geom name="left_leg" size="0.04 0.25"/>
          <body name="left_foot" pos="0.06 0 -0.25">
            <joint name="left_ankle" pos="-0.06 0 0" range="-45 45"/>
            <geom name="left_foot" zaxis="1 0 0" size="0.05 0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="right_hip" joint="right_hip" gear="100" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_knee" joint="right_knee" gear="50" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_ankle" joint="right_ankle" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_hip" joint="left_hip" gear="100" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_knee" joint="left_knee" gear="50" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_ankle" joint="left_ankle" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
  </sensor>
</mujoco>
