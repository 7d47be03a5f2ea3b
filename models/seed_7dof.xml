<!--
  seed_7dof.xml: a redundant 7-joint arm on the source paper's satellite (Liu, Zhang, Tang 1996,
  Table 1 base), for the reaction null space (Nenchev & Yoshida; ETS-VII 1999): with 7 joints and
  a 3-D hand position task, 3 + 3 <= 7, so the hand can follow a line while the base attitude
  stays exactly constant. Zero gravity, no contacts. MuJoCo integrates this file; Pinocchio
  builds the same model from it.

  Where the numbers come from:
  - Base: Table 1 body 0 as in seed_3dof.xml (2500 kg, I = (2800, 2800, 2140) kg m^2, a 3.5 m
    cube, arm mounted at the centre of the +z face, 1.75 m from the base CoM).
  - link1: Table 1 body 1 unchanged (20 kg, 0.25 m riser along +z, joint1 about z).
  - The two 3.5 m links of Table 1 (60 kg each) are each split at mid-length into two 1.75 m,
    30 kg halves, with a roll joint (about the link axis x) between the halves: upper arm =
    link2 (joint2, shoulder pitch, y) + link3 (joint3, upper-arm roll, x); forearm = link4
    (joint4, elbow pitch, y) + link5 (joint5, forearm roll, x). Splitting keeps the paper's
    reach (0.25 + 3.5 + 3.5 m) and arm mass (140 kg); each half gets half the link's mass, its
    CoM at its middle, and the Table 1 moments scaled for a body of half the mass and half the
    length: Ixx (about the axis: same cross-section) 0.35 / 2 = 0.175, Iyy = Izz 14.4 x (1/2) x
    (1/2)^2 = 1.8 kg m^2 (the scaling m l^2 of a slender body; A + B >= C holds).
  - Wrist (chosen; the paper has none): link6 (joint6, wrist pitch, y) and link7 (joint7, wrist
    yaw, z, perpendicular to both joint6 and the link axis, so the wrist can point the hand in
    two directions), each a 10 kg, 0.5 m solid cylinder of radius 0.1 m along x: Ixx = m r^2 / 2
    = 0.05, Iyy = Izz = m (3 r^2 + l^2) / 12 = 0.233 kg m^2. The end-effector site `ee` is at
    the tip of link7. A light wrist is what real arms carry, and it is what makes reactionless
    motion rich: it moves the hand with little reaction while the heavy links compensate.
  - Total: base 2500 + arm 160 = 2660 kg; reach 8.25 m from the mount.
  - Joint axes: pitch joints y, roll joints x (the link axis), joint1 and joint7 z. Sign
    conventions as in seed_3dof.xml (joint2 < 0 raises the upper arm, joint4 > 0 bends the elbow
    back down). Inertias about each CoM, principal axes = body axes.

  Home pose (keyframe "home"): joints (0, -0.6, 0.3, 1.9, 0.3, -0.5, 0.4): the seed arm's home
  (joint2 = -0.6, elbow joint4 = 1.9) with the rolls and the wrist off zero, so that no two
  axes are aligned (at zero rolls joint3/joint5 would only add the same pitch plane). The hand
  is at (4.41, 1.31, 0.09) m in the base frame. At home: singular values of the 3-row J*
  (free base, zero momentum) 5.43, 4.55, 1.68 m/rad; of the base-rotation rows J_bw of the
  base reaction map 0.391, 0.285, 0.055 rad/rad (full rank: the reaction null space is 4-D);
  of the hand task restricted to it, J* N_r: 4.29, 0.535, 0.342 m/rad (so the reactionless
  line below is far from a reactionless singularity).
  Reactionless motion is restricted: along 26 straight 1 m lines from home (6 axis and 20
  random directions, integrated kinematically with the reactionless controller), 5 stay in
  the joint ranges above with J* N_r well conditioned; the others run into a reactionless
  singularity or a wrist limit. The shipped line, offset (-0.97, -0.2, -0.15) m, keeps
  sigma_min(J* N_r) >= 0.34 m/rad and the joints within joint4 [1.90, 2.18], joint6
  [-0.87, -0.50], joint7 [0.40, 0.65], the others within 0.06 rad of home.

  Ranges (hard limits, autolimits) are chosen narrow around the intended motions, for the
  servos (see the gains): joint1 +-0.5, joint2 [-1.0, -0.2], joint3 +-0.6, joint4 [1.5, 2.4],
  joint5 +-0.6, joint6 [-1.2, 0.2], joint7 [-0.4, 1.2] rad. Wider ranges let the arm fold
  towards the joint1 axis (joint1 I_eff down to 8.7 kg m^2 with joint3/joint5 at +-pi/2) and
  push the slowest servo mode to 6 s. No joint damping, armature or friction (see
  seed_3dof.xml: none of them is in the momentum model). Geoms are visual only.
