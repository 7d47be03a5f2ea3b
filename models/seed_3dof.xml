<!--
  seed_3dof.xml: the source paper's free-floating space robot (Liu, Zhang, Tang 1996, Table 1):
  a satellite with a free joint and a single 3-DOF arm, zero gravity, no contacts.
  MuJoCo integrates this file; Pinocchio builds the same model from it (pin.buildModelFromMJCF).

  Interpretation of Table 1 (the paper's figures are not in the text):
  - Body 0, satellite: a 3.5 m cube (l = 3.5 m read as its edge), CoM at its centre = the body frame
    origin. Its inertia is taken from the table as printed, not from a uniform cube (that would be
    m l^2 / 6 = 5104 kg m^2); (2800, 2800, 2140) is physical (each moment <= sum of the other two).
  - The arm is mounted at the centre of the +z face, 1.75 m from the base CoM.
  - joint1 (axis z, the mount normal): roll/waist joint at the mount. link1 is a 0.25 m riser along
    +z, CoM at its middle.
  - joint2 (axis y, pitch) at the top of link1. link2 lies along its local +x (its small inertia
    0.35 is about x), length 3.5 m, CoM at its middle (1.75 m).
  - joint3 (axis y, pitch) at the end of link2 (3.5 m). link3 lies along its local +x, length
    3.5 m, CoM at 1.75 m; the end-effector site `ee` is at its tip (3.5 m).
  - Sign convention: a positive pitch (joint2, joint3) turns the link's +x towards -z, so
    joint2 < 0 raises link2 and joint3 > 0 bends the elbow back down ("elbow up").
  - Inertias are about each body's CoM, principal, with principal axes = body axes (no quat).

  Mass properties come only from the <inertial> elements; geoms are visual (class "visual":
  contype = conaffinity = 0, so no contacts, which would be external forces the analytic model
  lacks). No joint damping, armature or frictionloss: armature is not part of MuJoCo's body
  momentum and damping/friction are not in the momentum model either. Joint ranges are hard
  limits (autolimits): a limit that is hit acts as an internal constraint force (momentum is still
  conserved) but the joint then stops following its commanded rate; the ranges are sized so that
  the intended motions never touch them.

  Home pose (keyframe "home"): joint1 = 0, joint2 = -0.6, joint3 = 1.9. Chosen so that a
  straight hand line of 1.5 m from home in ANY direction stays inside the joint ranges below
  and away from singularities. The pose (0, -0.6, 1.2) (hand level with the shoulder,
  5.78 m out of a 7 m reach) fails: already a 1.0 m line straight outwards (+x) runs into the
  stretched singularity, because the free base pitches and recoils while the arm reaches out.
  From this home the hand is 3.82 m out and 1.40 m below the shoulder (x = 3.82, z = 0.60 in the
  base frame). At home the smallest singular value of the 3x3 ee position Jacobian is 2.42 m/rad
  (fixed base, jacp[:, 6:]) and 1.82 m/rad (generalized Jacobian J*, free base, zero momentum).
  Along 66 straight 1.5 m lines (6 axis and 60 random directions), integrated with J* and zero
  momentum, the joints stay in joint1 [-0.52, 0.52], joint2 [-1.33, 0.01], joint3 [1.20, 2.47],
  and the smallest singular value of J* stays >= 1.38 m/rad (fixed base >= 1.75 m/rad).
-->
<mujoco model="seed_3dof">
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

      <!-- mount at the centre of the +z face: 1.75 m = half of Table 1's l = 3.5 m -->
      <body name="link1" pos="0 0 1.75">
        <!-- joint1: waist/roll about the mount normal z. range: chosen +-pi/2 (the front half of the
             hand's sweep). Joint1 has no singularity of its own, and because the base is
             axisymmetric about z (Ixx = Iyy) and the arm is mounted on that axis, the free-floating
             joint-space inertia does not depend on joint1 at all; a 1.5 m line needs only +-0.52. -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg, l = 0.25 m, I = (0.10, 0.10, 0.10); CoM at the middle of the riser -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <!-- Table 1: length 0.25 m along +z; radius 0.15 m chosen (visual only) -->
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 0 0 0.25" size="0.15"/>

        <!-- top of link1: Table 1 l = 0.25 m -->
        <body name="link2" pos="0 0 0.25">
          <!-- joint2: shoulder pitch. range: chosen [-1.40, 0.10]. Lower end: link2 stays 0.17 rad
               short of vertical, i.e. of pointing along the joint1 axis. Upper end: link2 stays above
               the base's top face (it would cross the face edge at atan(0.25 / 1.75) = 0.142).
               Together with joint3 <= 2.6 the hand never reaches the joint1 axis (that needs
               joint3 = pi - 2 joint2 >= 2.94). 1.5 m lines from home need [-1.33, 0.01]. -->
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>
          <!-- Table 1, body 2: 60 kg, l = 3.5 m, I = (0.35, 14.4, 14.4); small inertia about x ->
               the link lies along x; CoM at its middle, 1.75 m -->
          <inertial pos="1.75 0 0" mass="60" diaginertia="0.35 14.4 14.4"/>
          <!-- Table 1: length 3.5 m along +x; radius 0.1 m chosen (visual only) -->
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 3.5 0 0" size="0.1"/>

          <!-- end of link2: Table 1 l = 3.5 m -->
          <body name="link3" pos="3.5 0 0">
            <!-- joint3: elbow pitch. range: chosen [1.0, 2.6]: 1.0 rad away from the stretched
                 singularity (joint3 = 0) and 0.54 rad away from the folded one (joint3 = pi, hand
                 back at the shoulder); elbow-up branch only. 1.5 m lines from home need [1.20, 2.47].
                 Tighter ranges would speed the servos up (see the gains) but cut the hand's workspace. -->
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
    The servo rates are the eigenvalues of M^-1 D, M the full free-floating mass matrix (9 x 9,
    mj_fullM) and D = diag(0,..,0, kv1, kv2, kv3); equivalently of H*^-1 K, H* the free-floating
    (base-recoil) joint-space inertia. Per joint: I_eff = 1 / (M^-1)_jj, tau = I_eff / kv.
    RK4 is explicit, so the fastest mode must satisfy lambda_max dt <= 0.05 at dt = 1e-3
    (fastest time constant >= 20 steps), over the whole joint range.
    Over the ranges above (grid 25^3 plus 2000 random samples; H* does not depend on joint1, checked
    to 4e-13):
      joint1: I_eff  69.5 .. 823  kg m^2 (smallest with the arm folded towards the z axis,
              joint2 = -1.40, joint3 = 2.60; largest in the most stretched pose,
              joint2 = -0.15, joint3 = 1.0)
      joint2: I_eff 295   .. 725  kg m^2
      joint3: I_eff  86.5 .. 188  kg m^2
    kv weights were searched (grid over kv2/kv1, kv3/kv1) for the fastest slowest mode over the
    range at lambda_max dt = 0.05, then rounded down to 2 significant digits:
      kv = (3400, 5400, 3500):
      tau1 20.5 .. 242 ms, tau2 54.7 .. 134 ms, tau3 24.7 .. 53.7 ms over the range;
      lambda_max dt = 0.0489 (max over the range, at joint2 = -1.40, joint3 = 2.60: fastest mode 20.5 ms);
      slowest mode over the range 4.13 1/s (242 ms, at joint2 = -0.15, joint3 = 1.0, arm stretched).
      At home: I_eff = (501, 577, 174) kg m^2, tau = (147, 107, 50) ms; modes of M^-1 D
      21.5, 7.96, 6.79 1/s (46, 126, 147 ms), lambda_max dt = 0.0215.
    What limits the speed is joint1: its effective inertia varies by 12x over the workspace and one
    gain has to serve both ends. Narrower joint2/joint3 ranges raise its minimum (joint2 in
    [-1.35, 0.05], joint3 in [1.1, 2.5] gives a slowest mode of 161 ms instead of 237 ms, both at
    optimal weights before rounding) but no longer leave margin around the 1.5 m lines. Unlimited
    ranges would allow I_eff1 = 0.80 kg m^2 (arm straight along the z axis) and force kv1 down 87x.
    ctrlrange / forcerange: none (unlimited): a saturated servo would stop following the
    commanded rates without any error. Joint torque = kv * rate error.
  -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="3400"/>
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
    <!-- base at the origin with identity attitude (quat w x y z = 1 0 0 0), arm at the home pose
         described at the top, at rest, servos commanding zero rate -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 1.9" qvel="0 0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
