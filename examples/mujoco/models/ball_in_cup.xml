<!-- Ball in cup: a cup on two sprung slide joints, pushed with up to 5 N per axis, and a
     ball tied to it by a 0.3 m string; the ball must be swung into the cup (facts sheet
     §4.6). Default timestep 0.002 s; masses from density 1000. -->
<mujoco model="ball_in_cup">
  <option timestep="0.002" integrator="Euler"/>
  <default>
    <joint type="slide"/>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="5 5" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <!-- Camera 0, the videos' view (docs/video.md). -->
    <camera name="side" pos="0 -1.15 0.8" xyaxes="1 0 0 0 0.23 1"/>
    <geom name="ground" type="plane" material="grid" size="0.6 0.2 0.1"/>
    <body name="cup" pos="0 0 0.6">
      <!-- Springs pull the cup back to its rest position when not driven. -->
      <joint name="cup_x" axis="1 0 0" damping="3" stiffness="20"/>
      <joint name="cup_z" axis="0 0 1" damping="3" stiffness="20"/>
      <geom name="cup_part_0" type="capsule" fromto="-0.05 0 0 -0.05 0 -0.075" size="0.008"/>
      <geom name="cup_part_1" type="capsule" fromto="-0.05 0 -0.075 -0.025 0 -0.1" size="0.008"/>
      <geom name="cup_part_2" type="capsule" fromto="-0.025 0 -0.1 0.025 0 -0.1" size="0.008"/>
      <geom name="cup_part_3" type="capsule" fromto="0.025 0 -0.1 0.05 0 -0.075" size="0.008"/>
      <geom name="cup_part_4" type="capsule" fromto="0.05 0 -0.075 0.05 0 0" size="0.008"/>
      <site name="cup" pos="0 0 -0.108" size="0.005"/>
      <!-- The catch region: the reward tests the ball centre against this box, shrunk by
           the ball radius. -->
      <site name="target" type="box" pos="0 0 -0.05" size="0.05 0.006 0.05" rgba="0 1 0 0.2"/>
    </body>
    <body name="ball" pos="0 0 0.2">
      <joint name="ball_x" axis="1 0 0"/>
      <joint name="ball_z" axis="0 0 1"/>
      <geom name="ball" type="sphere" size="0.025"/>
      <site name="ball" size="0.005"/>
    </body>
  </worldbody>
  <tendon>
    <!-- A length limit only: slack below 0.3 m, taut (inextensible) at it. -->
    <spatial name="string" limited="true" range="0 0.3" width="0.003">
      <site site="ball"/>
      <site site="cup"/>
    </spatial>
  </tendon>
  <actuator>
    <motor name="x" joint="cup_x" gear="5" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="z" joint="cup_z" gear="5" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
