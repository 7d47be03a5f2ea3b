<!--
  seed_3dof_flexible.xml: WRITTEN BY models/flexible_beam.py
  (python -m freefloat.models.flexible_beam); edit that module, not this file
  (tests/model/test_flexible.py checks they agree).

  The seed arm (seed_3dof.xml, Table 1 of Liu, Zhang, Tang 1996) with links 2 and 3 flexible:
  the paper's quasi-rigid premise (a flexible arm controlled as if rigid) made testable.
  Base, link1, joint1..3, their ranges, servos and motors, the home pose: as seed_3dof.xml.

  Each of links 2 and 3 is a lumped Euler-Bernoulli beam (Hencky bar chain): 2 passive hinges
  (class "elastic", about the link's y axis: bending in the arm's plane; out-of-plane bending and
  torsion are left rigid) at x_i = (i - 1/2) l, l = L / 2 = 1.75 m, joining 3 rigid
  segments (lengths l/2, l, ..., l, l/2). Spring stiffness k = EI / l: a beam segment of length l
  under a moment M turns by M l / EI.
  - Material (chosen): aluminium 6061-T6, E = 6.89e+10 Pa, rho = 2700 kg/m^3.
  - Cross-section (chosen): circular tube, outer radius r_o = 0.025 m, wall
    t = 12.35 mm from the tube's mass (area A = m_t / (rho L) = pi (r_o^2 - r_i^2)),
    area moment I = pi (r_o^4 - r_i^4) / 4 = 2.867e-07 m^4, EI = 19751.6 N m^2.
    A slender boom: first elastic mode a few Hz (large space arms: 0.1-5 Hz), fastest lumped
    mode inside RK4's stability at 1 ms (a 0.1 m tube of the same mass: 26x stiffer).
  - k = EI / l = 11286.6460474 N m/rad (x stiffness_scale; this file: 1).
  - Damping (chosen): stiffness-proportional, c = beta k, beta = 0.0002 s (a material loss
    property; scaled with k).
  - Spring reference: 0 (straight link); the elastic joints' ranges (+-0.5 rad) are never reached.

  Mass (Table 1 per link: 60 kg, CoM at 1.75 m, I = (0.35, 14.4, 14.4) kg m^2 about the CoM):
  a uniform 60 kg rod would have 61.25 kg m^2, so the link is a uniform tube of m_t = 13.8027 kg
  carrying a compact mass m_c = 46.1973 kg at mid-length (x = 1.75 m; the segment that holds
  it is the one starting there or containing it). m_t solves m_t L^2/12 + Ixx_t/2 + Ixx_c = 14.4
  (tube segments: Iyy = Ixx/2 + m l^2/12; compact mass: isotropic, its axial share), axial
  inertia 0.35 kg m^2 shared in proportion to mass. At rest each link's composite mass, CoM and
  inertia equal Table 1's (checked to 1e-12 by tests/model/test_flexible.py). Per link:
      segment 0: starts at x = 0 m, mass 3.45068 kg, CoM x = 0.4375 m (segment frame), I = (0.0201289, 0.230225, 0.230225) kg m^2
      segment 1: starts at x = 0.875 m, mass 53.0986 kg, CoM x = 0.875 m (segment frame), I = (0.309742, 2.0509, 2.0509) kg m^2
      segment 2: starts at x = 2.625 m, mass 3.45068 kg, CoM x = 0.4375 m (segment frame), I = (0.0201289, 0.230225, 0.230225) kg m^2
