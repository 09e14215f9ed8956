<!-- FLAIR table-tennis scene (our own model): a regulation table, a 7-DOF arm with Barrett-WAM-like
     kinematics and joint limits, a paddle at the wrist, a 40 mm / 2.7 g ball with air drag and a
     table bounce tuned to real restitution, and a ball feeder. Units: metres, kilograms, seconds.
     x runs along the table (robot at x < 0, feeder at x > 0), z up; the table top is at z = 0.76. -->
<mujoco model="flair_table_tennis">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 kHz physics; the PD loop runs at 500 Hz and the policy at 100 Hz (flair_lib.envs.table_tennis).
       Air (density, viscosity) drives MuJoCo's ellipsoid fluid model on the ball. -->
  <option timestep="0.001" integrator="implicitfast" density="1.204" viscosity="1.8e-5" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="960" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <joint damping="0.2" armature="0.05"/>
    <geom contype="0" conaffinity="0" rgba="0.75 0.75 0.78 1"/>
    <default class="hard">
      <!-- direct (stiffness, damping) contact; with the ball this gives the ITTF bounce, measured in tests -->
      <geom contype="1" conaffinity="1" solref="-100000 -16" solimp="0.99 0.99 0.001" friction="0.25 0.005 0.0001"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.27 0.3" rgb2="0.3 0.32 0.35" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <light pos="-2 2 3" dir="1 -1 -1" diffuse="0.4 0.4 0.4"/>
    <geom name="floor" class="hard" type="plane" size="6 6 0.1" material="floor"/>
    <!-- 2.74 m x 1.525 m top, surface at 0.76 m -->
    <geom name="table" class="hard" type="box" pos="0 0 0.745" size="1.37 0.7625 0.015" rgba="0.05 0.25 0.45 1"/>
    <geom name="table_line" type="box" pos="0 0 0.7601" size="1.37 0.0015 0.0001" rgba="1 1 1 1"/>
    <geom type="box" pos="-1.2 -0.6 0.37" size="0.03 0.03 0.36" rgba="0.2 0.2 0.2 1"/>
    <geom type="box" pos="-1.2 0.6 0.37" size="0.03 0.03 0.36" rgba="0.2 0.2 0.2 1"/>
    <geom type="box" pos="1.2 -0.6 0.37" size="0.03 0.03 0.36" rgba="0.2 0.2 0.2 1"/>
    <geom type="box" pos="1.2 0.6 0.37" size="0.03 0.03 0.36" rgba="0.2 0.2 0.2 1"/>
    <!-- net: 15.25 cm high, 1.83 m long -->
    <geom name="net" class="hard" type="box" pos="0 0 0.83625" size="0.002 0.915 0.07625" rgba="0.9 0.9 0.9 0.6"
          solref="-2000 -40"/>
    <!-- ball feeder on the far side (visual; the launch is set in code) -->
    <geom name="feeder" type="cylinder" pos="1.75 0 1.05" size="0.06 0.12" euler="0 1.5708 0" rgba="0.8 0.3 0.1 1"/>
    <body name="ball" pos="1.6 0 1.1">
      <freejoint name="ball"/>
      <!-- 40 mm, 2.7 g; blunt-drag coefficient 0.25 in MuJoCo's form is the textbook Cd = 0.5 (measured in tests) -->
      <geom name="ball" class="hard" type="sphere" size="0.02" mass="0.0027" rgba="1 0.55 0.1 1" priority="1"
            fluidshape="ellipsoid" fluidcoef="0.25 0.25 1.5 1.0 1.0"/>
    </body>
    <!-- the arm on a pedestal behind the robot's end of the table, shoulder at 1.0 m, 0.9 m behind the
         hitting plane (x = -1.45): of the placements we scanned with random-restart IK, the one whose
         ready pose is farthest from the joint limits (0.85 rad); the blade normal is the flange axis -->
    <body name="pedestal" pos="-2.35 0 0">
      <geom type="cylinder" pos="0 0 0.45" size="0.12 0.45" rgba="0.3 0.3 0.3 1"/>
      <body name="wam_base" pos="0 0 0.95">
        <geom type="box" size="0.12 0.12 0.05" rgba="0.4 0.4 0.4 1"/>
        <!-- Barrett-WAM-like chain: shoulder (yaw, pitch, roll), elbow, wrist (roll, pitch, roll);
             upper arm 0.55 m with the WAM's 0.045 m elbow offset, forearm 0.30 m, flange 0.06 m -->
        <body name="link1" pos="0 0 0.05">
          <joint name="j1" axis="0 0 1" range="-2.6 2.6"/>
          <geom type="cylinder" size="0.09 0.08" mass="5"/>
          <body name="link2">
            <joint name="j2" axis="0 1 0" range="-2.0 2.0"/>
            <geom type="sphere" size="0.08" mass="3"/>
            <body name="link3">
              <joint name="j3" axis="0 0 1" range="-2.8 2.8"/>
              <geom type="capsule" fromto="0 0 0 0 0 0.5" size="0.05" mass="3"/>
              <body name="link4" pos="0.045 0 0.55">
                <joint name="j4" axis="0 1 0" range="-0.9 3.1"/>
                <geom type="sphere" size="0.055" mass="1.5"/>
                <body name="link5" pos="-0.045 0 0">
                  <joint name="j5" armature="0.005" axis="0 0 1" range="-4.76 1.24"/>
                  <geom type="capsule" fromto="0 0 0.03 0 0 0.27" size="0.04" mass="1.2"/>
                  <body name="link6" pos="0 0 0.3">
                    <joint name="j6" armature="0.005" axis="0 1 0" range="-1.6 1.6"/>
                    <geom type="sphere" size="0.04" mass="0.4"/>
                    <body name="link7">
                      <joint name="j7" armature="0.005" axis="0 0 1" range="-3.0 3.0"/>
                      <geom type="cylinder" pos="0 0 0.03" size="0.04 0.03" mass="0.2"/>
                      <!-- paddle holder: the blade's normal is the flange axis (z), its handle along x, so
                           that an arm pointing forward faces the blade forward with the wrist mid-range -->
                      <body name="paddle" pos="0 0 0.07">
                        <geom type="capsule" fromto="0 0 0 0.09 0 0" size="0.014" mass="0.05" rgba="0.6 0.4 0.2 1"/>
                        <geom name="paddle" class="hard" type="cylinder" pos="0.165 0 0" size="0.075 0.006"
                              mass="0.12" rgba="0.8 0.1 0.1 1" solref="-60000 -30" friction="0.9 0.005 0.0001"/>
                        <site name="paddle_centre" pos="0.165 0 0" size="0.01"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <!-- three stereo cameras at fixed, calibrated poses, aimed at the robot's half; flair_lib.vision
         simulates their detections from these poses -->
    <camera name="overhead" pos="-0.6 0 3.2" xyaxes="0 -1 0 1 0 0"/>
    <camera name="left" pos="-0.9 2.4 1.8" xyaxes="-0.9923 -0.1240 0 0.0433 -0.3460 0.9372"/>
    <camera name="right" pos="-0.9 -2.4 1.8" xyaxes="0.9923 -0.1240 0 0.0433 0.3460 0.9372"/>
    <camera name="side_view" pos="-0.4 -3.6 1.5" xyaxes="1 0 0 0 0.25 0.97"/>
  </worldbody>
  <actuator>
    <!-- joint torques (about twice the WAM's continuous limits: a strike is a peak effort); the position
         loop is in code -->
    <motor name="m1" joint="j1" ctrlrange="-120 120"/>
    <motor name="m2" joint="j2" ctrlrange="-120 120"/>
    <motor name="m3" joint="j3" ctrlrange="-90 90"/>
    <motor name="m4" joint="j4" ctrlrange="-60 60"/>
    <motor name="m5" joint="j5" ctrlrange="-20 20"/>
    <motor name="m6" joint="j6" ctrlrange="-20 20"/>
    <motor name="m7" joint="j7" ctrlrange="-6 6"/>
  </actuator>
</mujoco>
