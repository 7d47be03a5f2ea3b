<mujoco model="dual_arm">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>
  <!-- gravity 0: free-floating in orbit (paper: no gravity, no external force).
       RK4: conserves momentum to ~3e-9 relative at dt = 1e-3; first-order integrators drift by O(dt).
       timestep 1e-3 s: chosen; the servo gains below are sized for it. -->

  <default>
    <default class="visual">
      <!-- chosen: visual-only geometry, never colliding (no contacts at all), in group 2 -->
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <!-- Table 1, body 0: mass 2500 kg, I = (2800, 2800, 2140) kg m^2 about the CoM;
           CoM at the cube centre (interpretation above) -->
      <inertial pos="0 0 0" mass="2500" diaginertia="2800 2800 2140"/>
      <!-- Table 1: l = 3.5 m read as the cube edge -> half-size 1.75 m -->
      <geom name="base_geom" class="visual" type="box" size="1.75 1.75 1.75" rgba="0.7 0.7 0.8 1"/>
      <!-- chosen: a frame at the base origin (= base CoM) for the code to read -->
      <site name="base_site" pos="0 0 0" size="0.05"/>

      <!-- left arm: mount on the +z face (1.75 m from the base CoM, as seed_3dof.xml), +1.0 m along y -->
      <body name="left_link1" pos="0 1.0 1.75">
        <!-- joint1: waist/roll about the mount normal z. range: chosen +-pi/2 (the front half of the
             hand's sweep). Joint1 has no singularity of its own. (In seed_3dof.xml, where the arm is
             mounted on the base's symmetry axis, the free-floating
             joint-space inertia does not depend on joint1 at all; a 1.5 m line needs only +-0.52. -->
        <joint name="left_joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg, l = 0.25 m, I = (0.10, 0.10, 0.10); CoM at the middle of the riser -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <!-- Table 1: length 0.25 m along +z; radius 0.15 m chosen (visual only) -->
        <geom name="left_link1_geom" class="visual" type="capsule" fromto="0 0 0 0 0 0.25" size="0.15"/>

        <!-- top of link1: Table 1 l = 0.25 m -->
        <body name="left_link2" pos="0 0 0.25">
          <!-- joint2: shoulder pitch. range: chosen [-1.40, 0.10]. Lower end: link2 stays 0.17 rad
               short of vertical, i.e. of pointing along the joint1 axis. Upper end: link2 stays above
               the base's top face (it would cross the face edge at atan(0.25 / 1.75) = 0.142).
               Together with joint3 <= 2.6 the hand never reaches the joint1 axis (that needs
               joint3 = pi - 2 joint2 >= 2.94). 1.5 m lines from home need [-1.33, 0.01]. -->
          <joint name="left_joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>
          <!-- Table 1, body 2: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); small inertia about x ->
               the link lies along x; CoM at its middle, 1.75 m -->
          <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
          <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
          <geom name="left_link2_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>

          <!-- end of link2: Table 1 l = 3.5 m -->
          <body name="left_link3" pos="3.5 0 0">
            <!-- joint3: elbow pitch. range: chosen [1.0, 2.6]: 1.0 rad away from the stretched
                 singularity (joint3 = 0) and 0.54 rad away from the folded one (joint3 = pi, hand
                 back at the shoulder); elbow-up branch only. 1.5 m lines from home need [1.20, 2.47].
                 Tighter ranges would speed the servos up (see the gains) but cut the hand's workspace. -->
            <joint name="left_joint3" type="hinge" axis="0 1 0" range="1.0 2.6"/>
            <!-- Table 1, body 3: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); along x, CoM at 1.75 m -->
            <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
            <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
            <geom name="left_link3_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>
            <!-- end effector at the tip of link3: Table 1 l = 3.5 m -->
            <site name="left_ee" pos="3.5 0 0" size="0.05"/>
          </body>
        </body>
      </body>
      <!-- right arm: mount on the +z face (1.75 m from the base CoM, as seed_3dof.xml), -1.0 m along y -->
      <body name="right_link1" pos="0 -1.0 1.75">
        <!-- joint1: waist/roll about the mount normal z. range: chosen +-pi/2 (the front half of the
             hand's sweep). Joint1 has no singularity of its own. (In seed_3dof.xml, where the arm is
             mounted on the base's symmetry axis, the free-floating
             joint-space inertia does not depend on joint1 at all; a 1.5 m line needs only +-0.52. -->
        <joint name="right_joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg, l = 0.25 m, I = (0.10, 0.10, 0.10); CoM at the middle of the riser -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <!-- Table 1: length 0.25 m along +z; radius 0.15 m chosen (visual only) -->
        <geom name="right_link1_geom" class="visual" type="capsule" fromto="0 0 0 0 0 0.25" size="0.15"/>

        <!-- top of link1: Table 1 l = 0.25 m -->
        <body name="right_link2" pos="0 0 0.25">
          <!-- joint2: shoulder pitch. range: chosen [-1.40, 0.10]. Lower end: link2 stays 0.17 rad
               short of vertical, i.e. of pointing along the joint1 axis. Upper end: link2 stays above
               the base's top face (it would cross the face edge at atan(0.25 / 1.75) = 0.142).
               Together with joint3 <= 2.6 the hand never reaches the joint1 axis (that needs
               joint3 = pi - 2 joint2 >= 2.94). 1.5 m lines from home need [-1.33, 0.01]. -->
          <joint name="right_joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>
          <!-- Table 1, body 2: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); small inertia about x ->
               the link lies along x; CoM at its middle, 1.75 m -->
          <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
          <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
          <geom name="right_link2_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>

          <!-- end of link2: Table 1 l = 3.5 m -->
          <body name="right_link3" pos="3.5 0 0">
            <!-- joint3: elbow pitch. range: chosen [1.0, 2.6]: 1.0 rad away from the stretched
                 singularity (joint3 = 0) and 0.54 rad away from the folded one (joint3 = pi, hand
                 back at the shoulder); elbow-up branch only. 1.5 m lines from home need [1.20, 2.47].
                 Tighter ranges would speed the servos up (see the gains) but cut the hand's workspace. -->
            <joint name="right_joint3" type="hinge" axis="0 1 0" range="1.0 2.6"/>
            <!-- Table 1, body 3: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); along x, CoM at 1.75 m -->
            <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
            <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
            <geom name="right_link3_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>
            <!-- end effector at the tip of link3: Table 1 l = 3.5 m -->
            <site name="right_ee" pos="3.5 0 0" size="0.05"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Velocity servos (force = kv (ctrl - qdot)), sized as seed_3dof.xml: modes = eigenvalues of
    M^-1 D (M the 12 x 12 free-floating mass matrix), lambda_max dt <= 0.05 at dt = 1e-3 over the
    joint ranges (3000 random samples of all six joints). With the seed's gains (3400, 5400,
    3500) the two arms' coupled elbow modes reach lambda_max dt = 0.0509; the elbow gain lowered
    to 3400 gives 0.0497. I_eff over the range: joint1 73.6 .. 996, joint2 289 .. 829, joint3
    85.7 .. 192 kg m^2 (left; the right arm within 10 %: 82.4 .. 1016, 282 .. 814, 86.0 .. 192).
      kv = (3400, 5400, 3400) per arm [N m s/rad];
      tau per joint over the range: 21.6-293, 53.4-154, 25.2-56.6 ms (left), 24.2-299, 52.2-151,
      25.3-56.3 ms (right); slowest mode 0.430 s; at home the modes are 4.18, 6.18, 8.72, 9.20,
      19.4, 23.7 1/s (lambda dt 0.024).
    Motors on every joint (gear 1, ctrlrange +-200 N m) for the torque controllers, as seed_3dof.xml.
  -->
  <actuator>
    <velocity name="left_joint1_vel" joint="left_joint1" kv="3400"/>
    <velocity name="left_joint2_vel" joint="left_joint2" kv="5400"/>
    <velocity name="left_joint3_vel" joint="left_joint3" kv="3500"/>
    <velocity name="right_joint1_vel" joint="right_joint1" kv="3400"/>
    <velocity name="right_joint2_vel" joint="right_joint2" kv="5400"/>
    <velocity name="right_joint3_vel" joint="right_joint3" kv="3500"/>
    <motor name="left_joint1_motor" joint="left_joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="left_joint2_motor" joint="left_joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="left_joint3_motor" joint="left_joint3" gear="1" ctrlrange="-200 200"/>
    <motor name="right_joint1_motor" joint="right_joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="right_joint2_motor" joint="right_joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="right_joint3_motor" joint="right_joint3" gear="1" ctrlrange="-200 200"/>
  </actuator>

  <keyframe>
    <!-- base at the origin, identity attitude, both arms at the seed home (0, -0.6, 1.9), at rest -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 1.9 0 -0.6 1.9" qvel="0 0 0 0 0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
