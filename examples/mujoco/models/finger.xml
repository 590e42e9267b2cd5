<!-- Finger: a two-link planar finger (proximal 30 N·m, distal 15 N·m) that flicks a
     free-spinning, dry-friction spinner, in zero gravity (facts sheet §4.5). Every
     observation is read from the sensors below. -->
<mujoco model="finger">
  <option timestep="0.01" integrator="Euler" gravity="0 0 0" cone="elliptic" iterations="200"/>
  <default>
    <!-- Soft, stiff-impedance contacts for every geom, the ground included. -->
    <geom solimp="0 0.9 0.01" solref="0.02 1"/>
    <!-- Everything turns in the x-z plane, about -y. -->
    <joint type="hinge" axis="0 -1 0"/>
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
    <camera name="side" pos="0 -1.1 0.95" xyaxes="1 0 0 0 0.5 1"/>
    <geom name="ground" type="plane" material="grid" size="0.6 0.2 0.1"/>
    <!-- Used by the turn tasks only; spin hides it. -->
    <site name="target" type="sphere" pos="0 0 0.4" size="0.03"/>
    <body name="proximal" pos="-0.2 0 0.4">
      <!-- Written hanging down, which ref declares as -90°, so angle 0 points at the spinner. -->
      <joint name="proximal" limited="true" range="-110 110" ref="-90" damping="2.5"/>
      <geom name="proximal_decoration" type="cylinder" fromto="0 -0.033 0 0 0.033 0" size="0.034"/>
      <geom name="proximal" type="capsule" fromto="0 0 0 0 0 -0.17" size="0.03"/>
      <body name="distal" pos="0 0 -0.18">
        <joint name="distal" limited="true" range="-110 110" damping="2.5"/>
        <!-- The shaft adds mass but never touches anything; only the fingertip collides. -->
        <geom name="distal" type="capsule" fromto="0 0 0 0 0 -0.16" size="0.028" contype="0" conaffinity="0"/>
        <geom name="fingertip" type="capsule" fromto="0 0 -0.13 0 0 -0.161" size="0.03"/>
        <site name="touchtop" type="ellipsoid" pos="0.01 0 -0.17" size="0.025 0.03 0.025"/>
        <site name="touchbottom" type="ellipsoid" pos="-0.01 0 -0.17" size="0.025 0.03 0.025"/>
      </body>
    </body>
    <body name="spinner" pos="0.2 0 0.4">
      <!-- Damping 0.5 here; the spin task lowers it to 0.03 at every reset. -->
      <joint name="hinge" damping="0.5" frictionloss="0.1"/>
      <geom name="cap1" type="capsule" pos="0.02 0 0" size="0.04 0.09"/>
      <geom name="cap2" type="capsule" pos="-0.02 0 0" size="0.04 0.09"/>
      <geom name="spinner_decoration" type="cylinder" fromto="0 -0.045 0 0 0.045 0" size="0.02"/>
      <site name="tip" type="sphere" pos="0 0 0.13" size="0.02"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="proximal" joint="proximal" gear="30" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="distal" joint="distal" gear="15" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <jointpos name="proximal" joint="proximal"/>
    <jointpos name="distal" joint="distal"/>
    <jointvel name="proximal_velocity" joint="proximal"/>
    <jointvel name="distal_velocity" joint="distal"/>
    <jointvel name="hinge_velocity" joint="hinge"/>
    <framepos name="tip" objtype="site" objname="tip"/>
    <framepos name="target" objtype="site" objname="target"/>
    <framepos name="spinner" objtype="xbody" objname="spinner"/>
    <touch name="touchtop" site="touchtop"/>
    <touch name="touchbottom" site="touchbottom"/>
    <framepos name="touchtop_pos" objtype="site" objname="touchtop"/>
    <framepos name="touchbottom_pos" objtype="site" objname="touchbottom"/>
  </sensor>
</mujoco>