-->
<mujoco model="seed_7dof">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>
  <!-- as seed_3dof.xml: zero gravity, RK4 (momentum to ~1e-13 here), 1 ms (the gains are sized
       for it) -->
  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0" mass="2500" diaginertia="2800 2800 2140"/>
      <geom name="base_geom" class="visual" type="box" size="1.75 1.75 1.75" rgba="0.7 0.7 0.8 1"/>
      <site name="base_site" pos="0 0 0" size="0.05"/>
      <body name="link1" pos="0 0 1.75">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-0.5 0.5"/>
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <geom name="link1_geom" class="visual" type="capsule" fromto="0 0 0 0 0 0.25" size="0.15"/>
        <body name="link2" pos="0 0 0.25">
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.0 -0.2"/>
          <inertial pos="0.875 0 0" mass="30" diaginertia="0.175 1.8 1.8"/>
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
          <body name="link3" pos="1.75 0 0">
            <joint name="joint3" type="hinge" axis="1 0 0" range="-0.6 0.6"/>
            <inertial pos="0.875 0 0" mass="30" diaginertia="0.175 1.8 1.8"/>
            <geom name="link3_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
            <body name="link4" pos="1.75 0 0">
              <joint name="joint4" type="hinge" axis="0 1 0" range="1.5 2.4"/>
              <inertial pos="0.875 0 0" mass="30" diaginertia="0.175 1.8 1.8"/>
              <geom name="link4_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
              <body name="link5" pos="1.75 0 0">
                <joint name="joint5" type="hinge" axis="1 0 0" range="-0.6 0.6"/>
                <inertial pos="0.875 0 0" mass="30" diaginertia="0.175 1.8 1.8"/>
                <geom name="link5_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
                <body name="link6" pos="1.75 0 0">
                  <joint name="joint6" type="hinge" axis="0 1 0" range="-1.2 0.2"/>
                  <inertial pos="0.25 0 0" mass="10" diaginertia="0.05 0.233 0.233"/>
                  <geom name="link6_geom" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.08"/>
                  <body name="link7" pos="0.5 0 0">
                    <joint name="joint7" type="hinge" axis="0 0 1" range="-0.4 1.2"/>
                    <inertial pos="0.25 0 0" mass="10" diaginertia="0.05 0.233 0.233"/>
                    <geom name="link7_geom" class="visual" type="capsule" fromto="0 0 0 0.5 0 0" size="0.08"/>
                    <site name="ee" pos="0.5 0 0" size="0.05"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <!--
    Velocity servos: force = kv (ctrl - qdot) [N m], sized as in seed_3dof.xml: modes = the
    eigenvalues of M^-1 D (M the 13 x 13 free-floating mass matrix, D = diag(0_6, kv)), and the
    fastest mode must satisfy lambda_max dt <= 0.05 at dt = 1e-3 over the whole joint range.
    Effective inertias I_eff = 1 / (M^-1)_jj over the ranges (3000 random samples):
      joint1 84.1 .. 359, joint2 416 .. 797, joint3 34.5 .. 187, joint4 199 .. 413,
      joint5 0.275 .. 1.64, joint6 1.39 .. 5.13, joint7 0.205 .. 0.780 kg m^2.
    The wrist is ~1000x lighter than the shoulder, so the gains span 3 decades. kv maximise the
    slowest mode at lambda_max dt = 0.05 (coordinate search in log kv over 600 samples, checked
    on 3000 others), rounded down to 2 significant digits:
      kv = (1800, 5400, 910, 3000, 13, 28, 4.8) N m s/rad;
      lambda_max dt = 0.049 (max over the range); slowest mode over the range 1.04 1/s (0.96 s);
      at home the modes are 1.26, 2.61, 5.04, 9.26, 12.9, 18.5, 37.7 1/s (lambda dt 0.038).
    The slowest mode (~1 s) is 4x slower than seed_3dof's (242 ms): the light wrist and the heavy
    shoulder cannot both be fast under one timestep. A rate controller's gain must stay
    <= 4 lambda_min (validation/servo.py): <= 4 1/s here. What the slow servos cost a reactionless
    rate run is measured in validation/scenarios/seed7-line-reactionless-servo.toml.
    Motors (force = ctrl, gear 1) on every joint for the torque controllers, as in
    seed_3dof.xml; ctrlrange +-200 N m: far above the shipped torque runs' peaks.
  -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="1800"/>
    <velocity name="joint2_vel" joint="joint2" kv="5400"/>
    <velocity name="joint3_vel" joint="joint3" kv="910"/>
    <velocity name="joint4_vel" joint="joint4" kv="3000"/>
    <velocity name="joint5_vel" joint="joint5" kv="13"/>
    <velocity name="joint6_vel" joint="joint6" kv="28"/>
    <velocity name="joint7_vel" joint="joint7" kv="4.8"/>
    <motor name="joint1_motor" joint="joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="joint2_motor" joint="joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="joint3_motor" joint="joint3" gear="1" ctrlrange="-200 200"/>
    <motor name="joint4_motor" joint="joint4" gear="1" ctrlrange="-200 200"/>
    <motor name="joint5_motor" joint="joint5" gear="1" ctrlrange="-200 200"/>
    <motor name="joint6_motor" joint="joint6" gear="1" ctrlrange="-200 200"/>
    <motor name="joint7_motor" joint="joint7" gear="1" ctrlrange="-200 200"/>
  </actuator>
  <keyframe>
    <!-- base at the origin, identity attitude, arm at the home pose above, at rest -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 0.3 1.9 0.3 -0.5 0.4" qvel="0 0 0 0 0 0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
