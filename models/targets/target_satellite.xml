<!--
  target_satellite.xml: a defunct box-shaped satellite, free-floating, no actuators: a target
  for impact and capture scenarios (validation/model/targets.py puts it into a scene beside a
  robot; a scenario names it in [[target]]).

  Numbers and their sources:
  - mass 410 kg: the target satellite "Orihime" of NASDA's ETS-VII mission (chaser "Hikoboshi"
    2450 kg, target 410 kg; Oda, "Experiences and lessons learned from the ETS-VII robot
    satellite", ICRA 2000), the one flown free-floating target of a space manipulator.
  - hull: chosen, a 1.2 x 1.0 x 0.8 m box (half-sizes 0.6 0.5 0.4), of the order of Orihime's
    bus. Its inertia is that of a uniform box of that mass, m (b^2 + c^2) / 12 etc.:
    principal (56.03, 71.07, 83.37) kg m^2.
  - principal axes: chosen, turned from the hull axes by 20 deg about z then 10 deg about x
    (an off-axis apogee tank and solar array, as a real bus has), which gives the full,
    non-diagonal inertia below about the CoM in the body frame, R diag(I) R^T rounded to 0.01
    (its eigenvalues 56.04, 71.07, 83.37 kg m^2: physical, A + B >= C).
  - CoM: chosen, 3 / -2 / 1 cm off the hull centre (propellant not centred).
  - grapple handle: chosen, a 0.25 m bar of radius 2.5 cm standing out 0.15 m from the centre of
    the +y face, with the site "grapple" at its tip (the point a capture aims at; the
    moving-target reference's line ends there).
  Geoms are visual (class "visual": contype = conaffinity = 0): this file alone never collides;
  a scenario's [contact] declares which of its geoms may touch which hand geom (explicit
  <pair>s built into the scene), every other pair stays impossible. The hull geom
  "target_hull" is the one the shipped impact scenarios declare.
-->
<mujoco model="target_satellite">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" integrator="RK4" timestep="0.001"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <worldbody>
    <body name="target">
      <freejoint name="target_free"/>
      <!-- 410 kg (ETS-VII Orihime); full inertia about the CoM, body axes (see the header) -->
      <inertial pos="0.03 -0.02 0.01" mass="410"
                fullinertia="57.84 69.64 83.00 -4.95 0.72 -1.98"/>
      <geom name="target_hull" class="visual" type="box" size="0.6 0.5 0.4"
            rgba="0.85 0.65 0.2 1"/>
      <geom name="grapple_handle" class="visual" type="capsule" fromto="0 0.5 0 0 0.65 0"
            size="0.025" rgba="0.3 0.3 0.3 1"/>
      <site name="grapple" pos="0 0.65 0" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