-->
<mujoco model="seed_3dof_flexible">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.00025"/>
  <!-- free-floating (no gravity), RK4 as seed_3dof.xml. timestep 0.25 ms, not 1 ms: the servos
       damp each chain's light root segment against its spring, a mode of 2.9/ms at home, so
       lambda dt = 0.73 here and 2.9 at 1 ms, beyond RK4's stability (2.785) -->

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <!-- class "elastic": the passive spring hinges the loader accepts without an actuator
         (models/README.md); the harness's controller never sees them -->
    <default class="elastic">
      <joint type="hinge" axis="0 1 0" range="-0.5 0.5" springref="0"/>
    </default>
  </default>

  <worldbody>
    <body name="base">
      <freejoint name="base_free"/>
      <!-- Table 1, body 0, as seed_3dof.xml -->
      <inertial pos="0 0 0" mass="2500" diaginertia="2800 2800 2140"/>
      <geom name="base_geom" class="visual" type="box" size="1.75 1.75 1.75" rgba="0.7 0.7 0.8 1"/>
      <site name="base_site" pos="0 0 0" size="0.05"/>
      <body name="link1" pos="0 0 1.75">
        <!-- joint1: waist, as seed_3dof.xml -->
        <joint name="joint1" type="hinge" axis="0 0 1" range="-1.5707963 1.5707963"/>
        <!-- Table 1, body 1: 20 kg riser of 0.25 m, rigid -->
        <inertial pos="0 0 0.125" mass="20" diaginertia="0.1 0.1 0.1"/>
        <geom name="link1_geom" class="visual" type="cylinder" fromto="0 0 0 0 0 0.25" size="0.15"/>
        <!-- link2 on top of link1 (0.25 m riser) -->
        <body name="link2" pos="0 0 0.25">
          <!-- joint2: shoulder pitch, as seed_3dof.xml -->
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.4 0.1"/>
          <inertial pos="0.4375 0 0" mass="3.4506753991" diaginertia="0.0201289398281 0.230224749284 0.230224749284"/>
          <geom name="link2_geom" class="visual" type="capsule" fromto="0 0 0 0.875 0 0" size="0.1"/>
          <body name="link2_seg1" pos="0.875 0 0">
            <joint name="link2_flex1" class="elastic" stiffness="11286.6460474" damping="2.25732920948"/>
            <inertial pos="0.875 0 0" mass="53.0986492018" diaginertia="0.309742120344 2.05089541547 2.05089541547"/>
            <geom name="link2_seg1_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
            <body name="link2_seg2" pos="1.75 0 0">
              <joint name="link2_flex2" class="elastic" stiffness="11286.6460474" damping="2.25732920948"/>
              <inertial pos="0.4375 0 0" mass="3.4506753991" diaginertia="0.0201289398281 0.230224749284 0.230224749284"/>
              <geom name="link2_seg2_geom" class="visual" type="capsule" fromto="0 0 0 0.875 0 0" size="0.1"/>
              <!-- link3 at the tip of link2 (3.5 m from joint2) -->
              <body name="link3" pos="0.875 0 0">
                <!-- joint3: elbow pitch at the end of link2, as seed_3dof.xml -->
                <joint name="joint3" type="hinge" axis="0 1 0" range="1.0 2.6"/>
                <inertial pos="0.4375 0 0" mass="3.4506753991" diaginertia="0.0201289398281 0.230224749284 0.230224749284"/>
                <geom name="link3_geom" class="visual" type="capsule" fromto="0 0 0 0.875 0 0" size="0.1"/>
                <body name="link3_seg1" pos="0.875 0 0">
                  <joint name="link3_flex1" class="elastic" stiffness="11286.6460474" damping="2.25732920948"/>
                  <inertial pos="0.875 0 0" mass="53.0986492018" diaginertia="0.309742120344 2.05089541547 2.05089541547"/>
                  <geom name="link3_seg1_geom" class="visual" type="capsule" fromto="0 0 0 1.75 0 0" size="0.1"/>
                  <body name="link3_seg2" pos="1.75 0 0">
                    <joint name="link3_flex2" class="elastic" stiffness="11286.6460474" damping="2.25732920948"/>
                    <inertial pos="0.4375 0 0" mass="3.4506753991" diaginertia="0.0201289398281 0.230224749284 0.230224749284"/>
                    <geom name="link3_seg2_geom" class="visual" type="capsule" fromto="0 0 0 0.875 0 0" size="0.1"/>
                    <!-- end effector at the tip of link3 (3.5 m from joint3) -->
                    <site name="ee" pos="0.875 0 0" size="0.05"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- servos and motors on the actuated joints only, as seed_3dof.xml (kv sized there for the
       rigid arm: the controller's model) -->
  <actuator>
    <velocity name="joint1_vel" joint="joint1" kv="3400"/>
    <velocity name="joint2_vel" joint="joint2" kv="5400"/>
    <velocity name="joint3_vel" joint="joint3" kv="3500"/>
    <motor name="joint1_motor" joint="joint1" gear="1" ctrlrange="-200 200"/>
    <motor name="joint2_motor" joint="joint2" gear="1" ctrlrange="-200 200"/>
    <motor name="joint3_motor" joint="joint3" gear="1" ctrlrange="-200 200"/>
  </actuator>

  <keyframe>
    <!-- seed_3dof.xml's home, links straight (elastic joints at their spring reference 0) -->
    <key name="home" qpos="0 0 0 1 0 0 0 0 -0.6 0 0 1.9 0 0"/>
  </keyframe>
</mujoco>
