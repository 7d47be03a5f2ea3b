<!--
  seed_3dof_offset.xml: the seed arm (seed_3dof.xml, Liu, Zhang, Tang 1996, Table 1) with mass
  properties chosen to exercise the terms that seed_3dof.xml leaves at zero. Same kinematics,
  names, joint ranges, home pose and contract (models/README.md); only the <inertial> elements of
  `base` and `link2` and the joint1 servo gain differ.

  Why: in seed_3dof.xml every body has a diagonal inertia in its own frame and the base CoM is at
  the base frame origin, so code that drops the off-diagonal inertia terms, or confuses the base
  CoM with the base origin (com_b, the base twist shift to the base origin in the momentum model),
  gives the same numbers there. Here:
  - base: CoM offset (0.2, -0.15, -0.25) m from the base frame origin (0.36 m; chosen, small against
    the 3.5 m cube, so the arm still sits on top of the satellite) and a full (non-diagonal)
    inertia tensor about the CoM: Table 1's (2800, 2800, 2140) with Iyy lowered to 2600 and the
    products Ixy = 120, Ixz = -180, Iyz = 90 kg m^2 (chosen: ~5 % of the moments, like a
    satellite whose principal axes are tilted by ~0.2 rad against its body frame). Principal moments
    (2068, 2592, 2880) kg m^2: positive, each below the sum of the other two. MuJoCo diagonalises
    the tensor (body_iquat); Pinocchio keeps the 3x3 matrix: the cross-engine tests compare them.
  - link2: CoM 0.06 m sideways (+y) and 0.05 m below (-z) its axis (chosen: a link whose cabling or
    actuator hangs off-centre) and Table 1's principal inertia (0.35, 14.4, 14.4) turned by 0.2 rad
    about the axis (0, 0.6, 0.8) (chosen: non-axial, so the rotation shows in Ixy, Ixz and Iyz:
    about the link frame Ixy = -2.19, Ixz = 1.64, Iyz = 0.27 kg m^2). Written as `quat` +
    `diaginertia` (the base uses `fullinertia`): both MJCF forms are exercised.
  With the base no longer axisymmetric about the joint1 axis and link2's CoM off the joint2/joint3
  plane, the free-floating joint-space inertia now depends on joint1, and the motion of a hand line
  is fully three-dimensional for the base.

  Kinematics, interpretation of Table 1, joint ranges and home pose: as in seed_3dof.xml (see its
  header). Mass properties only from the <inertial> elements; geoms are visual (class "visual").
  No joint damping, armature or frictionloss.
