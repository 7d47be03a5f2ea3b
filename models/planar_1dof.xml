<!--
  planar_1dof.xml: the smallest free-floating robot, for the closed-form (holonomic) base rotation.
  A free base (100 kg box) with one link on a hinge about z, zero gravity, no contacts.

  Why the motion stays exactly planar: the hinge axis is z; every CoM lies in the plane z = 0
  (in body frames that all share the world z axis); z is a principal axis of every body
  (diaginertia, no quat). Starting at rest, only the base's x, y and yaw move; the other base
  coordinates stay at zero up to round-off.

  Why the closed form is non-trivial: the joint is NOT at the base CoM (it is at the base edge,
  x = +0.5 m) and the link's CoM is 0.5 m from the joint, so the base both translates and rotates
  and the rotation depends on the joint angle through the distance between the two CoMs.
  All parameters are chosen (the paper has no planar case); see each comment.
-->
<mujoco model="planar_1dof">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>
  <!-- gravity 0: free-floating. RK4: conserves momentum to ~1e-9 relative at dt = 1e-3.
       timestep 1e-3 s: chosen, as for the seed model; the gain below is sized for it. -->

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
        <!-- joint1: axis z. range: chosen [-2.5, 2.5]: wide sweeps for the closed-form tests;
             at +-2.5 the link is swung back over the base (no contacts, so only visual overlap),
             0.64 rad short of pointing straight back through the base (+-pi). -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
        <!-- chosen: 10 kg, 1 m uniform rod of radius 0.05 m along x, CoM at its middle (0.5 m):
             Ixx = m r^2 / 2 = 0.0125, Iyy = Izz = m (3 r^2 + l^2) / 12 = 0.8396 -> 0.84 -->
        <inertial pos="0.5 0 0" mass="10" diaginertia="0.0125 0.84 0.84"/>
        <!-- chosen: length 1 m along +x, radius 0.05 m (visual only) -->
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
        <!-- end effector at the tip of link1 (1 m) -->
        <site name="ee" pos="1 0 0" size="0.02"/>
      </body>
    </body>
  </worldbody>

  <!--
    Velocity servo: force = kv (ctrl - qdot), ctrl = commanded joint rate [rad/s]; kv in [N m s/rad].
    One joint: the servo rate is kv / I_eff, I_eff = 1 / (M^-1)_66 the free-floating effective
    inertia about z (the base recoils in x, y and yaw). RK4 is explicit: require
    lambda_max dt = kv / min(I_eff) dt <= 0.05 at dt = 1e-3 (time constant >= 20 steps).
    Over the range (grid of 61 plus 3000 random samples):
      I_eff 1.99 kg m^2 (joint1 = 0, link straight out) .. 3.02 kg m^2 (joint1 = +-2.5).
      (Fixed base it would be 0.84 + 10 * 0.5^2 = 3.34: the base's recoil reduces it.)
    kv = 99 (largest 2-significant-digit value with lambda_max dt <= 0.05):
      tau = 20.1 .. 30.5 ms over the range, lambda_max dt = 0.0496; at home I_eff = 2.03, tau = 20.5 ms.
    ctrlrange / forcerange: none (unlimited): a saturated servo would stop following the
    commanded rate without any error. Joint torque = kv * rate error.
  -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="99"/>
    <!-- Motors: force = ctrl [N m] (gear 1), next to the velocity servos on the same joints.
         The controller's command kind picks the set: joint rates drive the servos (motors at
         ctrl = 0: zero force); joint torques drive the motors (the harness zeroes the servos'
         gain and bias on the run's model: a servo at ctrl = 0 would damp the joint).
         ctrlrange: none (unlimited torque); a scenario that needs limits uses a model variant. -->
    <motor name="joint1_motor" joint="joint1" gear="1"/>
  </actuator>

  <keyframe>
    <!-- base at the origin with identity attitude (quat w x y z = 1 0 0 0); joint1 = 0.3: chosen,
         not a symmetric configuration (joint1 = 0 puts both CoMs on the x axis) -->
    <key name="home" qpos="0 0 0 1 0 0 0 0.3" qvel="0 0 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
