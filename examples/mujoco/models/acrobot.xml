<!-- Acrobot: two 1 kg, 1 m links on unlimited hinges; only the elbow is driven, with at
     most 2 N·m (facts sheet §4.3). Both angles 0 is straight up, the tip at z = 4. -->
<mujoco model="acrobot">
  <option timestep="0.01" integrator="RK4">
    <!-- No contacts and no limits: the swing-up is pure rigid-body dynamics. -->
    <flag constraint="disable" energy="enable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.05"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1"/>
    <!-- Camera 0, the videos' view (docs/video.md). -->
    <camera name="side" pos="0 -6 2" xyaxes="1 0 0 0 0 1"/>
    <!-- The goal the tip must reach; a site, so it has no physics. -->
    <site name="target" type="sphere" pos="0 0 4" size="0.2" rgba="1 0 0 0"/>
    <body name="upper_arm" pos="0 0 2">
      <joint name="shoulder"/>
      <geom name="shoulder" type="cylinder" fromto="0 -0.06 0 0 0.06 0" size="0.051" mass="0"/>
      <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 1" size="0.05" mass="1"/>
      <body name="lower_arm" pos="0 0 1">
        <joint name="elbow"/>
        <geom name="lower_arm" type="capsule" fromto="0 0 0 0 0 1" size="0.049" mass="1"/>
        <site name="tip" pos="0 0 1" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="elbow" joint="elbow" gear="2" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
