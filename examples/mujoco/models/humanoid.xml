<!-- Humanoid: a 3-D body of torso, head, waist, pelvis, two legs of thigh, shin and foot
     and two arms of upper arm, lower arm and hand, on a free joint; 40.844 kg in all from
     density 1000 (facts sheet §4.10). 21 hinges, each driven by one motor. At qpos 0 the
     torso is at 1.5 m and the feet 0.2 m above the floor: it falls from there. -->
<mujoco model="humanoid">
  <option timestep="0.005" integrator="Euler"/>
  <default>
    <!-- The body parts (childclass of the torso); the floor keeps MuJoCo's defaults, so a
         floor contact mixes to condim 3, friction 1, solref (0.0175, 1) and solimp
         (0.9, 0.97, 0.002), and a contact between two parts is frictionless (condim 1). -->
    <default class="humanoid">
      <joint type="hinge" limited="true" damping="0.2" stiffness="1" armature="0.01" solimplimit="0 0.99 0.01"/>
      <geom type="capsule" condim="1" friction="0.7" solimp="0.9 0.99 0.003" solref="0.015 1"/>
      <default class="big">
        <joint damping="5" stiffness="10"/>
      </default>
      <default class="big_stiff">
        <joint damping="5" stiffness="20"/>
      </default>
    </default>
  </default>
  <!-- For the videos only (docs/video.md): no physics reads textures or materials. -->
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" width="300" height="300"
             mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" material="grid" size="100 100 0.2"/>
    <body name="torso" pos="0 0 1.5" childclass="humanoid">
      <!-- The light follows the body too (4 m above the floor at the start): a light fixed
           in the world leaves the floor dark a few metres away. -->
      <light pos="0 0 2.5" dir="0 0 -1" mode="trackcom"/>
      <!-- Camera 0, the videos' view: from the side, following the centre of mass. -->
      <camera name="side" pos="0 -4 0" xyaxes="1 0 0 0 0.27 1" mode="trackcom"/>
      <!-- A free joint takes no defaults: no damping, stiffness or armature. Its qpos is
           the position, then the orientation quaternion; its qvel 3 linear, 3 angular. -->
      <freejoint name="root"/>
      <geom name="torso" fromto="0 -0.07 0 0 0.07 0" size="0.07"/>
      <geom name="upper_waist" fromto="-0.01 -0.06 -0.12 -0.01 0.06 -0.12" size="0.06"/>
      <body name="head" pos="0 0 0.19">
        <geom name="head" type="sphere" size="0.09"/>
      </body>
      <body name="lower_waist" pos="-0.01 0 -0.26" quat="1 0 -0.002 0">
        <joint name="abdomen_z" pos="0 0 0.065" axis="0 0 1" range="-45 45" class="big_stiff"/>
        <joint name="abdomen_y" pos="0 0 0.065" axis="0 1 0" range="-75 30" class="big"/>
        <geom name="lower_waist" fromto="0 -0.06 0 0 0.06 0" size="0.06"/>
        <body name="pelvis" pos="0 0 -0.165" quat="1 0 -0.002 0">
          <joint name="abdomen_x" pos="0 0 0.1" axis="1 0 0" range="-35 35" class="big"/>
          <geom name="pelvis" fromto="-0.02 -0.07 0 -0.02 0.07 0" size="0.09"/>
          <body name="right_thigh" pos="0 -0.1 -0.04">
            <joint name="right_hip_x" axis="1 0 0" range="-25 5" class="big"/>
            <joint name="right_hip_z" axis="0 0 1" range="-60 35" class="big"/>
            <joint name="right_hip_y" axis="0 1 0" range="-110 20" class="big_stiff"/>
            <geom name="right_thigh" fromto="0 0 0 0 0.01 -0.34" size="0.06"/>
            <body name="right_shin" pos="0 0.01 -0.403">
              <joint name="right_knee" pos="0 0 0.02" axis="0 -1 0" range="-160 2"/>
              <geom name="right_shin" fromto="0 0 0 0 0 -0.3" size="0.049"/>
              <body name="right_foot" pos="0 0 -0.39">
                <joint name="right_ankle_y" pos="0 0 0.08" axis="0 1 0" range="-50 50" stiffness="6"/>
                <joint name="right_ankle_x" pos="0 0 0.04" axis="1 0 0.5" range="-50 50" stiffness="3"/>
                <geom name="right_foot_outer" fromto="-0.07 -0.02 0 0.14 -0.04 0" size="0.027"/>
                <geom name="right_foot_inner" fromto="-0.07 0 0 0.14 0.02 0" size="0.027"/>
              </body>
            </body>
          </body>
          <!-- The left leg mirrors the right in y: hip x and z turn about -x and -z, and
               the hip y range reaches 10 degrees further (-120, as in the facts). -->
          <body name="left_thigh" pos="0 0.1 -0.04">
            <joint name="left_hip_x" axis="-1 0 0" range="-25 5" class="big"/>
            <joint name="left_hip_z" axis="0 0 -1" range="-60 35" class="big"/>
            <joint name="left_hip_y" axis="0 1 0" range="-120 20" class="big_stiff"/>
            <geom name="left_thigh" fromto="0 0 0 0 -0.01 -0.34" size="0.06"/>
            <body name="left_shin" pos="0 -0.01 -0.403">
              <joint name="left_knee" pos="0 0 0.02" axis="0 -1 0" range="-160 2"/>
              <geom name="left_shin" fromto="0 0 0 0 0 -0.3" size="0.049"/>
              <body name="left_foot" pos="0 0 -0.39">
                <joint name="left_ankle_y" pos="0 0 0.08" axis="0 1 0" range="-50 50" stiffness="6"/>
                <joint name="left_ankle_x" pos="0 0 0.04" axis="1 0 0.5" range="-50 50" stiffness="3"/>
                <geom name="left_foot_outer" fromto="-0.07 0.02 0 0.14 0.04 0" size="0.027"/>
                <geom name="left_foot_inner" fromto="-0.07 0 0 0.14 -0.02 0" size="0.027"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Arms hang forward and down from the shoulders; the lower arms point forward and
           up, with the hands at their ends. Axes are normalised by the compiler. -->
      <body name="right_upper_arm" pos="0 -0.17 0.06">
        <joint name="right_shoulder1" axis="2 1 1" range="-85 60"/>
        <joint name="right_shoulder2" axis="0 -1 1" range="-85 60"/>
        <geom name="right_upper_arm" fromto="0 0 0 0.16 -0.16 -0.16" size="0.04"/>
        <body name="right_lower_arm" pos="0.18 -0.18 -0.18">
          <joint name="right_elbow" axis="0 -1 1" range="-90 50" stiffness="0"/>
          <geom name="right_lower_arm" fromto="0.01 0.01 0.01 0.17 0.17 0.17" size="0.031"/>
          <body name="right_hand" pos="0.18 0.18 0.18">
            <geom name="right_hand" type="sphere" size="0.04"/>
          </body>
        </body>
      </body>
      <body name="left_upper_arm" pos="0 0.17 0.06">
        <joint name="left_shoulder1" axis="2 -1 1" range="-60 85"/>
        <joint name="left_shoulder2" axis="0 1 1" range="-60 85"/>
        <geom name="left_upper_arm" fromto="0 0 0 0.16 0.16 -0.16" size="0.04"/>
        <body name="left_lower_arm" pos="0.18 0.18 -0.18">
          <joint name="left_elbow" axis="0 -1 -1" range="-90 50" stiffness="0"/>
          <geom name="left_lower_arm" fromto="0.01 -0.01 0.01 0.17 -0.17 0.17" size="0.031"/>
          <body name="left_hand" pos="0.18 -0.18 0.18">
            <geom name="left_hand" type="sphere" size="0.04"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <!-- The actuator order is not the joint order: abdomen y before z. -->
  <actuator>
    <motor name="abdomen_y" joint="abdomen_y" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="abdomen_z" joint="abdomen_z" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="abdomen_x" joint="abdomen_x" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_hip_x" joint="right_hip_x" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_hip_z" joint="right_hip_z" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_hip_y" joint="right_hip_y" gear="120" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_knee" joint="right_knee" gear="80" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_ankle_x" joint="right_ankle_x" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_ankle_y" joint="right_ankle_y" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_hip_x" joint="left_hip_x" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_hip_z" joint="left_hip_z" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_hip_y" joint="left_hip_y" gear="120" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_knee" joint="left_knee" gear="80" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_ankle_x" joint="left_ankle_x" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_ankle_y" joint="left_ankle_y" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_shoulder1" joint="right_shoulder1" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_shoulder2" joint="right_shoulder2" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="right_elbow" joint="right_elbow" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_shoulder1" joint="left_shoulder1" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_shoulder2" joint="left_shoulder2" gear="20" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="left_elbow" joint="left_elbow" gear="40" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
  </sensor>
</mujoco>