-->
<mujoco model="seed_3dof_offset">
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
      <!-- Table 1, body 0: mass 2500 kg. pos: chosen to exercise a base CoM away from the base frame
           origin (0.36 m). fullinertia (Ixx Iyy Izz Ixy Ixz Iyz) about the CoM in base axes: Table 1's
           moments (Iyy 2800 -> 2600) with products of inertia chosen to exercise the off-diagonal
           terms; principal moments 2068, 2592, 2880 kg m^2 (physical: see the header) -->
      <inertial pos="0.2 -0.15 -0.25" mass="2500" fullinertia="2800 2600 2140 120 -180 90"/>
      <!-- Table 1: l = 3.5 m read as the cube edge -> half-size 1.75 m -->
      <geom name="base_geom" class="visual" type="box" size="1.75 1.75 1.75" rgba="0.7 0.7 0.8 1"/>
      <!-- chosen: a frame at the base origin (NOT the base CoM in this model) for the code to read -->
      <site name="base_site" pos="0 0 0" size="0.05"/>

      <!-- mount at the centre of the +z face: 1.75 m = half of Table 1's l = 3.5 m -->
      <body name="link1" pos="0 0 1.75">
        <!-- joint1: waist/roll about the mount normal z. range: as seed_3dof.xml, +-pi/2; a 1.5 m line
             from home needs +-0.52. Unlike seed_3dof.xml the joint-space inertia depends on joint1
             here (the base is not axisymmetric about z): the servo table below covers its range. -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg, l = 0.25 m, I = (0.10, 0.10, 0.10); CoM at the middle of the riser -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <!-- Table 1: length 0.25 m along +z; radius 0.15 m chosen (visual only) -->
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 0 0 0.25" size="0.15"/>

        <!-- top of link1: Table 1 l = 0.25 m -->
        <body name="link2" pos="0 0 0.25">
          <!-- joint2: shoulder pitch. range: as seed_3dof.xml, [-1.40, 0.10] -->
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>
          <!-- Table 1, body 2: 60 kg, principal I = (0.35, 14.4, 14.4), CoM 1.75 m along the link.
               pos: the CoM moved (0, 0.06, -0.05) m off the link axis, chosen to exercise an off-axis
               link CoM. quat (w x y z): principal axes turned 0.2 rad about (0, 0.6, 0.8), chosen to
               exercise a rotated link inertia: w = cos 0.1, (x y z) = sin 0.1 (0, 0.6, 0.8) -->
          <inertial pos="1.75 0.06 -0.05" quat="0.9950041652780258 0 0.0599000499833375 0.07986673331111666" mass="60" diaginertia="0.35 14.4 14.4"/>
          <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>

          <!-- end of link2: Table 1 l = 3.5 m -->
          <body name="link3" pos="3.5 0 0">
            <!-- joint3: elbow pitch. range: as seed_3dof.xml, [1.0, 2.6] (elbow-up branch only) -->
            <joint name="joint3" type="hinge" axis="0 1 0" range="1.0 2.6"/>
            <!-- Table 1, body 3: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); along x, CoM at 1.75 m -->
            <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
            <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
            <geom name="link3_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>
            <!-- end effector at the tip of link3: Table 1 l = 3.5 m -->
            <site name="ee" pos="3.5 0 0" size="0.05"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Velocity servos: force = kv (ctrl - qdot), ctrl = commanded joint rate [rad/s]; kv in [N m s/rad].
    Sized as in seed_3dof.xml (lambda_max of M^-1 D, M = mj_fullM, D = diag(0,..,0, kv), times dt
    <= 0.05 over the whole joint range), now over all three joints (grid 13 x 25 x 25 plus 2000
    random samples), because the joint-space inertia depends on joint1 here:
      joint1: I_eff  66.4 .. 866  kg m^2
      joint2: I_eff 280   .. 758  kg m^2
      joint3: I_eff  84.4 .. 187  kg m^2
    seed_3dof.xml's kv = (3400, 5400, 3500) gives lambda_max dt = 0.0513 here (at joint1 = pi/2,
    joint2 = -1.40, joint3 = 2.60): over the bound. kv1 lowered to 3300 (2 significant digits):
      kv = (3300, 5400, 3500):
      tau1 20.1 .. 262 ms, tau2 51.8 .. 140 ms, tau3 24.1 .. 53.4 ms over the range;
      lambda_max dt = 0.0498 (max over the range, at joint1 = pi/2, joint2 = -1.40, joint3 = 2.60);
      slowest mode over the range 3.81 1/s (263 ms, at joint2 = -0.15, joint3 = 1.0).
      At home: I_eff = (519, 579, 170) kg m^2, tau = (157, 107, 49) ms; modes of M^-1 D
      22.1, 7.82, 6.35 1/s (45, 128, 157 ms), lambda_max dt = 0.0221.
    ctrlrange / forcerange: none (unlimited), as in seed_3dof.xml.
  -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="3300"/>
    <velocity name="joint2_vel" joint="joint2" kv="5400"/>
    <velocity name="joint3_vel" joint="joint3" kv="3500"/>
    <!-- Motors: force = ctrl [N m] (gear 1), next to the velocity servos on the same joints.
         The controller's command kind picks the set: joint rates drive the servos (motors at
         ctrl = 0: zero force); joint torques drive the motors (the harness zeroes the servos'
         gain and bias on the run's model: a servo at ctrl = 0 would damp the joint).
         ctrlrange: chosen +-200 N m (ctrllimited): above the shipped torque runs' peaks
         (seed-line-torque 9.2 N m, seed-computed-torque 145 N m), so they never saturate; the
         torque controllers clip to it and report the saturated intervals. -->
    <motor name="joint1_motor" joint="joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="joint2_motor" joint="joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="joint3_motor" joint="joint3" gear="1" ctrlrange="-200 200"/>
  </actuator>

  <keyframe>
    <!-- base frame at the origin with identity attitude (quat w x y z = 1 0 0 0; the base CoM is at
         (0.2, -0.15, -0.25)), arm at seed_3dof.xml's home pose (0, -0.6, 1.9), at rest, servos
         commanding zero rate -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 1.9" qvel="0 0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
