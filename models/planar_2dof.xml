<!--
  planar_2dof.xml: a planar free-floating robot with two links, for the nonholonomic base
  rotation: a closed loop in joint space leaves a net base rotation, which the analytic model
  gets by quadrature of the momentum constraint along the recorded joint path.
  A free base (100 kg box) and two links on hinges about z, zero gravity, no contacts.

  Why the motion stays exactly planar: both hinge axes are z; every CoM lies in the plane z = 0
  (in body frames that all share the world z axis); z is a principal axis of every body
  (diaginertia, no quat). Starting at rest, only the base's x, y and yaw move.

  Why the closed forms are non-trivial: joint1 is NOT at the base CoM (it is at the base edge,
  x = +0.5 m), the link CoMs are 0.5 m from their joints, and the links have different masses,
  so the base yaw rate depends on both joint angles.
  Base and link1 are identical to planar_1dof.xml. All parameters are chosen (the paper has no
  planar case); see each comment.
-->
<mujoco model="planar_2dof">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>
  <!-- gravity 0: free-floating. RK4: conserves momentum to ~1e-9 relative at dt = 1e-3.
       timestep 1e-3 s: chosen, as for the seed model; the gains below are sized for it. -->

  <default>
    <default class="visual">
      <!-- chosen: visual-only geometry, never colliding (no contacts at all), in group 2 -->
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <!-- chosen: 100 kg; CoM at the box centre = body origin; inertia round values close to a
           uniform 1 x 1 x 0.5 m box (10.4, 10.4, 16.7); physical: Ixx + Iyy = 20 >= Izz = 16 and
           Ixx + Izz >= Iyy -->
      <inertial pos="0 0 0" mass="100" diaginertia="10 10 16"/>
      <!-- chosen: 1 x 1 x 0.5 m box (half-sizes), visual only -->
      <geom name="base_geom" class="visual" type="box" size="0.5 0.5 0.25" rgba="0.7 0.7 0.8 1"/>
      <!-- chosen: a frame at the base origin (= base CoM) for the code to read -->
      <site name="base_site" pos="0 0 0" size="0.02"/>

      <!-- chosen: mount at the centre of the base's +x edge face, 0.5 m from the base CoM -->
      <body name="link1" pos="0.5 0 0">
        <!-- joint1: axis z. range: chosen [-2.5, 2.5]: wide loops for the quadrature tests; at +-2.5
             link1 is swung back over the base (no contacts, so only visual overlap). -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
        <!-- chosen: 10 kg, 1 m uniform rod of radius 0.05 m along x, CoM at its middle (0.5 m):
             Ixx = m r^2 / 2 = 0.0125, Iyy = Izz = m (3 r^2 + l^2) / 12 = 0.8396 -> 0.84 -->
        <inertial pos="0.5 0 0" mass="10" diaginertia="0.0125 0.84 0.84"/>
        <!-- chosen: length 1 m along +x, radius 0.05 m (visual only) -->
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>

        <!-- tip of link1 (1 m) -->
        <body name="link2" pos="1 0 0">
          <!-- joint2: axis z. range: chosen [-2.5, 2.5], both elbow branches, 0.64 rad short of
               folding link2 back onto link1 (+-pi). joint2 = 0 (stretched) is the singularity of
               the planar ee position Jacobian and lies inside the range on purpose: joint-space
               loops may cross it; a Cartesian controller must keep away from it. -->
          <joint name="joint2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
          <!-- chosen: 5 kg (half of link1, so the two links differ), 1 m uniform rod of radius
               0.05 m along x, CoM at its middle: Ixx = 0.00625, Iyy = Izz = 0.4198 -> 0.42 -->
          <inertial pos="0.5 0 0" mass="5" diaginertia="0.00625 0.42 0.42"/>
          <!-- chosen: length 1 m along +x, radius 0.04 m (visual only) -->
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.04"/>
          <!-- end effector at the tip of link2 (1 m) -->
          <site name="ee" pos="1 0 0" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>

  <!--
    Velocity servos: force = kv (ctrl - qdot), ctrl = commanded joint rate [rad/s]; kv in [N m s/rad].
    The servo rates are the eigenvalues of M^-1 D (M the 8 x 8 free-floating mass matrix,
    D = diag(0,..,0, kv1, kv2)); per joint I_eff = 1 / (M^-1)_jj about z (the base recoils),
    tau = I_eff / kv. RK4 is explicit: require lambda_max dt <= 0.05 at dt = 1e-3 (fastest time
    constant >= 20 steps) over the whole range.
    Over the ranges (grid 61 x 61 plus 3000 random samples):
      joint1: I_eff 2.49 (both joints 0, stretched) .. 6.67 kg m^2 (joint1 = -2.5, joint2 = 1.5)
      joint2: I_eff 0.49 (both joints 0)            .. 1.62 kg m^2 (joint1 = joint2 = -2.33)
    kv weights were searched (grid over kv2/kv1) for the fastest slowest mode over the range at
    lambda_max dt = 0.05, then set to 2 significant digits with lambda_max dt <= 0.05:
      kv = (77, 13):
      tau1 32.4 .. 86.6 ms, tau2 37.7 .. 124 ms over the range;
      lambda_max dt = 0.0497 (at joint1 = joint2 = 0, where the coupled fast mode is 20.1 ms);
      slowest mode over the range 4.92 1/s (203 ms, at joint1 = -2.5, joint2 = -0.25).
      At home: I_eff = (2.77, 0.59) kg m^2, tau = (36.0, 45.7) ms; modes 23.6 and 136 ms.
    The slow coupled mode (links moving against each other) is about 10x slower than the fast one
    everywhere in the range; narrowing the ranges barely changes it (joint1 within +-1.6: 178 ms at optimal weights).
    ctrlrange / forcerange: none (unlimited): a saturated servo would stop following the
    commanded rates without any error. Joint torque = kv * rate error.
  -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="77"/>
    <velocity name="joint2_vel" joint="joint2" kv="13"/>
    <!-- Motors: force = ctrl [N m] (gear 1), next to the velocity servos on the same joints.
         The controller's command kind picks the set: joint rates drive the servos (motors at
         ctrl = 0: zero force); joint torques drive the motors (the harness zeroes the servos'
         gain and bias on the run's model: a servo at ctrl = 0 would damp the joint).
         ctrlrange: none (unlimited torque); a scenario that needs limits uses a model variant. -->
    <motor name="joint1_motor" joint="joint1" gear="1"/>
    <motor name="joint2_motor" joint="joint2" gear="1"/>
  </actuator>

  <keyframe>
    <!-- base at the origin with identity attitude (quat w x y z = 1 0 0 0); joint1 = 0.3,
         joint2 = 0.5: chosen, away from the stretched singularity (joint2 = 0) and from symmetric
         configurations -->
    <key name="home" qpos="0 0 0 1 0 0 0 0.3 0.5" qvel="0 0 0 0 0 0 0 0" ctrl="0 0 0 0"/>
  </keyframe>
</mujoco>
